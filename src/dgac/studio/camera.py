"""The live view's camera: world points to pixels and back, and hand moves as the person sees them.

The reaching env renders from a fixed camera (``InMoovReachEnv.render``: eye
``CAMERA_EYE`` looking at ``CAMERA_TARGET``, vertical field of view 45 degrees).
:class:`ViewCamera` is the same pinhole camera in numpy, so the page can draw the
hand's target where it is and a click on the image can become a point in the world:
the click's ray meets the vertical plane through the current target that faces the
camera, so a click moves the target across the screen and keeps its depth (the two
depth keys change that); :meth:`ViewCamera.hits` tells whether a click's ray passes
through a ball (the fruit), whose centre the session then takes as the target.
tests/studio/test_camera.py checks the model against the renderer's own image (the
fruit's projected centre is fruit-coloured).
"""

from __future__ import annotations

import math

import numpy as np

from dgac.errors import DgacError

CAMERA_EYE = (1.55, -1.25, 1.6)
"""The render camera's position (m), as in ``InMoovReachEnv.render``."""
CAMERA_TARGET = (0.1, -0.1, 1.1)
"""The point it looks at (m)."""
CAMERA_FOV_DEG = 45.0
"""Vertical field of view (degrees)."""

MOVES = ("left", "right", "up", "down", "far", "near")
"""The hand moves the page sends: across the screen, up and down, into and out of it."""


class ViewCamera:
    """The env's render camera for images of ``width`` x ``height`` pixels.

    Args:
        width: Image width (pixels).
        height: Image height (pixels).
    """

    def __init__(self, width: int, height: int) -> None:
        if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
            raise DgacError(f"image size must be two positive integers, got {width!r} x {height!r}")
        self.width, self.height = width, height
        self.eye = np.array(CAMERA_EYE, dtype=np.float64)
        forward = np.array(CAMERA_TARGET) - self.eye
        self.forward = forward / np.linalg.norm(forward)
        right = np.cross(self.forward, (0.0, 0.0, 1.0))
        self.right = right / np.linalg.norm(right)
        self.up = np.cross(self.right, self.forward)
        self._tan_y = math.tan(math.radians(CAMERA_FOV_DEG) / 2)
        self._tan_x = self._tan_y * width / height
        # Depth moves stay horizontal: into the screen along the ground, not down into the floor.
        ground = self.forward * (1.0, 1.0, 0.0)
        self.depth = ground / np.linalg.norm(ground)

    def project(self, point: np.ndarray) -> tuple[float, float] | None:
        """Pixel coordinates ``(u, v)`` (from the top-left corner) of a world point, None behind the camera."""
        rel = np.asarray(point, dtype=np.float64) - self.eye
        z = float(rel @ self.forward)
        if z <= 1e-6:
            return None
        x = float(rel @ self.right) / (z * self._tan_x)
        y = float(rel @ self.up) / (z * self._tan_y)
        return (x + 1.0) * self.width / 2, (1.0 - y) * self.height / 2

    def ray(self, u: float, v: float) -> np.ndarray:
        """The unit direction from the eye through pixel position ``(u, v)``."""
        x = 2.0 * u / self.width - 1.0
        y = 1.0 - 2.0 * v / self.height
        direction = self.forward + x * self._tan_x * self.right + y * self._tan_y * self.up
        return direction / np.linalg.norm(direction)

    def point_at(self, u: float, v: float, through: np.ndarray) -> np.ndarray:
        """Where pixel ``(u, v)``'s ray meets the vertical plane through ``through`` that faces the camera."""
        for name, value, limit in (("u", u, self.width), ("v", v, self.height)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 <= value <= limit):
                raise DgacError(f"pointer {name} must be a number from 0 to {limit} (image pixels), got {value!r}")
        direction = self.ray(float(u), float(v))
        facing = float(direction @ self.depth)
        # The plane's normal is horizontal and the camera looks down a little, so every
        # ray of the image meets it in front of the eye.
        distance = float((np.asarray(through, dtype=np.float64) - self.eye) @ self.depth) / facing
        return self.eye + distance * direction

    def hits(self, u: float, v: float, centre: np.ndarray, radius: float) -> bool:
        """Whether pixel ``(u, v)``'s ray passes within ``radius`` of ``centre``, in front of the eye."""
        direction = self.ray(float(u), float(v))
        rel = np.asarray(centre, dtype=np.float64) - self.eye
        along = float(rel @ direction)
        return along > 0 and float(np.linalg.norm(rel - along * direction)) <= radius

    def move(self, name: str) -> np.ndarray:
        """The unit world direction of hand move ``name`` (one of :data:`MOVES`)."""
        directions = {
            "left": -self.right * (1.0, 1.0, 0.0),
            "right": self.right * (1.0, 1.0, 0.0),
            "up": np.array([0.0, 0.0, 1.0]),
            "down": np.array([0.0, 0.0, -1.0]),
            "far": self.depth,
            "near": -self.depth,
        }
        if name not in directions:
            raise DgacError(f"unknown hand move {name!r}; the moves are {', '.join(MOVES)}")
        direction = directions[name]
        return direction / np.linalg.norm(direction)
