// The store drawn in its own frame: x right, y up, metres, origin at the floor
// plan's bottom-left. SVG's y grows downwards, so every y is flipped here.
import type { ComponentChildren } from "preact";
import { useEffect, useMemo } from "preact/hooks";
import type { HeatmapGrid, Store } from "../api/client";
import { heat, heatAlpha } from "./colors";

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

/** An obstacle's footprint (shelf, wall, checkout) in store metres. */
export interface Obstacle {
  kind: string;
  polygon: [number, number][];
}

export function obstacles(store: Store): Obstacle[] {
  return (store.obstacles ?? [])
    .map((o) => ({ kind: String(o.kind ?? "shelf"), polygon: (o.polygon ?? []) as [number, number][] }))
    .filter((o) => o.polygon.length >= 3);
}

export function insidePolygon(poly: number[][], x: number, y: number): boolean {
  let inside = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if (yi > y !== yj > y && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

/** Heat image pixels per grid cell: bilinear upsampling turns blocky cells into a smooth density. */
export const HEAT_PX_PER_CELL = 8;

/**
 * The heat as a PNG: colour and opacity from the value (low values transparent), smoothed,
 * then cleared inside every obstacle and outside the store, so heat lies on walkable floor only.
 */
function heatmapImage(grid: HeatmapGrid, store: Store): string | null {
  if (!grid.nx || !grid.ny) return null;
  const small = document.createElement("canvas");
  small.width = grid.nx;
  small.height = grid.ny;
  const sctx = small.getContext("2d");
  if (!sctx) return null;
  const img = sctx.createImageData(grid.nx, grid.ny);
  const cap = grid.color_max > 0 ? grid.color_max : grid.max_value || 1;
  for (let r = 0; r < grid.ny; r++) {
    const row = grid.values[r] ?? [];
    // values[0] is the bottom row of the store: it goes to the canvas's last row
    const cr = grid.ny - 1 - r;
    for (let c = 0; c < grid.nx; c++) {
      const v = row[c] ?? 0;
      const o = (cr * grid.nx + c) * 4;
      const t = v > 0 ? Math.sqrt(Math.min(1, v / cap)) : 0;
      const [R, G, B] = heat(t);
      img.data[o] = R;
      img.data[o + 1] = G;
      img.data[o + 2] = B;
      img.data[o + 3] = Math.round(heatAlpha(t) * 255);
    }
  }
  sctx.putImageData(img, 0, 0);
  const S = HEAT_PX_PER_CELL;
  const big = document.createElement("canvas");
  big.width = grid.nx * S;
  big.height = grid.ny * S;
  const ctx = big.getContext("2d");
  if (!ctx) return null;
  ctx.imageSmoothingEnabled = true;
  ctx.imageSmoothingQuality = "high";
  ctx.drawImage(small, 0, 0, big.width, big.height);
  // metres → heat pixels
  const [x0, , , y1] = grid.extent;
  const px = (x: number) => ((x - x0) / grid.cell_m) * S;
  const py = (y: number) => ((y1 - y) / grid.cell_m) * S;
  ctx.globalCompositeOperation = "destination-out";
  ctx.fillStyle = "#000";
  ctx.strokeStyle = "#000";
  // a 1 px stroke round each footprint clears the anti-aliased edge too: thin walls stay clear
  ctx.lineWidth = 2;
  for (const ob of obstacles(store)) {
    ctx.beginPath();
    ob.polygon.forEach(([x, y], i) => (i ? ctx.lineTo(px(x), py(y)) : ctx.moveTo(px(x), py(y))));
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
  }
  // beyond the store's walls (the grid's last cells may reach past them)
  ctx.fillRect(px(store.width_m), 0, big.width, big.height);
  ctx.fillRect(0, 0, big.width, py(store.height_m));
  return big.toDataURL("image/png");
}

/** Where a zone's label goes: its vertex centroid, in screen units. */
function labelPoint(store: Store, polygon: number[][]): [number, number] {
  const pts = polygon.map(([x, y]) => toScreen(store, x, y));
  return [
    pts.reduce((a, p) => a + p[0], 0) / Math.max(1, pts.length),
    pts.reduce((a, p) => a + p[1], 0) / Math.max(1, pts.length),
  ];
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
  /** draw shelves and other obstacles (grey, over the heat) */
  shelves?: boolean;
  /** fill each zone by its own colour (a choropleth), keyed by zone_index */
  zoneFill?: Map<number, string>;
  /** the pointer over the plan, in store metres (null when it leaves) */
  onHover?: (p: { x: number; y: number } | null) => void;
}) {
  const { store } = props;
  const W = store.width_m * PX_PER_M;
  const H = store.height_m * PX_PER_M;
  const heatImg = useMemo(() => (props.heatmap ? heatmapImage(props.heatmap, store) : null), [props.heatmap, store]);
  const obs = useMemo(() => (props.shelves ? obstacles(store) : []), [props.shelves, store]);
  // The first frame that shows the heat: measured in the page's own clock (a test driver's
  // polling lags while the main thread is busy), read by `egocart bench first-paint`.
  useEffect(() => {
    if (!heatImg) return;
    // a task queued from the frame callback runs once that frame has been painted
    const id = requestAnimationFrame(() => setTimeout(() => performance.mark("egocart:heatmap-painted"), 0));
    return () => cancelAnimationFrame(id);
  }, [heatImg]);
  const toMetres = (e: MouseEvent): [number, number] | null => {
    const svg = e.currentTarget as SVGSVGElement;
    const pt = svg.createSVGPoint();
    pt.x = e.clientX;
    pt.y = e.clientY;
    const ctm = svg.getScreenCTM();
    if (!ctm) return null;
    const p = pt.matrixTransform(ctm.inverse());
    return toStore(store, p.x, p.y);
  };
  const onMove = props.onHover
    ? (e: MouseEvent) => {
        const m = toMetres(e);
        props.onHover!(m && m[0] >= 0 && m[1] >= 0 && m[0] <= store.width_m && m[1] <= store.height_m ? { x: m[0], y: m[1] } : null);
      }
    : undefined;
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
        const m = toMetres(e);
        if (m) props.onPoint!(Math.round(m[0] * 10) / 10, Math.round(m[1] * 10) / 10);
      }
    : undefined;
  const analytic = !!(props.heatmap || props.zoneFill);

  const m = props.marker;
  return (
    <svg
      class={props.onPoint ? "floorplan drawing" : "floorplan"}
      viewBox={`0 0 ${W} ${H}`}
      role="img"
      aria-label={props.label}
      data-testid={props.testId}
      onClick={onClick}
      onMouseMove={onMove}
      onMouseLeave={props.onHover ? () => props.onHover!(null) : undefined}
    >
      <rect x={0} y={0} width={W} height={H} fill="#eceef1" />
      {store.floorplan_url && (
        <image
          href={store.floorplan_url}
          x={0}
          y={0}
          width={W}
          height={H}
          preserveAspectRatio="none"
          class={analytic ? "plan-image neutral" : "plan-image"}
        />
      )}
      {props.zoneFill &&
        store.zones.map((z) => (
          <polygon
            key={`fill-${z.zone_index}`}
            class="zone-fill"
            data-zone={z.zone_index}
            points={z.polygon.map(([x, y]) => toScreen(store, x, y).join(",")).join(" ")}
            fill={props.zoneFill!.get(z.zone_index) ?? "transparent"}
          />
        ))}
      {heatImg && props.heatmap && (
        <image
          class="heat"
          data-testid="heatmap-layer"
          href={heatImg}
          x={props.heatmap.extent[0] * PX_PER_M}
          y={(store.height_m - props.heatmap.extent[3]) * PX_PER_M}
          width={(props.heatmap.extent[1] - props.heatmap.extent[0]) * PX_PER_M}
          height={(props.heatmap.extent[3] - props.heatmap.extent[2]) * PX_PER_M}
          preserveAspectRatio="none"
        />
      )}
      {obs.map((o, i) => (
        <polygon
          key={`ob-${i}`}
          class={`obstacle obstacle-${o.kind}`}
          data-testid="shelf"
          points={o.polygon.map(([x, y]) => toScreen(store, x, y).join(",")).join(" ")}
        />
      ))}
      {props.showZones !== false &&
        store.zones.map((z) => {
          const pts = z.polygon.map(([x, y]) => toScreen(store, x, y));
          return (
            <polygon
              key={z.zone_index}
              class={analytic ? "zone-outline" : "zone"}
              points={pts.map((p) => p.join(",")).join(" ")}
              fill={analytic ? "none" : z.color}
              fill-opacity={analytic ? undefined : (props.zoneOpacity ?? 0.28)}
              stroke={analytic ? undefined : z.color}
              stroke-width={analytic ? undefined : 1.5}
            >
              <title>
                {z.name} ({z.department})
              </title>
            </polygon>
          );
        })}
      {props.showZones !== false &&
        store.zones.map((z) => {
          const [cx, cy] = labelPoint(store, z.polygon);
          return (
            <text key={`label-${z.zone_index}`} x={cx} y={cy} class="zone-label" text-anchor="middle" dominant-baseline="middle">
              {/* "Open area: fresh produce, …" → "Open area": long names would cover the aisles */}
              {z.name.split(":")[0]}
            </text>
          );
        })}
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
