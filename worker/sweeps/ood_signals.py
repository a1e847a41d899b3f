"""Diagnose out-of-store evidence: windowed similarity of the store's own frames vs another
layout's, relative to the thresholds the model recorded at training.

Data looked at (and so never the bench's): a layout given by --foreign (default lshape; the bench
uses crosswise) and the model's own recorded validation statistics. The store's test runs and
sessions are not read. Usage:
    python -m worker.sweeps.ood_signals --model DIR [--foreign lshape] [--videos 4]
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np


@click.command()
@click.option("--model", "model_dir", required=True)
@click.option("--foreign", default="lshape")
@click.option("--videos", default=4, show_default=True)
@click.option("--frames", default=90, show_default=True)
def main(model_dir: str, foreign: str, videos: int, frames: int) -> None:
    from worker.localize.evidence import running_median
    from worker.localize.foreign import other_layout_frames
    from worker.localize.pipeline import get_localizer

    loc = get_localizer(Path(model_dir))
    ood = loc.art.ood
    h, w = loc.art.input_hw
    print("thresholds", json.dumps({k: v for k, v in ood.to_dict().items() if k != "stats"}))
    print("own stats", json.dumps(ood.stats))
    own = "crosswise" if foreign == "lshape" else "lshape"  # picks `foreign` as the other one
    for seed in range(videos):
        fr = other_layout_frames(frames, w, h, seed=seed * 5, own_layout=own)
        _, obs, _ = loc.observations(loc.features(fr))
        sim = obs.cand_sim[:, 0]
        dis = np.linalg.norm(obs.reg_xy - obs.cand_xy[:, 0], axis=1)
        ws = running_median(sim)
        wd = running_median(dis)
        flags = ood.flags(sim, dis)
        spread = np.median(np.linalg.norm(obs.cand_xy - obs.cand_xy[:, :1], axis=2)[:, 1:], axis=1)
        print(
            f"{foreign} video {seed}: flagged {100 * flags.mean():.0f}%; windowed sim q5/50/95 "
            f"{np.quantile(ws, 0.05):.3f}/{np.median(ws):.3f}/{np.quantile(ws, 0.95):.3f}; "
            f"above soft {100 * (ws >= ood.sim_soft).mean():.0f}%, above own median "
            f"{100 * (ws >= ood.stats.get('sim_q50', 1)).mean():.0f}%; disagree median "
            f"{np.median(wd):.2f} m; candidate spread median {np.median(spread):.2f} m"
        )


@click.command()
@click.option("--model", "model_dir", required=True)
@click.option("--val", "val_dir", required=True, help="Validation sessions (demo-store sessions).")
@click.option("--foreign", default="lshape")
@click.option("--videos", default=4, show_default=True)
@click.option("--frames", default=150, show_default=True)
def consistency(model_dir: str, val_dir: str, foreign: str, videos: int, frames: int) -> None:
    """The smoother's track consistency on validation sessions vs another layout's videos."""

    from worker.localize.evidence import running_median
    from worker.localize.foreign import other_layout_frames
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    loc = get_localizer(Path(model_dir))
    h, w = loc.art.input_hw
    dt = 1 / 3.0

    def stats(name: str, fr: list[np.ndarray]) -> None:
        _, obs, _ = loc.observations(loc.features(fr))
        tr = loc.smooth(obs, dt)
        c = np.asarray(tr.consistency)
        wc = running_median(c, 5)
        qs = " ".join(f"{q}:{np.quantile(wc, q / 100):.2f}" for q in (0.1, 1, 5, 50))
        print(
            f"{name}: frames {len(c)}; windowed consistency q {qs}; "
            + " ".join(f"<{t}: {100 * (wc < t).mean():.1f}%" for t in (0.0, 0.5, 1.0, 2.0))
        )
        n_states = float(loc.grid.free.sum()) * loc.art.smoother_params.n_heading
        for win in (31, 61):
            lc = running_median(c / np.log(n_states), win)
            ls = running_median(obs.cand_sim[:, 0], win)
            print(
                f"   window {win}: norm. consistency min/q1/q50 {lc.min():.3f}/"
                f"{np.quantile(lc, 0.01):.3f}/{np.median(lc):.3f}; sim min/q50 "
                f"{ls.min():.3f}/{np.median(ls):.3f}"
            )

    for v in sorted(Path(val_dir, "sessions").glob("*/video.mp4")):
        stats(f"own {v.parent.name}", list(decode_sampled(v, 3.0, loc.art.input_hw).frames))
    own = "crosswise" if foreign == "lshape" else "lshape"
    for seed in range(videos):
        stats(
            f"{foreign} {seed}", other_layout_frames(frames, w, h, seed=seed * 50, own_layout=own)
        )


@click.command()
@click.option("--model", "model_dir", required=True)
@click.option("--val", "val_dir", required=True, help="Validation sessions (demo-store sessions).")
@click.option("--foreign", default="lshape")
@click.option("--videos", default=8, show_default=True)
@click.option("--frames", default=90, show_default=True)
def path_factor(model_dir: str, val_dir: str, foreign: str, videos: int, frames: int) -> None:
    """Whole-video track consistency over the store's own validation-block median (the ratio
    PATH_FACTOR is compared with): validation sessions vs another layout's videos."""

    from worker.localize.foreign import other_layout_frames
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    loc = get_localizer(Path(model_dir))
    qs = loc.art.ood.stats.get("path_consistency_q10_50_90")
    if not qs:
        raise click.ClickException("this model has no recorded path consistency: retrain it")
    med = qs[1]
    h, w = loc.art.input_hw

    def ratio(fr: list[np.ndarray]) -> float:
        _, obs, _ = loc.observations(loc.features(fr))
        tr = loc.smooth(obs, 1 / 3.0, judge_video=False)
        return loc.path_consistency(tr, tr.zone_id >= 0) / med

    own = [
        ratio(list(decode_sampled(v, 3.0, loc.art.input_hw).frames))
        for v in sorted(Path(val_dir, "sessions").glob("*/video.mp4"))
    ]
    other = "crosswise" if foreign == "lshape" else "lshape"
    far = [
        ratio(other_layout_frames(frames, w, h, seed=k * 50, own_layout=other))
        for k in range(videos)
    ]
    print(
        f"block median {med:.3f}; own validation sessions / median: "
        + ", ".join(f"{r:.2f}" for r in own)
    )
    print(f"{foreign} videos ({frames} frames) / median: " + ", ".join(f"{r:.2f}" for r in far))
    for f in (0.4, 0.5, 0.6, 0.7, 0.8):
        print(
            f"factor {f}: own flagged {sum(r < f for r in own)}/{len(own)}, "
            f"{foreign} flagged {sum(r < f for r in far)}/{len(far)}"
        )


