// The "what if" view (SPEC §8): the robot placed at (x, y) and the tower fell (or stood);
// would it have stood elsewhere? Sends the next-best-action query and the counterfactual
// query of the same tower and seed, and draws their two heatmaps side by side, with the
// commanded cell outlined and the two causes.

import { CHOSEN, phiColour, textOn } from "./colors.js";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);

function el(name, attrs, parent) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (parent) parent.appendChild(node);
  return node;
}

/** A grid of cells coloured by Φ, row-major as the answer lists them (i along x, j along y,
 * drawn with x to the right and y up); ``marked`` is the commanded cell's index. */
export function drawGrid(svg, candidates, grid, marked) {
  svg.replaceChildren();
  const [length, width] = grid;
  svg.setAttribute("viewBox", `0 0 ${length} ${width}`);
  candidates.forEach((c, k) => {
    const i = Math.floor(k / width);
    const j = k % width;
    const y = width - 1 - j;
    el("rect", { x: i, y, width: 1, height: 1, fill: phiColour(c.p_stable), "data-x": c.x, "data-y": c.y, "data-p": c.p_stable }, svg);
    const label = el("text", { x: i + 0.5, y: y + 0.62, "text-anchor": "middle", "font-size": 0.32, fill: textOn(c.p_stable) }, svg);
    label.textContent = c.p_stable.toFixed(2);
  });
  if (marked !== null && marked >= 0) {
    const i = Math.floor(marked / width);
    const y = width - 1 - (marked % width);
    el("rect", { x: i + 0.04, y: y + 0.04, width: 0.92, height: 0.92, fill: "none", stroke: CHOSEN, "stroke-width": 0.08, "data-testid": "whatif-action-cell" }, svg);
  }
}

/** The index of the cell nearest to (x, y). */
function nearest(candidates, x, y) {
  let best = -1;
  let distance = Infinity;
  candidates.forEach((c, k) => {
    const d = (c.x - x) ** 2 + (c.y - y) ** 2;
    if (d < distance) [best, distance] = [k, d];
  });
  return best;
}

/**
 * Run both queries and draw them. ``page`` gives what the page already knows:
 * ``body()`` the next-best-action body of the current form (or null with the error
 * shown), ``post(kind, body)`` the fetch with the page's headers (resolving to
 * {ok, status, answer, text}), ``fail(error)`` to show an error.
 */
export async function runWhatIf(page) {
  const result = $("whatif-result");
  if (result.dataset.state === "running") return;
  const base = page.body();
  if (!base) return;
  const x = page.number("whatif_x");
  const y = page.number("whatif_y");
  const action = { x, y };
  const stood = $("whatif_outcome").value === "stood";
  // the counterfactual has no adaptive allocation: both maps on the same fixed draws
  delete base.adaptive;
  const body = { action, outcome: { stood } };
  for (const name of ["tower", "observations", "prior", "noise", "samples", "seed", "grid", "mode", "target"]) {
    if (base[name] !== undefined) body[name] = base[name];
  }
  if (body.seed === undefined) body.seed = Math.floor(Math.random() * 2 ** 31); // both on the same draws
  base.seed = body.seed;
  result.dataset.state = "running";
  $("run-whatif").disabled = true;
  $("whatif-summary").textContent = "Scoring the grid, then the same draws given the outcome…";
  try {
    const nba = await page.post("nba", base);
    if (!nba.ok) return fail(page, nba);
    const cf = await page.post("counterfactual", body);
    if (!cf.ok) return fail(page, cf);
    render(nba.answer, cf.answer, base.grid || page.defaultGrid(), action, stood);
    result.dataset.state = "done";
  } catch (error) {
    page.fail({ code: "network", message: `could not reach the server: ${error.message}` });
    result.dataset.state = "error";
  } finally {
    $("run-whatif").disabled = false;
  }
}

function fail(page, reply) {
  page.fail({ ...((reply.answer && reply.answer.error) || { message: reply.text }), status: reply.status });
  $("whatif-result").dataset.state = "error";
  $("whatif-summary").textContent = "–";
}

function render(nba, cf, grid, action, stood) {
  const marked = nearest(nba.candidates, action.x, action.y);
  drawGrid($("whatif-interventional"), nba.candidates, grid, marked);
  const what = stood ? "stood" : "fell";
  if (!cf.supported) {
    $("whatif-counterfactual").replaceChildren();
    $("whatif-causes").textContent = "–";
    $("whatif-summary").textContent = `No counterfactual: ${cf.reason}`;
    return;
  }
  drawGrid($("whatif-counterfactual"), cf.candidates, grid, marked);
  const causes = cf.causes;
  $("whatif-causes").textContent =
    `Had W_A been 0: ${causes.actuation.toFixed(2)}; aimed at the true top-block centre: ${causes.perception.toFixed(2)}`;
  $("whatif-causes").dataset.actuation = String(causes.actuation);
  $("whatif-causes").dataset.perception = String(causes.perception);
  $("whatif-summary").textContent =
    `It ${what} at (${action.x}, ${action.y}): the model gave that ${cf.p_evidence.toFixed(2)} ` +
    `probability (${cf.agreeing} of ${cf.samples} draws agree, ESS ${cf.ess.toFixed(1)}). ` +
    `Left: P(stands | z, do(a')) before; right: P(would have stood at a' | it ${what} at a).`;
}
