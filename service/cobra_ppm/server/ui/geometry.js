// Scene geometry for drawing: the same conventions as cobra_ppm.core.geometry and .scene.
// Quaternions are [x, y, z, w]; sizes are full edge lengths; z is up, table at z = 0.

export const DEFAULT_SIZE = [0.075, 0.075, 0.075];
export const IDENTITY = [0, 0, 0, 1];

/** Rotation matrix (rows) of a unit quaternion [x, y, z, w]. */
export function rotation(q) {
  const [x, y, z, w] = normalise(q);
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
  ];
}

function normalise(q) {
  const n = Math.hypot(...q) || 1;
  return q.map((v) => v / n);
}

/** Heading of a block: angle of its x axis projected onto the table, radians. */
export function yawOf(q) {
  const r = rotation(q);
  return Math.atan2(r[1][0], r[0][0]);
}

/** Quaternion of a pure rotation about z by `yaw` radians. */
export function yawQuaternion(yaw) {
  return [0, 0, Math.sin(yaw / 2), Math.cos(yaw / 2)];
}

/** A wire block with the server's defaults filled in (orientation, size). */
export function resolved(block) {
  return {
    position: block.position,
    orientation: block.orientation || IDENTITY,
    size: block.size || DEFAULT_SIZE,
  };
}

/** The 8 corners of a box in the world frame. */
export function corners(position, orientation, size) {
  const r = rotation(orientation);
  const out = [];
  for (const sx of [-1, 1]) {
    for (const sy of [-1, 1]) {
      for (const sz of [-1, 1]) {
        const local = [(sx * size[0]) / 2, (sy * size[1]) / 2, (sz * size[2]) / 2];
        out.push([0, 1, 2].map((i) => position[i] + r[i][0] * local[0] + r[i][1] * local[1] + r[i][2] * local[2]));
      }
    }
  }
  return out;
}

/** Half the vertical extent of a rotated box. */
export function verticalHalf(orientation, size) {
  const r = rotation(orientation);
  return 0.5 * (Math.abs(r[2][0]) * size[0] + Math.abs(r[2][1]) * size[1] + Math.abs(r[2][2]) * size[2]);
}

/** Re-seat heights as the model seats a column: keep x, y; each block rests on the one
 * before it in ``order`` (default: the list order), the first on the table. */
export function seat(positions, blocks, order = blocks.map((_, i) => i)) {
  const out = positions.map((p) => [p[0], p[1], p[2]]);
  let top = 0;
  for (const i of order) {
    const b = resolved(blocks[i]);
    const half = verticalHalf(b.orientation, b.size);
    out[i][2] = top + half;
    top += 2 * half;
  }
  return out;
}

/** Re-seat heights as the model seats a scene (SPEC §9, ``geometry.seat_scene``): keep
 * x, y; in order of perceived height, each block on the highest top face among the
 * blocks ``beneath`` it that its footprint overlaps at its new place, else on the table. */
export function seatScene(positions, blocks, beneath) {
  const out = positions.map((p) => [p[0], p[1], p[2]]);
  const prints = blocks.map((block, i) => footprint({ ...block, position: out[i] }));
  const tops = new Array(blocks.length).fill(0);
  for (const i of heightOrder(blocks)) {
    const b = resolved(blocks[i]);
    const half = verticalHalf(b.orientation, b.size);
    let base = 0;
    for (const j of beneath[i]) {
      if (overlapDepth(prints[i], prints[j]) > 0) base = Math.max(base, tops[j]);
    }
    tops[i] = base + 2 * half;
    out[i][2] = tops[i] - half;
  }
  return out;
}

/** Block indices by perceived centre height, the order the server seats a scene in. */
export function heightOrder(blocks) {
  const key = (i) => resolved(blocks[i]).position;
  return blocks.map((_, i) => i).sort((a, b) => key(a)[2] - key(b)[2] || key(a)[0] - key(b)[0] || key(a)[1] - key(b)[1]);
}

/** The vertical tolerance of the server's support test: 3·√2·σ_z/√looks + 2 mm. */
export function supportTolerance(sigmaZ, looks = 1) {
  return (3 * Math.SQRT2 * sigmaZ) / Math.sqrt(looks) + 0.002;
}

/** For each block, the blocks it may come to rest on in a sampled state: every block
 * perceived beneath it (a lower centre, a top face no higher than its bottom + ``tol``). */
export function beneathOf(blocks, tol) {
  const r = blocks.map(resolved);
  const half = r.map((b) => verticalHalf(b.orientation, b.size));
  return r.map((b, i) => r.map((_, j) => j).filter((j) =>
    j !== i && r[j].position[2] < b.position[2] && r[j].position[2] + half[j] <= b.position[2] - half[i] + tol));
}

/** The blocks bottom-up when the answer's ``support`` is one column (each block on the
 * one before it, the first on the table), else null. */
