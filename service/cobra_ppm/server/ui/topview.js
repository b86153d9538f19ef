// The top view: block footprints (click one to pick the target), the support structure,
// posterior sample centres, and the candidate heatmap.
// Drawn in SVG in world metres: a group flipped in y holds world (x, y) as they are,
// so every mark sits exactly at the coordinates the API returned.

import { CHOSEN, STABLE, UNSTABLE, phiColour, phiStops, textOn } from "./colors.js";
import { DEFAULT_SIZE, contains, defaultTarget, footprint, heightOrder, targetFace, targetIndices, yawOf } from "./geometry.js";

const NS = "http://www.w3.org/2000/svg";

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (parent) parent.appendChild(node);
  return node;
}

const points = (pts) => pts.map(([x, y]) => `${x},${y}`).join(" ");
const fmt = (v, digits = 4) => Number(v).toFixed(digits);

/** A cell polygon of size (du, dv) centred on (x, y), turned by yaw. */
function cellPolygon(x, y, du, dv, yaw) {
  const c = Math.cos(yaw);
  const s = Math.sin(yaw);
  return [
    [-du / 2, -dv / 2],
    [du / 2, -dv / 2],
    [du / 2, dv / 2],
    [-du / 2, dv / 2],
  ].map(([u, v]) => [x + c * u - s * v, y + s * u + c * v]);
}

function bounds(pointSets) {
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  for (const pts of pointSets) {
    for (const [x, y] of pts) {
      x0 = Math.min(x0, x);
      y0 = Math.min(y0, y);
      x1 = Math.max(x1, x);
      y1 = Math.max(y1, y);
    }
  }
  return [x0, y0, x1, y1];
}

/**
 * Draw the scene. `scene` = {tower, stability?, nba?, grid?, support?, target?, picked?};
 * `stability` is the stability answer (with samples_detail when asked), `nba` the
 * next-best-action answer and `grid` the [L, W] it was asked with, `support` the last
 * answer's support of this tower, `target` the block indices to place on (highlighted;
 * `picked`: chosen by the person, not the default).
 */
