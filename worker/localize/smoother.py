"""Sequence smoother: an HMM over free-space cells x heading bins, solved by forward-backward.

Observations per frame: the PoseNet regression (position, heading), the top-k retrieval
candidates (weighted by similarity) and the zone classifier's probabilities. The motion model is
a cart's speed and turn-rate limits; cells inside shelves have zero probability. The state lives
on a grid [heading, row, col]; one motion step is a circular heading blur followed by depthwise
2D convolutions whose kernel, per heading bin, spreads mass forward along that heading.

The move is split into sub-steps of at most one cell (3x3 kernels), with blocked cells zeroed
after each: mass can then only flow through free space, never tunnel through a shelf into the
look-alike aisle next door (a single wide kernel would jump a 0.9 m gondola in one frame).

Speed (docs/throughput.md): every tensor here is small (24 x ~50 x ~70 cells on the demo store),
so one op costs tens of microseconds and OpenMP's fork/join across threads costs more than it
saves; beside other busy processes the spinning threads thrashed (60x slower). `run` therefore
uses one intra-op thread whatever the process' setting, and the forward pass keeps each frame's
emission for the backward pass instead of computing it twice (within a memory budget).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from worker.localize.geometry import StoreGrid

_TINY = 1e-25
# Emissions kept from the forward pass for the backward pass, at most this many floats a block
# (64 Mi floats = 256 MB); past that the backward pass recomputes them.
EMISSION_CACHE_FLOATS = 64 * 1024 * 1024


@contextmanager
def single_threaded() -> Iterator[None]:
    """One intra-op torch thread inside the block (small tensors: threads cost, not help)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass
class SmootherParams:
    """Tunable constants; the sigmas are usually calibrated on validation frames by training."""

    n_heading: int = 24
    max_speed_mps: float = 1.6
    max_turn_dps: float = 120.0
    motion_sigma_m: float = 0.25
    sigma_reg_m: float = 1.0
    sigma_ret_m: float = 0.8
    kappa_reg: float = 6.0  # von Mises concentration of the regressed heading
    kappa_ret: float = 4.0
    w_reg: float = 0.5
    w_ret: float = 0.5
    # Softmax temperature over the candidates' cosine similarities. 0.01 chosen on 8 validation
    # sessions of the demo store (never the bench's test runs or demo sessions): mean position
    # error 0.42 -> 0.40 m against 0.02 (0.005: 0.40, 0.015: 0.41).
    retrieval_temperature: float = 0.01
    floor: float = 1e-3  # uniform part of the emission: an outlier frame never zeroes the truth
    zone_power: float = 0.5
    zone_floor: float = 0.02
    refine_radius_m: float = 1.5
    block_frames: int = 600
    no_tunnel: bool = True  # one-cell sub-steps: mass cannot cross a shelf between frames
    # A cart standing still films the same view again and again: those frames are not
    # independent evidence. Emissions are tempered by how new a frame is (cosine similarity of
    # its embedding with the previous frame's): weight 1 up to repeat_sim_lo, repeat_min_weight
    # from repeat_sim_hi (measured on demo sessions: moving frames 0.90 median, 0.97 at p95;
    # still frames 0.99 at p5).
    repeat_sim_lo: float = 0.95
    repeat_sim_hi: float = 0.995
    repeat_min_weight: float = 0.02
    # Carts are taken at the entrance: this share of the first frame's prior sits within
    # entrance_sigma_m of the store's entrance (when the store has one), the rest is uniform.
    entrance_prior: float = 0.5
    entrance_sigma_m: float = 1.5
    # Retrieval trusted by how alike its best candidate is (off): its share of the emission
    # moves to PoseNet as the frame's best similarity falls from ret_trust_hi to ret_trust_lo.
    # Meant for views the index has no twin of (a shopper stopped facing a shelf), where the
    # candidates come from the look-alike aisle next door. With ret_trust, loading a model
    # fills lo / hi with the 5th and 50th percentiles of the store's own held-out similarities
    # (ModelArtifact.smoother_params). Off because the evidence is mixed (2026-12-20,
    # worker/sweeps/lookalike.py, docs/demo-store-layouts.md): on validation sessions of two
    # layouts dwell error fell (lshape 12.5 -> 11.8 % and 1.6 -> 0.9 %, egocart 2.3 -> 2.1 %),
    # but on lshape's validation blocks the position error rose (0.45 -> 0.61 m mean).
    ret_trust: bool = False
    ret_trust_lo: float = 0.0
    ret_trust_hi: float = 0.0
    # A belief an aisle off (off): each second this share of the moved mass hops to nearby free
    # cells, a Gaussian of hop_sigma_m that ignores shelves, so a track that followed the aisle
    # next door can come back once the evidence points at the true one (the cut of tiny mass
    # leaves nothing there otherwise). Local, unlike a relocation anywhere on the floor. Off: it
    # made look-alike aisles worse at every rate tried (docs/demo-store-layouts.md).
    hop_rate_per_s: float = 0.0
    hop_sigma_m: float = 2.5

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass
class Observations:
    """Per-frame inputs to the smoother (T frames, K retrieval candidates, Z zones)."""

    reg_xy: np.ndarray  # [T, 2]
    reg_uv: np.ndarray  # [T, 2]
    zone_prob: np.ndarray  # [T, Z]
    cand_xy: np.ndarray  # [T, K, 2]
    cand_uv: np.ndarray  # [T, K, 2]
    cand_sim: np.ndarray  # [T, K] cosine similarities
    frame_sim: np.ndarray | None = None  # [T] cosine similarity with the previous frame