export function columnOrder(support) {
  const n = support.length;
  const onTable = support.filter((s) => s.rests_on.length === 0);
  if (n === 0 || onTable.length !== 1) return null;
  const above = new Map();
  for (const s of support) {
    if (s.rests_on.length > 1) return null;
    if (s.rests_on.length === 1) {
      if (above.has(s.rests_on[0])) return null;
      above.set(s.rests_on[0], s.block);
    }
  }
  const order = [onTable[0].block];
  while (above.has(order[order.length - 1]) && order.length <= n) order.push(above.get(order[order.length - 1]));
  return order.length === n ? order : null;
}

/** Sampled positions re-seated as the server does: along the answer's ``support`` (a
 * column, or a scene with the vertical tolerance ``tol``); in list order without one. */
export function seatSample(positions, blocks, support, tol) {
  if (!support || support.length !== blocks.length) return seat(positions, blocks);
  const order = columnOrder(support);
  return order ? seat(positions, blocks, order) : seatScene(positions, blocks, beneathOf(blocks, tol));
}

/** Perceived top face height of a block. */
export function topOf(block) {
  const b = resolved(block);
  return b.position[2] + verticalHalf(b.orientation, b.size);
}

/** The default placement target: the highest block, ties to the last listed. */
export function defaultTarget(blocks) {
  let best = 0;
  blocks.forEach((block, i) => { if (topOf(block) >= topOf(blocks[best])) best = i; });
  return [best];
}

/** A ``target`` as the wire takes it (an index, an id, or [i, j]) as block indices, or
 * null when it names no block of ``blocks`` (the server then says why). */
export function targetIndices(raw, blocks) {
  const one = (ref) => {
    if (typeof ref === "string") {
      const i = blocks.findIndex((b) => b.id === ref);
      return i >= 0 ? i : null;
    }
    return Number.isInteger(ref) && ref >= 0 && ref < blocks.length ? ref : null;
  };
  const refs = Array.isArray(raw) ? raw : [raw];
  if (refs.length < 1 || refs.length > 2) return null;
  const indices = refs.map(one);
  if (indices.includes(null) || (indices.length === 2 && indices[0] === indices[1])) return null;
  return indices;
}

/** The face a placement aims at (``geometry.target_face``): the target block, or for two
 * the rectangle in the first one's frame that spans both footprints; ``top`` is the
 * height of its top face. */
export function targetFace(blocks, indices) {
  const targets = indices.map((i) => resolved(blocks[i]));
  const top = Math.max(...indices.map((i) => topOf(blocks[i])));
  if (targets.length === 1) return { ...targets[0], top };
  const first = targets[0];
  const yaw = yawOf(first.orientation);
  const [c, s] = [Math.cos(yaw), Math.sin(yaw)];
  const pts = indices.flatMap((i) => footprint(blocks[i]));
  const us = pts.map(([x, y]) => c * x + s * y);
  const vs = pts.map(([x, y]) => -s * x + c * y);
  const [u0, u1, v0, v1] = [Math.min(...us), Math.max(...us), Math.min(...vs), Math.max(...vs)];
  const [cu, cv] = [(u0 + u1) / 2, (v0 + v1) / 2];
  return {
    position: [c * cu - s * cv, s * cu + c * cv, Math.max(...targets.map((b) => b.position[2]))],
    orientation: first.orientation,
    size: [u1 - u0, v1 - v0, first.size[2]],
    top,
  };
}

/** How deep two convex footprints overlap (separating axes); > 0 when they share area. */
export function overlapDepth(a, b) {
  let depth = Infinity;
  for (const poly of [a, b]) {
    for (let k = 0; k < poly.length; k++) {
      const [p, q] = [poly[k], poly[(k + 1) % poly.length]];
      const n = [q[1] - p[1], p[0] - q[0]];
      const length = Math.hypot(...n) || 1;
      const project = (pts) => pts.map(([x, y]) => (x * n[0] + y * n[1]) / length);
      const [pa, pb] = [project(a), project(b)];
      depth = Math.min(depth, Math.min(Math.max(...pa), Math.max(...pb)) - Math.max(Math.min(...pa), Math.min(...pb)));
    }
  }
  return depth;
}

/** Whether the point (x, y) lies inside a convex footprint (counter-clockwise). */
export function contains(print, x, y) {
  return print.every((p, k) => {
    const q = print[(k + 1) % print.length];
    return (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0]) >= 0;
  });
}

/** Height of the highest top face of the scene (perceived poses). */
export function topHeight(blocks) {
  let top = 0;
  for (const block of blocks) {
    const b = resolved(block);
    top = Math.max(top, b.position[2] + verticalHalf(b.orientation, b.size));
  }
  return top;
}

/** Footprint of a block seen from above: the convex hull (x-y) of its corners. */
export function footprint(block) {
  const b = resolved(block);
  const pts = corners(b.position, b.orientation, b.size).map((p) => [p[0], p[1]]);
  return convexHull(pts);
}

function convexHull(points) {
  const pts = points.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [];
  for (const p of pts) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], p) <= 1e-15) lower.pop();
    lower.push(p);
  }
  const upper = [];
  for (const p of pts.reverse()) {
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], p) <= 1e-15) upper.pop();
    upper.push(p);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}
