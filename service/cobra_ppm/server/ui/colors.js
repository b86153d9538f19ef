// Colours: viridis for Φ (perceptually uniform, readable in grey and by colour-blind
// readers) and a blue/orange pair for the sample verdicts.

const VIRIDIS = [
  [0x44, 0x01, 0x54], [0x48, 0x24, 0x75], [0x41, 0x44, 0x87], [0x35, 0x5f, 0x8d],
  [0x2a, 0x78, 0x8e], [0x21, 0x91, 0x8c], [0x22, 0xa8, 0x84], [0x44, 0xbf, 0x70],
  [0x7a, 0xd1, 0x51], [0xbd, 0xdf, 0x26], [0xfd, 0xe7, 0x25],
];

export const STABLE = "#1f77b4";
export const UNSTABLE = "#e8590c";
export const CHOSEN = "#d6336c";
export const SUPPORT = "#7048e8"; // the support structure: what rests on what
export const TARGET = "#3b5bdb"; // the placement target

/** Viridis colour of p in [0, 1], as an rgb() string. */
export function phiColour(p) {
  const t = Math.min(1, Math.max(0, Number(p))) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(t));
  const f = t - i;
  const rgb = VIRIDIS[i].map((v, k) => Math.round(v + f * (VIRIDIS[i + 1][k] - v)));
  return `rgb(${rgb.join(",")})`;
}

/** Dark or light text, whichever reads on a cell of colour phiColour(p). */
export function textOn(p) {
  return Number(p) > 0.55 ? "#111" : "#fff";
}

/** Gradient stops (offset 0..1, colour) for a legend. */
export function phiStops(n = 11) {
  return Array.from({ length: n }, (_, k) => [k / (n - 1), phiColour(k / (n - 1))]);
}
