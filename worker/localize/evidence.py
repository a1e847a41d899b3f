"""Does a frame look like this store? Per-frame evidence against the store's own frames.

Two signals per frame, both cheap by-products of localization:

- `sim`: the best cosine similarity of the frame's embedding to the retrieval index (the store's
  mapping frames). A frame of this store is always close to some mapping frame; colour bars,
  noise, a black or covered lens and another store are not.
- `disagree`: the distance (m) between the PoseNet position and the best retrieval match. On the
  store's own frames the two heads agree to about a metre; on a frame they have never seen each
  answers something different.

Both are taken as a running median over a short window (a few frames): one odd frame of the
store (a person walking by) is not a foreign stretch, and a foreign stretch is many frames long.

At training the same statistics are recorded on the held-out validation blocks (frames the heads
and the index never saw, searched against the training frames only), and the thresholds come
from their distribution: a frame is out of store when its windowed similarity is below what the
store's own held-out frames produce (their 0.1 % quantile, less a margin), or when it is only
moderately similar and the heads disagree far more than they ever do on the store's frames, or
when it is only moderately similar in a video that as a whole is less like the store than 95 %
of the store's own frames (see OodModel.flags).

A third signal judges the video as a whole: another store built from the same shelf modules can
look as similar, frame by frame, as the store's own frames, but its frames do not follow a path
a cart can drive through this store's plan. The smoother measures that (its track consistency,
see CONSISTENCY_MIN); a video that fails it is out of store as a whole.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

log = logging.getLogger("egocart.localize")

WINDOW = 5  # frames (1.7 s at 3 fps)
MIN_CONTEXT_FRAMES = 6  # a video this long is judged as a whole too
SIM_QUANTILE = 0.001
SIM_MARGIN = 0.02
SOFT_QUANTILE = 0.05
DISAGREE_QUANTILE = 0.999
DISAGREE_FACTOR = 1.5
# Flagged stretches up to this long are bridged by the smoother; longer ones are unlocalized.
BRIDGE_SECONDS = 2.0
# The video as a whole must follow a path a cart can drive through this store: the median over
# its localized frames of the smoother's track consistency (log of how much better the motion
# model's prediction explains a frame than a uniform guess), divided by log(number of states).
# Its floor is the store's own: PATH_FACTOR times the median over the validation blocks
# (recorded at training, OodModel.path_min); models without the record skip this test. Chosen on
# validation data only. First 0.8 (`python -m worker.sweeps.ood_signals path-factor`: the small
# egocart store's validation sessions at 1.14-1.27 times the block median, 90-frame lshape
# videos at 0.13-0.68); then 0.5 once the heads test below catches what it let through
# (`... video-signals`, 2026-12-19): own validation sessions of the lshape (seed 0) and egocart
# (seed 7) demo stores at 0.79-1.15, one of them under 0.8; random-layout videos at 0.15-0.77.
PATH_FACTOR = 0.5
PATH_MIN_BLOCKS = 8  # fewer validation blocks give no reliable floor: the test is off
# The video as a whole must also let the two heads agree about as well as the store's own frames
# do: the median over its localized frames of the windowed PoseNet-to-retrieval distance may be
# at most HEADS_FACTOR times the median the store's own held-out frames gave at training
# (OodModel.stats["disagree_q50"]; models without it skip this test). A video of another store
# built from the same shelf modules has typical similarities and a path that may look driveable,
# but each head answers something else. Chosen on validation data only (`python -m
# worker.sweeps.ood_signals video-signals`, 2026-12-19, docs/trust.md): own validation sessions
# of the lshape (seed 0) and egocart (seed 7) demo stores at 0.46-0.79 times that median, 12
# videos of random layouts (plans the bench never renders) at 1.60-2.60; 1.1 lies between.
HEADS_FACTOR = 1.1
HEADS_MIN_FRAMES = 1000  # fewer recorded held-out frames give no reliable median: the test is off
CONSISTENCY_MIN_FRAMES = 30  # shorter videos are judged by their frames' similarity only
# A video of at least CONSISTENCY_MIN_FRAMES frames of which fewer stay localized (the rest
# failed the frame test) has its remainder judged by the heads test alone, from this many frames
# up (two windows' worth). On validation data only (`python -m worker.sweeps.ood_signals
# remainder`, 2026-12-20: `make demo`'s store, seed 7, its validation sessions 100-102 and six
# random layouts) the test refuses 17-39 % of windows of the store's own frames and 68-100 % of
# look-alike stores' whatever the length from 6 to 29 frames: a weak test, used only where most
# of the video already failed the frame test (such a video needs review whatever this says).
REMAINDER_MIN_FRAMES = 10


def running_median(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Centred running median (the window shrinks at the ends)."""
    x = np.asarray(x, np.float64)
    n = len(x)
    if n == 0 or window <= 1:
        return x.copy()
    h = window // 2
    pad = np.pad(x, (h, h), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * h + 1)
    return np.asarray(np.median(win, axis=1))


