"""`egocart bench sfm`: what mapping spends its time on, and what cheaper SfM settings cost in
the pieces they give.

Mapping a store is SfM time: keyframes by optical flow, then per segment SIFT features,
sequential matching and incremental mapping (``worker.mapping.reconstruct``). This bench takes
one mapping video of a generated store (or the first ``--seconds`` of it), selects its keyframes
with each setting's rule and reconstructs every segment with each setting in turns, in this one
process and one thread (what one worker slot does), and prints per setting the seconds of each
stage, their ratio to the product's settings measured beside them, and what came out: keyframes
kept in checked pieces, pieces, and each piece's error against the hidden ground truth after the
best rigid fit on the floor (the piece's own metric scale kept: that is what placement can
reach, whatever the search then does). The ground truth is read only to score.

A setting is ``name:key=value,key=value`` with keys of ``SfmSettings`` (``max_features``,
``first_octave``, ``overlap``, ``quadratic``, ``ba_global_ratio``, ``ba_global_iterations``, ``ba_global_refinements``,
``ba_local_iterations``) and of the keyframe rule (``min_flow_px``, ``max_gap``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from worker.mapping.keyframes import KEYFRAMES, KeyframeRule
from worker.mapping.reconstruct import COLMAP, SFM, STAGES, SfmSettings


def parse_setting(text: str) -> tuple[str, SfmSettings, KeyframeRule]:
    """``name:key=value,...`` -> (name, SfM settings, keyframe rule), the product's elsewhere."""
    name, _, body = text.partition(":")
    if not name or not body:
        raise click.BadParameter(f"{text!r}: expected name:key=value[,key=value]")
    sfm_f = {f.name: f.type for f in dataclasses.fields(SfmSettings)}
    kf_f = {f.name: f.type for f in dataclasses.fields(KeyframeRule)}
    sfm_kw: dict[str, Any] = {}
    kf_kw: dict[str, Any] = {}
    for item in body.split(","):
        k, _, v = item.partition("=")
        k = k.strip()
        kind = sfm_f.get(k) or kf_f.get(k)
        if kind is None:
            known = ", ".join([*sfm_f, *kf_f])
            raise click.BadParameter(f"{text!r}: unknown key {k!r} (known: {known})")
        val: Any = (
            v.strip().lower() in ("1", "true", "yes")
            if kind in (bool, "bool")
            else (int(v) if kind in (int, "int") else float(v))
        )
        (sfm_kw if k in sfm_f else kf_kw)[k] = val
    return (
        name,
        dataclasses.replace(SFM, **sfm_kw),
        dataclasses.replace(KEYFRAMES, **kf_kw),
    )


