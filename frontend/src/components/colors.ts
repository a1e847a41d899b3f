// Colour scales chosen for colour-blind readers: viridis for magnitudes (ordered
// in lightness, readable in greyscale), a blue/orange diverging scale for differences,
// and a light-to-dark sequential scale (ColorBrewer YlOrRd, monotone in lightness) for
// heat drawn over a grey floor plan, transparent where values are low.
const VIRIDIS = [
  [68, 1, 84], [72, 35, 116], [64, 67, 135], [52, 94, 141], [41, 120, 142], [32, 144, 140],
  [34, 167, 132], [68, 190, 112], [121, 209, 81], [189, 222, 38], [253, 231, 37],
];

function ramp(stops: number[][], t: number): [number, number, number] {
  const x = Math.min(1, Math.max(0, t)) * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(x));
  const f = x - i;
  const a = stops[i], b = stops[i + 1];
  return [0, 1, 2].map((k) => Math.round(a[k] + (b[k] - a[k]) * f)) as [number, number, number];
}

export function viridis(t: number): [number, number, number] {
  return ramp(VIRIDIS, t);
}

export const VIRIDIS_CSS = `linear-gradient(to right, ${VIRIDIS.map((c) => `rgb(${c.join(",")})`).join(",")})`;

/** Plotly colorscale with the same stops. */
export const VIRIDIS_PLOTLY: [number, string][] = VIRIDIS.map((c, i) => [
  i / (VIRIDIS.length - 1),
  `rgb(${c.join(",")})`,
]);

const YLORRD = [
  [255, 237, 160], [254, 217, 118], [254, 178, 76], [253, 141, 60], [252, 78, 42],
  [227, 26, 28], [189, 0, 38], [128, 0, 38],
];

/** Heat colour of t in 0..1 (light yellow → dark red). */
export function heat(t: number): [number, number, number] {
  return ramp(YLORRD, t);
}

/** Opacity of the heat at t: low values fade out so the plan stays readable. */
export function heatAlpha(t: number): number {
  if (t <= 0.02) return 0;
  return Math.min(0.9, 0.15 + 0.8 * Math.sqrt(t));
}

export const HEAT_CSS = `linear-gradient(to right, ${[0, 0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1]
  .map((t) => `rgba(${heat(t).join(",")},${heatAlpha(t).toFixed(2)})`)
  .join(",")})`;

/** Okabe–Ito palette: distinguishable under the common colour-vision deficiencies. */
export const OKABE_ITO = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000"];
