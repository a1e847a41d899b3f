"""`egocart bench localization`: the thesis' Table 6.2 per test condition, plus zones, dwell and speed."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from backend.domain.dwell import dwell_by_zone

CONDITIONS = ("nominal", "lighting", "occluders", "rearranged")
ORACLE_ALPHA = 0.5
TEMPORAL_RADIUS_M = 4.0


def _split_for(data: Path, condition: str) -> Path | None:
    from worker.localize.dataset import find_split

    if condition == "nominal":
        return find_split(data, "test_set")
    p = data / "test_conditions" / condition / "test_set.txt"
    return p if p.exists() else None


def _require_test_splits(data: Path, conditions: list[str], ood: bool) -> None:
    """A store generated without its test splits (as `make demo` does) says how to add them,
    before any work: the condition rows and the out-of-store rows (own test runs) need them."""
    man = data / "manifest.json"
    if not (conditions or ood) or not man.is_file():
        return
    m = json.loads(man.read_text())
    if m.get("test_splits", True) is False:
        layout = m.get("layout", {}).get("name", "egocart")
        mapping = "" if m.get("mapping_videos") else " --no-mapping-videos"
        raise click.ClickException(
            f"{data} was generated without its test splits (make demo leaves them out); add them "
            f"(the same frames a full run writes, nothing else changes) with: egocart demo-store "
            f"generate --out {data} --preset {m.get('preset')} --seed {m.get('seed')} --layout "
            f"{layout}{mapping} --if-stale, or pass --conditions '' --no-ood for the sessions alone"
        )


def evaluate_condition(loc: Any, frames: Any, dt: float) -> tuple[list[dict[str, Any]], int]:
    """Every method on every run of a split; one row dict per method."""
    from backend.domain.zones import zone_of_points
    from worker.localize.backbone import retrieval_embedding
    from worker.localize.metrics import oracle_nearest, summarize
    from worker.localize.retrieval import nn_temporal, resolve_temporal

    idx = loc.art.index
    n = len(frames)
    imgs = [frames.image(i) for i in range(n)]
    loc.features(imgs[: min(n, 8)])  # warm-up: first calls build oneDNN kernels
    t0 = time.perf_counter()
    feats = loc.features(imgs)
    t_backbone = time.perf_counter() - t0

    est: dict[str, dict[str, np.ndarray]] = {
        m: {} for m in ("knn", "temporal", "posenet", "zone", "smoother")
    }
    secs = dict.fromkeys(est, 0.0)
    parts: dict[str, list[np.ndarray]] = {}

    def add(key: str, arr: np.ndarray) -> None:
        parts.setdefault(key, []).append(arr)

    for r in np.unique(frames.run):
        sel = np.nonzero(frames.run == r)[0]
        f = feats[sel]
        q = retrieval_embedding(f)
        t = time.perf_counter()
        top1 = idx.knn(q, 1)[0][:, 0]
        secs["knn"] += time.perf_counter() - t
        add("knn_xy", idx.xy[top1])
        add("knn_uv", idx.uv[top1])
        add("knn_z", idx.zone[top1])
        t = time.perf_counter()
        txy, tuv = resolve_temporal(idx, nn_temporal(idx, q, TEMPORAL_RADIUS_M))
        secs["temporal"] += time.perf_counter() - t
        add("tmp_xy", txy)
        add("tmp_uv", tuv)
        add("tmp_z", zone_of_points(loc.art.store, txy))
        t = time.perf_counter()
        pose = loc.art.pose.predict(f)
        dt_head = time.perf_counter() - t
        secs["posenet"] += dt_head
        secs["zone"] += dt_head
        add("reg_xy", pose.xy)
        add("reg_uv", pose.uv)
        add("reg_z", zone_of_points(loc.art.store, pose.xy))
        add("cls_z", pose.zone_prob.argmax(1))
        t = time.perf_counter()
        _, obs, _ = loc.observations(f)
        # the methods' table scores where each method puts every frame; whether a run is
        # trusted as a whole is the out-of-store table's question
        track = loc.smooth(obs, dt, judge_video=False)
        secs["smoother"] += time.perf_counter() - t
        add("sm_xy", track.xy)
        add("sm_uv", track.uv)
        add("sm_z", track.zone_id)
        add("sel", sel)
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    order = cat["sel"]
    gxy, guv, gz = frames.xy[order], frames.uv[order], frames.zone[order]
    orc = oracle_nearest(idx.xy, idx.uv, gxy, guv, ORACLE_ALPHA)

    def fps(method: str) -> float:
        return n / (t_backbone + secs[method])

    rows = [
        {
            "method": f"oracle nearest neighbour (α={ORACLE_ALPHA})",
            **summarize(idx.xy[orc], idx.uv[orc], gxy, guv, idx.zone[orc], gz),
            "fps": None,
        },
        {
            "method": "1-NN retrieval (cosine)",
            **summarize(cat["knn_xy"], cat["knn_uv"], gxy, guv, cat["knn_z"], gz),
            "fps": fps("knn"),
        },
        {
            "method": f"1-NN + temporal constraint ({TEMPORAL_RADIUS_M:g} m)",
            **summarize(cat["tmp_xy"], cat["tmp_uv"], gxy, guv, cat["tmp_z"], gz),
            "fps": fps("temporal"),
        },
        {
            "method": "PoseNet single frame",
            **summarize(cat["reg_xy"], cat["reg_uv"], gxy, guv, cat["reg_z"], gz),
            "fps": fps("posenet"),
        },
        {
            "method": "zone classifier alone",
            **summarize(None, None, gxy, guv, cat["cls_z"], gz),
            "fps": fps("zone"),
        },
        {
            "method": "sequence smoother (HMM)",
            **summarize(cat["sm_xy"], cat["sm_uv"], gxy, guv, cat["sm_z"], gz),
            "fps": fps("smoother"),
        },
    ]
    return rows, n


def evaluate_sessions(data: Path, model_dir: Path, sample_fps: float, limit: int) -> dict[str, Any]:
    """Localize demo session videos end to end; dwell error and speed per stage."""
    import pyarrow.parquet as pq

    from backend.domain.quality import quality, session_review_reason
    from backend.domain.spec import StoreSpec
    from worker.localize.artifact import METRICS, STORE
    from worker.localize.pipeline import get_localizer, localize_video_timed
    from worker.localize.video import decode_sampled

    sdir = data / "sessions"
    if not sdir.is_dir():
        return {}
    store = StoreSpec.load(model_dir / STORE)
    loc = get_localizer(model_dir)
    mf = model_dir / METRICS
    # a session from a provisional model ends "needs review" in the product too
    model_metrics = json.loads(mf.read_text()) if mf.is_file() else None
    out: list[dict[str, Any]] = []
    stage_tot: dict[str, float] = {}
    frames_tot = 0
    backbone_s = 0.0
    for sess in sorted(p for p in sdir.iterdir() if p.is_dir())[:limit]:
        video = next((sess / n for n in ("video.mp4", "video.webm") if (sess / n).exists()), None)
        gt_path = sess / "trajectory.parquet"
        if video is None or not gt_path.exists():
            continue
        table, times = localize_video_timed(
            video, store=store, model_dir=model_dir, sample_fps=sample_fps
        )
        gt = pq.read_table(gt_path).to_pandas()
        end = float(gt["t"].max())
        nz = len(store.zones)
        pred_d = dwell_by_zone(
            table.column("t").to_numpy(),
            table.column("zone_id").to_numpy(),
            nz,
            end=end,
            max_gap_s=None,
        )
        gt_d = dwell_by_zone(
            gt["t"].to_numpy(), gt["zone_id"].to_numpy(), nz, end=end, max_gap_s=None
        )
        pt = table.column("t").to_numpy()
        gi = np.clip(np.searchsorted(gt["t"].to_numpy(), pt), 0, len(gt) - 1)
        gxy = gt[["x", "y"]].to_numpy()[gi]
        pxy = np.stack([table.column("x").to_numpy(), table.column("y").to_numpy()], 1)
        err = np.linalg.norm(pxy - gxy, axis=1)
        zacc = float(
            100 * np.mean(table.column("zone_id").to_numpy() == gt["zone_id"].to_numpy()[gi])
        )
        q = quality(
            table.column("zone_id").to_numpy(),
            table.column("position_sigma_m").to_numpy(),
            table.column("zone_confidence").to_numpy(),
        )
        out.append(
            {
                "session": sess.name,
                "seconds": end,
                "frames": table.num_rows,
                "dwell_error_pct": float(100 * np.abs(pred_d - gt_d).sum() / max(end, 1e-9)),
                "pos_mean_m": float(err.mean()),
                "zone_acc_pct": zacc,
                "unlocalized_pct": 100.0 * q["unlocalized_frames"] / max(1, q["frames"]),
                "quality_score": q["score"],
                "verdict": "needs review" if session_review_reason(q, model_metrics) else "ready",
            }
        )
        for k, v in times.items():
            stage_tot[k] = stage_tot.get(k, 0.0) + v
        frames_tot += table.num_rows
        # Backbone alone on the same frames, the baseline for the end-to-end rate.
        dec = decode_sampled(video, sample_fps, loc.art.input_hw)
        t0 = time.perf_counter()
        loc.features(dec.frames)
        backbone_s += time.perf_counter() - t0
    if not out:
        return {}
    total = sum(stage_tot.values())
    return {
        "sessions": out,
        "dwell_error_pct_mean": float(np.mean([s["dwell_error_pct"] for s in out])),
        "frames": frames_tot,
        "stage_seconds": stage_tot,
        "end_to_end_fps": frames_tot / total,
        "backbone_fps": frames_tot / backbone_s,
    }


def _verdict(loc: Any, feats: np.ndarray, dt: float) -> tuple[np.ndarray, dict[str, Any], str]:
    """Per-frame out-of-store flags, the smoothed track's quality and the session verdict."""
    from backend.domain.quality import quality, review_reason

    _, obs, _ = loc.observations(feats)
    track = loc.smooth(obs, dt)
    flags = track.out_of_store if track.out_of_store is not None else loc.out_of_store(obs)
    q = quality(track.zone_id, track.position_sigma_m, track.zone_confidence)
    return flags, q, "needs review" if review_reason(q) else "ready"


