// The 3D view: a small canvas renderer (perspective camera orbiting the tower,
// painter's algorithm over shaded faces) for the perceived tower, the posterior
// samples as wireframes coloured by verdict, and the candidate heatmap on the top face.

import { CHOSEN, STABLE, UNSTABLE, phiColour } from "./colors.js";
import { corners, resolved, seat, topHeight, yawOf } from "./geometry.js";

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

  /** scene = {tower, stability?, nba?, grid?, showSamples?} */
  setScene(scene) {
    const refit =
      !this.scene.tower || !scene.tower || this.scene.tower.blocks.length !== scene.tower.blocks.length ||
      Boolean(this.scene.nba) !== Boolean(scene.nba);
    this.scene = scene;
    if (refit) this.distance = null;
    this.draw();
  }

  target() {
    const blocks = this.scene.tower ? this.scene.tower.blocks : [];
    if (!blocks.length) return [0, 0, 0.05];
    const xs = blocks.map((b) => b.position[0]);
    const ys = blocks.map((b) => b.position[1]);
    return [(Math.min(...xs) + Math.max(...xs)) / 2, (Math.min(...ys) + Math.max(...ys)) / 2, this.sceneHeight() / 2];
  }

  /** Height of what is drawn: the tower, and the block to place when there is an answer. */
  sceneHeight() {
    const blocks = this.scene.tower ? this.scene.tower.blocks : [];
    if (!blocks.length) return 0.1;
    const top = resolved(blocks[blocks.length - 1]);
    return topHeight(blocks) + (this.scene.nba ? top.size[2] : 0);
  }

  fitDistance() {
    return Math.max(0.22, this.sceneHeight() * 1.7 + 0.12);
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
    const faces = [];
    blocks.forEach((block, i) => faces.push(...this.boxFaces(cam, resolved(block), i === blocks.length - 1 ? "#b9c3d3" : "#d6dbe4")));
    faces.sort((a, b) => b.depth - a.depth);
    for (const f of faces) this.fillFace(f);
    const stability = this.scene.stability;
    if (this.scene.showSamples !== false && stability && stability.samples_detail) this.drawSamples(cam, blocks, stability.samples_detail);
    for (const block of blocks) this.strokeBox(cam, resolved(block), "#222", 1.2);
    if (this.scene.nba && blocks.length) this.drawCandidates(cam, blocks, this.scene.nba);
    this.drawAxes(cam);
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
      // drawn re-seated, as the model simulates them
      const seated = seat(s.positions, blocks);
      const alpha = 0.08 + 0.32 * (s.weight / maxWeight);
      seated.forEach((p, i) => {
        const b = resolved(blocks[i]);
        this.strokeBox(cam, { ...b, position: p }, s.stable ? STABLE : UNSTABLE, 0.8, alpha);
      });
    }
  }

  drawCandidates(cam, blocks, nba) {
    const { ctx } = this;
    const top = resolved(blocks[blocks.length - 1]);
    const z = topHeight(blocks) + 0.0005;
    const grid = this.scene.grid && this.scene.grid.length === 2 ? this.scene.grid : [5, 5];
    const du = top.size[0] / grid[0];
    const dv = top.size[1] / grid[1];
    const yaw = yawOf(top.orientation);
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
    // the block to place, resting on the top face at the chosen action
    const next = { ...top, position: [nba.action.x, nba.action.y, z + top.size[2] / 2] };
    this.strokeBox(cam, next, CHOSEN, 1.8, 0.9, [5, 4]);
    const [mx, my] = cam.project([nba.action.x, nba.action.y, z]);
    ctx.fillStyle = CHOSEN;
    ctx.beginPath();
    ctx.arc(mx, my, 4, 0, 2 * Math.PI);
    ctx.fill();
  }

  drawTable(cam) {
    const { ctx } = this;
    const [tx, ty] = this.target();
    const half = 0.15;
    const x0 = Math.round((tx - half) * 100) / 100;
    const y0 = Math.round((ty - half) * 100) / 100;
    ctx.save();
    for (let k = 0; k <= 30; k++) {
      ctx.strokeStyle = k % 5 ? "rgba(0,0,0,0.07)" : "rgba(0,0,0,0.18)";
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(...cam.project([x0 + k / 100, y0, 0]));
      ctx.lineTo(...cam.project([x0 + k / 100, y0 + 0.3, 0]));
      ctx.moveTo(...cam.project([x0, y0 + k / 100, 0]));
      ctx.lineTo(...cam.project([x0 + 0.3, y0 + k / 100, 0]));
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
