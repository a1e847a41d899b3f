// plotly.js is large: it is imported on first use so the first page load stays small.
import { useEffect, useRef, useState } from "preact/hooks";
import type { PlotlyFigure } from "../api/client";
import { ErrorBox } from "./ui";

type PlotlyModule = {
  react(el: HTMLElement, data: object[], layout: object, config?: object): Promise<unknown>;
  purge(el: HTMLElement): void;
};
let plotly: Promise<PlotlyModule> | null = null;

export function loadPlotly(): Promise<PlotlyModule> {
  plotly ??= import("plotly.js-dist-min").then((m) => (m.default ?? m) as unknown as PlotlyModule);
  return plotly;
}

/** "Open area: fresh produce, entrance, checkouts" → "Open area": long category names squeeze the plot. */
export function shortLabels(fig: PlotlyFigure): PlotlyFigure {
  const cut = (v: unknown) => (typeof v === "string" ? v.split(":")[0] : v);
  const data = fig.data.map((trace) => {
    const t: Record<string, unknown> = { ...trace };
    for (const k of ["x", "y"]) if (Array.isArray(t[k])) t[k] = (t[k] as unknown[]).map(cut);
    const node = t.node as { label?: unknown[] } | undefined;
    if (node?.label) t.node = { ...node, label: node.label.map(cut) };
    // sankey links without colours: tint each by its source zone so flows can be followed
    const link = t.link as { source?: number[]; color?: unknown } | undefined;
    const colors = (t.node as { color?: unknown[] } | undefined)?.color;
    if (t.type === "sankey" && link?.source && !link.color && Array.isArray(colors)) {
      t.link = { ...link, color: link.source.map((i) => withAlpha(String(colors[i] ?? "#888888"), 0.4)) };
    }
    return t;
  });
  return { ...fig, data };
}

function withAlpha(hex: string, a: number): string {
  const m = hex.match(/^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i);
  if (!m) return hex;
  return `rgba(${parseInt(m[1], 16)},${parseInt(m[2], 16)},${parseInt(m[3], 16)},${a})`;
}

const BASE_LAYOUT = {
  margin: { l: 48, r: 16, t: 16, b: 40 },
  font: { family: "system-ui, sans-serif", size: 12, color: "#1f2933" },
  paper_bgcolor: "rgba(0,0,0,0)",
  plot_bgcolor: "rgba(0,0,0,0)",
  autosize: true,
};

export function Plot(props: {
  figure: PlotlyFigure;
  label: string;
  height?: number;
  testId?: string;
  /** a figure built by the server keeps its own margins and title */
  server?: boolean;
}) {
  const ref = useRef<HTMLDivElement>(null);
  const [error, setError] = useState<string | null>(null);
  const [ready, setReady] = useState(false);
  useEffect(() => {
    let alive = true;
    loadPlotly()
      .then((P) => {
        if (!alive || !ref.current) return;
        const base = props.server ? { ...BASE_LAYOUT, margin: { l: 90, r: 24, t: 56, b: 80 } } : BASE_LAYOUT;
        const layout = { ...base, ...props.figure.layout, height: props.height ?? 320 };
        delete (layout as { width?: number }).width;
        return P.react(ref.current, props.figure.data, layout, {
          responsive: true,
          displaylogo: false,
          modeBarButtonsToRemove: ["lasso2d", "select2d"],
        }).then(() => {
          // the toolbar's ~8 buttons stay usable by mouse but out of the Tab order: a keyboard
          // user tabs from chart to chart, not through every zoom button
          ref.current?.querySelectorAll("a, button, [tabindex]").forEach((el) => el.setAttribute("tabindex", "-1"));
          if (alive) setReady(true);
        });
      })
      .catch((e) => alive && setError(`The chart could not be drawn: ${e}`));
    return () => {
      alive = false;
    };
  }, [props.figure, props.height]);
  useEffect(() => () => void (ref.current && plotly?.then((P) => ref.current && P.purge(ref.current))), []);
  if (error) return <ErrorBox message={error} />;
  return (
    <div
      class="plot"
      ref={ref}
      role="img"
      aria-label={props.label}
      data-testid={props.testId}
      data-ready={ready ? "1" : "0"}
      style={{ minHeight: `${props.height ?? 320}px` }}
    />
  );
}
