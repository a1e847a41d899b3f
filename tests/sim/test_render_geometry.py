"""The renderer's geometry is exact: depth is the distance to the shelf face the ray hits."""

from __future__ import annotations

import numpy as np
import pytest

from worker.sim import store as st
from worker.sim.render import Conditions, Figure, Renderer


def _first_face_along(spec, x, y, u, v):
    """Independent check: nearest obstacle edge (height above the camera) along the ray."""
    best = np.inf
    for ob in spec.obstacles:
        if ob.height_m < spec.camera_height_m:
            continue
        p = ob.polygon
        for i in range(len(p)):
            (ax, ay), (bx, by) = p[i], p[(i + 1) % len(p)]
            ex, ey = bx - ax, by - ay
            den = u * ey - v * ex
            if abs(den) < 1e-12:
                continue
            t = ((ax - x) * ey - (ay - y) * ex) / den
            s = ((ax - x) * v - (ay - y) * u) / den
            if t > 0 and 0 <= s <= 1:
                best = min(best, t)
    return best


def test_depth_at_centre_is_the_distance_to_the_facing_shelf(renderer: Renderer) -> None:
    # a cart in aisle 1 looking across the aisle: the right gondola face is at x = 11 + 2.7
    x = st.aisle_centre_x(0)
    _rgb, depth = renderer.render(x, 8.0, 1.0, 0.0)
    face_x = st.GONDOLA_X0 + st.PITCH
    assert depth[120, 160] == pytest.approx(face_x - x, abs=1e-5)


@pytest.mark.parametrize(
    "pose",
    [
        (12.8, 8.0, 0.0, 1.0),
        (5.0, 12.0, 0.96, 0.28),
        (20.0, 4.5, -0.8, 0.6),
        (32.0, 18.0, -0.7, -0.7),
        (8.0, 3.6, 0.6, -0.8),
    ],
)
def test_central_ray_depth_matches_an_independent_ray_cast(renderer: Renderer, pose) -> None:
    x, y, u, v = pose
    n = np.hypot(u, v)
    u, v = u / n, v / n
    _rgb, depth = renderer.render(x, y, u, v)
    # the central pixel (odd image size) looks exactly along the heading, at camera height
    expected = _first_face_along(renderer.spec, x, y, u, v)
    assert np.isfinite(expected)
    assert depth[120, 160] == pytest.approx(expected, rel=1e-6)


def test_floor_depth_follows_the_ground_plane(renderer: Renderer) -> None:
    _rgb, depth = renderer.render(12.8, 5.2, 0.0, 1.0)  # looking down a 7 m aisle
    row = 240
    yr = (row + 0.5 - 241 / 2) / renderer.f
    assert depth[row, 160] == pytest.approx(renderer.cam_h / yr, rel=1e-6)


def test_a_pose_inside_a_shelf_is_rejected(renderer: Renderer) -> None:
    with pytest.raises(ValueError, match="inside a shelf"):
        renderer.render(st.GONDOLA_X0 + 0.3, 8.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="outside"):
        renderer.render(-1.0, 8.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="non-zero"):
        renderer.render(12.8, 8.0, 0.0, 0.0)


def test_the_same_pose_renders_the_same_image(renderer: Renderer) -> None:
    c = Conditions(noise_sigma=3.0, exposure=1.2, seed=5, speed_mps=1.0, turn_rate_rps=0.5)
    a, da = renderer.render(12.8, 8.0, 0.0, 1.0, c)
    b, db = renderer.render(12.8, 8.0, 0.0, 1.0, c)
    assert a.dtype == np.uint8 and a.shape == (241, 321, 3)
    assert np.array_equal(a, b) and np.array_equal(da, db)
    other = Renderer(renderer.spec, 321, 241)
    assert np.array_equal(other.render(12.8, 8.0, 0.0, 1.0, c)[0], a)


def test_heading_changes_the_view_at_one_spot(renderer: Renderer) -> None:
    a, _ = renderer.render(12.8, 8.0, 0.0, 1.0)
    b, _ = renderer.render(12.8, 8.0, 1.0, 0.0)
    assert np.mean(np.abs(a.astype(float) - b.astype(float))) > 20


def test_an_occluder_in_front_is_nearer_than_the_shelf(renderer: Renderer) -> None:
    _rgb, free = renderer.render(12.8, 6.0, 0.0, 1.0)
    _rgb, occ = renderer.render(
        12.8, 6.0, 0.0, 1.0, Conditions(occluders=(Figure(12.8, 8.0, 0.0, "shopper"),))
    )
    # the shopper's 0.26 m deep body faces the camera 2 m ahead
    assert occ[120, 160] == pytest.approx(2.0 - 0.13, abs=1e-6)
    assert free[120, 160] > 5.0


def test_rearranged_shelves_change_facings_not_geometry(renderer: Renderer) -> None:
    a, da = renderer.render(12.8, 8.0, 1.0, 0.0)
    b, db = renderer.render(12.8, 8.0, 1.0, 0.0, Conditions(rearranged=0.35))
    changed = np.mean(np.any(a != b, axis=2))
    assert 0.03 < changed < 0.9
    assert np.array_equal(da, db)


def test_render_bench_times_the_post_effects_it_names_and_a_fair_naive_loop() -> None:
    """`egocart bench render` renders with noise, motion blur and JPEG (it ran clean frames
    while saying otherwise), and its naive loop still draws the ray caster's image."""
    from click.testing import CliRunner

    from worker.sim.bench import POSES, POST_EFFECTS, bench_render, r_pose, render_naive

    assert POST_EFFECTS.noise_sigma > 0 and POST_EFFECTS.jpeg_quality is not None
    assert POST_EFFECTS.speed_mps > 0 and POST_EFFECTS.turn_rate_rps > 0
    small = Renderer(st.build_demo_store(), 48, 36)
    clean, _ = small.render(*POSES[2])
    post, _ = small.render(*POSES[2], POST_EFFECTS)
    plain, _ = small.render(*POSES[2], Conditions(noise_sigma=POST_EFFECTS.noise_sigma, seed=0))
    assert np.abs(post.astype(int) - clean).mean() > np.abs(plain.astype(int) - clean).mean()
    img_n, dep_n = render_naive(small, *POSES[2])
    img_v, dep_v = small._cast(*r_pose(POSES[2]), small.faces, small._atlas0)
    np.testing.assert_allclose(dep_n, dep_v, atol=1e-3)
    assert np.mean(np.all(np.abs(img_n - img_v) < 0.5, axis=2)) > 0.99
    res = CliRunner().invoke(
        bench_render,
        ["--frames", "2", "--naive-frames", "1", "--width", "48", "--height", "36", "--no-pin"],
    )
    assert res.exit_code == 0, res.output
    assert "noise, blur, JPEG" in res.output and "pixels identical" in res.output