def rigid_errors(xy: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per point distance after the best rotation + translation (no mirror, no scale) of ``xy``
    onto ``truth``."""
    a, b = xy - xy.mean(0), truth - truth.mean(0)
    u, _s, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    R = (u @ np.diag([1.0, d]) @ vt).T
    return np.linalg.norm(a @ R.T - b, axis=1)


def map_clip(
    video: Path,
    work: Path,
    cam: Any,
    max_frames: int | None,
    sfm: SfmSettings,
    rule: KeyframeRule,
    max_segment: int = 150,
) -> tuple[dict[str, float], list[Any], int]:
    """Keyframes + SfM + checks of one video (its first ``max_frames`` frames): (seconds per
    stage, checked pieces, keyframes)."""
    from worker.mapping.checks import check_and_cut
    from worker.mapping.keyframes import select_keyframes
    from worker.mapping.pipeline import depth_dir_for
    from worker.mapping.reconstruct import reconstruct, segments

    clock = {"keyframes": 0.0, **{k: 0.0 for k in STAGES}, "checks": 0.0}
    t0 = time.perf_counter()
    kf = select_keyframes(video, work / "kf", video.stem, rule=rule, max_frames=max_frames)
    clock["keyframes"] = time.perf_counter() - t0
    c = cam.scaled_to(kf.width, kf.height) if kf.width != cam.width else cam
    breaks = [
        k
        for k in range(1, len(kf.indices))
        if any(kf.indices[k - 1] < a <= kf.indices[k] for a, _b, _w in kf.bad_spans)
    ]
    pieces: list[Any] = []
    for si, seg in enumerate(segments(kf.indices, breaks, max_segment)):
        subs = reconstruct(
            [kf.images[k] for k in seg], [kf.indices[k] for k in seg], work / f"sfm{si:02d}", c,
            depth_dir_for(video), threads=1, settings=sfm, timings=clock,
        )  # fmt: skip
        t1 = time.perf_counter()
        for sub in subs:
            pieces += check_and_cut(video.stem, sub, kf.fps)[0]
        clock["checks"] += time.perf_counter() - t1
    return clock, pieces, len(kf.indices)


def score_pieces(pieces: list[Any], truth: dict[str, np.ndarray], n_kf: int) -> dict[str, Any]:
    """Keyframes and video frames inside checked pieces (each counted once: COLMAP's models may
    share a few images), and the pieces' error after the best rigid fit to the truth."""
    errs: list[np.ndarray] = []
    kfs: set[int] = set()
    spanned: set[int] = set()
    for p in pieces:
        if not np.isfinite(p.scale):
            continue
        f = np.minimum(np.asarray(p.frames), len(truth["x"]) - 1)
        errs.append(rigid_errors(np.asarray(p.xy), np.c_[truth["x"][f], truth["y"][f]]))
        kfs.update(int(k) for k in f)
        spanned.update(range(int(f[0]), int(f[-1]) + 1))
    e = np.concatenate(errs) if errs else np.zeros(0)
    piece_p90 = [float(np.percentile(x, 90)) for x in errs]
    return {
        "pieces": len(errs),
        "keyframes": n_kf,
        "keyframes_in_pieces": round(len(kfs) / max(1, n_kf), 3),
        "frames_in_pieces": len(spanned),
        "rigid_err_m": {}
        if len(e) == 0
        else {
            "mean": round(float(e.mean()), 3),
            "p90": round(float(np.percentile(e, 90)), 3),
            "worst_piece_p90": round(max(piece_p90), 3),
        },
    }


@click.command(name="sfm")
@click.option(
    "--data", type=click.Path(path_type=Path, file_okay=False, exists=True), required=True,
    help="A store made by `egocart demo-store generate` (its mapping/ videos).",
)  # fmt: skip
@click.option("--run", "run_id", default="train-00", show_default=True)
@click.option(
    "--seconds", type=float, default=None, help="Only the first this many seconds of the video."
)
@click.option(
    "--try", "tries", multiple=True,
    help="A setting to compare with the product's: name:key=value[,key=value] (repeatable).",
)  # fmt: skip
@click.option(
    "--colmap", is_flag=True,
    help="Also COLMAP's own bundle adjustment settings (the product's before 2026-12-20).",
)  # fmt: skip
@click.option("--rounds", default=1, show_default=True, help="Every setting this many times.")
@click.option("--json", "json_out", type=click.Path(path_type=Path, dir_okay=False))
def bench_sfm(
    data: Path,
    run_id: str,
    seconds: float | None,
    tries: tuple[str, ...],
    colmap: bool,
    rounds: int,
    json_out: Path | None,
) -> None:
    """Seconds per mapping stage (keyframes, features, matching, mapping, checks) for SfM
    settings against the product's, side by side, with the pieces' error against ground truth."""
    from rich.progress import Progress

    from backend.domain.spec import StoreSpec
    from worker.mapping.camera import Intrinsics
    from worker.sim.truth import mapping_truth
    from worker.sim.writers import MAPPING_FPS

    spec = StoreSpec.load(data / "store.json")
    video = data / "mapping" / f"{run_id}.mp4"
    if not video.exists():
        raise click.ClickException(f"no mapping video {video}")
    settings = [("product", SFM, KEYFRAMES), *(parse_setting(t) for t in tries)]
    if colmap:
        settings.insert(1, ("colmap", COLMAP, KEYFRAMES))
    cam = Intrinsics(height_m=spec.camera_height_m)
    n_frames = None if seconds is None else round(seconds * MAPPING_FPS)
    res: dict[str, Any] = {
        "store": str(data),
        "run": run_id,
        "seconds": seconds,
        "load_start": round(os.getloadavg()[0], 2),
        "settings": {n: {**dataclasses.asdict(s), **dataclasses.asdict(r)} for n, s, r in settings},
        "rounds": [],
    }
    kept: dict[str, tuple[list[Any], int]] = {}
    with tempfile.TemporaryDirectory(prefix="egocart-bench-sfm-") as tmp, Progress() as bar:
        task = bar.add_task("SfM settings", total=rounds * len(settings))
        for r in range(rounds):
            row: dict[str, Any] = {}
            # alternate the order between rounds so neither side always runs first
            order = settings if r % 2 == 0 else settings[::-1]
            for name, sfm, rule in order:
                clock, pieces, n_kf = map_clip(
                    video, Path(tmp) / f"{name}-{r}", cam, n_frames, sfm, rule
                )
                row[name] = {k: round(v, 1) for k, v in clock.items()}
                row[name]["total"] = round(sum(clock.values()), 1)
                kept.setdefault(name, (pieces, n_kf))
                bar.advance(task)
            res["rounds"].append(row)
    truth = mapping_truth(data)[run_id]  # after mapping, to score: the mapping never sees it
    scored = {name: score_pieces(ps, truth, n_kf) for name, (ps, n_kf) in kept.items()}
    base = [row["product"]["total"] for row in res["rounds"]]
    res["results"] = {}
    for name, *_ in settings:
        tot = [row[name]["total"] for row in res["rounds"]]
        res["results"][name] = {
            **scored[name],
            "total_s": tot,
            "vs_product": [round(b / t, 2) for b, t in zip(base, tot, strict=True)],
        }
    res["load_end"] = round(os.getloadavg()[0], 2)
    text = json.dumps(res, indent=1)
    click.echo(text)
    click.echo(
        "\n".join(
            f"{n:>12}: {v['total_s']} s, {v['vs_product']}x faster than the product's; "
            f"{v['pieces']} pieces, {v['keyframes']} keyframes, {v['keyframes_in_pieces']:.1%} in "
            f"pieces, rigid error {v['rigid_err_m']}"
            for n, v in res["results"].items()
        )
    )
    if json_out:
        json_out.write_text(text + "\n")
