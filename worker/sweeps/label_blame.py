"""Which labels cost a session its dwell error: the onboarded model against the exact-pose one.

    python -m worker.sweeps.label_blame --data STORE --keep K --session gt-15-003 [--json OUT]

K is what `egocart bench onboarding --data STORE --train --keep K` keeps: ``model-onboarded``
(trained on the SfM labels), ``model-exact`` (the same frames with their exact poses),
``labels`` and ``labels-exact`` (their ``train_set/frames.parquet``) and ``placement.json``.

Both models localize the session. Frames the onboarded model puts in a wrong zone while the
exact-pose one has them right are grouped into stretches (at most ``--gap-s`` apart). For each
stretch, the labels whose *true* pose sees the same place (true position within ``--radius`` of
the session's true positions there, true heading within ``--heading-deg`` of the session's):
how many, how far off their labels are, how many carry another zone than their true one, and the
worst of them with their run, video time and piece (``bridged`` when the frame lies in a gap
between two pieces). The two models differ only by these labels, so a stretch whose views carry
labels a metre off, or in the wrong zone, names the labels to look at; a stretch with none near
it says the labels are not the cause there.

Reads the hidden ground truth (the session's trajectory, the exact labels): a measuring tool for
validation stores only. Why (2026-12-22): on the seed-15 layout the labels' model lost 7 points
of dwell error on one session against the exact-pose model; the same search had been done by
hand for `make demo`'s `gt-7-001` (docs/onboarding.md). Nothing is chosen by it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
import numpy as np


def _localize(video: Path, model_dir: Path, sample_fps: float) -> dict[str, np.ndarray]:
    from backend.domain.spec import StoreSpec
    from worker.localize.artifact import STORE
    from worker.localize.pipeline import localize_video_timed

    store = StoreSpec.load(model_dir / STORE)
    table, _times = localize_video_timed(
        video, store=store, model_dir=model_dir, sample_fps=sample_fps
    )
    return {c: table.column(c).to_numpy() for c in ("t", "x", "y", "zone_id")}


def stretches(lost: np.ndarray, t: np.ndarray, gap_s: float) -> list[tuple[int, int]]:
    """(first, last) indices of the runs of ``lost`` frames, runs at most ``gap_s`` apart joined."""
    idx = np.flatnonzero(lost)
    out: list[tuple[int, int]] = []
    for i in idx:
        if out and t[i] - t[out[-1][1]] <= gap_s:
            out[-1] = (out[-1][0], int(i))
        else:
            out.append((int(i), int(i)))
    return out


def piece_at(doc: dict[str, Any], run_id: str, frame: int) -> str:
    """The placed piece whose keyframes span a frame of a run, else ``bridged``."""
    for d in doc["pieces"]:
        if d["run_id"] != run_id or d.get("placement") is None or not d["frames"]:
            continue
        if d["frames"][0] <= frame <= d["frames"][-1]:
            return str(d["id"])
    return "bridged"


def _mode(z: np.ndarray) -> int:
    """The most frequent zone of some frames (-1: none in a zone)."""
    z = z[z >= 0]
    return int(np.bincount(z).argmax()) if len(z) else -1


def _angle_deg(u1: np.ndarray, v1: np.ndarray, u2: np.ndarray, v2: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(v1, u1) - np.arctan2(v2, u2))))))


def blame(
    labels: Any,
    exact: Any,
    gt: Any,
    pred_onb: dict[str, np.ndarray],
    pred_exact: dict[str, np.ndarray],
    doc: dict[str, Any],
    *,
    radius: float,
    heading_deg: float,
    gap_s: float,
    worst: int,
) -> dict[str, Any]:
    """The stretches and the labels near each (see the module's text). ``labels`` and ``exact``
    are the two ``frames.parquet`` tables as DataFrames; ``gt`` the session's trajectory."""
    m = labels.merge(exact, on=["run_id", "frame_in_run"], suffixes=("", "_true"))
    err = np.hypot(m["x"] - m["x_true"], m["y"] - m["y_true"]).to_numpy()
    herr = _angle_deg(m["u"].to_numpy(), m["v"].to_numpy(), m["u_true"].to_numpy(),
                      m["v_true"].to_numpy())  # fmt: skip
    t = pred_onb["t"]
    gi = np.clip(np.searchsorted(gt["t"].to_numpy(), t), 0, len(gt) - 1)
    gz = gt["zone_id"].to_numpy()[gi]
    gxy = gt[["x", "y"]].to_numpy()[gi]
    has_uv = {"u", "v"} <= set(gt.columns)
    guv = gt[["u", "v"]].to_numpy()[gi] if has_uv else None
    lost = (pred_onb["zone_id"] != gz) & (pred_exact["zone_id"] == gz)
    won = (pred_onb["zone_id"] == gz) & (pred_exact["zone_id"] != gz)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    out: dict[str, Any] = {
        "frames": len(t),
        "lost_frames": int(lost.sum()),
        "won_frames": int(won.sum()),
        "labels": len(m),
        "label_err_m_mean": round(float(err.mean()), 3) if len(m) else None,
        "stretches": [],
    }
    lxy_true = m[["x_true", "y_true"]].to_numpy()
    for a, b in sorted(stretches(lost, t, gap_s), key=lambda s: s[0] - s[1]):
        sel = np.arange(a, b + 1)
        d = np.linalg.norm(lxy_true[:, None, :] - gxy[None, sel, :], axis=2)
        near = d <= radius
        if guv is not None:
            ang = _angle_deg(m["u_true"].to_numpy()[:, None], m["v_true"].to_numpy()[:, None],
                             guv[None, sel, 0], guv[None, sel, 1])  # fmt: skip
            near &= ang <= heading_deg
        k = np.flatnonzero(near.any(axis=1))
        zone_wrong = m["zone_id"].to_numpy()[k] != m["zone_id_true"].to_numpy()[k]
        rows = []
        for j in k[np.argsort(-err[k])][:worst]:
            r = m.iloc[int(j)]
            rows.append(
                {"run_id": str(r["run_id"]), "t_s": round(float(r["t"]), 1),
                 "piece": piece_at(doc, str(r["run_id"]), int(r["frame_in_run"])),
                 "err_m": round(float(err[j]), 2), "heading_err_deg": round(float(herr[j]), 1),
                 "zone": int(r["zone_id"]), "zone_true": int(r["zone_id_true"]),
                 "label_xy": [round(float(r["x"]), 2), round(float(r["y"]), 2)],
                 "true_xy": [round(float(r["x_true"]), 2), round(float(r["y_true"]), 2)]}
            )  # fmt: skip
        pz, tz = pred_onb["zone_id"][sel], gz[sel]

        def off(pred: dict[str, np.ndarray], sel: np.ndarray = sel) -> float:
            pxy = np.stack([pred["x"][sel], pred["y"][sel]], 1)
            return round(float(np.linalg.norm(pxy - gxy[sel], axis=1).mean()), 2)

        out["stretches"].append(
            {"start_s": round(float(t[a]), 1), "end_s": round(float(t[b]), 1),
             "lost_frames": int(lost[sel].sum()), "lost_s": round(float(lost[sel].sum() * dt), 1),
             "true_zone": _mode(tz), "onboarded_zone": _mode(pz),
             "true_xy_start": [round(float(v), 2) for v in gxy[a]],
             "true_xy_end": [round(float(v), 2) for v in gxy[b]],
             "onboarded_off_m": off(pred_onb), "exact_off_m": off(pred_exact),
             "labels_near": len(k),
             "labels_near_err_m_mean": round(float(err[k].mean()), 3) if len(k) else None,
             "labels_near_over_0_3_m": int((err[k] > 0.3).sum()),
             "labels_near_zone_wrong": int(zone_wrong.sum()),
             "worst_labels": rows}
        )  # fmt: skip
    return out


_DIR = click.Path(path_type=Path, file_okay=False, exists=True)


@click.command()
@click.option("--data", type=_DIR, required=True)
@click.option("--keep", type=_DIR, required=True)
@click.option("--session", "names", multiple=True, required=True)
@click.option("--onboarded-model", type=_DIR, help="Instead of KEEP/model-onboarded (a seed).")
@click.option("--exact-model", type=_DIR, help="Instead of KEEP/model-exact.")
@click.option("--radius", default=1.5, show_default=True, help="Metres around the true place.")
@click.option("--heading-deg", default=45.0, show_default=True)
@click.option("--gap-s", default=2.0, show_default=True)
@click.option("--worst", default=8, show_default=True, help="Labels listed per stretch.")
@click.option("--sample-fps", default=3.0, show_default=True)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def main(
    data: Path,
    keep: Path,
    names: tuple[str, ...],
    onboarded_model: Path | None,
    exact_model: Path | None,
    radius: float,
    heading_deg: float,
    gap_s: float,
    worst: int,
    sample_fps: float,
    json_out: Path | None,
) -> None:
    import pyarrow.parquet as pq

    labels = pq.read_table(keep / "labels" / "train_set" / "frames.parquet").to_pandas()
    exact = pq.read_table(keep / "labels-exact" / "train_set" / "frames.parquet").to_pandas()
    exact = exact[["run_id", "frame_in_run", "x", "y", "u", "v", "zone_id"]]
    doc = json.loads((keep / "placement.json").read_text())
    out: dict[str, Any] = {}
    for name in names:
        sess = data / "sessions" / name
        video = next(sess / n for n in ("video.mp4", "video.webm") if (sess / n).exists())
        gt = pq.read_table(sess / "trajectory.parquet").to_pandas()
        onb = _localize(video, onboarded_model or keep / "model-onboarded", sample_fps)
        ex = _localize(video, exact_model or keep / "model-exact", sample_fps)
        res = blame(labels, exact, gt, onb, ex, doc, radius=radius, heading_deg=heading_deg,
                    gap_s=gap_s, worst=worst)  # fmt: skip
        out[name] = res
        click.echo(f"{name}: {res['lost_frames']} frames lost, {res['won_frames']} won, "
                   f"of {res['frames']}")  # fmt: skip
        for s in res["stretches"]:
            click.echo(json.dumps({k: v for k, v in s.items() if k != "worst_labels"}))
            for r in s["worst_labels"]:
                click.echo(f"    {json.dumps(r)}")
    if json_out:
        json_out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
