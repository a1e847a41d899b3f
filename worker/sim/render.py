"""Cart-camera renderer: a vectorized 2.5D ray caster over a StoreSpec (RGB + metric depth).

The camera sits ``camera_height_m`` above the floor with a horizontal optical axis, so a pose is
exactly (x, y, u, v). Every obstacle edge is a vertical face from the floor to its height; hanging
department signs are faces high above the aisles. Per image column the ray is intersected with all
front-facing faces at once; the nearest ``k`` hits plus the nearest full-height wall are kept, and
each pixel takes the nearest face whose vertical span covers it (so farther shelves show above
nearer low ones), else the floor or ceiling plane. Depth is z-depth along the optical axis, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from backend.domain.spec import StoreSpec
from worker.sim import textures as tx
from worker.sim.store import CEILING_M, FAMILY

SIGN_Z = (2.35, 2.75)
FLOOR_PPM = 40
CEIL_PPM = 20
MIP_SIGMAS = (1.2, 3.0)


@dataclass(frozen=True)
class Figure:
    """An occluder standing on the floor: a shopper or another cart."""

    x: float
    y: float
    yaw: float = 0.0
    kind: str = "shopper"  # shopper | cart
    variant: int = 0


@dataclass(frozen=True)
class Conditions:
    """Per-frame capture conditions; defaults are a clean frame."""

    exposure: float = 1.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    noise_sigma: float = 0.0
    speed_mps: float = 0.0
    turn_rate_rps: float = 0.0
    exposure_time_s: float = 1 / 30
    jpeg_quality: int | None = None
    occluders: tuple[Figure, ...] = ()
    rearranged: float = 0.0  # fraction of product facings changed since mapping day
    seed: int = 0  # noise seed


@dataclass
class Faces:
    """Vertical faces as parallel arrays (one row per face)."""

    a: np.ndarray  # (F, 2) start point
    e: np.ndarray  # (F, 2) end - start
    n: np.ndarray  # (F, 2) outward normal
    z0: np.ndarray
    z1: np.ndarray
    off: np.ndarray  # first atlas column
    ncol: np.ndarray
    full: np.ndarray  # floor-to-ceiling (walls): always kept as the last layer

    @property
    def length(self) -> np.ndarray:
        return np.hypot(self.e[:, 0], self.e[:, 1])

    def concat(self, other: Faces) -> Faces:
        return Faces(
            *(
                np.concatenate([getattr(self, k), getattr(other, k)])
                for k in Faces.__dataclass_fields__
            )
        )


@dataclass
class _FaceDef:
    a: tuple[float, float]
    b: tuple[float, float]
    z0: float
    z1: float
    kind: str
    department: str | None
    obstacle: int
    tex: np.ndarray | None = None
    extra: dict[str, object] = field(default_factory=dict)


def _ccw(poly: list[tuple[float, float]]) -> list[tuple[float, float]]:
    p = np.asarray(poly)
    area = 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    return list(poly) if area > 0 else list(reversed(poly))


def _key(p: tuple[float, float]) -> tuple[int, int]:
    return round(p[0] * 1000), round(p[1] * 1000)


def _hex(c: str) -> tuple[float, float, float]:
    return float(int(c[1:3], 16)), float(int(c[3:5], 16)), float(int(c[5:7], 16))


def _box(cx: float, cy: float, w: float, d: float, yaw: float) -> list[tuple[float, float]]:
    c, s = np.cos(yaw), np.sin(yaw)
    pts = [(-w / 2, -d / 2), (w / 2, -d / 2), (w / 2, d / 2), (-w / 2, d / 2)]
    return [(cx + c * px - s * py, cy + s * px + c * py) for px, py in pts]


# Occluder parts: (width, depth, z0, z1, texture bands)
SHIRTS = (
    (180, 40, 40),
    (40, 90, 170),
    (60, 140, 70),
    (220, 200, 60),
    (120, 60, 140),
    (230, 230, 230),
)


def _figure_parts(
    fig: Figure,
) -> list[tuple[float, float, float, float, list[tuple[float, float, tuple[int, int, int]]]]]:
    if fig.kind == "cart":
        return [
            (0.9, 0.55, 0.25, 1.0, [(0.25, 1.0, (150, 156, 162))]),
            (0.8, 0.5, 0.05, 0.25, [(0.05, 0.25, (40, 40, 44))]),
        ]
    shirt = SHIRTS[fig.variant % len(SHIRTS)]
    return [
        (0.44, 0.26, 0.0, 1.48, [(0.0, 0.82, (45, 45, 60)), (0.82, 1.48, shirt)]),
        (0.2, 0.22, 1.48, 1.72, [(1.48, 1.6, (205, 160, 130)), (1.6, 1.72, (50, 35, 25))]),
    ]


class Renderer:
    """Renders RGB (uint8 HxWx3) and depth (float32 metres) for a cart pose in a store."""

    def __init__(
        self,
        store: StoreSpec,
        width: int = 320,
        height: int = 240,
        hfov_deg: float = 90.0,
        seed: int = 0,
        k_layers: int = 8,
    ) -> None:
        self.spec = store
        self.W, self.H = width, height
        self.f = (width / 2) / np.tan(np.radians(hfov_deg) / 2)
        self.seed = seed
        self.k = k_layers
        self.cam_h = store.camera_height_m
        self.ceiling = max([CEILING_M] + [o.height_m for o in store.obstacles])
        self.xc = ((np.arange(width) + 0.5 - width / 2) / self.f).astype(np.float64)
        self.yr = ((np.arange(height) + 0.5 - height / 2) / self.f).astype(np.float64)
        self._defs = self._face_defs()
        self._dept_rgb = {z.department: _hex(z.color) for z in store.zones}
        self._atlases: dict[float, np.ndarray] = {}
        self._figure_tex: dict[tuple[str, int], list[int]] = {}
        self.faces, self._atlas0 = self._build_textures()
        self._atlases[0.0] = self._atlas0
        ys, xs = np.meshgrid(
            np.arange(round(store.height_m * FLOOR_PPM)),
            np.arange(round(store.width_m * FLOOR_PPM)),
            indexing="ij",
        )
        from worker.sim import geometry

        warm_zone = [z.id for z in store.zones if z.department == "produce"]
        wy = store.height_m - (ys + 0.5) / FLOOR_PPM
        zid = geometry.zone_of(store, (xs + 0.5) / FLOOR_PPM, wy)
        warm = np.isin(zid, warm_zone) & (wy > 4.0)
        floor = tx.floor_texture(store.width_m, store.height_m, FLOOR_PPM, warm, seed)
        self._floor = np.stack([lv.reshape(-1, 3) for lv in tx.blur_levels(floor, MIP_SIGMAS)])
        self._floor_shape = floor.shape[:2]
        ceil = tx.ceiling_texture(store.width_m, store.height_m, CEIL_PPM)
        self._ceil = np.stack([lv.reshape(-1, 3) for lv in tx.blur_levels(ceil, MIP_SIGMAS)])
        self._ceil_shape = ceil.shape[:2]
        rr, cc = np.meshgrid(self.yr, self.xc, indexing="ij")
        self._vignette = (1.0 - 0.25 * (rr**2 + cc**2)).astype(np.float32)[..., None]
        self._bbox = np.array(
            [[*np.min(o.polygon, axis=0), *np.max(o.polygon, axis=0)] for o in store.obstacles]
        )

    # --- scene -------------------------------------------------------------------------------

    def _face_defs(self) -> list[_FaceDef]:
        defs: list[_FaceDef] = []
        for i, ob in enumerate(self.spec.obstacles):
            poly = _ccw(ob.polygon)
            for j in range(len(poly)):
                a, b = poly[j], poly[(j + 1) % len(poly)]
                defs.append(_FaceDef(a, b, 0.0, ob.height_m, ob.kind, ob.department, i))
        # back-to-back faces (two half-gondolas) are never visible: drop both
        seen: dict[tuple[tuple[int, int], tuple[int, int]], int] = {}
        for idx, d in enumerate(defs):
            seen[(_key(d.a), _key(d.b))] = idx
        drop = set()
        for idx, d in enumerate(defs):
            other = seen.get((_key(d.b), _key(d.a)))
            if other is not None and defs[other].obstacle != d.obstacle:
                drop.add(idx)
        defs = [d for i, d in enumerate(defs) if i not in drop]
        # one double-sided hanging sign per zone, across the zone's long axis
        for z in sorted(self.spec.zones, key=lambda z: z.id):
            p = np.asarray(z.polygon)
            lo, hi = p.min(axis=0), p.max(axis=0)
            cx, cy = (lo + hi) / 2
            along_x = (hi[0] - lo[0]) < (hi[1] - lo[1])
            half = min(0.8, 0.4 * float(min(hi - lo)))
            dx, dy = (half, 0.0) if along_x else (0.0, half)
            text = (
                f"{z.id} {z.department.upper()}"
                if z.name.lower().startswith("aisle")
                else z.department.upper()
            )
            # two one-sided faces 2 cm apart; s runs left to right for the viewer of each side
            if along_x:
                sides = [
                    ((cx + dx, cy + 0.01), (cx - dx, cy + 0.01)),
                    ((cx - dx, cy - 0.01), (cx + dx, cy - 0.01)),
                ]
            else:
                sides = [
                    ((cx + 0.01, cy - dy), (cx + 0.01, cy + dy)),
                    ((cx - 0.01, cy + dy), (cx - 0.01, cy - dy)),
                ]
            for a, b in sides:
                defs.append(
                    _FaceDef(
                        a, b, SIGN_Z[0], SIGN_Z[1], "sign", z.department, -1, extra={"text": text}
                    )
                )
        return defs

    def _texture_for(self, d: _FaceDef, rearranged: float) -> np.ndarray:
        length = float(np.hypot(d.b[0] - d.a[0], d.b[1] - d.a[1]))
        h = d.z1 - d.z0
        dept = d.department or ""
        rgb = self._dept_rgb.get(dept, (150.0, 150.0, 150.0))
        rng = tx.rng_for("face", d.a, d.b, self.seed)
        if d.kind == "sign":
            return tx.draw_sign(length, str(d.extra["text"]), rgb)
        if d.kind == "wall":
            doors = []
            for pt in (self.spec.entrance, self.spec.exit):
                if pt is None:
                    continue
                ex, ey = d.b[0] - d.a[0], d.b[1] - d.a[1]
                s = ((pt[0] - d.a[0]) * ex + (pt[1] - d.a[1]) * ey) / max(length, 1e-9)
                dist = abs((pt[0] - d.a[0]) * ey - (pt[1] - d.a[1]) * ex) / max(length, 1e-9)
                if 0 <= s <= length and dist < 1.5:
                    doors.append(s)
            return tx.draw_wall(length, h, rng, doors)
        if d.kind == "checkout":
            return tx.draw_checkout(length, h)
        if h < 1.2:
            return tx.draw_produce(length, h, rng)
        if length < 1.2:
            return tx.draw_endcap(length, h, rgb, rng)
        return self._shelf_face(length, h, dept, rng, rearranged)

    def _shelf_face(
        self, length: float, h: float, dept: str, rng: np.random.Generator, rearranged: float
    ) -> np.ndarray:
        family = FAMILY.get(dept, "dry")
        n_levels = len(tx.levels_for(h))
        fam_products = tx.product_catalog(family, family, 24, self.seed)
        own = tx.product_catalog(dept, family, 16, self.seed)
        lib = []
        for m in range(5):  # department's own modules mix family and own products
            mr = tx.rng_for("module", dept, h, m, self.seed)
            lib.append(tx.module_slots(fam_products[:12] + own, n_levels, mr))
        for m in range(3):  # modules shared by the whole family: the same shelf in different aisles
            mr = tx.rng_for("module", family, h, m, self.seed)
            lib.append(tx.module_slots(fam_products, n_levels, mr))
        n_mod = int(np.ceil(length / tx.MODULE_M))
        picks = rng.integers(len(lib), size=n_mod)
        placements = [list(lib[int(p)]) for p in picks]
        if rearranged > 0:
            rr = tx.rng_for("rearranged", dept, length, rearranged, self.seed, float(rng.random()))
            pool = fam_products + own
            for slots in placements:
                for i, sl in enumerate(slots):
                    if rr.random() < rearranged:
                        slots[i] = tx.Slot(
                            sl.level, sl.x0_m, sl.count, pool[int(rr.integers(len(pool)))]
                        )
        header = tuple(float(c) for c in np.asarray(self._dept_rgb.get(dept, (120, 120, 120))))
        return tx.draw_shelf_face(length, h, placements, header)  # type: ignore[arg-type]

    def _build_textures(self, rearranged: float = 0.0) -> tuple[Faces, np.ndarray]:
        """Faces and their atlas (levels, TROWS, columns, 3); occluder textures sit at the end."""
        cols, off = [], 0
        a, e, n, z0, z1, offs, ncol, full = [], [], [], [], [], [], [], []
        light = np.array([0.35, 0.94])
        for d in self._defs:
            tex = self._texture_for(d, rearranged)
            ex, ey = d.b[0] - d.a[0], d.b[1] - d.a[1]
            ln = float(np.hypot(ex, ey)) or 1e-9
            nrm = np.array([ey / ln, -ex / ln])
            # fixed key light: faces turned one way are brighter than the other (heading matters)
            tex = tex * (0.82 + 0.18 * float(nrm @ light))
            cols.append(tex)
            a.append(d.a)
            e.append((ex, ey))
            n.append(nrm)
            z0.append(d.z0)
            z1.append(d.z1)
            offs.append(off)
            ncol.append(tex.shape[1])
            full.append(d.kind == "wall" and d.z0 <= 0.0 and d.z1 >= self.ceiling - 1e-6)
            off += tex.shape[1]
        for kind, nvar in (("shopper", len(SHIRTS)), ("cart", 1)):
            for var in range(nvar):
                offsets = []
                for w, _d, pz0, pz1, bands in _figure_parts(Figure(0, 0, 0, kind, var)):
                    tex = tx.draw_figure(
                        w, [(b0 - pz0, b1 - pz0, c) for b0, b1, c in bands], pz1 - pz0
                    )
                    if kind == "cart" and pz0 > 0.2:
                        tex = tx.mesh(tex)
                    cols.append(tex)
                    offsets.append(off)
                    off += tex.shape[1]
                self._figure_tex[(kind, var)] = offsets
        faces = Faces(
            np.asarray(a, np.float64),
            np.asarray(e, np.float64),
            np.asarray(n, np.float64),
            np.asarray(z0, np.float64),
            np.asarray(z1, np.float64),
            np.asarray(offs, np.int64),
            np.asarray(ncol, np.int64),
            np.asarray(full, bool),
        )
        # blur each face on its own so far-away texels never bleed into a neighbour's
        per_face = [tx.blur_levels(c, MIP_SIGMAS) for c in cols]
        atlas = np.stack([np.concatenate(lv, axis=1) for lv in zip(*per_face, strict=True)])
        return faces, np.ascontiguousarray(atlas, dtype=np.float32)

    def _atlas(self, rearranged: float) -> np.ndarray:
        if rearranged not in self._atlases:
            self._atlases[rearranged] = self._build_textures(rearranged)[1]
        return self._atlases[rearranged]

    def _figure_faces(self, figs: tuple[Figure, ...]) -> Faces:
        a, e, n, z0, z1, offs, ncol = [], [], [], [], [], [], []
        for fig in figs:
            parts = _figure_parts(fig)
            for (w, dep, pz0, pz1, _b), toff in zip(
                parts,
                self._figure_tex[
                    (fig.kind, fig.variant % (len(SHIRTS) if fig.kind == "shopper" else 1))
                ],
                strict=True,
            ):
                poly = _ccw(_box(fig.x, fig.y, w, dep, fig.yaw))
                for j in range(4):
                    pa, pb = poly[j], poly[(j + 1) % 4]
                    ex, ey = pb[0] - pa[0], pb[1] - pa[1]
                    ln = float(np.hypot(ex, ey))
                    a.append(pa)
                    e.append((ex, ey))
                    n.append((ey / ln, -ex / ln))
                    z0.append(pz0)
                    z1.append(pz1)
                    offs.append(toff)
                    ncol.append(max(1, int(np.ceil(w * tx.TPPM))))
        k = len(a)
        return Faces(
            np.asarray(a, np.float64).reshape(k, 2),
            np.asarray(e, np.float64).reshape(k, 2),
            np.asarray(n, np.float64).reshape(k, 2),
            np.asarray(z0, np.float64),
            np.asarray(z1, np.float64),
            np.asarray(offs, np.int64),
            np.asarray(ncol, np.int64),
            np.zeros(k, bool),
        )

    # --- rendering ---------------------------------------------------------------------------

    def check_pose(self, x: float, y: float, u: float, v: float) -> tuple[float, float]:
        """Validate a pose; returns the normalized heading. Raises ValueError inside an obstacle."""
        norm = float(np.hypot(u, v))
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError("heading (u, v) must be a non-zero vector")
        if not (0.0 < x < self.spec.width_m and 0.0 < y < self.spec.height_m):
            raise ValueError(f"pose ({x:.2f}, {y:.2f}) is outside the store")
        b = self._bbox
        cand = np.flatnonzero((b[:, 0] <= x) & (x <= b[:, 2]) & (b[:, 1] <= y) & (y <= b[:, 3]))
        from worker.sim.geometry import points_in_polygon

        for i in cand:
            ob = self.spec.obstacles[int(i)]
            if points_in_polygon(np.array([x]), np.array([y]), ob.polygon)[0]:
                raise ValueError(f"pose ({x:.2f}, {y:.2f}) is inside a {ob.kind}")
        return u / norm, v / norm

    def render(
        self, x: float, y: float, u: float, v: float, conditions: Conditions | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """RGB uint8 (H, W, 3) and z-depth float32 metres (H, W) seen from pose (x, y, u, v)."""
        cond = conditions or Conditions()
        u, v = self.check_pose(x, y, u, v)
        faces = self.faces
        atlas = self._atlas0 if cond.rearranged == 0 else self._atlas(cond.rearranged)
        if cond.occluders:
            faces = faces.concat(self._figure_faces(cond.occluders))
        img, depth = self._cast(x, y, u, v, faces, atlas)
        return self._post(img, depth, cond), depth

    def _cast(
        self, px: float, py: float, u: float, v: float, faces: Faces, atlas: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        W, H, k = self.W, self.H, self.k
        dx = u + self.xc * v  # ray directions with unit forward component: t is z-depth
        dy = v - self.xc * u
        relx = faces.a[:, 0] - px
        rely = faces.a[:, 1] - py
        ex, ey = faces.e[:, 0], faces.e[:, 1]
        denom = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
        front = (dx[:, None] * faces.n[None, :, 0] + dy[:, None] * faces.n[None, :, 1]) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (relx * ey - rely * ex)[None, :] / denom
            s = (relx[None, :] * dy[:, None] - rely[None, :] * dx[:, None]) / denom
        ok = front & (t > 1e-6) & (s >= 0) & (s <= 1)
        tt = np.where(ok, t, np.inf)
        nf = tt.shape[1]
        if nf > k:
            idx = np.argpartition(tt, k, axis=1)[:, :k]
        else:
            idx = np.broadcast_to(np.arange(nf), (W, nf)).copy()
        tk = np.take_along_axis(tt, idx, axis=1)
        order = np.argsort(tk, axis=1, kind="stable")
        idx = np.take_along_axis(idx, order, axis=1)
        # nearest floor-to-ceiling wall closes every column so planes never show through it
        wall_t = np.where(faces.full[None, :], tt, np.inf)
        widx = np.argmin(wall_t, axis=1)
        idx = np.concatenate([idx, widx[:, None]], axis=1)  # (W, L)
        tk = np.take_along_axis(tt, idx, axis=1)
        sk = np.take_along_axis(s, idx, axis=1)
        hit = np.isfinite(tk)
        tk_safe = np.where(hit, tk, 1.0)
        z0, z1 = faces.z0[idx], faces.z1[idx]
        # pixel row r sees height cam_h - yr[r] * t: covered iff (cam_h - z1)/t <= yr <= (cam_h - z0)/t
        lo = np.where(hit, (self.cam_h - z1) / tk_safe, np.inf).T  # (L, W)
        hi = np.where(hit, (self.cam_h - z0) / tk_safe, -np.inf).T
        yr = self.yr[:, None]
        layer = np.full((H, W), -1, np.int16)
        for j in range(idx.shape[1] - 1, -1, -1):
            cov = (yr >= lo[j][None, :]) & (yr <= hi[j][None, :])
            layer[cov] = j
        covered = layer >= 0
        lay = np.maximum(layer, 0)
        cols = np.broadcast_to(np.arange(W), (H, W))
        f_px = idx[cols, lay]
        t_px = tk_safe[cols, lay]
        s_px = sk[cols, lay]
        # planes (floor below the horizon, ceiling above) for uncovered pixels
        yrb = np.broadcast_to(yr, (H, W))
        with np.errstate(divide="ignore"):
            t_plane = np.where(yrb > 0, self.cam_h / yrb, (self.ceiling - self.cam_h) / -yrb)
        depth = np.where(covered, t_px, t_plane).astype(np.float32)
        foot = depth / self.f  # metres per pixel at that depth
        img = np.empty((H, W, 3), np.float32)
        # faces
        fz0, fz1 = faces.z0[f_px], faces.z1[f_px]
        z = self.cam_h - yrb * t_px
        row = np.clip(((fz1 - z) / (fz1 - fz0) * tx.TROWS).astype(np.int64), 0, tx.TROWS - 1)
        col = (
            np.clip((s_px * faces.ncol[f_px]).astype(np.int64), 0, faces.ncol[f_px] - 1)
            + faces.off[f_px]
        )
        lvl = (foot * tx.TPPM > 1.6).astype(np.int64) + (foot * tx.TPPM > 4.0)
        _nl, nr, nc, _ = atlas.shape
        flat = (lvl * (nr * nc) + row * nc + col)[covered]
        img[covered] = atlas.reshape(-1, 3)[flat]
        # planes
        pl = ~covered
        if pl.any():
            dxp = np.broadcast_to(dx[None, :], (H, W))[pl]
            dyp = np.broadcast_to(dy[None, :], (H, W))[pl]
            tp = t_plane[pl]
            wx = px + tp * dxp
            wy = py + tp * dyp
            floor = yrb[pl] > 0
            out = np.empty((int(pl.sum()), 3), np.float32)
            for sel, tex, shape, ppm in (
                (floor, self._floor, self._floor_shape, FLOOR_PPM),
                (~floor, self._ceil, self._ceil_shape, CEIL_PPM),
            ):
                if not sel.any():
                    continue
                hh, ww = shape
                c = np.clip((wx[sel] * ppm).astype(np.int64), 0, ww - 1)
                r = np.clip(((self.spec.height_m - wy[sel]) * ppm).astype(np.int64), 0, hh - 1)
                fp = foot[pl][sel] * ppm
                lv = (fp > 1.6).astype(np.int64) + (fp > 4.0)
                out[sel] = tex.reshape(-1, 3)[lv * (hh * ww) + r * ww + c]
            img[pl] = out
        img *= (1.0 / (1.0 + 0.02 * depth))[..., None]
        return img, depth

    def _post(self, img: np.ndarray, depth: np.ndarray, c: Conditions) -> np.ndarray:
        img = img * self._vignette
        img *= np.asarray(c.white_balance, np.float32) * np.float32(c.exposure)
        # turning smears horizontally by f * omega * exposure_time pixels
        k_turn = round(abs(c.turn_rate_rps) * self.f * c.exposure_time_s)
        if k_turn >= 2:
            img = cv2.blur(img, (k_turn, 1), borderType=cv2.BORDER_REPLICATE)
        # driving forward: a zoom blur, a blend of slightly magnified copies
        zoom = c.speed_mps * c.exposure_time_s / 2.5
        if zoom * self.W / 2 >= 1.0:
            acc = img.copy()
            taps = 3
            for i in range(1, taps):
                sc = 1.0 + zoom * i / (taps - 1)
                m = np.array(
                    [[sc, 0, (1 - sc) * self.W / 2], [0, sc, (1 - sc) * self.H / 2]], np.float32
                )
                acc += cv2.warpAffine(
                    img,
                    m,
                    (self.W, self.H),
                    flags=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE,
                )
            img = acc / taps
        if c.noise_sigma > 0:
            rng = np.random.default_rng(c.seed)
            img = img + rng.standard_normal(img.shape, dtype=np.float32) * np.float32(c.noise_sigma)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if c.jpeg_quality is not None:
            _ok, buf = cv2.imencode(
                ".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(c.jpeg_quality)]
            )
            dec = cv2.imdecode(buf, cv2.IMREAD_COLOR)
            assert dec is not None
            out = dec[..., ::-1].copy()
        return out