export function drawTopView(svg, scene) {
  svg.replaceChildren();
  const blocks = scene.tower ? scene.tower.blocks : [];
  svg.dataset.blocks = String(blocks.length);
  svg.dataset.target = scene.target ? JSON.stringify(scene.target) : "";
  if (!blocks.length) {
    svg.setAttribute("viewBox", "-0.1 -0.1 0.2 0.2");
    return;
  }
  const prints = blocks.map(footprint);
  const nba = scene.nba;
  const faceIndices = (nba && nba.target !== undefined && targetIndices(nba.target, blocks)) || scene.target || defaultTarget(blocks);
  const face = targetFace(blocks, faceIndices);
  const yaw = yawOf(face.orientation);
  const extra = [];
  if (nba) extra.push(...nba.candidates.map((c) => [c.x, c.y]), [nba.action.x, nba.action.y]);
  const samples = (scene.stability && scene.stability.samples_detail) || [];
  for (const s of samples) extra.push(...s.positions.map((p) => [p[0], p[1]]));
  const nextPrint = nba ? cellPolygon(nba.action.x, nba.action.y, DEFAULT_SIZE[0], DEFAULT_SIZE[1], yaw) : [];
  let [x0, y0, x1, y1] = bounds([...prints, extra, nextPrint]);
  const margin = 0.012 + 0.02 * Math.max(x1 - x0, y1 - y0);
  const side = Math.max(x1 - x0, y1 - y0) + 2 * margin;
  const cx = (x0 + x1) / 2;
  const cy = (y0 + y1) / 2;
  [x0, y0] = [cx - side / 2, cy - side / 2];
  svg.setAttribute("viewBox", `${x0} ${-(y0 + side)} ${side} ${side}`);
  const unit = side / 100; // one hundredth of the view, for text and marks

  const world = el("g", { transform: "scale(1,-1)", class: "world" }, svg);
  const labels = el("g", { class: "labels" }, svg);

  // table grid every centimetre, darker every 5 cm (every 5 and 25 cm on a wide scene)
  const step = side > 0.6 ? 5 : 1;
  const gridLines = el("g", { class: "table-grid" }, world);
  for (let k = Math.ceil((x0 * 100) / step) * step; k <= Math.floor((x0 + side) * 100); k += step) {
    el("line", { x1: k / 100, y1: y0, x2: k / 100, y2: y0 + side, class: k % (5 * step) ? "minor" : "major", "vector-effect": "non-scaling-stroke" }, gridLines);
  }
  for (let k = Math.ceil((y0 * 100) / step) * step; k <= Math.floor((y0 + side) * 100); k += step) {
    el("line", { x1: x0, y1: k / 100, x2: x0 + side, y2: k / 100, class: k % (5 * step) ? "minor" : "major", "vector-effect": "non-scaling-stroke" }, gridLines);
  }

  // the footprints, lower blocks first, so that a block is drawn over what it rests on
  const targets = new Set(scene.target || []);
  const tower = el("g", { class: "footprints" }, world);
  for (const i of heightOrder(blocks)) {
    const cls = targets.has(i) ? `block target${scene.picked ? " picked" : ""}` : "block";
    const shape = el("polygon", { points: points(prints[i]), class: cls, "data-index": i, "vector-effect": "non-scaling-stroke" }, tower);
    el("title", {}, shape).textContent = `${blockName(blocks, i)} at (${fmt(blocks[i].position[0])}, ${fmt(blocks[i].position[1])}) m: click to place on it, shift-click a second to lay the block across both`;
  }

  if (scene.support) drawSupport(world, blocks, scene.support, unit);

  if (samples.length) {
    const maxWeight = Math.max(...samples.map((s) => s.weight)) || 1;
    const dots = el("g", { class: "samples", "data-testid": "samples" }, world);
    for (const s of samples) {
      const opacity = 0.25 + 0.65 * (s.weight / maxWeight);
      for (const p of s.positions) {
        el("circle", { cx: p[0], cy: p[1], r: unit * 0.7, fill: s.stable ? STABLE : UNSTABLE, "fill-opacity": opacity }, dots);
      }
    }
  }

  if (nba) drawHeatmap(world, labels, nba, scene.grid, face, yaw, unit, nextPrint);

  // axes from the world origin
  const axis = Math.max(0.01, Math.round(side * 10) / 100);
  const axes = el("g", { class: "axes" }, world);
  el("line", { x1: 0, y1: 0, x2: axis, y2: 0, class: "axis-x", "vector-effect": "non-scaling-stroke" }, axes);
  el("line", { x1: 0, y1: 0, x2: 0, y2: axis, class: "axis-y", "vector-effect": "non-scaling-stroke" }, axes);
  el("text", { x: axis * 1.05, y: unit, "font-size": unit * 3, class: "axis-label" }, labels).textContent = "x";
  el("text", { x: unit * 0.5, y: -axis * 1.05, "font-size": unit * 3, class: "axis-label" }, labels).textContent = "y";
  el("text", { x: x0 + unit * 2, y: -(y0 + unit * 2), "font-size": unit * 3, class: "scale-label" }, labels).textContent = `grid: ${step} cm`;
}

function blockName(blocks, i) {
  return `block ${i}${blocks[i].id ? ` (${blocks[i].id})` : ""}`;
}

/** The support structure of the answer: a line from each block to each block it rests
 * on, with an arrowhead at the supporting block, and a mark on each block on the table. */
function drawSupport(world, blocks, support, unit) {
  const group = el("g", { class: "support", "data-testid": "support" }, world);
  for (const entry of support) {
    const i = entry.block;
    if (!blocks[i]) continue;
    const [x, y] = blocks[i].position;
    if (!entry.rests_on.length) {
      const r = unit * 1.4;
      const mark = el("g", { class: "table-support", "data-block": i }, group);
      el("polygon", { points: points([[x, y - r], [x + r, y], [x, y + r], [x - r, y]]), "vector-effect": "non-scaling-stroke" }, mark);
      el("title", {}, mark).textContent = `${blockName(blocks, i)} rests on the table`;
      continue;
    }
    for (const j of entry.rests_on) {
      if (!blocks[j]) continue;
      const [xj, yj] = blocks[j].position;
      const edge = el("g", { class: "support-edge", "data-from": i, "data-to": j }, group);
      const length = Math.hypot(xj - x, yj - y);
      if (length < unit * 3) {
        // straight above its support: the line would vanish; a ring says "on the one below"
        el("circle", { cx: x, cy: y, r: unit * 1.6, "vector-effect": "non-scaling-stroke" }, edge);
      } else {
        const [ux, uy] = [(xj - x) / length, (yj - y) / length];
        const head = unit * 2.2;
        const [bx, by] = [xj - ux * head, yj - uy * head];
        el("line", { x1: x, y1: y, x2: bx, y2: by, "vector-effect": "non-scaling-stroke" }, edge);
        el("polygon", {
          points: points([[xj, yj], [bx - uy * head * 0.5, by + ux * head * 0.5], [bx + uy * head * 0.5, by - ux * head * 0.5]]),
          class: "arrowhead",
        }, edge);
      }
      el("circle", { cx: x, cy: y, r: unit * 0.6, class: "support-foot" }, edge);
      el("title", {}, edge).textContent = `${blockName(blocks, i)} rests on ${blockName(blocks, j)}`;
    }
  }
}