def evaluate_ood(
    loc: Any, data: Path, sample_fps: float, n_frames: int = 90, seed: int = 0
) -> dict[str, Any]:
    """Out-of-store rows: detection on foreign frames, false alarms on the store's own frames.

    Foreign: another layout (rendered), colour bars, noise, black frames, each as a video of
    n_frames sampled frames (its verdict must never be "ready"); a covered lens for a stretch
    inside one of the store's sessions. Own: the held-out test runs (frames flagged) and, in
    evaluate_sessions, the sessions' unlocalized share and verdict."""
    from worker.localize.dataset import find_split, load_egocart_split
    from worker.localize.foreign import FOREIGN_KINDS, covered_lens, foreign_frames
    from worker.localize.video import decode_sampled

    # another layout than the store's own (store.json names the layout that made it)
    sj = data / "store.json"
    layout = json.loads(sj.read_text()).get("layout") if sj.is_file() else None
    own_layout = layout.get("name") if isinstance(layout, dict) else None

    h, w = loc.art.input_hw
    dt = 1.0 / sample_fps
    rows: list[dict[str, Any]] = []
    for kind in FOREIGN_KINDS:
        feats = loc.features(foreign_frames(kind, n_frames, w, h, seed, own_layout))
        flags, q, verdict = _verdict(loc, feats, dt)
        rows.append(
            {
                "input": kind.replace("_", " "),
                "frames": len(flags),
                "flagged_pct": 100.0 * float(flags.mean()),
                "unlocalized_pct": 100.0 * q["unlocalized_frames"] / max(1, q["frames"]),
                "verdict": verdict,
                "foreign": True,
                "whole_video": True,
            }
        )
    sdir = data / "sessions"
    videos = (
        [
            v
            for p in sorted(sdir.iterdir())
            if p.is_dir()
            for v in (p / "video.mp4", p / "video.webm")
            if v.exists()
        ]
        if sdir.is_dir()
        else []
    )
    if videos:
        dec = decode_sampled(videos[0], sample_fps, loc.art.input_hw)
        # a 10 s stretch (at 3 fps) in the middle of the session's first 50 s
        frames = list(dec.frames[: int(50 * sample_fps)])
        n = len(frames)
        a, b = n // 2 - n_frames // 6, min(n, n // 2 + n_frames // 6)
        frames[a:b] = covered_lens(frames[a:b], seed)
        feats = loc.features(frames)
        from backend.domain.quality import quality, review_reason, unlocalized_mask

        _, obs, _ = loc.observations(feats)
        flags = loc.out_of_store(obs)
        track = loc.smooth(obs, dt)
        q = quality(track.zone_id, track.position_sigma_m, track.zone_confidence)
        verdict = "needs review" if review_reason(q) else "ready"

        un = unlocalized_mask(track.zone_id, track.position_sigma_m)
        inside = np.zeros(n, bool)
        inside[a:b] = True
        rows.append(
            {
                "input": f"covered lens, {b - a} frames inside {n} of a session",
                "frames": int(b - a),
                "flagged_pct": 100.0 * float(flags[inside].mean()),
                "unlocalized_pct": 100.0 * float(un[inside].mean()),
                "own_flagged_pct": 100.0 * float(flags[~inside].mean()),
                "verdict": verdict,
                "foreign": True,
            }
        )
    split = find_split(data, "test_set")
    own_flagged = own_frames = 0
    flagged_err: list[np.ndarray] = []
    if split is not None:
        fr = load_egocart_split(split, len(loc.art.store.zones))
        feats = loc.features([fr.image(i) for i in range(len(fr))])
        step = fr.step_seconds(1.0 / sample_fps)
        for r in np.unique(fr.run):
            sel = np.nonzero(fr.run == r)[0]
            _, obs, _ = loc.observations(feats[sel])
            # each run judged as a video: its frames' evidence and its path through the store
            track = loc.smooth(obs, step)
            out = track.out_of_store if track.out_of_store is not None else loc.out_of_store(obs)
            own_flagged += int(out.sum())
            own_frames += len(sel)
            if out.any():
                # how far off the track would have been on the frames it refused to place
                plain = loc.smooth(obs, step, judge_video=False)
                err = np.linalg.norm(plain.xy - fr.xy[sel], axis=1)[out]
                flagged_err.append(err)
        rows.append(
            {
                "input": f"own held-out test runs ({len(np.unique(fr.run))})",
                "frames": own_frames,
                "flagged_pct": 100.0 * own_flagged / max(1, own_frames),
                "unlocalized_pct": None,
                "verdict": None,
                "foreign": False,
                # the smoother's mean position error on the flagged frames, had it placed them
                "flagged_error_m": float(np.concatenate(flagged_err).mean())
                if flagged_err
                else None,
            }
        )
    foreign = [r for r in rows if r["foreign"]]
    n_f = sum(r["frames"] for r in foreign)
    det = sum(r["flagged_pct"] * r["frames"] for r in foreign) / max(1, n_f)
    return {
        "rows": rows,
        "detection_pct": det,
        "own_false_alarm_pct": 100.0 * own_flagged / max(1, own_frames) if own_frames else None,
        "foreign_ready": [
            r["input"] for r in foreign if r.get("whole_video") and r["verdict"] == "ready"
        ],
        "thresholds": loc.art.ood.to_dict(),
    }


