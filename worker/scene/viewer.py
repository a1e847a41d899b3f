"""A viser 3D scene of one session: shelves as boxes, zones on the floor, the trajectory, and
camera frustums showing the (face-blurred) frames. Started by the API on demand:

    python -m worker.scene.viewer --store store.json --trajectory s.parquet --frames DIR --port 8123
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import click
import cv2
import numpy as np
import pyarrow.parquet as pq

from backend.domain.spec import StoreSpec

CAMERA_HEIGHT_M = 1.0
HFOV_DEG = 90.0


def _rgb(hex_color: str) -> tuple[int, int, int]:
    h = hex_color.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def _yaw_wxyz(u: float, v: float) -> tuple[float, float, float, float]:
    """Quaternion turning a camera (looking along +z, y down) to look along (u, v, 0), z up."""
    # Camera axes in the world: forward f=(u,v,0), right r=(v,-u,0), down d=(0,0,-1).
    rot = np.array([[v, 0.0, u], [-u, 0.0, v], [0.0, -1.0, 0.0]])  # columns: x=r, y=d, z=f
    w = np.sqrt(max(1e-12, 1.0 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2.0
    x = (rot[2, 1] - rot[1, 2]) / (4 * w)
    y = (rot[0, 2] - rot[2, 0]) / (4 * w)
    z = (rot[1, 0] - rot[0, 1]) / (4 * w)
    return float(w), float(x), float(y), float(z)


def _angle(
    eye: tuple[float, float, float], f: tuple[float, float, float], fn: float, x: float, y: float
) -> float:
    """Angle between the view direction f (length fn) and the ray from eye to floor point (x, y)."""
    r = (x - eye[0], y - eye[1], -eye[2])
    rn = math.sqrt(sum(c * c for c in r))
    cos = sum(a * b for a, b in zip(r, f, strict=True)) / (rn * fn)
    return math.acos(max(-1.0, min(1.0, cos)))


def framing_camera(
    width_m: float, height_m: float, fov_deg: float = 75.0, elevation_deg: float = 60.0
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera that shows the whole floor at once: in front of and above the store (negative
    y), looking down at its centre at `elevation_deg`, moved back until every floor corner is
    inside the field of view with a margin (so nobody starts a metre from the first frustum)."""
    cx, cy = width_m / 2, height_m / 2
    elev = math.radians(elevation_deg)
    limit = math.radians(fov_deg / 2 - 4.0)
    corners = [(0.0, 0.0), (width_m, 0.0), (0.0, height_m), (width_m, height_m)]
    dist = max(width_m, height_m) / 2
    while True:
        eye = (cx, cy - dist * math.cos(elev), dist * math.sin(elev))
        f = (cx - eye[0], cy - eye[1], -eye[2])
        fn = math.sqrt(sum(c * c for c in f))

        if all(_angle(eye, f, fn, x, y) <= limit for x, y in corners) or dist > 1e4:
            return eye, (cx, cy, 0.0)
        dist *= 1.1


def build_scene(
    server, spec: StoreSpec, trajectory: Path, frames_dir: Path | None, max_frustums: int = 60
) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """Populate a viser server's scene; returns what was added (for tests and logs)."""
    scene = server.scene
    scene.add_grid(
        "/floor",
        width=spec.width_m,
        height=spec.height_m,
        cell_size=1.0,
        position=(spec.width_m / 2, spec.height_m / 2, 0.0),
    )
    n_boxes = 0
    for i, ob in enumerate(spec.obstacles):
        pts = np.asarray(ob.polygon, float)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        size = np.maximum(hi - lo, 0.05)
        color = (120, 120, 130) if ob.kind == "wall" else (196, 164, 120)
        scene.add_box(
            f"/shelves/{i}",
            color=color,
            dimensions=(size[0], size[1], ob.height_m),
            position=(*(lo + size / 2), ob.height_m / 2),
        )
        n_boxes += 1
    for z in spec.zones:
        poly = np.asarray(z.polygon, float)
        verts = np.c_[poly, np.full(len(poly), 0.01)]
        faces = np.array([[0, k, k + 1] for k in range(1, len(poly) - 1)], np.uint32)
        scene.add_mesh_simple(
            f"/zones/{z.id}",
            verts.astype(np.float32),
            faces,
            color=_rgb(z.color),
            opacity=0.35,
            side="double",
        )
        c = poly.mean(axis=0)
        scene.add_label(f"/zones/{z.id}/label", z.name, position=(c[0], c[1], 0.05))
    t = pq.read_table(trajectory, columns=["frame_index", "x", "y", "u", "v"]).to_pandas()
    xyz = np.c_[t["x"].to_numpy(), t["y"].to_numpy(), np.full(len(t), 0.05)].astype(np.float32)
    if len(xyz) > 1:
        seg = np.stack([xyz[:-1], xyz[1:]], axis=1)
        scene.add_line_segments("/trajectory", seg, colors=(230, 60, 40), thickness=0.06)
    index = {}
    if frames_dir is not None and (frames_dir / "index.json").is_file():
        index = {f["frame_index"]: f for f in json.loads((frames_dir / "index.json").read_text())}
    n_frustums = 0
    if len(t):
        step = max(1, len(t) // max_frustums)
        for row in t.iloc[::step].itertuples():
            img = None
            if row.frame_index in index and frames_dir is not None:
                bgr = cv2.imread(str(frames_dir / f"{row.frame_index:07d}.jpg"))
                img = None if bgr is None else cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            aspect = (img.shape[1] / img.shape[0]) if img is not None else 4 / 3
            vfov = 2 * np.arctan(np.tan(np.radians(HFOV_DEG) / 2) / aspect)
            scene.add_camera_frustum(
                f"/cameras/{row.frame_index}",
                fov=float(vfov),
                aspect=float(aspect),
                scale=0.4,
                image=img,
                wxyz=_yaw_wxyz(row.u, row.v),
                position=(row.x, row.y, CAMERA_HEIGHT_M),
                color=(40, 90, 200),
            )
            n_frustums += 1
    return {"shelves": n_boxes, "zones": len(spec.zones), "points": len(t), "frustums": n_frustums}


@click.command()
@click.option("--store", "store_json", type=click.Path(exists=True, path_type=Path), required=True)
@click.option("--trajectory", type=click.Path(exists=True, path_type=Path), required=True)
@click.option("--frames", type=click.Path(path_type=Path), default=None)
@click.option("--host", default="127.0.0.1")
@click.option("--port", type=int, required=True)
@click.option(
    "--idle-exit", type=float, default=600.0, help="Exit after this many seconds without a viewer."
)
def main(
    store_json: Path, trajectory: Path, frames: Path | None, host: str, port: int, idle_exit: float
) -> None:
    """Serve the 3D scene until nobody has watched it for --idle-exit seconds."""
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.scene.set_up_direction("+z")
    spec = StoreSpec.load(store_json)
    position, look_at = framing_camera(spec.width_m, spec.height_m)
    server.initial_camera.position = position
    server.initial_camera.look_at = look_at
    stats = build_scene(server, spec, trajectory, frames)
    click.echo(json.dumps({"ready": True, **stats}), err=True)
    last_seen = time.monotonic()
    while True:
        time.sleep(2.0)
        if server.get_clients():
            last_seen = time.monotonic()
        elif time.monotonic() - last_seen > idle_exit:
            server.stop()
            return


if __name__ == "__main__":
    main()