/** The block under the pointer of a click on the top view: the highest one whose
 * footprint holds the point, or null. */
export function blockAt(svg, blocks, clientX, clientY) {
  const world = svg.querySelector("g.world");
  if (!world || !blocks.length) return null;
  const point = new DOMPoint(clientX, clientY).matrixTransform(world.getScreenCTM().inverse());
  let hit = null;
  for (const i of heightOrder(blocks)) {
    if (contains(footprint(blocks[i]), point.x, point.y)) hit = i;
  }
  return hit;
}

function drawHeatmap(world, labels, nba, grid, face, yaw, unit, nextPrint) {
  const [length, width] = grid && grid.length === 2 ? grid : [Math.round(Math.sqrt(nba.candidates.length)), Math.round(Math.sqrt(nba.candidates.length))];
  const du = face.size[0] / length;
  const dv = face.size[1] / width;
  const heat = el("g", { class: "heatmap", "data-testid": "heatmap" }, world);
  const cells = nba.candidates.map((c, i) => {
    const pts = cellPolygon(c.x, c.y, du, dv, yaw);
    const cell = el("polygon", {
      points: points(pts),
      fill: phiColour(c.p_stable),
      "data-index": i,
      "data-x": String(c.x),
      "data-y": String(c.y),
      "data-p": String(c.p_stable),
    }, heat);
    el("title", {}, cell).textContent = `candidate ${i}: Φ = ${c.p_stable} at (${fmt(c.x)}, ${fmt(c.y)}) m`;
    return pts;
  });
  // labels in the upper part of each cell, so the marks at cell centres leave them readable
  const fontSize = Math.min(du, dv) * 0.28;
  const lift = Math.min(du, dv) * 0.22;
  nba.candidates.forEach((c) => {
    el("text", { x: c.x, y: -c.y - lift + fontSize * 0.35, "font-size": fontSize, fill: textOn(c.p_stable), class: "cell-label" }, labels).textContent = Number(c.p_stable).toFixed(2);
  });
  const marks = el("g", { class: "marks" }, world);
  for (const i of nba.stable_set) {
    if (cells[i]) el("polygon", { points: points(cells[i]), class: "stable-cell", "vector-effect": "non-scaling-stroke" }, marks);
  }
  const bestIndex = nba.candidates.findIndex((c) => c.x === nba.best.x && c.y === nba.best.y);
  const bestPts = bestIndex >= 0 ? cells[bestIndex] : cellPolygon(nba.best.x, nba.best.y, du, dv, yaw);
  el("polygon", { points: points(bestPts), class: "best-cell", "data-testid": "best-cell", "vector-effect": "non-scaling-stroke" }, marks);
  const baseline = el("g", { class: "baseline", "data-testid": "baseline", "data-x": String(nba.baseline.x), "data-y": String(nba.baseline.y) }, marks);
  el("circle", { cx: nba.baseline.x, cy: nba.baseline.y, r: unit * 1.3, class: "baseline-under", "vector-effect": "non-scaling-stroke" }, baseline);
  el("circle", { cx: nba.baseline.x, cy: nba.baseline.y, r: unit * 1.3, class: "baseline-over", "vector-effect": "non-scaling-stroke" }, baseline);
  el("title", {}, baseline).textContent = `centre baseline: Φ = ${nba.baseline.p_stable}`;
  el("polygon", { points: points(nextPrint), class: "next-block", "vector-effect": "non-scaling-stroke" }, marks);
  const { x, y } = nba.action;
  const chosen = el("g", { class: "chosen", "data-testid": "chosen-action", "data-x": String(x), "data-y": String(y), "data-p": String(nba.action.p_stable) }, marks);
  const r = unit * 1.8;
  el("circle", { cx: x, cy: y, r, fill: "none", stroke: CHOSEN, "vector-effect": "non-scaling-stroke" }, chosen);
  el("line", { x1: x - r * 1.6, y1: y, x2: x + r * 1.6, y2: y, stroke: CHOSEN, "vector-effect": "non-scaling-stroke" }, chosen);
  el("line", { x1: x, y1: y - r * 1.6, x2: x, y2: y + r * 1.6, stroke: CHOSEN, "vector-effect": "non-scaling-stroke" }, chosen);
  const how = nba.chosen_by === "best" ? "the best cell" : "centroid of the stable set";
  el("title", {}, chosen).textContent = `chosen action (${how}): Φ = ${nba.action.p_stable}`;
}