def _fmt(v: Any, nd: int = 2) -> str:
    return "—" if v is None else f"{v:.{nd}f}"


@click.command("localization")
@click.option(
    "--data",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    required=True,
    help="Demo-store / EgoCart folder.",
)
@click.option(
    "--model",
    "model_dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Model directory (default: DIR/model).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the table as JSON.",
)
@click.option("--conditions", default=",".join(CONDITIONS), show_default=True)
@click.option(
    "--max-frames",
    default=0,
    type=int,
    help="Evaluate at most this many frames per condition (whole runs).",
)
@click.option(
    "--sessions",
    "n_sessions",
    default=5,
    show_default=True,
    type=int,
    help="Demo sessions to localize end to end.",
)
@click.option("--sample-fps", default=3.0, show_default=True, type=float)
@click.option(
    "--ood/--no-ood",
    default=True,
    show_default=True,
    help="Out-of-store rows: foreign frames (another layout, test patterns, covered lens).",
)
def bench_localization(
    data: Path,
    model_dir: Path | None,
    json_out: Path | None,
    conditions: str,
    max_frames: int,
    n_sessions: int,
    sample_fps: float,
    ood: bool,
) -> None:
    """Thesis-style localization table (Table 6.2) per condition."""
    from rich.console import Console
    from rich.table import Table

    from worker.localize.dataset import load_egocart_split
    from worker.localize.errors import LocalizationError
    from worker.localize.pipeline import get_localizer

    console = Console(width=max(Console().width, 120))
    model_dir = model_dir or data / "model"
    try:
        loc = get_localizer(model_dir)
    except LocalizationError as exc:
        raise click.ClickException(str(exc)) from exc
    result: dict[str, Any] = {
        "model": str(model_dir),
        "data": str(data),
        "oracle_alpha": ORACLE_ALPHA,
        "conditions": {},
    }
    dt = 1.0 / sample_fps
    conds = [c.strip() for c in conditions.split(",") if c.strip()]
    _require_test_splits(data, conds, ood)
    for cond in conds:
        split = _split_for(data, cond)
        if split is None:
            console.print(f"[yellow]{cond}: no test_conditions/{cond}/test_set.txt, skipped")
            continue
        frames = load_egocart_split(split, len(loc.art.store.zones))
        if max_frames and len(frames) > max_frames:
            runs, counts = np.unique(frames.run, return_counts=True)
            take = runs[: max(1, int(np.searchsorted(np.cumsum(counts), max_frames, side="right")))]
            frames = frames.subset(np.nonzero(np.isin(frames.run, take))[0])
        rows, n = evaluate_condition(loc, frames, frames.step_seconds(dt))
        tab = Table(
            title=f"{cond}: {n} frames, {len(np.unique(frames.run))} runs (Table 6.2 style)"
        )
        for col in (
            "method",
            "pos mean (m)",
            "pos median (m)",
            "ori mean (°)",
            "ori median (°)",
            "zone acc (%)",
            "frames/s",
        ):
            tab.add_column(col, justify="left" if col == "method" else "right")
        for r in rows:
            tab.add_row(
                r["method"],
                _fmt(r["pos_mean_m"]),
                _fmt(r["pos_median_m"]),
                _fmt(r["ori_mean_deg"]),
                _fmt(r["ori_median_deg"]),
                _fmt(r["zone_acc_pct"], 1),
                _fmt(r["fps"], 0),
            )
        console.print(tab)
        single = [r["pos_mean_m"] for r in rows[1:4]]
        best = min(single)
        sm = rows[-1]
        console.print(
            f"smoother / best single-frame mean position error = {sm['pos_mean_m'] / best:.3f} "
            f"(target ≤ 0.50); smoother zone accuracy {sm['zone_acc_pct']:.1f}% (target ≥ 98%)"
        )
        result["conditions"][cond] = {
            "frames": n,
            "rows": rows,
            "smoother_over_best_single": sm["pos_mean_m"] / best,
        }
    sess = evaluate_sessions(data, model_dir, sample_fps, n_sessions)
    if sess:
        st = Table(title="demo sessions, end to end (decode + infer + smooth + write)")
        for col in (
            "session",
            "seconds",
            "frames",
            "pos mean (m)",
            "zone acc (%)",
            "dwell error (%)",
            "unlocalized (%)",
            "verdict",
        ):
            st.add_column(col, justify="right")
        for s in sess["sessions"]:
            st.add_row(
                s["session"],
                f"{s['seconds']:.0f}",
                str(s["frames"]),
                _fmt(s["pos_mean_m"]),
                _fmt(s["zone_acc_pct"], 1),
                _fmt(s["dwell_error_pct"], 1),
                _fmt(s["unlocalized_pct"], 1),
                s["verdict"],
            )
        console.print(st)
        stages = ", ".join(
            f"{k} {v / sess['frames'] * 1000:.1f} ms" for k, v in sess["stage_seconds"].items()
        )
        console.print(
            f"dwell error mean {sess['dwell_error_pct_mean']:.1f}% of session length (target ≤ 10%)\n"
            f"end to end {sess['end_to_end_fps']:.0f} sampled frames/s (target ≥ 60) vs backbone alone "
            f"{sess['backbone_fps']:.0f} frames/s (ratio {sess['end_to_end_fps'] / sess['backbone_fps']:.2f}); "
            f"per frame: {stages}; thesis Inception-V3 PoseNet: 100 frames / 34 s = 2.9 frames/s on 6 cores"
        )
        result["sessions"] = sess
    if ood:
        res = evaluate_ood(loc, data, sample_fps)
        ot = Table(title="out of store: frames flagged as not this store, and the video's verdict")
        for col in ("input", "frames", "flagged (%)", "unlocalized (%)", "verdict"):
            ot.add_column(col, justify="left" if col == "input" else "right")
        for r in res["rows"]:
            ot.add_row(
                r["input"],
                str(r["frames"]),
                _fmt(r["flagged_pct"], 1),
                _fmt(r["unlocalized_pct"], 1),
                r["verdict"] or "—",
            )
        console.print(ot)
        own_sess = [s["unlocalized_pct"] for s in sess.get("sessions", [])] if sess else []
        fa = res["own_false_alarm_pct"]
        console.print(
            f"detection {res['detection_pct']:.1f}% of foreign frames flagged (target ≥ 99%); "
            f"false alarms {_fmt(fa, 2)}% of own held-out frames (target ≤ 1%)"
            + (f", own sessions unlocalized {max(own_sess):.2f}% at most" if own_sess else "")
            + f"; foreign videos ending ready: {', '.join(res['foreign_ready']) or 'none'}"
        )
        own_row = next((r for r in res["rows"] if not r["foreign"]), None)
        if own_row and own_row.get("flagged_error_m") is not None:
            console.print(
                f"own frames flagged: the smoother would have placed them "
                f"{own_row['flagged_error_m']:.2f} m off on average (a lost track, not a store "
                "mismatch, when this is metres)"
            )
        result["ood"] = res
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=2) + "\n")
        console.print(f"table written to {json_out}")