@click.command()
@click.option("--model", "model_dir", required=True)
@click.option("--val", "val_dir", required=True, help="Validation sessions (demo-store sessions).")
@click.option("--layout-seeds", default="1,2,3,4", show_default=True)
@click.option("--frames", default=150, show_default=True)
def video_signals(model_dir: str, val_dir: str, layout_seeds: str, frames: int) -> None:
    """Whole-video statistics on the store's own validation sessions vs videos of random layouts
    (`--layout random --seed N`: plans the bench never renders): the path consistency ratio,
    how far the heads disagree, how far the smoothed track lies from each head, and how often
    the best retrieval match lies near the smoothed track."""

    from worker.localize.evidence import running_median
    from worker.localize.foreign import other_layout_frames
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    loc = get_localizer(Path(model_dir))
    qs = loc.art.ood.stats.get("path_consistency_q10_50_90")
    med = qs[1] if qs else float("nan")
    h, w = loc.art.input_hw
    print(f"block median path consistency {med:.3f}; soft sim {loc.art.ood.sim_soft:.3f}")
    q50 = float(loc.art.ood.stats.get("disagree_q50", float("nan")))
    print(f"own held-out frames' median heads disagreement (disagree_q50) {q50:.2f} m")
    header = (
        "video                 frames  path/med  sim q50  heads m  heads/q50  track-PN m"
        "  track-1NN m  1NN<1.5m"
    )
    print(header)

    def row(name: str, fr: list[np.ndarray]) -> None:
        _, obs, _ = loc.observations(loc.features(fr))
        tr = loc.smooth(obs, 1 / 3.0, judge_video=False)
        keep = tr.zone_id >= 0
        ratio = loc.path_consistency(tr, keep) / med
        # as Localizer.smooth judges a video: the median of the windowed distance
        heads = running_median(np.linalg.norm(obs.reg_xy - obs.cand_xy[:, 0], axis=1))
        t_pn = np.linalg.norm(tr.xy - obs.reg_xy, axis=1)
        t_nn = np.linalg.norm(tr.xy - obs.cand_xy[:, 0], axis=1)
        ws = running_median(obs.cand_sim[:, 0])
        print(
            f"{name:<22}{len(fr):>6}  {ratio:>8.2f}  {np.median(ws):>7.3f}  "
            f"{np.median(heads):>7.2f}  {np.median(heads) / q50:>9.2f}  {np.median(t_pn):>10.2f}  "
            f"{np.median(t_nn):>11.2f}  "
            f"{100 * np.mean(t_nn < 1.5):>7.0f}%"
        )

    for v in sorted(Path(val_dir, "sessions").glob("*/video.mp4")):
        row(f"own {v.parent.name}", list(decode_sampled(v, 3.0, loc.art.input_hw).frames))
    for s in (int(x) for x in layout_seeds.split(",") if x.strip()):
        fr = other_layout_frames(frames, w, h, seed=s * 50, layout="random", layout_seed=s)
        row(f"random layout {s}", fr)


