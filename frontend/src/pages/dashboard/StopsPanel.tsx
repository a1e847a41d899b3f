import { api, load } from "../../api/client";
import { ExportLinks } from "../../components/ExportLinks";
import { Empty, ErrorBox, Loading, Panel, fmtDuration, fmtPct } from "../../components/ui";
import { useLoad } from "../../stores";
import { NoMatch, type PanelProps } from "./common";

export function StopsPanel(props: PanelProps) {
  const [stops, retry] = useLoad(() => load(() => api.GET("/api/analytics/stops", { params: { query: props.af } })), [props.fkey]);
  const rows = stops.state === "ok" ? stops.data.zones.filter((z) => z.stops > 0).sort((a, b) => b.stop_s - a.stop_s) : [];
  return (
    <Panel title="Where carts stand still" id="stops-panel" actions={props.exports && <ExportLinks dataset="stops" query={props.af} label="stops per zone" />}>
      {stops.state === "loading" && <Loading what="stops" />}
      {stops.state === "error" && <ErrorBox message={stops.message} retry={retry} />}
      {stops.state === "missing" && <Empty>Stop analytics are not available on this server.</Empty>}
      {stops.state === "ok" && !rows.length && (
        // the stops view does not count the sessions it read: say what is missing, and what to loosen
        <NoMatch filters={props.filters}>
          No cart stood still for {stops.data.min_stop_s} s or more in this selection.
        </NoMatch>
      )}
      {rows.length > 0 && stops.state === "ok" && (
        <>
          <p class="muted small">
            {stops.data.total_stops} stops of at least {stops.data.min_stop_s} s below {stops.data.stop_speed_mps} m/s.
          </p>
          <div class="table-wrap">
            <table data-testid="stops-table">
              <thead>
                <tr>
                  <th scope="col">Zone</th>
                  <th scope="col" class="num">Stops</th>
                  <th scope="col" class="num">Time still</th>
                  <th scope="col" class="num">Median stop</th>
                  <th scope="col" class="num">Share of zone time</th>
                </tr>
              </thead>
              <tbody>
                {rows.slice(0, 10).map((z) => (
                  <tr key={z.zone_id}>
                    <td>{z.zone_name}</td>
                    <td class="num">{z.stops}</td>
                    <td class="num">{fmtDuration(z.stop_s)}</td>
                    <td class="num">{fmtDuration(z.median_stop_s)}</td>
                    <td class="num">{fmtPct(z.still_share)}</td>
                  </tr>
                ))}
              </tbody>
            </table>
          </div>
        </>
      )}
    </Panel>
  );
}