@dataclass
class SmoothedTrack:
    """Per-frame smoother output."""

    xy: np.ndarray  # [T, 2]
    uv: np.ndarray  # [T, 2] unit
    zone_id: np.ndarray  # [T]
    zone_confidence: np.ndarray  # [T]
    position_sigma_m: np.ndarray  # [T]
    zone_posterior: np.ndarray | None = None  # [T, Z] posterior mass per zone
    # [T] log of how much better the track's prediction (the past frames moved by the motion
    # model) explains frame t than a uniform guess over the store: high while the evidence
    # follows a path a cart can drive, about 0 or below when it jumps around the plan (frames of
    # another store with look-alike shelves, or a track that is lost).
    consistency: np.ndarray | None = None
    # [T] True for frames judged not of this store (their own evidence, or the whole video's)
    out_of_store: np.ndarray | None = None
    # the whole video's normalized track consistency (evidence.path_consistency), when judged
    path_consistency: float | None = None
    # the whole video's median windowed heads' disagreement (m), when judged
    heads_disagreement: float | None = None


class SequenceSmoother:
    """Forward-backward over one store's grid; build once per store, run per video."""

    def __init__(
        self,
        grid: StoreGrid,
        params: SmootherParams,
        dt: float,
        entrance: tuple[float, float] | None = None,
    ) -> None:
        self.grid, self.p, self.dt = grid, params, float(dt)
        self.entrance = entrance
        h = params.n_heading
        self.theta = torch.arange(h, dtype=torch.float32) * (2 * math.pi / h)
        self.dirs = torch.stack([torch.cos(self.theta), torch.sin(self.theta)], 1)  # [H, 2]
        self.free = torch.from_numpy(grid.free.astype(np.float32))
        gx, gy = grid.centers()
        self.gx, self.gy = torch.from_numpy(gx), torch.from_numpy(gy)
        self.zone_flat = torch.from_numpy(grid.zone.astype(np.int64)).reshape(-1)
        self.kernel = self._motion_kernel()  # [H, 1, k, k], as a true convolution (flipped)
        self.pad = self.kernel.shape[-1] // 2
        self.head_kernel = self._heading_kernel()
        # Circulant heading-change matrix: out[i] = sum_j w_j in[i - j].
        self.turn_matrix = torch.zeros(h, h)
        for j, w in self.head_kernel:
            for i in range(h):
                self.turn_matrix[i, (i - j) % h] += w
        self.kernel_adj = torch.flip(self.kernel, dims=(-2, -1)).contiguous()
        self.hop = min(1.0, max(0.0, params.hop_rate_per_s * self.dt))
        hr = max(1, math.ceil(2.5 * params.hop_sigma_m / grid.res))
        ho = torch.arange(-hr, hr + 1, dtype=torch.float32) * grid.res
        hk = torch.exp(-(ho**2) / (2 * max(params.hop_sigma_m, 1e-3) ** 2))
        self.hop_kernel = (hk / hk.sum()).reshape(1, 1, -1)  # 1D, symmetric: its own adjoint

    def _motion_kernel(self) -> torch.Tensor:
        p, res = self.p, self.grid.res
        step = p.max_speed_mps * self.dt
        sigma = max(p.motion_sigma_m, 0.5 * res)
        r = math.ceil((step + 2.5 * sigma) / res)
        self.substeps = 1
        if p.no_tunnel:
            # n one-cell moves reach as far as the single kernel's bulk (step + 2 sigma).
            self.substeps = max(1, math.ceil((step + 2 * p.motion_sigma_m) / res))
            step = step / self.substeps
            sigma = max(p.motion_sigma_m / math.sqrt(self.substeps), 0.5 * res)
            r = 1
        offs = torch.arange(-r, r + 1, dtype=torch.float32) * res
        dy, dx = torch.meshgrid(offs, offs, indexing="ij")
        speeds = torch.linspace(0.0, step, 9)
        ks = []
        for d in self.dirs:
            cx = speeds[:, None, None] * d[0]
            cy = speeds[:, None, None] * d[1]
            fwd = torch.exp(-((dx - cx) ** 2 + (dy - cy) ** 2) / (2 * sigma**2)).mean(0)
            fwd = torch.where(fwd < 1e-12, 0.0, fwd)
            iso = torch.exp(-(dx**2 + dy**2) / (2 * max(step / 2, sigma) ** 2))
            iso = torch.where(iso < 1e-12, 0.0, iso)
            k = 0.8 * fwd / fwd.sum() + 0.2 * iso / iso.sum()
            ks.append(k)
        kern = torch.stack(ks)[:, None]  # K(d) indexed [dy, dx]
        # conv2d is a cross-correlation; flipping makes it push mass from p to p + d.
        return torch.flip(kern, dims=(-2, -1)).contiguous()

    def _heading_kernel(self) -> list[tuple[int, float]]:
        h = self.p.n_heading
        bin_deg = 360.0 / h
        sigma_bins = max(0.5, self.p.max_turn_dps * self.dt / bin_deg / 2)
        r = math.ceil(2.5 * sigma_bins)
        w = [math.exp(-(j**2) / (2 * sigma_bins**2)) for j in range(-r, r + 1)]
        s = sum(w)
        return [(j, wj / s) for j, wj in zip(range(-r, r + 1), w, strict=True)]

    def _turn(self, a: torch.Tensor) -> torch.Tensor:
        h = a.shape[0]
        return (self.turn_matrix @ a.reshape(h, -1)).reshape(a.shape)

    def _move(self, a: torch.Tensor) -> torch.Tensor:
        for _ in range(self.substeps):
            a = F.conv2d(a[None], self.kernel, padding=self.pad, groups=a.shape[0])[0] * self.free
        return a

    def _blur(self, a: torch.Tensor) -> torch.Tensor:
        """Separable Gaussian blur of every heading plane (zero outside the grid)."""
        h, ny, nx = a.shape
        k = self.hop_kernel
        r = k.shape[-1] // 2
        x = F.conv1d(a.reshape(h * ny, 1, nx), k, padding=r).reshape(h, ny, nx)
        x = x.transpose(1, 2).reshape(h * nx, 1, ny)
        return F.conv1d(x, k, padding=r).reshape(h, nx, ny).transpose(1, 2)

    def _hop(self, a: torch.Tensor) -> torch.Tensor:
        if self.hop <= 0.0:
            return a
        return (1.0 - self.hop) * a + self.hop * self._blur(a) * self.free

    def _hop_adjoint(self, b: torch.Tensor) -> torch.Tensor:
        if self.hop <= 0.0:
            return b
        return (1.0 - self.hop) * b + self.hop * self._blur(b * self.free)

    def _move_adjoint(self, b: torch.Tensor) -> torch.Tensor:
        for _ in range(self.substeps):
            b = F.conv2d(
                (b * self.free)[None], self.kernel_adj, padding=self.pad, groups=b.shape[0]
            )[0]
        return b

    def _emission(self, obs: Observations, t: int) -> torch.Tensor:
        p = self.p
        xy = np.concatenate([obs.reg_xy[t][None], obs.cand_xy[t]], 0)
        uv = np.concatenate([obs.reg_uv[t][None], obs.cand_uv[t]], 0)
        sim = obs.cand_sim[t].astype(np.float64)
        cw = np.exp((sim - sim.max()) / p.retrieval_temperature)
        w_ret, w_reg = p.w_ret, p.w_reg
        if p.ret_trust and p.ret_trust_hi > p.ret_trust_lo:
            span = p.ret_trust_hi - p.ret_trust_lo
            trust = min(1.0, max(0.0, (float(sim.max()) - p.ret_trust_lo) / span))
            w_reg, w_ret = w_reg + w_ret * (1.0 - trust), w_ret * trust
        cw = cw / cw.sum() * w_ret
        w = torch.from_numpy(np.concatenate([[w_reg], cw]).astype(np.float32))
        sig = torch.tensor([p.sigma_reg_m] + [p.sigma_ret_m] * len(cw))
        kap = torch.tensor([p.kappa_reg] + [p.kappa_ret] * len(cw))
        xy_t = torch.from_numpy(xy.astype(np.float32))
        uv_t = torch.from_numpy(uv.astype(np.float32))
        d2 = (self.gx[None] - xy_t[:, 0, None, None]) ** 2 + (
            self.gy[None] - xy_t[:, 1, None, None]
        ) ** 2
        # Clamped so far cells get ~1e-22, never denormal floats (which make every op ~10x slower).
        g = torch.exp(torch.clamp(-d2 / (2 * sig[:, None, None] ** 2), min=-50.0))  # [M, ny, nx]
        cos = uv_t @ self.dirs.T / torch.clamp(uv_t.norm(dim=1, keepdim=True), min=1e-6)
        vm = torch.exp(kap[:, None] * (cos - 1))  # [M, H]
        e = ((w[:, None] * vm).T @ g.reshape(len(w), -1)).reshape(-1, *g.shape[1:]) + p.floor
        zp = torch.from_numpy(obs.zone_prob[t].astype(np.float32))
        zcell = (zp[self.zone_flat].reshape(self.free.shape) + p.zone_floor) ** p.zone_power
        e = e * (zcell * self.free)[None]
        w_t = self.evidence_weight(obs, t)
        if w_t < 1.0:
            e = (e / torch.clamp(e.max(), min=1e-30)) ** w_t
        return e

    def repeat_fraction(self, obs: Observations, t: int) -> float:
        """0 for a new view, 1 for frame t repeating frame t-1 (a cart standing still)."""
        p = self.p
        if obs.frame_sim is None or t == 0 or p.repeat_sim_hi <= p.repeat_sim_lo:
            return 0.0
        c = float(obs.frame_sim[t])
        return min(1.0, max(0.0, (c - p.repeat_sim_lo) / (p.repeat_sim_hi - p.repeat_sim_lo)))

    def evidence_weight(self, obs: Observations, t: int) -> float:
        """How much independent evidence frame t adds: 1 for a new view, less for a repeat."""
        return 1.0 - self.repeat_fraction(obs, t) * (1.0 - self.p.repeat_min_weight)

    def _step(self, a: torch.Tensor, obs: Observations, t: int) -> torch.Tensor:
        """Motion from frame t-1 to t. A repeated view also says the cart stood still: without
        that, tempered evidence would let the motion model spread a long stop over the store."""
        f = self.repeat_fraction(obs, t)
        moved = self._hop(self._move(self._turn(a)))
        return moved if f <= 0.0 else (1.0 - f) * moved + f * a

    def _step_adjoint(self, b: torch.Tensor, obs: Observations, t: int) -> torch.Tensor:
        f = self.repeat_fraction(obs, t)
        moved = self._turn(self._move_adjoint(self._hop_adjoint(b)))
        return moved if f <= 0.0 else (1.0 - f) * moved + f * b

    def run(self, obs: Observations) -> SmoothedTrack:
        """Smoothed pose, zone, zone confidence and position sigma for every frame."""
        n = len(obs.reg_xy)
        out = SmoothedTrack(
            xy=np.zeros((n, 2)),
            uv=np.zeros((n, 2)),
            zone_id=np.zeros(n, np.int64),
            zone_confidence=np.zeros(n),
            position_sigma_m=np.zeros(n),
            zone_posterior=np.zeros((n, self.grid.n_zones)),
            consistency=np.zeros(n),
        )
        if n == 0:
            return out
        with torch.inference_mode(), single_threaded():
            prior = self._start_prior()
            # Blocks bound memory: each keeps its filtered state; the backward pass stays inside it.
            for s in range(0, n, self.p.block_frames):
                e_idx = min(n, s + self.p.block_frames)
                prior = self._block(obs, s, e_idx, prior, out)
        return out

    def _start_prior(self) -> torch.Tensor:
        """Uniform over free space, plus a share near the entrance when the store has one."""
        h, p = self.p.n_heading, self.p
        uniform = self.free / self.free.sum()
        prior = uniform
        if self.entrance is not None and p.entrance_prior > 0:
            ex, ey = self.entrance
            d2 = (self.gx - ex) ** 2 + (self.gy - ey) ** 2
            near = torch.exp(-d2 / (2 * p.entrance_sigma_m**2)) * self.free
            if float(near.sum()) > 0:
                near = near / near.sum()
                prior = p.entrance_prior * near + (1 - p.entrance_prior) * uniform
        return (prior[None] / h).expand(h, -1, -1).clone()

    def _block(
        self, obs: Observations, s: int, e: int, prior: torch.Tensor, out: SmoothedTrack
    ) -> torch.Tensor:
        alphas = []
        keep = (e - s) * self.free.numel() * self.p.n_heading <= EMISSION_CACHE_FLOATS
        emissions: list[torch.Tensor] = []
        n_states = float(self.free.sum()) * self.p.n_heading
        a = prior
        for t in range(s, e):
            if t > s or s > 0:
                a = self._step(a, obs, t)
            em = self._emission(obs, t)
            if keep:
                emissions.append(em)
            a = a * em
            tot = a.sum()
            if out.consistency is not None:
                # a sums to 1 before the emission; a uniform state would give mean(em)
                uniform = float(em.sum()) / n_states
                out.consistency[t] = math.log(max(float(tot), 1e-300) / max(uniform, 1e-300))
            a = a / tot if tot > 0 else prior.clone()
            # Denormal floats make convolutions ~10x slower; such mass is meaningless anyway.
            a = torch.where(a < _TINY, 0.0, a)
            alphas.append(a)
        b = torch.ones_like(a)
        for t in range(e - 1, s - 1, -1):
            g = alphas[t - s] * b
            tot = g.sum()
            g = g / tot if tot > 0 else alphas[t - s]
            self._summarize(g, obs, t, out)
            if t > s:
                em = emissions[t - s] if keep else self._emission(obs, t)
                b = self._step_adjoint(em * b, obs, t)
                b = b / torch.clamp(b.max(), min=1e-30)
                b = torch.where(b < _TINY, 0.0, b)
        return alphas[-1]

    def _summarize(self, g: torch.Tensor, obs: Observations, t: int, out: SmoothedTrack) -> None:
        p, res = self.p, self.grid.res
        pos = g.sum(0)
        flat = int(torch.argmax(pos))
        iy, ix = divmod(flat, pos.shape[1])
        mx, my = float(self.gx[iy, ix]), float(self.gy[iy, ix])
        near = ((self.gx - mx) ** 2 + (self.gy - my) ** 2) <= p.refine_radius_m**2
        wloc = pos * near
        sw = float(wloc.sum())
        ex = float((wloc * self.gx).sum()) / sw
        ey = float((wloc * self.gy).sum()) / sw
        var = float((pos * ((self.gx - ex) ** 2 + (self.gy - ey) ** 2)).sum())
        hd = (g * near[None]).sum((1, 2))
        hv = (hd[:, None] * self.dirs).sum(0)
        huv = (hv / torch.clamp(hv.norm(), min=1e-9)).numpy().astype(np.float64)
        # Refine the grid estimate with the observations that agree with it (sub-cell accuracy).
        var_grid = float((wloc * ((self.gx - ex) ** 2 + (self.gy - ey) ** 2)).sum()) / sw
        var_grid += res**2 / 12
        est = np.array([ex, ey])
        num, den = est / var_grid, 1.0 / var_grid
        cands = [(obs.reg_xy[t], obs.reg_uv[t], p.sigma_reg_m, 1.0)]
        sim = obs.cand_sim[t]
        cw = np.exp((sim - sim.max()) / p.retrieval_temperature)
        cw = cw / cw.sum()
        cands += [
            (obs.cand_xy[t, k], obs.cand_uv[t, k], p.sigma_ret_m, float(cw[k]))
            for k in range(len(cw))
        ]
        hnum = huv * 2.0
        for cxy, cuv, sig, w in cands:
            if np.linalg.norm(cxy - est) <= p.refine_radius_m:
                num = num + w * cxy / sig**2
                den = den + w / sig**2
            if float(np.dot(cuv, huv)) > math.cos(math.radians(30)):
                hnum = hnum + w * cuv
        xy = self.grid.snap_to_free((num / den)[None])[0]
        out.xy[t] = xy
        out.uv[t] = hnum / max(float(np.linalg.norm(hnum)), 1e-9)
        zpost = torch.bincount(
            self.zone_flat, weights=pos.reshape(-1).double(), minlength=self.grid.n_zones
        )
        zpost = zpost / torch.clamp(zpost.sum(), min=1e-30)
        out.zone_id[t] = int(torch.argmax(zpost))
        out.zone_confidence[t] = float(zpost.max())
        if out.zone_posterior is not None:
            out.zone_posterior[t] = zpost.numpy()
        out.position_sigma_m[t] = math.sqrt(var + res**2 / 12)
