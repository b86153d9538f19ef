// Tower geometry for drawing: the same conventions as cobra_ppm.core.geometry.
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

/** Re-seat heights as the model does: keep x, y; each block rests on the one below. */
export function seat(positions, blocks) {
  let top = 0;
  return positions.map((p, i) => {
    const b = resolved(blocks[i]);
    const half = verticalHalf(b.orientation, b.size);
    const z = top + half;
    top += 2 * half;
    return [p[0], p[1], z];
  });
}

/** Height of the tower's top face (perceived poses). */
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