/** The legend under the top view: the Φ colour scale with τ_stable, and the marks. */
export function drawLegend(container, { tauStable = null, nba = null, samples = false, support = false, target = false } = {}) {
  container.replaceChildren();
  if (nba) drawScale(container, tauStable);
  drawKeys(container, { nba, samples, support, target });
}

function drawScale(container, tauStable) {
  const svg = el("svg", { viewBox: "0 0 320 44", class: "scale", role: "img", "aria-label": "colour scale of Φ from 0 to 1" });
  const defs = el("defs", {}, svg);
  const gradient = el("linearGradient", { id: "phi-gradient", x1: 0, x2: 1, y1: 0, y2: 0 }, defs);
  for (const [offset, colour] of phiStops()) el("stop", { offset, "stop-color": colour }, gradient);
  el("text", { x: 0, y: 12, class: "legend-title" }, svg).textContent = "Φ = P(stable | do(A = a))";
  el("rect", { x: 10, y: 16, width: 300, height: 12, fill: "url(#phi-gradient)", stroke: "#555" }, svg);
  for (const t of [0, 0.25, 0.5, 0.75, 1]) {
    el("line", { x1: 10 + 300 * t, x2: 10 + 300 * t, y1: 28, y2: 32, stroke: "#555" }, svg);
    el("text", { x: 10 + 300 * t, y: 42, class: "tick" }, svg).textContent = String(t);
  }
  if (tauStable !== null && Number.isFinite(tauStable)) {
    const xt = 10 + 300 * tauStable;
    el("line", { x1: xt, x2: xt, y1: 13, y2: 31, stroke: "#000", "stroke-width": 2 }, svg);
    el("text", { x: Math.min(298, Math.max(22, xt)), y: 12, class: "tick tau" }, svg).textContent = `τ ${tauStable}`;
  }
  container.appendChild(svg);
}

function drawKeys(container, { nba, samples, support, target }) {
  const keys = document.createElement("ul");
  keys.className = "keys";
  const items = [];
  if (target) items.push(["key-target", "placement target (click a block; shift-click a second to lay the block across both)"]);
  if (support) {
    items.push(["key-support", "rests on (arrow to the block beneath; a ring: straight above it)"]);
    items.push(["key-table", "rests on the table"]);
  }
  if (nba) {
    const how = nba.chosen_by === "best" ? "the best cell" : "centroid of the stable set";
    items.push(["key-chosen", `chosen action (${how})`]);
    items.push(["key-best", "best cell"]);
    items.push(["key-stable", "stable set"]);
    items.push(["key-baseline", "centre baseline"]);
    items.push(["key-next", "block placed at the chosen action"]);
  }
  if (samples) {
    items.push(["key-sample-stable", "posterior sample, stands"]);
    items.push(["key-sample-unstable", "posterior sample, falls"]);
  }
  for (const [cls, text] of items) {
    const li = document.createElement("li");
    const swatch = document.createElement("span");
    swatch.className = `swatch ${cls}`;
    li.append(swatch, text);
    keys.appendChild(li);
  }
  container.appendChild(keys);
}
