"""The live view's camera model agrees with the env's renderer, and clicks keep the target's depth."""

from __future__ import annotations

import numpy as np
import pytest

from dgac.errors import DgacError
from dgac.experiments.runs.evaluation import make_env
from dgac.studio.camera import MOVES, ViewCamera


def test_the_fruit_projects_onto_fruit_coloured_pixels() -> None:
    camera = ViewCamera(320, 240)
    env = make_env("dgac/InMoovReach-v1", render_mode="rgb_array")
    try:
        for seed in range(5):
            env.reset(seed=seed)
            image = env.render()
            u, v = camera.project(env.unwrapped.fruit_position)
            red, green, blue = (int(c) for c in image[int(v), int(u)])
            # The fruit is (0.85, 0.12, 0.10) red; the robot and the floor are grey or blue.
            assert red > 3 * green and red > 3 * blue, (seed, u, v, (red, green, blue))
    finally:
        env.close()


@pytest.mark.parametrize(("u", "v"), [(0, 0), (160, 120), (319.5, 12.25), (320, 240), (40, 200)])
def test_a_click_lands_on_its_pixel_at_the_depth_of_the_target(u: float, v: float) -> None:
    camera = ViewCamera(320, 240)
    through = np.array([0.4, -0.2, 1.2])
    point = camera.point_at(u, v, through)
    assert camera.project(point) == pytest.approx((u, v), abs=1e-9)
    assert (point - camera.eye) @ camera.depth == pytest.approx((through - camera.eye) @ camera.depth)


def test_moves_are_screen_relative_and_depth_is_horizontal() -> None:
    camera = ViewCamera(320, 240)
    np.testing.assert_allclose(camera.move("up"), [0, 0, 1])
    np.testing.assert_allclose(camera.move("left"), -camera.move("right"))
    np.testing.assert_allclose(camera.move("far"), -camera.move("near"))
    assert camera.move("far")[2] == 0 and camera.move("right")[2] == 0
    for name in MOVES:
        assert np.linalg.norm(camera.move(name)) == pytest.approx(1.0)
    start = np.array([0.4, -0.2, 1.2])
    # Moving right moves the projection right, up moves it up, far keeps it near the same pixel column.
    assert camera.project(start + 0.05 * camera.move("right"))[0] > camera.project(start)[0]
    assert camera.project(start + 0.05 * camera.move("up"))[1] < camera.project(start)[1]
    with pytest.raises(DgacError, match="unknown hand move 'jump'"):
        camera.move("jump")


def test_a_ray_hits_a_ball_it_passes_within_the_radius_of() -> None:
    camera = ViewCamera(320, 240)
    centre = np.array([0.0, -0.1, 1.1])
    u, v = camera.project(centre)
    assert camera.hits(u, v, centre, 0.04)
    # 0.039 m and 0.041 m from the centre, across the view at the ball's depth.
    for offset, hit in ((0.039, True), (0.041, False)):
        edge = camera.project(centre + offset * camera.right)
        assert camera.hits(*edge, centre, 0.04) is hit
    # A ball behind the eye is not hit, even on the line of the ray.
    behind = camera.eye - 0.5 * camera.ray(u, v)
    assert not camera.hits(u, v, behind, 0.04)


@pytest.mark.parametrize(("u", "v"), [(-1, 0), (0, 241), (float("nan"), 3), ("1", 2), (None, 0)])
def test_pointer_outside_the_image_is_refused(u: object, v: object) -> None:
    with pytest.raises(DgacError, match="pointer"):
        ViewCamera(320, 240).point_at(u, v, np.zeros(3))  # type: ignore[arg-type]
