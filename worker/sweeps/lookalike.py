"""Look-alike aisles (issue 12): where the smoother follows the aisle next door, and what helps.

Validation sessions only (`egocart demo-store sessions --out VAL --seed S --layout L --first 100`),
never the bench's own sessions or test runs. The backbone features of each session are computed
once and cached under VAL (`.lookalike-<model>.npz`); every variant then re-runs only the heads'
observations and the smoother.

    python -m worker.sweeps.lookalike errors --model M --val VAL [--session gt-0-101]
    python -m worker.sweeps.lookalike sweep --model M --val VAL --variant NAME ...

`errors` lists each session's stretches more than 1.5 m off, with what each piece of evidence
said there (PoseNet, the best retrieval candidate, the zone classifier). `sweep` prints dwell
error (mean and worst), zone accuracy and position error per variant.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np

OFF_M = 1.5  # a frame this far from the truth is in the wrong aisle (aisle pitch >= 2.6 m)


@dataclasses.dataclass
class Session:
    name: str
    feats: np.ndarray
    t: np.ndarray  # sampled frame times
    dt: float
    gt_xy: np.ndarray  # truth at the sampled frames
    gt_zone: np.ndarray
    gt_t: np.ndarray  # the whole truth, for dwell
    gt_zone_all: np.ndarray
    end: float


def _load_sessions(loc: Any, model_dir: Path, val: Path, sample_fps: float) -> list[Session]:
    import pyarrow.parquet as pq

    from worker.localize.video import decode_sampled

    key = hashlib.sha1(str(model_dir.resolve()).encode()).hexdigest()[:10]
    out = []
    for sess in sorted(p for p in (val / "sessions").iterdir() if p.is_dir()):
        cache = sess / f".lookalike-{key}-{sample_fps:g}.npz"
        if cache.is_file():
            z = np.load(cache)
            feats, t = z["feats"], z["t"]
        else:
            dec = decode_sampled(sess / "video.mp4", sample_fps, loc.art.input_hw)
            feats = loc.features(dec.frames)
            t = np.asarray(dec.t, float)
            np.savez(cache, feats=feats, t=t)
        gt = pq.read_table(sess / "trajectory.parquet").to_pandas()
        gi = np.clip(np.searchsorted(gt["t"].to_numpy(), t), 0, len(gt) - 1)
        out.append(
            Session(
                name=sess.name,
                feats=feats,
                t=t,
                dt=float(np.median(np.diff(t))) if len(t) > 1 else 1.0 / sample_fps,
                gt_xy=gt[["x", "y"]].to_numpy()[gi],
                gt_zone=gt["zone_id"].to_numpy()[gi],
                gt_t=gt["t"].to_numpy(),
                gt_zone_all=gt["zone_id"].to_numpy(),
                end=float(gt["t"].max()),
            )
        )
    return out


def score(loc: Any, s: Session) -> dict[str, Any]:
    from backend.domain.dwell import dwell_by_zone

    _, obs, _ = loc.observations(s.feats)
    track = loc.smooth(obs, s.dt)
    nz = len(loc.art.store.zones)
    pred = dwell_by_zone(s.t, track.zone_id, nz, end=s.end, max_gap_s=None)
    gt = dwell_by_zone(s.gt_t, s.gt_zone_all, nz, end=s.end, max_gap_s=None)
    err = np.linalg.norm(track.xy - s.gt_xy, axis=1)
    return {
        "dwell": float(100 * np.abs(pred - gt).sum() / max(s.end, 1e-9)),
        "zones": float(100 * np.mean(track.zone_id == s.gt_zone)),
        "pos": float(err.mean()),
        "off": float(100 * np.mean(err > OFF_M)),
        "track": track,
        "obs": obs,
    }


# variant name -> a change to the localizer (its smoother parameters, or a method switch)
VARIANTS: dict[str, Callable[[Any], None]] = {"today": lambda loc: None}


def _params(**kw: Any) -> Callable[[Any], None]:
    def apply(loc: Any) -> None:
        loc.art.config["smoother"] = {**loc.art.config["smoother"], **kw}
        loc._smoothers.clear()

    return apply


def _trust(lo: str, hi: str) -> Callable[[Any], None]:
    """Retrieval trusted by the frame's best similarity, between two of the store's own
    held-out similarity quantiles (recorded at training in the model's ood stats)."""

    def apply(loc: Any) -> None:
        st = loc.art.config["ood"]["stats"]
        _params(ret_trust=True, ret_trust_lo=st[f"sim_{lo}"], ret_trust_hi=st[f"sim_{hi}"])(loc)

    return apply


VARIANTS["trust"] = _params(ret_trust=True)  # the range the model's load fills: q5-q50
for _lo, _hi in (("q5", "q50"), ("q1", "q50"), ("q1", "q5"), ("q0.1", "q5")):
    VARIANTS[f"trust {_lo}-{_hi}"] = _trust(_lo, _hi)
for _t in (0.005, 0.02, 0.05):
    VARIANTS[f"temperature {_t}"] = _params(retrieval_temperature=_t)
for _w in (0.25, 0.5, 0.65, 0.75, 0.85, 0.9):
    VARIANTS[f"w_reg {_w}"] = _params(w_reg=_w, w_ret=round(1 - _w, 6))
    VARIANTS[f"w_reg {_w}, zone_power 1"] = _params(
        w_reg=_w, w_ret=round(1 - _w, 6), zone_power=1.0
    )
    VARIANTS[f"w_reg {_w}, temperature 0.02"] = _params(
        w_reg=_w, w_ret=round(1 - _w, 6), retrieval_temperature=0.02
    )
for _z in (0.25, 1.0):
    VARIANTS[f"zone_power {_z}"] = _params(zone_power=_z)
for _f in (1e-4, 1e-2):
    VARIANTS[f"floor {_f}"] = _params(floor=_f)


def _model(model_dir: Path) -> Any:
    from worker.localize.pipeline import get_localizer

    return get_localizer(model_dir)


@click.group()
def cli() -> None:
    """Look-alike aisle sweeps on validation sessions."""


@cli.command()
@click.option("--model", "model_dir", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--val", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--session", "only", default=None)
@click.option("--variant", "name", default="today", show_default=True)
@click.option("--sample-fps", default=3.0, show_default=True)
def errors(model_dir: Path, val: Path, only: str | None, name: str, sample_fps: float) -> None:
    """Each session's stretches more than OFF_M off, and what the evidence said there."""
    loc = _model(model_dir)
    VARIANTS[name](loc)
    for s in _load_sessions(loc, model_dir, val, sample_fps):
        if only and s.name != only:
            continue
        r = score(loc, s)
        tr, obs = r["track"], r["obs"]
        click.echo(
            f"{s.name}: dwell {r['dwell']:.1f} %, zones {r['zones']:.1f} %, pos {r['pos']:.2f} m,"
            f" {r['off']:.1f} % of frames > {OFF_M} m off"
        )
        err = np.linalg.norm(tr.xy - s.gt_xy, axis=1)
        bad = err > OFF_M
        i = 0
        while i < len(bad):
            if not bad[i]:
                i += 1
                continue
            j = i
            while j < len(bad) and bad[j]:
                j += 1
            reg = np.linalg.norm(obs.reg_xy[i:j] - s.gt_xy[i:j], axis=1)
            top = np.argmax(obs.cand_sim[i:j], axis=1)
            cand = obs.cand_xy[np.arange(i, j), top]
            ret = np.linalg.norm(cand - s.gt_xy[i:j], axis=1)
            # how many of the 8 candidates lie within OFF_M of the truth
            near = np.linalg.norm(obs.cand_xy[i:j] - s.gt_xy[i:j, None], axis=2) < OFF_M
            zp = obs.zone_prob[i:j]
            zt = zp[np.arange(j - i), s.gt_zone[i:j]]
            zw = zp[np.arange(j - i), np.clip(tr.zone_id[i:j], 0, None)]
            click.echo(
                f"  t {s.t[i]:6.1f}-{s.t[j - 1]:6.1f} s ({j - i:3d} frames): off {err[i:j].mean():.1f} m"
                f" zone truth {np.bincount(s.gt_zone[i:j]).argmax()} shown"
                f" {np.bincount(np.clip(tr.zone_id[i:j], 0, None)).argmax()};"
                f" PoseNet off {np.median(reg):.1f} m, top candidate off {np.median(ret):.1f} m,"
                f" candidates near truth {near.sum(1).mean():.1f}/8;"
                f" classifier p(truth) {zt.mean():.2f} p(shown) {zw.mean():.2f}"
            )
            i = j


@cli.command()
@click.option("--model", "model_dir", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--val", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--variant", "names", multiple=True, help="Default: all of VARIANTS.")
@click.option("--sample-fps", default=3.0, show_default=True)
def sweep(model_dir: Path, val: Path, names: tuple[str, ...], sample_fps: float) -> None:
    """Dwell error (mean / worst), zones and position per variant, on the validation sessions."""
    loc = _model(model_dir)
    sessions = _load_sessions(loc, model_dir, val, sample_fps)
    base = dict(loc.art.config["smoother"])
    click.echo(f"{len(sessions)} validation sessions: {', '.join(s.name for s in sessions)}")
    for name in names or tuple(VARIANTS):
        loc.art.config["smoother"] = dict(base)
        loc._smoothers.clear()
        VARIANTS[name](loc)
        rows = [score(loc, s) for s in sessions]
        dw = [r["dwell"] for r in rows]
        click.echo(
            f"{name:>24}: dwell {np.mean(dw):5.1f} % mean, {np.max(dw):5.1f} % worst"
            f" ({' '.join(f'{d:.1f}' for d in dw)}); zones {np.mean([r['zones'] for r in rows]):.1f} %;"
            f" pos {np.mean([r['pos'] for r in rows]):.2f} m;"
            f" off > {OFF_M} m {np.mean([r['off'] for r in rows]):.1f} %"
        )
    loc.art.config["smoother"] = base
    loc._smoothers.clear()


@cli.command()
@click.option("--data", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--model", "model_dir", type=click.Path(path_type=Path, exists=True), required=True)
@click.option("--variant", "names", multiple=True, help="Default: all of VARIANTS.")
@click.option("--cache-dir", type=click.Path(path_type=Path), default=Path("data/cache"))
def blocks(data: Path, model_dir: Path, names: tuple[str, ...], cache_dir: Path) -> None:
    """Per variant, the model's smoothed held-out blocks of its own mapping runs (validation
    data: the blocks training calibrates on, each against the training frames' index only),
    position mean / median and zones. Needs the training run's feature cache."""
    from dataclasses import replace

    from worker.localize.dataset import find_split, load_egocart_split
    from worker.localize.metrics import position_errors
    from worker.localize.retrieval import RetrievalIndex
    from worker.train.trainer import (
        TrainConfig,
        _cache_path,
        retrieval_embedding,
        validation_blocks,
        validation_split,
    )

    loc = _model(model_dir)
    frames = load_egocart_split(find_split(data, "train_set"), len(loc.art.store.zones))
    cfg = TrainConfig(cache_dir=cache_dir)
    path = _cache_path(cfg, frames)
    if path is None or not path.is_file():
        raise click.ClickException(f"no feature cache for {data} under {cache_dir}")
    with np.load(path) as z:
        clean = z["clean"].astype(np.float32)
    tr, va = validation_split(frames, cfg.val_block, cfg.val_every)
    emb = retrieval_embedding(clean)
    loc.art = replace(
        loc.art, index=RetrievalIndex(emb[tr], frames.xy[tr], frames.uv[tr], frames.zone[tr])
    )
    block = validation_blocks(frames, va, cfg.val_block)
    dt = frames.step_seconds(1.0 / 3.0)
    base = dict(loc.art.config["smoother"])
    for name in names or tuple(VARIANTS):
        loc.art.config["smoother"] = dict(base)
        loc._smoothers.clear()
        VARIANTS[name](loc)
        errs, hits = [], []
        for b in np.unique(block):
            rows = va[block == b]
            if len(rows) < 2:
                continue
            _, obs, _ = loc.observations(clean[rows])
            track = loc.smooth(obs, dt, judge_video=False)
            errs.append(position_errors(track.xy, frames.xy[rows]))
            hits.append(track.zone_id == frames.zone[rows])
        e, h = np.concatenate(errs), np.concatenate(hits)
        click.echo(
            f"{name:>24}: {len(errs)} blocks, pos {e.mean():.3f} m mean / {np.median(e):.3f} m"
            f" median, > {OFF_M} m off {100 * np.mean(e > OFF_M):.1f} %, zones {100 * h.mean():.1f} %"
        )
    loc.art.config["smoother"] = base
    loc._smoothers.clear()


if __name__ == "__main__":
    cli()