@click.command()
@click.option("--model", "model_dir", required=True)
@click.option("--val", "val_dir", required=True, help="Validation sessions (demo-store sessions).")
@click.option("--layout-seeds", default="1,2,3,4,5,6", show_default=True)
@click.option("--frames", default=150, show_default=True)
@click.option("--lengths", default="6,10,15,20,29", show_default=True)
def remainder(model_dir: str, val_dir: str, layout_seeds: str, frames: int, lengths: str) -> None:
    """The whole-video heads test on the few frames a mostly flagged video leaves localized.

    A video whose frames mostly fail the frame test keeps a remainder of K < CONSISTENCY_MIN_FRAMES
    frames. This slides every window of K consecutive unflagged frames over the store's own
    validation sessions (what a covered lens over most of an own video would leave) and over
    videos of random layouts (plans the bench never renders), and prints the share of windows
    the heads test (median windowed disagreement > OodModel.heads_max) refuses."""
    from worker.localize.evidence import running_median
    from worker.localize.foreign import other_layout_frames
    from worker.localize.pipeline import get_localizer
    from worker.localize.video import decode_sampled

    loc = get_localizer(Path(model_dir))
    ceiling = loc.art.ood.heads_max()
    if ceiling is None:
        raise click.ClickException("this model records no heads' median: the test is off")
    ks = [int(x) for x in lengths.split(",") if x.strip()]
    h, w = loc.art.input_hw

    def refused(fr: list[np.ndarray]) -> dict[int, float]:
        _, obs, _ = loc.observations(loc.features(fr))
        dis = np.linalg.norm(obs.reg_xy - obs.cand_xy[:, 0], axis=1)
        flags = loc.art.ood.flags(obs.cand_sim[:, 0], dis)
        wd = running_median(dis, loc.art.ood.window)[~flags]
        out = {}
        for k in ks:
            if len(wd) < k:
                out[k] = float("nan")
                continue
            med = np.median(np.lib.stride_tricks.sliding_window_view(wd, k), axis=1)
            out[k] = float(np.mean(med > ceiling))
        return out

    print(f"heads ceiling {ceiling:.2f} m; share of windows of K unflagged frames refused")
    print("video                 " + "".join(f"  K={k:<5}" for k in ks))
    rows: dict[str, dict[int, float]] = {}
    for v in sorted(Path(val_dir, "sessions").glob("*/video.mp4")):
        rows[f"own {v.parent.name}"] = refused(
            list(decode_sampled(v, 3.0, loc.art.input_hw).frames)
        )
    for s in (int(x) for x in layout_seeds.split(",") if x.strip()):
        fr = other_layout_frames(frames, w, h, seed=s * 50, layout="random", layout_seed=s)
        rows[f"random layout {s}"] = refused(fr)
    for name, r in rows.items():
        print(f"{name:<22}" + "".join(f"  {100 * r[k]:>5.1f}%" for k in ks))
    own = [r for n, r in rows.items() if n.startswith("own")]
    far = [r for n, r in rows.items() if not n.startswith("own")]
    print(
        "worst own (refused)   " + "".join(f"  {100 * max(r[k] for r in own):>5.1f}%" for k in ks)
    )
    print(
        "worst foreign (kept)  "
        + "".join(f"  {100 * (1 - min(r[k] for r in far)):>5.1f}%" for k in ks)
    )


@click.group()
def cli() -> None:
    """OOD diagnostics."""


cli.add_command(main, "similarity")
cli.add_command(consistency, "consistency")
cli.add_command(path_factor, "path-factor")
cli.add_command(video_signals, "video-signals")
cli.add_command(remainder, "remainder")


if __name__ == "__main__":
    cli()