def collect_confidence(
    loc: Any, data: Path, conditions: list[str], n_sessions: int, sample_fps: float
) -> dict[str, np.ndarray]:
    """Raw (uncalibrated) zone confidence and zone correctness of every localized frame of the
    held-out test runs of `conditions` and of up to n_sessions demo sessions."""
    import pyarrow.parquet as pq

    from backend.domain.quality import unlocalized_mask
    from worker.localize.dataset import load_egocart_split
    from worker.localize.video import decode_sampled

    saved, loc.calibration = loc.calibration, None
    conf: list[np.ndarray] = []
    hit: list[np.ndarray] = []
    try:
        for cond in conditions:
            split = _split_for(data, cond)
            if split is None:
                continue
            fr = load_egocart_split(split, len(loc.art.store.zones))
            feats = loc.features([fr.image(i) for i in range(len(fr))])
            dt = fr.step_seconds(1.0 / sample_fps)
            for r in np.unique(fr.run):
                sel = np.nonzero(fr.run == r)[0]
                _, obs, _ = loc.observations(feats[sel])
                tr = loc.smooth(obs, dt)
                keep = ~unlocalized_mask(tr.zone_id, tr.position_sigma_m)
                conf.append(tr.zone_confidence[keep])
                hit.append(tr.zone_id[keep] == fr.zone[sel][keep])
        sdir = data / "sessions"
        sessions = sorted(p for p in sdir.iterdir() if p.is_dir()) if sdir.is_dir() else []
        for sess in sessions[:n_sessions]:
            video = next(
                (sess / n for n in ("video.mp4", "video.webm") if (sess / n).exists()), None
            )
            if video is None or not (sess / "trajectory.parquet").exists():
                continue
            dec = decode_sampled(video, sample_fps, loc.art.input_hw)
            _, obs, _ = loc.observations(loc.features(dec.frames))
            tr = loc.smooth(obs, 1.0 / sample_fps)
            gt = pq.read_table(sess / "trajectory.parquet").to_pandas()
            gi = np.clip(np.searchsorted(gt["t"].to_numpy(), dec.t), 0, len(gt) - 1)
            keep = ~unlocalized_mask(tr.zone_id, tr.position_sigma_m)
            conf.append(tr.zone_confidence[keep])
            hit.append(tr.zone_id[keep] == gt["zone_id"].to_numpy()[gi][keep])
    finally:
        loc.calibration = saved
    return {
        "conf": np.concatenate(conf) if conf else np.zeros(0),
        "correct": np.concatenate(hit) if hit else np.zeros(0, bool),
    }


