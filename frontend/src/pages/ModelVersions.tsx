// A store's localization model versions (issue 13): the figures each training measured on its
// held-out blocks, which one localizes new uploads, and (admins) switching to another.
import { useState } from "preact/hooks";
import { api, errorText, load, type Schemas } from "../api/client";
import { useLoad } from "../stores";
import { Empty, ErrorBox, Loading, Panel, StatusBadge, fmtDate, fmtNum } from "../components/ui";

type ModelVersion = Schemas["ModelVersionOut"];

/** Said wherever a store has no active model (the API refuses its shopper uploads: 409). */
export const NO_ACTIVE_MODEL = "No active model: uploads for this store are refused until one is trained and activated.";

const capitalized = (s: string | null | undefined) => (s ? s[0].toUpperCase() + s.slice(1) : "");

function figures(m: ModelVersion, which: string) {
  const v = m.validation[which];
  if (!v) return "—";
  return `${fmtNum(v.pos_mean_m, 2)} / ${fmtNum(v.pos_median_m, 2)} m · ${fmtNum(v.ori_mean_deg, 1)}° · ${fmtNum(v.zone_acc_pct, 0)} %`;
}

export function ModelVersions({ storeId, admin, onChange }: { storeId: string; admin: boolean; onChange?: () => void }) {
  const [models, reload] = useLoad(
    () => load(() => api.GET("/api/stores/{store_id}/models", { params: { path: { store_id: storeId } } })),
    [storeId],
  );
  const [msg, setMsg] = useState<{ error: boolean; text: string } | null>(null);
  const [busy, setBusy] = useState<string | null>(null);

  async function activate(version: string) {
    setBusy(version);
    const r = await api.POST("/api/stores/{store_id}/models/{version}/activate", {
      params: { path: { store_id: storeId, version } },
    });
    setBusy(null);
    if (r.error) setMsg({ error: true, text: errorText(r.error, r.response.status) });
    else {
      setMsg({ error: false, text: `Version ${version} is active: the next uploaded video is localized with it.` });
      reload();
      onChange?.();
    }
  }

  const rows = models.state === "ok" ? models.data : [];
  const active = rows.find((m) => m.active);
  return (
    <Panel title="Model versions" id="model-versions">
      {models.state === "loading" && <Loading what="model versions" />}
      {models.state === "error" && <ErrorBox message={models.message} />}
      {msg && <p class={msg.error ? "error" : "ok"} role="status" data-testid="model-message">{msg.text}</p>}
      {models.state === "ok" && !active && <p class="error" data-testid="no-active-model">{NO_ACTIVE_MODEL}</p>}
      {active && !active.trusted && (
        <p class="state warning" role="alert" data-testid="provisional-model">
          Version {active.version} is provisional, so every session it localizes waits for review. {capitalized(active.trust_detail)}.
        </p>
      )}
      {models.state === "ok" && !rows.length && <Empty>No model trained yet: accept the mapping below to train the first.</Empty>}
      {rows.length > 0 && (
        <table data-testid="model-versions">
          <caption class="muted small">
            Validation on the held-out blocks of the training labels: position error mean / median, heading error mean, zone accuracy
            per frame; then the smoothed blocks the model is trusted by (position median, zone accuracy).
          </caption>
          <thead>
            <tr><th>Version</th><th>Trained</th><th>Labels</th><th>Frames (train / held out)</th><th>Regression</th><th>Retrieval</th><th>Smoothed</th><th>Trust</th><th></th></tr>
          </thead>
          <tbody>
            {rows.map((m) => (
              <tr key={m.version} data-version={m.version} data-active={m.active ? "true" : "false"}>
                <td>{m.version}</td>
                <td>{fmtDate(m.created_at)}</td>
                <td>{m.labels_source === "sfm" ? "mapping videos" : (m.labels_source ?? "—")}</td>
                <td>{m.train_frames ?? "—"} / {m.val_frames ?? "—"}</td>
                <td>{figures(m, "posenet")}</td>
                <td>{figures(m, "knn")}</td>
                <td>{fmtNum(m.held_out_pos_median_m, 2)} m · {fmtNum(m.held_out_zone_acc_pct, 0)} %</td>
                <td title={m.trust_reason ?? "trusted on its held-out stretches"}>
                  <StatusBadge status={m.trusted ? "trusted" : "provisional"} />
                </td>
                <td>
                  {m.active ? (
                    <StatusBadge status="active" />
                  ) : admin ? (
                    <button type="button" disabled={busy !== null} onClick={() => activate(m.version)} aria-label={`Activate version ${m.version}`}>
                      {busy === m.version ? "Activating…" : "Activate"}
                    </button>
                  ) : null}
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      )}
    </Panel>
  );
}
