// The 3D view: a small canvas renderer (perspective camera orbiting the scene,
// painter's algorithm over shaded faces) for the perceived blocks, the support
// structure, the posterior samples as wireframes coloured by verdict, and the candidate
// heatmap on the target's top face. The camera fits the whole scene (several towers,
// loose blocks); the canvas says what it drew in data-blocks, data-in-view (the blocks
// wholly inside it) and data-supports.

import { CHOSEN, STABLE, SUPPORT, TARGET, UNSTABLE, phiColour } from "./colors.js";
import { DEFAULT_SIZE, corners, defaultTarget, resolved, seatSample, targetFace, targetIndices, yawOf } from "./geometry.js";

// corner indices of each face, in order around it (geometry.corners: x outermost, then y, then z)
const FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
const EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];
const LIGHT = normalise([0.4, -0.6, 0.9]);

function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function normalise(a) { const n = Math.hypot(...a) || 1; return a.map((v) => v / n); }

export class View3D {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.scene = { tower: null };
    this.reset();
    this.listen();
  }

  reset() {
    this.yaw = -Math.PI / 3;
    this.pitch = 0.45;
    this.distance = null; // fitted to the tower on the next draw
  }

  listen() {
    let drag = null;
    this.canvas.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY, yaw: this.yaw, pitch: this.pitch };
      this.canvas.setPointerCapture(e.pointerId);
    });
    this.canvas.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.yaw = drag.yaw - (e.clientX - drag.x) * 0.01;
      this.pitch = Math.min(1.5, Math.max(-0.2, drag.pitch + (e.clientY - drag.y) * 0.01));
      this.draw();
    });
    const end = () => { drag = null; };
    this.canvas.addEventListener("pointerup", end);
    this.canvas.addEventListener("pointercancel", end);
    this.canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.distance = (this.distance || this.fitDistance()) * Math.exp(e.deltaY * 0.001);
      this.draw();
    }, { passive: false });
    this.canvas.addEventListener("dblclick", () => { this.reset(); this.draw(); });
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  /** scene = {tower, stability?, nba?, grid?, showSamples?, support?, target?, tolerance?} */
  setScene(scene) {
    const refit =
      !this.scene.tower || !scene.tower || this.scene.tower.blocks.length !== scene.tower.blocks.length ||
      Boolean(this.scene.nba) !== Boolean(scene.nba);
    this.scene = scene;
    if (refit) this.distance = null;
    this.draw();
  }

  /** The face the heatmap lies on: the answer's target, else the page's. */
  face() {
    const blocks = this.scene.tower ? this.scene.tower.blocks : [];
    const nba = this.scene.nba;
    const indices = (nba && nba.target !== undefined && targetIndices(nba.target, blocks)) || this.scene.target || defaultTarget(blocks);
    return targetFace(blocks, indices);
  }

  /** The block to place, resting on the target's face at the chosen action. */
  nextBlock() {
    const face = this.face();
    const { x, y } = this.scene.nba.action;
    return { position: [x, y, face.top + DEFAULT_SIZE[2] / 2], orientation: face.orientation, size: DEFAULT_SIZE };
  }

  /** The box [min, max] around every block drawn (and the block to place). */
  bounds() {
    const blocks = this.scene.tower ? this.scene.tower.blocks : [];
    if (!blocks.length) return [[-0.05, -0.05, 0], [0.05, 0.05, 0.1]];
    const boxes = blocks.map(resolved);
    if (this.scene.nba) boxes.push(this.nextBlock());
    const pts = boxes.flatMap((b) => corners(b.position, b.orientation, b.size));
    const lo = [0, 1, 2].map((a) => Math.min(...pts.map((p) => p[a])));
    const hi = [0, 1, 2].map((a) => Math.max(...pts.map((p) => p[a])));
    lo[2] = Math.min(lo[2], 0);
    return [lo, hi];
  }

  target() {
    const [lo, hi] = this.bounds();
    return [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] / 2];
  }

  /** Far enough back for the whole scene: a tall column as before, and a sphere around
   * the scene's box inside the narrower half-angle of the view (tan = 1 / 2.52). */
  fitDistance() {
    const [lo, hi] = this.bounds();
    const target = this.target();
    const radius = Math.hypot(...[0, 1, 2].map((a) => Math.max(hi[a] - target[a], target[a] - lo[a])));
    return Math.max(0.22, hi[2] * 1.7 + 0.12, radius * Math.hypot(1, 2.52) * 1.08);
  }

  camera(width, height) {
    const target = this.target();
    const distance = this.distance || this.fitDistance();
    const eye = [
      target[0] + distance * Math.cos(this.pitch) * Math.cos(this.yaw),
      target[1] + distance * Math.cos(this.pitch) * Math.sin(this.yaw),
      target[2] + distance * Math.sin(this.pitch),
    ];
    const forward = normalise(sub(target, eye));
    const right = normalise(cross(forward, [0, 0, 1]));
    const up = cross(right, forward);
    const focal = 0.9 * Math.min(width, height) * 1.4;
    return {
      eye,
      depth: (p) => dot(sub(p, eye), forward),
      project: (p) => {
        const d = sub(p, eye);
        const z = Math.max(1e-4, dot(d, forward));
        return [width / 2 + (focal * dot(d, right)) / z, height / 2 - (focal * dot(d, up)) / z];
      },
    };
  }

  draw() {
    const { canvas, ctx } = this;
    const ratio = window.devicePixelRatio || 1;
    const width = canvas.clientWidth || canvas.width;
    const height = canvas.clientHeight || canvas.height;
    if (canvas.width !== Math.round(width * ratio) || canvas.height !== Math.round(height * ratio)) {
      canvas.width = Math.round(width * ratio);
      canvas.height = Math.round(height * ratio);
    }
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    ctx.clearRect(0, 0, width, height);
    const cam = this.camera(width, height);
    this.drawTable(cam);
    const blocks = this.scene.tower ? this.scene.tower.blocks : [];
    const targets = new Set(this.scene.target || []);
    const faces = [];
    blocks.forEach((block, i) => faces.push(...this.boxFaces(cam, resolved(block), targets.has(i) ? "#9fb2f0" : "#d6dbe4")));
    faces.sort((a, b) => b.depth - a.depth);
    for (const f of faces) this.fillFace(f);
    const stability = this.scene.stability;
    if (this.scene.showSamples !== false && stability && stability.samples_detail) this.drawSamples(cam, blocks, stability.samples_detail);
    blocks.forEach((block, i) => this.strokeBox(cam, resolved(block), targets.has(i) ? TARGET : "#222", targets.has(i) ? 2 : 1.2));
    canvas.dataset.supports = String(this.scene.support ? this.drawSupport(cam, blocks, this.scene.support) : 0);
    if (this.scene.nba && blocks.length) this.drawCandidates(cam, this.scene.nba);
    this.drawAxes(cam);
    canvas.dataset.blocks = String(blocks.length);
    canvas.dataset.inView = String(blocks.filter((b) => this.inView(cam, resolved(b), width, height)).length);
  }

  /** Whether every corner of a box is in front of the camera and inside the canvas. */
  inView(cam, block, width, height) {
    return corners(block.position, block.orientation, block.size).every((p) => {
      const [x, y] = cam.project(p);
      return cam.depth(p) > 0 && x >= 0 && x <= width && y >= 0 && y <= height;
    });
  }

  /** The support structure: an arrow from each block's centre to the centre of each
   * block it rests on, and for a block on the table a drop line to a mark on the table.
   * Returns how many it drew. */
  drawSupport(cam, blocks, support) {
    const { ctx } = this;
    let drawn = 0;
    ctx.save();
    ctx.strokeStyle = SUPPORT;
    ctx.fillStyle = SUPPORT;
    ctx.lineWidth = 2;
    for (const entry of support) {
      const from = blocks[entry.block] && blocks[entry.block].position;
      if (!from) continue;
      const start = cam.project(from);
      if (!entry.rests_on.length) {
        const foot = cam.project([from[0], from[1], 0]);
        ctx.setLineDash([3, 3]);
        ctx.beginPath();
        ctx.moveTo(...start);
        ctx.lineTo(...foot);
        ctx.stroke();
        ctx.setLineDash([]);
        const r = 0.008;
        ctx.beginPath();
        [[r, 0], [0, r], [-r, 0], [0, -r]].forEach(([dx, dy], k) => {
          const p = cam.project([from[0] + dx, from[1] + dy, 0]);
          if (k) ctx.lineTo(...p);
          else ctx.moveTo(...p);
        });
        ctx.closePath();
        ctx.stroke();
        drawn += 1;
        continue;
      }
      for (const j of entry.rests_on) {
        if (!blocks[j]) continue;
        const end = cam.project(blocks[j].position);
        const length = Math.hypot(end[0] - start[0], end[1] - start[1]) || 1;
        const [ux, uy] = [(end[0] - start[0]) / length, (end[1] - start[1]) / length];
        const head = Math.min(9, length / 2);
        ctx.beginPath();
        ctx.moveTo(...start);
        ctx.lineTo(end[0] - ux * head, end[1] - uy * head);
        ctx.stroke();
        ctx.beginPath();
        ctx.moveTo(...end);
        ctx.lineTo(end[0] - ux * head - uy * head * 0.5, end[1] - uy * head + ux * head * 0.5);
        ctx.lineTo(end[0] - ux * head + uy * head * 0.5, end[1] - uy * head - ux * head * 0.5);
        ctx.closePath();
        ctx.fill();
        drawn += 1;
      }
      ctx.beginPath();
      ctx.arc(...start, 2.5, 0, 2 * Math.PI);
      ctx.fill();
    }
    ctx.restore();
    return drawn;
  }

  boxFaces(cam, block, colour) {
    const pts = corners(block.position, block.orientation, block.size);
    const centre = block.position;
    const out = [];
    for (const idx of FACES) {
      const quad = idx.map((k) => pts[k]);
      const mid = [0, 1, 2].map((a) => quad.reduce((s, p) => s + p[a], 0) / 4);
      const normal = normalise(sub(mid, centre));
      if (dot(normal, sub(cam.eye, mid)) <= 0) continue; // facing away
      const shade = 0.55 + 0.45 * Math.max(0, dot(normal, LIGHT));
      out.push({ points: quad.map(cam.project), depth: cam.depth(mid), colour, shade });
    }
    return out;
  }

  fillFace(face) {
    const { ctx } = this;
    ctx.beginPath();
    face.points.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath();
    ctx.fillStyle = face.colour;
    ctx.globalAlpha = 0.55;
    ctx.fill();
    ctx.globalAlpha = 1 - face.shade;
    ctx.fillStyle = "#000";
    ctx.fill();
    ctx.globalAlpha = 1;
  }

  strokeBox(cam, block, colour, width, alpha = 1, dash = []) {
    const { ctx } = this;
    const pts = corners(block.position, block.orientation, block.size).map(cam.project);
    ctx.save();
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.globalAlpha = alpha;
    ctx.setLineDash(dash);
    ctx.beginPath();
    for (const [a, b] of EDGES) {
      ctx.moveTo(...pts[a]);
      ctx.lineTo(...pts[b]);
    }
    ctx.stroke();
    ctx.restore();
  }

  drawSamples(cam, blocks, samples) {
    const maxWeight = Math.max(...samples.map((s) => s.weight)) || 1;
    for (const s of samples) {
      // drawn re-seated, as the model simulates them: a column, or along the supports
      const seated = seatSample(s.positions, blocks, this.scene.support, this.scene.tolerance ?? 0.002);
      const alpha = 0.08 + 0.32 * (s.weight / maxWeight);
      seated.forEach((p, i) => {
        const b = resolved(blocks[i]);
        this.strokeBox(cam, { ...b, position: p }, s.stable ? STABLE : UNSTABLE, 0.8, alpha);
      });
    }
  }

  drawCandidates(cam, nba) {
    const { ctx } = this;
    const face = this.face();
    const z = face.top + 0.0005;
    const grid = this.scene.grid && this.scene.grid.length === 2 ? this.scene.grid : [5, 5];
    const du = face.size[0] / grid[0];
    const dv = face.size[1] / grid[1];
    const yaw = yawOf(face.orientation);
    const c = Math.cos(yaw);
    const s = Math.sin(yaw);
    const stable = new Set(nba.stable_set);
    nba.candidates.forEach((cand, i) => {
      const quad = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([u, v]) => {
        const [lu, lv] = [(u * du) / 2, (v * dv) / 2];
        return cam.project([cand.x + c * lu - s * lv, cand.y + s * lu + c * lv, z]);
      });
      ctx.beginPath();
      quad.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.closePath();
      ctx.fillStyle = phiColour(cand.p_stable);
      ctx.fill();
      ctx.strokeStyle = stable.has(i) ? "#fff" : "rgba(0,0,0,0.35)";
      ctx.lineWidth = stable.has(i) ? 2 : 0.5;
      ctx.stroke();
    });
    // the block to place, resting on the target's face at the chosen action
    this.strokeBox(cam, this.nextBlock(), CHOSEN, 1.8, 0.9, [5, 4]);
    const [mx, my] = cam.project([nba.action.x, nba.action.y, z]);
    ctx.fillStyle = CHOSEN;
    ctx.beginPath();
    ctx.arc(mx, my, 4, 0, 2 * Math.PI);
    ctx.fill();
  }

  /** A centimetre grid on the table under the scene: 30 cm square, or the scene's
   * footprint and 8 cm around it when that is larger. */
  drawTable(cam) {
    const { ctx } = this;
    const [lo, hi] = this.bounds();
    const [tx, ty] = this.target();
    const half = Math.max(0.15, (hi[0] - lo[0]) / 2 + 0.08, (hi[1] - lo[1]) / 2 + 0.08);
    const x0 = Math.round((tx - half) * 100) / 100;
    const y0 = Math.round((ty - half) * 100) / 100;
    const n = Math.round(half * 200);
    ctx.save();
    for (let k = 0; k <= n; k++) {
      ctx.strokeStyle = k % 5 ? "rgba(0,0,0,0.07)" : "rgba(0,0,0,0.18)";
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(...cam.project([x0 + k / 100, y0, 0]));
      ctx.lineTo(...cam.project([x0 + k / 100, y0 + n / 100, 0]));
      ctx.moveTo(...cam.project([x0, y0 + k / 100, 0]));
      ctx.lineTo(...cam.project([x0 + n / 100, y0 + k / 100, 0]));
      ctx.stroke();
    }
    ctx.restore();
  }

  drawAxes(cam) {
    const { ctx } = this;
    const o = cam.project([0, 0, 0]);
    const axes = [[[0.03, 0, 0], "#c92a2a", "x"], [[0, 0.03, 0], "#2b8a3e", "y"], [[0, 0, 0.03], "#1c7ed6", "z"]];
    ctx.save();
    ctx.lineWidth = 2;
    ctx.font = "12px sans-serif";
    for (const [tip, colour, name] of axes) {
      const p = cam.project(tip);
      ctx.strokeStyle = colour;
      ctx.fillStyle = colour;
      ctx.beginPath();
      ctx.moveTo(...o);
      ctx.lineTo(...p);
      ctx.stroke();
      ctx.fillText(name, p[0] + 3, p[1] - 3);
    }
    ctx.restore();
  }
}
