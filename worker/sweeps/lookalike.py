"""Look-alike aisles (issue 12): where the smoother follows the aisle next door, and what helps.

Validation sessions only (`egocart demo-store sessions --out VAL --seed S --layout L --first 100`),
never the bench's own sessions or test runs. The backbone features of each session are computed
once and cached under VAL (`.lookalike-<model>.npz`); every variant then re-runs only the heads'
observations and the smoother.

    python -m worker.sweeps.lookalike errors --model M --val VAL [--session gt-0-101]
    python -m worker.sweeps.lookalike sweep --model M --val VAL --variant NAME ...

`errors` lists each session's stretches more than 1.5 m off, with what each piece of evidence
said there (PoseNet, the best retrieval candidate, the zone classifier). `sweep` prints dwell
error (mean and worst), zone accuracy and position error per variant (a name of VARIANTS, or
``set KEY=VALUE,...`` for any SmootherParams fields). `trace` follows one stretch frame by
frame (emission at the truth against at the track, forward mass near the truth); `twins` says
whether the index holds the view at all:

    python -m worker.sweeps.lookalike trace --model M --val VAL --session gt-0-102 --start 66 --end 98
    python -m worker.sweeps.lookalike twins --model M --val VAL --session gt-0-102 --start 70.4 --end 96
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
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
# a belief an aisle off may hop back (SmootherParams.hop_rate_per_s, hop_sigma_m)
for _r in (1e-4, 1e-3, 1e-2, 0.03, 0.1):
    for _s in (2.5, 4.0):
        VARIANTS[f"hop {_r:g}/s {_s:g} m"] = _params(hop_rate_per_s=_r, hop_sigma_m=_s)


def _variant(name: str) -> Callable[[Any], None]:
    """A named variant, or ``set KEY=VALUE,...`` for any SmootherParams fields."""
    if name in VARIANTS:
        return VARIANTS[name]
    if name.startswith("set "):
        kw: dict[str, Any] = {}
        for item in name[4:].split(","):
            k, _, v = item.strip().partition("=")
            kw[k] = v.lower() == "true" if v.lower() in ("true", "false") else float(v)
        return _params(**kw)
    raise click.BadParameter(f"unknown variant {name!r}: one of {', '.join(VARIANTS)} or set K=V")


def _stretch(f: Callable[..., Any]) -> Callable[..., Any]:
    """The options of a command that looks at one stretch of one validation session."""
    for opt in reversed(
        (
            click.option(
                "--model", "model_dir", type=click.Path(path_type=Path, exists=True), required=True
            ),
            click.option("--val", type=click.Path(path_type=Path, exists=True), required=True),
            click.option("--session", "only", required=True),
            click.option("--start", type=float, required=True, help="Seconds into the session."),
            click.option("--end", type=float, required=True),
        )
    ):
        f = opt(f)
    return f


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
    _variant(name)(loc)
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
@_stretch
@click.option("--variant", "name", default="today", show_default=True)
@click.option("--sample-fps", default=3.0, show_default=True)
def trace(
    model_dir: Path,
    val: Path,
    only: str,
    start: float,
    end: float,
    name: str,
    sample_fps: float,
) -> None:
    """Frame by frame over [start, end] s of one session: the emission at the truth's cell and
    at the track's (their log ratio), and how much of the forward filter's and the smoothed
    belief's mass lies within 1 m of the truth. Shows whether the evidence or the belief keeps a
    track in the aisle next door."""
    import torch

    loc = _model(model_dir)
    _variant(name)(loc)
    s = next(x for x in _load_sessions(loc, model_dir, val, sample_fps) if x.name == only)
    r = score(loc, s)
    tr, obs = r["track"], r["obs"]
    sm = loc.smoother(s.dt)
    gx, gy = sm.gx.numpy(), sm.gy.numpy()
    iy_t, ix_t = loc.grid.cell_of(s.gt_xy)
    iy_k, ix_k = loc.grid.cell_of(tr.xy)
    near = [((gx - x) ** 2 + (gy - y) ** 2) <= 1.0 for x, y in s.gt_xy]
    with torch.inference_mode():
        a = sm._start_prior()
        fwd = np.zeros(len(s.t))
        for t in range(len(s.t)):
            if t:
                a = sm._step(a, obs, t)
            em_t = sm._emission(obs, t)
            a = a * em_t
            a = a / a.sum()
            a = torch.where(a < 1e-25, 0.0, a)
            fwd[t] = float(a.sum(0).numpy()[near[t]].sum())
            if not start <= s.t[t] <= end:
                continue
            em = em_t.amax(0).numpy()
            e_t, e_k = em[iy_t[t], ix_t[t]], em[iy_k[t], ix_k[t]]
            err = float(np.linalg.norm(tr.xy[t] - s.gt_xy[t]))
            post = tr.zone_posterior[t, s.gt_zone[t]] if tr.zone_posterior is not None else 0.0
            click.echo(
                f"t {s.t[t]:6.1f} off {err:4.1f} m  log e(truth)/e(track) "
                f"{math.log(max(e_t, 1e-30) / max(e_k, 1e-30)):6.2f}  forward mass near truth "
                f"{fwd[t]:.2e}  posterior of the true zone {post:.2f}  zone p(truth) "
                f"{obs.zone_prob[t, s.gt_zone[t]]:.2f}  best sim {obs.cand_sim[t, 0]:.3f}"
                f"  repeat weight {sm.evidence_weight(obs, t):.2f}"
            )


@cli.command()
@_stretch
@click.option("--every", type=float, default=1.33, show_default=True, help="Seconds between rows.")
@click.option("--sample-fps", default=3.0, show_default=True)
def twins(
    model_dir: Path,
    val: Path,
    only: str,
    start: float,
    end: float,
    every: float,
    sample_fps: float,
) -> None:
    """Does the index hold the view? Per frame of [start, end] s: the top candidate's similarity
    and distance from the truth, and the index rows within 1 m and 30 deg of the true pose (the
    view's twins): how many, the best one's similarity and its rank among all rows."""
    import pyarrow.parquet as pq

    from worker.localize.backbone import retrieval_embedding

    loc = _model(model_dir)
    s = next(x for x in _load_sessions(loc, model_dir, val, sample_fps) if x.name == only)
    gt = pq.read_table(val / "sessions" / only / "trajectory.parquet").to_pandas()
    ix = loc.art.index
    q = retrieval_embedding(s.feats)
    for tt in np.arange(start, end, every):
        i = int(np.argmin(np.abs(s.t - tt)))
        g = gt.iloc[int(np.argmin(np.abs(gt["t"].to_numpy() - s.t[i])))]
        sim = ix.similarity(q[i : i + 1])[0]
        d = np.linalg.norm(ix.xy - [g["x"], g["y"]], axis=1)
        twin = (d < 1.0) & (ix.uv @ np.array([g["u"], g["v"]]) > math.cos(math.radians(30)))
        top = int(np.argmax(sim))
        best = float(sim[twin].max()) if twin.any() else float("nan")
        rank = int((sim > best).sum()) if twin.any() else -1
        click.echo(
            f"t {s.t[i]:6.1f}: top {sim[top]:.3f} at {d[top]:.1f} m from the truth; twins"
            f" {int(twin.sum()):3d}, best {best:.3f}, rank {rank}"
        )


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
        _variant(name)(loc)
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
        _variant(name)(loc)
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
