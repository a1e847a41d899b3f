// The store drawn in its own frame: x right, y up, metres, origin at the floor
// plan's bottom-left. SVG's y grows downwards, so every y is flipped here.
import type { ComponentChildren } from "preact";
import { useMemo } from "preact/hooks";
import type { HeatmapGrid, Store } from "../api/client";
import { viridis } from "./colors";

export const PX_PER_M = 20;

export interface Marker {
  x: number;
  y: number;
  u: number;
  v: number;
  sigma: number | null;
}

export function toScreen(store: Store, x: number, y: number): [number, number] {
  return [x * PX_PER_M, (store.height_m - y) * PX_PER_M];
}

/** Screen (SVG user units) back to store metres. */
export function toStore(store: Store, sx: number, sy: number): [number, number] {
  return [sx / PX_PER_M, store.height_m - sy / PX_PER_M];
}

function heatmapImage(grid: HeatmapGrid): string | null {
  if (!grid.nx || !grid.ny) return null;
  const canvas = document.createElement("canvas");
  canvas.width = grid.nx;
  canvas.height = grid.ny;
  const ctx = canvas.getContext("2d");
  if (!ctx) return null;
  const img = ctx.createImageData(grid.nx, grid.ny);
  const cap = grid.color_max > 0 ? grid.color_max : grid.max_value || 1;
  for (let r = 0; r < grid.ny; r++) {
    const row = grid.values[r] ?? [];
    // values[0] is the bottom row of the store: it goes to the canvas's last row
    const cr = grid.ny - 1 - r;
    for (let c = 0; c < grid.nx; c++) {
      const v = row[c] ?? 0;
      const o = (cr * grid.nx + c) * 4;
      if (v <= 0) {
        img.data[o + 3] = 0;
        continue;
      }
      const [R, G, B] = viridis(Math.sqrt(Math.min(1, v / cap)));
      img.data[o] = R;
      img.data[o + 1] = G;
      img.data[o + 2] = B;
      img.data[o + 3] = 200;
    }
  }
  ctx.putImageData(img, 0, 0);
  return canvas.toDataURL("image/png");
}

export function FloorPlan(props: {
  store: Store;
  showZones?: boolean;
  zoneOpacity?: number;
  heatmap?: HeatmapGrid | null;
  path?: { x: number[]; y: number[]; sigma?: (number | null)[] };
  marker?: Marker | null;
  label: string;
  onPoint?: (x: number, y: number) => void;
  draft?: [number, number][];
  children?: ComponentChildren;
  testId?: string;
}) {
  const { store } = props;
  const W = store.width_m * PX_PER_M;
  const H = store.height_m * PX_PER_M;
  const heat = useMemo(() => (props.heatmap ? heatmapImage(props.heatmap) : null), [props.heatmap]);
  const pathD = useMemo(() => {
    const p = props.path;
    if (!p || !p.x.length) return "";
    let d = "";
    for (let i = 0; i < p.x.length; i++) {
      const [sx, sy] = toScreen(store, p.x[i], p.y[i]);
      d += `${i ? "L" : "M"}${sx.toFixed(1)},${sy.toFixed(1)}`;
    }
    return d;
  }, [props.path, store]);
  // a faint band of uncertainty circles along the path (every few points, or it is a blur)
  const band = useMemo(() => {
    const p = props.path;
    if (!p?.sigma) return [];
    const step = Math.max(1, Math.floor(p.x.length / 150));
    const out: [number, number, number][] = [];
    for (let i = 0; i < p.x.length; i += step) {
      const s = p.sigma[i];
      if (s != null && s > 0) {
        const [sx, sy] = toScreen(store, p.x[i], p.y[i]);
        out.push([sx, sy, s * PX_PER_M]);
      }
    }
    return out;
  }, [props.path, store]);

  const onClick = props.onPoint
    ? (e: MouseEvent) => {
        const svg = e.currentTarget as SVGSVGElement;
        const pt = svg.createSVGPoint();
        pt.x = e.clientX;
        pt.y = e.clientY;
        const ctm = svg.getScreenCTM();
        if (!ctm) return;
        const p = pt.matrixTransform(ctm.inverse());
        const [x, y] = toStore(store, p.x, p.y);
        props.onPoint!(Math.round(x * 10) / 10, Math.round(y * 10) / 10);
      }
    : undefined;

  const m = props.marker;
  return (
    <svg
      class={props.onPoint ? "floorplan drawing" : "floorplan"}
      viewBox={`0 0 ${W} ${H}`}
      role="img"
      aria-label={props.label}
      data-testid={props.testId}
      onClick={onClick}
    >
      <rect x={0} y={0} width={W} height={H} fill="#f4f5f7" />
      {store.floorplan_url && (
        <image href={store.floorplan_url} x={0} y={0} width={W} height={H} preserveAspectRatio="none" />
      )}
      {props.showZones !== false &&
        store.zones.map((z) => {
          const pts = z.polygon.map(([x, y]) => toScreen(store, x, y));
          const cx = pts.reduce((a, p) => a + p[0], 0) / Math.max(1, pts.length);
          const cy = pts.reduce((a, p) => a + p[1], 0) / Math.max(1, pts.length);
          return (
            <g key={z.zone_index} class="zone">
              <polygon
                points={pts.map((p) => p.join(",")).join(" ")}
                fill={z.color}
                fill-opacity={props.zoneOpacity ?? 0.28}
                stroke={z.color}
                stroke-width={1.5}
              >
                <title>
                  {z.name} ({z.department})
                </title>
              </polygon>
              <text x={cx} y={cy} class="zone-label" text-anchor="middle" dominant-baseline="middle">
                {/* "Open area: fresh produce, …" → "Open area": long names would cover the aisles */}
                {z.name.split(":")[0]}
              </text>
            </g>
          );
        })}
      {heat && props.heatmap && (
        <image
          class="heat"
          data-testid="heatmap-layer"
          href={heat}
          x={props.heatmap.extent[0] * PX_PER_M}
          y={(store.height_m - props.heatmap.extent[3]) * PX_PER_M}
          width={(props.heatmap.extent[1] - props.heatmap.extent[0]) * PX_PER_M}
          height={(props.heatmap.extent[3] - props.heatmap.extent[2]) * PX_PER_M}
          preserveAspectRatio="none"
          style={{ imageRendering: "pixelated" }}
        />
      )}
      {band.map(([x, y, r], i) => (
        <circle key={i} cx={x} cy={y} r={r} class="sigma-band" />
      ))}
      {pathD && <path d={pathD} class="trajectory-halo" />}
      {pathD && <path d={pathD} class="trajectory" data-testid="trajectory" />}
      {props.draft && props.draft.length > 0 && (
        <polyline
          class="draft"
          points={props.draft.map(([x, y]) => toScreen(store, x, y).join(",")).join(" ")}
        />
      )}
      {m && (
        <g class="marker" data-testid="cart-marker">
          {m.sigma != null && m.sigma > 0 && (
            <circle
              cx={toScreen(store, m.x, m.y)[0]}
              cy={toScreen(store, m.x, m.y)[1]}
              r={m.sigma * PX_PER_M}
              class="sigma"
            >
              <title>position uncertainty ±{m.sigma.toFixed(2)} m</title>
            </circle>
          )}
          <g
            transform={`translate(${toScreen(store, m.x, m.y).join(",")}) rotate(${(-Math.atan2(m.v, m.u) * 180) / Math.PI})`}
          >
            <path d="M 14 0 L -8 -8 L -4 0 L -8 8 Z" class="cart" />
          </g>
        </g>
      )}
      {props.children}
    </svg>
  );
}