@click.command("calibration")
@click.option(
    "--data",
    type=click.Path(path_type=Path, file_okay=False, exists=True),
    required=True,
    help="Demo-store / EgoCart folder (its test runs and sessions are the held-out data).",
)
@click.option(
    "--model",
    "model_dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Model directory (default: DIR/model).",
)
@click.option(
    "--png",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the reliability diagram here (e.g. docs/images/reliability.png).",
)
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--conditions", default="nominal", show_default=True)
@click.option("--sessions", "n_sessions", default=5, show_default=True, type=int)
@click.option("--sample-fps", default=3.0, show_default=True, type=float)
@click.option("--bins", default=10, show_default=True, type=int)
def bench_calibration(
    data: Path,
    model_dir: Path | None,
    png: Path | None,
    json_out: Path | None,
    conditions: str,
    n_sessions: int,
    sample_fps: float,
    bins: int,
) -> None:
    """Expected calibration error of the zone confidence on held-out runs and sessions, raw
    (the smoother's posterior) and calibrated (the map fitted on validation blocks at training,
    never on these frames), with the reliability diagram."""
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from worker.localize.calibration import apply_calibration, reliability, reliability_png
    from worker.localize.errors import LocalizationError
    from worker.localize.pipeline import get_localizer

    console = Console(width=max(Console().width, 100))
    model_dir = model_dir or data / "model"
    try:
        loc = get_localizer(model_dir)
    except LocalizationError as exc:
        raise click.ClickException(str(exc)) from exc
    conds = [c.strip() for c in conditions.split(",") if c.strip()]
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("held-out runs and sessions", total=None)
        got = collect_confidence(loc, data, conds, n_sessions, sample_fps)
        bar.update(task, completed=1, total=1)
    if not len(got["conf"]):
        raise click.ClickException(f"no held-out frames with ground truth under {data}")
    raw = got["conf"]
    cal = apply_calibration(loc.calibration, raw)
    ece_raw, bins_raw = reliability(raw, got["correct"], bins)
    ece_cal, bins_cal = reliability(cal, got["correct"], bins)
    method = (loc.calibration or {}).get("method", "none")
    tab = Table(title=f"zone confidence on {len(raw)} held-out frames ({method} calibration)")
    for col in ("bin", "frames", "mean confidence", "zone accuracy"):
        tab.add_column(col, justify="right")
    for b in bins_cal:
        tab.add_row(
            f"{b['lo']:.1f}-{b['hi']:.1f}", str(b["n"]), f"{b['conf']:.3f}", f"{b['acc']:.3f}"
        )
    console.print(tab)
    acc = float(np.mean(got["correct"]))
    console.print(
        f"ECE raw {ece_raw:.3f}, calibrated {ece_cal:.3f} (target ≤ 0.05); zone accuracy "
        f"{100 * acc:.1f}%, mean confidence raw {raw.mean():.3f}, calibrated {cal.mean():.3f}"
    )
    result = {
        "model": str(model_dir),
        "data": str(data),
        "frames": len(raw),
        "calibration": method,
        "calibration_fit_frames": (loc.calibration or {}).get("frames"),
        "ece_raw": ece_raw,
        "ece_calibrated": ece_cal,
        "zone_accuracy": acc,
        "bins_raw": bins_raw,
        "bins_calibrated": bins_cal,
    }
    if png:
        reliability_png(
            png,
            {
                f"raw posterior (ECE {ece_raw:.3f})": bins_raw,
                f"calibrated (ECE {ece_cal:.3f})": bins_cal,
            },
            f"Zone confidence vs accuracy, {len(raw)} held-out frames",
        )
        console.print(f"reliability diagram written to {png}")
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=2) + "\n")