def frame_evidence(
    reg_xy: np.ndarray, cand_xy: np.ndarray, cand_sim: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(best similarity, PoseNet-to-retrieval distance in m) per frame."""
    sim = np.asarray(cand_sim, np.float64)[:, 0]
    disagree = np.linalg.norm(np.asarray(reg_xy) - np.asarray(cand_xy)[:, 0], axis=1)
    return sim, disagree


@dataclass
class OodModel:
    """Thresholds on the windowed evidence, fitted on the store's own held-out frames."""

    sim_floor: float  # below: out of store whatever the heads say
    sim_soft: float  # below this and heads disagreeing: out of store
    disagree_max: float | None  # m; None when the heads' agreement was not recorded
    window: int = WINDOW
    source: str = "training"  # or "index fallback" (old models)
    # whole-video track consistency below this: out of store (None: not recorded, no test)
    path_min: float | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> OodModel:
        ood = cls(**d)
        # The floor is today's PATH_FACTOR times the recorded block median, so a change of the
        # factor applies to models trained before it too (the stored path_min used the old one).
        qs = ood.stats.get("path_consistency_q10_50_90")
        if ood.path_min is not None and qs:
            ood.path_min = float(PATH_FACTOR * qs[1])
        return ood

    def heads_max(self) -> float | None:
        """Whole-video ceiling on the heads' median disagreement (m), None when not recorded."""
        q50 = self.stats.get("disagree_q50")
        if q50 is None or int(self.stats.get("frames", 0)) < HEADS_MIN_FRAMES:
            return None
        return float(HEADS_FACTOR * q50)

    def flags(self, sim: np.ndarray, disagree: np.ndarray | None) -> np.ndarray:
        """True for frames that do not look like this store.

        Evidence also accumulates over the video: when the video as a whole (its median
        windowed similarity) is less like the store than 95 % of the store's own frames, a
        frame gets no benefit of the doubt, and every frame below that level is flagged. A
        video of another store with look-alike shelves has many frames above the hard floor,
        but not a typical similarity; the store's own sessions do."""
        ws = running_median(sim, self.window)
        out = ws < self.sim_floor
        if len(ws) >= MIN_CONTEXT_FRAMES and float(np.median(ws)) < self.sim_soft:
            out |= ws < self.sim_soft
        if disagree is not None and self.disagree_max is not None:
            wd = running_median(disagree, self.window)
            out |= (ws < self.sim_soft) & (wd > self.disagree_max)
        return np.asarray(out, bool)


def _blocks_windowed(x: np.ndarray, block: np.ndarray, window: int) -> np.ndarray:
    """Running median inside each block of consecutive frames (blocks are not joined)."""
    out = np.empty(len(x))
    for b in np.unique(block):
        i = np.nonzero(block == b)[0]
        out[i] = running_median(x[i], window)
    return out


def fit_ood(
    sim: np.ndarray,
    disagree: np.ndarray | None,
    block: np.ndarray,
    *,
    source: str = "training",
    window: int = WINDOW,
) -> OodModel:
    """Thresholds from held-out frames of the store (`block`: which contiguous block each is in)."""
    ws = _blocks_windowed(np.asarray(sim, np.float64), np.asarray(block), window)
    q = {f"sim_q{p:g}": float(np.quantile(ws, p / 100)) for p in (0.1, 1, 5, 50)}
    stats: dict[str, Any] = {"frames": len(ws), **q}
    dmax = None
    if disagree is not None:
        wd = _blocks_windowed(np.asarray(disagree, np.float64), np.asarray(block), window)
        stats.update(
            {f"disagree_q{p:g}": float(np.quantile(wd, p / 100)) for p in (50, 95, 99, 99.9)}
        )
        dmax = float(DISAGREE_FACTOR * np.quantile(wd, DISAGREE_QUANTILE))
    return OodModel(
        sim_floor=float(np.quantile(ws, SIM_QUANTILE)) - SIM_MARGIN,
        sim_soft=float(np.quantile(ws, SOFT_QUANTILE)),
        disagree_max=dmax,
        window=window,
        source=source,
        stats=stats,
    )


def fit_ood_from_index(emb: np.ndarray, block: int = 30, max_rows: int = 4000) -> OodModel:
    """Fallback for models trained before the evidence was recorded: each index frame searched
    against the index without its own stretch of `block` neighbouring rows (rows are stored in
    run order, so that approximates a held-out block). Similarity only: the heads' agreement
    needs raw features, which the index does not keep."""
    emb = np.asarray(emb, np.float32)
    m = len(emb)
    rows = np.arange(m) if m <= max_rows else np.linspace(0, m - 1, max_rows).astype(np.int64)
    best = np.empty(len(rows))
    for s in range(0, len(rows), 256):
        r = rows[s : s + 256]
        sim = emb[r] @ emb.T
        near = np.abs(r[:, None] - np.arange(m)[None]) < block
        sim[near] = -np.inf
        best[s : s + len(r)] = sim.max(axis=1) if m > 2 * block else 0.0
    log.warning(
        "this model has no recorded out-of-store evidence (trained before it was recorded): "
        "thresholds estimated from its retrieval index, similarity only; retrain to record them"
    )
    return fit_ood(best, None, rows // block, source="index fallback")


def path_consistency(consistency: np.ndarray, n_states: float, localized: np.ndarray) -> float:
    """Median normalized track consistency over the localized frames (see CONSISTENCY_MIN)."""
    c = np.asarray(consistency, np.float64)[np.asarray(localized, bool)]
    if len(c) == 0 or n_states <= 1:
        return 0.0
    return float(np.median(c) / np.log(n_states))


def long_runs(flags: np.ndarray, min_len: int, edges: bool = True) -> np.ndarray:
    """The flagged frames that belong to a run of at least min_len consecutive flagged frames.

    With edges=True a run at the start or the end of the sequence counts whatever its length:
    it is not a gap between localized frames, so there is nothing to bridge it with."""
    flags = np.asarray(flags, bool)
    out = np.zeros(len(flags), bool)
    i, n = 0, len(flags)
    while i < n:
        if not flags[i]:
            i += 1
            continue
        j = i
        while j < n and flags[j]:
            j += 1
        if j - i >= min_len or (edges and (i == 0 or j == n)):
            out[i:j] = True
        i = j
    return out