@click.command("backbone")
@click.option("--frames", default=256, show_default=True, type=int, help="Frames per timing.")
@click.option("--rounds", default=3, show_default=True, type=int, help="Alternating rounds.")
@click.option("--threads", default="1,2", show_default=True, help="torch thread counts to time.")
def bench_backbone(frames: int, rounds: int, threads: str) -> None:
    """The feature extractor's fused forward (BatchNorm folded, pads merged) against the
    package's own forward on the same rendered frames, alternating in one process."""
    import torch

    from worker.localize.backbone import FeatureExtractor, preprocess
    from worker.sim.render import Renderer
    from worker.sim.store import build_demo_store

    store = build_demo_store()
    r = Renderer(store, 320, 240, seed=0)
    rng = np.random.default_rng(0)
    imgs: list[np.ndarray] = []
    while len(imgs) < min(frames, 64):
        x, y = rng.uniform([1.0, 1.0], [store.width_m - 1, store.height_m - 1])
        a = rng.uniform(0, 2 * np.pi)
        try:
            imgs.append(
                r.render(float(x), float(y), float(np.cos(a)), float(np.sin(a)))[0][..., ::-1]
            )
        except ValueError:
            continue  # a pose inside a shelf
    batch = [imgs[i % len(imgs)] for i in range(frames)]
    ex = FeatureExtractor()
    x = preprocess(batch)
    with torch.inference_mode():
        diff = float((ex(x[:64]) - ex.reference(x[:64])).abs().max())
        click.echo(f"{frames} frames at {tuple(x.shape[2:])}, max |fused - package| {diff:.2e}")
        for n in (int(t) for t in threads.split(",")):
            torch.set_num_threads(n)
            ex(x[:64])
            ex.reference(x[:64])
            secs: dict[str, list[float]] = {"package": [], "fused": []}
            for _ in range(rounds):
                for name, fn in (("package", ex.reference), ("fused", ex)):
                    t0 = time.perf_counter()
                    for s in range(0, frames, 64):
                        fn(x[s : s + 64])
                    secs[name].append(time.perf_counter() - t0)
            pk, fu = min(secs["package"]), min(secs["fused"])
            click.echo(
                f"threads {n}: package {frames / pk:6.1f} frames/s, fused {frames / fu:6.1f} "
                f"frames/s, fused / package time {fu / pk:.2f} (best of {rounds})"
            )
