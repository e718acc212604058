"""The paper's humanoid reaching task: bring the right index fingertip to a fruit.

:class:`InMoovReachEnv` simulates the generated 53-joint humanoid
(:mod:`dgac.robot.urdf`) in PyBullet. The state is the 53 joint angles plus the
fruit's position (with ``observe_fingertip``, also the vector from the fingertip
to the fruit), the action is a 53-dimensional change of the joints' position
targets, and the reward is minus the fingertip-to-fruit distance in metres.
``dgac/InMoovReach-v1`` and ``dgac/InMoovReachMoving-v1`` observe the fingertip;
``-v0`` are the same tasks without it.
:class:`InMoovReachMovingEnv` moves the fruit along a smooth path during the
episode. Neither ends an episode by itself unless ``terminate_on_success`` is set;
the horizon comes from Gymnasium's ``max_episode_steps`` (200 at registration).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dgac.errors import DgacError
from dgac.robot.bullet import direct_client
from dgac.robot.kinematics import joint_indices, load_robot
from dgac.robot.urdf import JOINT_LIMITS, JOINT_SPECS, NUM_JOINTS, REST_POSITIONS

# The fruit's region, an axis-aligned box in front of the right shoulder (which is at
# (0, -0.22, 1.40)). Obtained with dgac.robot.kinematics on the model itself:
# RobotKinematics.sample_fingertip_positions over 20,000 uniform random poses of the
# five right-arm joints (shoulder flexion and abduction, upper-arm rotation, elbow,
# wrist; everything else at rest) gave the fingertip's reachable cloud; we took a box
# in its front part and checked with reach_errors (inverse kinematics from the rest
# pose) that its corners, centre and 200 uniform points (box_points) are all reached
# to within 1 mm, and that the same box grown by 5 cm on every side is still reached
# to within 3.2 cm (so the box sits well inside the reachable set).
# tests/envs/test_inmoov.py re-checks the box the same way.
FRUIT_BOX_LOW: tuple[float, float, float] = (0.30, -0.40, 1.05)
FRUIT_BOX_HIGH: tuple[float, float, float] = (0.50, -0.05, 1.40)
FRUIT_RADIUS = 0.04
SUCCESS_DISTANCE = 0.03
GRAVITY = -9.81


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise DgacError(f"{name} must be a positive number, got {value!r}")


def reach_ball(client: Any, body: int, tip_link: int) -> tuple[np.ndarray, float]:
    """A ball that holds the link ``tip_link``'s frame origin in every pose of a fixed-base robot.

    Walks the links from the base to ``tip_link``. The first moving joint's child
    frame sits on that joint, whose place never changes (everything above it is
    fixed): the ball's centre. A revolute or fixed joint keeps its child frame at a
    fixed offset from its parent's frame, so the distance between consecutive frames
    on the path is the same in every pose, and their sum bounds how far the tip can
    be from the centre (the triangle inequality): the radius, plus 1 mm for rounding.

    Args:
        client: A ``BulletClient`` holding the body.
        body: The robot's body id (loaded with ``useFixedBase=True``).
        tip_link: The link index of the tip.

    Returns:
        ``(centre, radius)``: world position (m) and radius (m).
    """
    path = [tip_link]
    while (parent := int(client.getJointInfo(body, path[-1])[16])) >= 0:
        path.append(parent)
    path.reverse()  # base side first
    types = [int(client.getJointInfo(body, link)[2]) for link in path]
    if any(kind not in (client.JOINT_REVOLUTE, client.JOINT_FIXED) for kind in types):
        raise DgacError("observe_fingertip needs a robot whose joints are all revolute or fixed; this model has others")
    moving = [i for i, kind in enumerate(types) if kind == client.JOINT_REVOLUTE]
    first = moving[0] if moving else len(path) - 1
    frames = np.array(
        [client.getLinkState(body, link, computeForwardKinematics=True)[4] for link in path[first:]]
    )
    radius = float(np.sum(np.linalg.norm(np.diff(frames, axis=0), axis=1))) + 1e-3
    return frames[0].copy(), radius


class InMoovReachEnv(gym.Env[np.ndarray, np.ndarray]):
    """Reach a fruit with the right index fingertip of a 53-joint humanoid.

    Observation (float32, 56 values, or 59 with ``observe_fingertip``), in this order:

    * ``[0:53]``: the 53 joint angles (rad) in ``JOINT_NAMES`` order, clipped to the
      joint limits (which the soft limit constraints can overshoot by a hair);
      bounds: the joint limits.
    * ``[53:56]``: the fruit's centre in world coordinates (m); bounds: the fruit box.
    * ``[56:59]`` (``observe_fingertip`` only): fruit minus fingertip, the
      ``right_index_tip`` frame's world position (:meth:`fingertip_position`), in
      world coordinates (m), as a robot computes it from its joint angles by forward
      kinematics; bounds: the fruit box minus every point the fingertip can reach
      (:attr:`reach_centre`, :attr:`reach_radius`).

    Every part is taken after the step (after the fruit moved, for the moving
    variant), like the reward. Action (float32, 53 values in
    ``[-1, 1]``): each value times ``max_joint_delta`` is added to that joint's
    position target, which is clipped to the joint's limits and tracked by
    PyBullet's position motors for ``frame_skip`` simulation steps. Reward: minus the
    distance (m) between the ``right_index_tip`` frame and the fruit's centre after
    the step. ``info`` holds ``distance`` and ``is_success`` (distance below
    ``success_distance``).

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (software renderer, no GPU).
        max_joint_delta: Largest change of a joint target per env step (rad).
        sim_hz: Physics rate (Hz).
        frame_skip: Physics steps per env step.
        solver_iterations: PyBullet constraint-solver iterations per physics step.
        position_gain: Position gain of PyBullet's position motors.
        success_distance: Distance (m) under which the step counts as a success.
        terminate_on_success: End the episode (``terminated``) on success.
        self_collision: Let the robot's links collide with each other (slower).
        render_width: Width of rendered images (pixels).
        render_height: Height of rendered images (pixels).
        urdf_path: The robot model; defaults to the cached generated URDF.
        observe_fingertip: Append fruit minus fingertip (3 values) to the
            observation; the ``-v1`` ids set it.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 60}

    def __init__(
        self,
        *,
        render_mode: str | None = None,
        max_joint_delta: float = 0.05,
        sim_hz: float = 240.0,
        frame_skip: int = 4,
        solver_iterations: int = 10,
        position_gain: float = 0.1,
        success_distance: float = SUCCESS_DISTANCE,
        terminate_on_success: bool = False,
        self_collision: bool = False,
        render_width: int = 320,
        render_height: int = 240,
        urdf_path: Path | None = None,
        observe_fingertip: bool = False,
    ) -> None:
        if not isinstance(observe_fingertip, bool):
            raise DgacError(f"observe_fingertip must be True or False, got {observe_fingertip!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DgacError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, value in (
            ("max_joint_delta", max_joint_delta),
            ("sim_hz", sim_hz),
            ("position_gain", position_gain),
            ("success_distance", success_distance),
        ):
            _check_positive(name, value)
        for name, count in (
            ("frame_skip", frame_skip),
            ("solver_iterations", solver_iterations),
            ("render_width", render_width),
            ("render_height", render_height),
        ):
            if not isinstance(count, int) or isinstance(count, bool) or count < 1:
                raise DgacError(f"{name} must be a positive integer, got {count!r}")
        self.render_mode = render_mode
        self.max_joint_delta = float(max_joint_delta)
        self.frame_skip = frame_skip
        self.dt = frame_skip / float(sim_hz)
        self.position_gain = float(position_gain)
        self.success_distance = float(success_distance)
        self.terminate_on_success = terminate_on_success
        self.render_width, self.render_height = render_width, render_height
        # An instance copy, so that render_fps follows this instance's own timing.
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self.dt))}

        self.lower = np.array([low for low, _ in JOINT_LIMITS])
        self.upper = np.array([high for _, high in JOINT_LIMITS])
        self.rest = np.array(REST_POSITIONS)
        self.forces = np.array([spec.effort for spec in JOINT_SPECS])
        self.fruit_low = np.array(FRUIT_BOX_LOW)
        self.fruit_high = np.array(FRUIT_BOX_HIGH)
        self.observe_fingertip = observe_fingertip
        self.action_space = gym.spaces.Box(-1.0, 1.0, (NUM_JOINTS,), np.float32)

        # One physics client per instance, so that vectorised copies never share state.
        self.client: Any = direct_client()
        self.client.setTimeStep(1.0 / float(sim_hz))
        self.client.setGravity(0.0, 0.0, GRAVITY)
        self.client.setPhysicsEngineParameter(numSolverIterations=solver_iterations)
        self.urdf_path = urdf_path
        self.robot = load_robot(self.client, urdf_path, self_collision=self_collision)
        self.joint_indices, self.tip_link = joint_indices(self.client, self.robot)
        self._joint_list = list(self.joint_indices)
        low, high = [self.lower, self.fruit_low], [self.upper, self.fruit_high]
        self.reach_centre: np.ndarray | None = None
        """Centre (m) of a ball holding every fingertip position (``observe_fingertip`` only; :func:`reach_ball`)."""
        self.reach_radius: float | None = None
        """Radius (m) of that ball (``observe_fingertip`` only)."""
        if observe_fingertip:
            try:
                self.reach_centre, self.reach_radius = reach_ball(self.client, self.robot, self.tip_link)
            except DgacError:
                self.close()
                raise
            # fruit - tip with the fruit anywhere in its box and the tip anywhere in the reach ball.
            low.append(self.fruit_low - self.reach_centre - self.reach_radius)
            high.append(self.fruit_high - self.reach_centre + self.reach_radius)
        self.observation_space = gym.spaces.Box(
            low=np.concatenate(low).astype(np.float32), high=np.concatenate(high).astype(np.float32), dtype=np.float32
        )
        visual = self.client.createVisualShape(
            self.client.GEOM_SPHERE, radius=FRUIT_RADIUS, rgbaColor=(0.85, 0.12, 0.10, 1.0)
        )
        # Visual only (no collision shape, no mass): the fruit is a target, not an obstacle.
        self.fruit = self.client.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=visual, basePosition=self.fruit_low.tolist()
        )
        self._targets = self.rest.copy()
        self._fruit_position = (self.fruit_low + self.fruit_high) / 2
        self._needs_reset = True

    # -- state ---------------------------------------------------------------

    @property
    def joint_targets(self) -> np.ndarray:
        """The current position targets of the 53 joints (a copy, rad)."""
        return self._targets.copy()

    @property
    def fruit_position(self) -> np.ndarray:
        """The fruit's centre in world coordinates (a copy, m)."""
        return self._fruit_position.copy()

    def joint_positions(self) -> np.ndarray:
        """The 53 joint angles as simulated (rad, not clipped)."""
        return np.array([state[0] for state in self.client.getJointStates(self.robot, self._joint_list)])

    def fingertip_position(self) -> np.ndarray:
        """World position (m) of the ``right_index_tip`` frame."""
        return np.array(self.client.getLinkState(self.robot, self.tip_link, computeForwardKinematics=True)[4])

    def _observation(self) -> np.ndarray:
        parts = [np.clip(self.joint_positions(), self.lower, self.upper), self._fruit_position]
        if self.observe_fingertip:
            parts.append(self._fruit_position - self.fingertip_position())
        return np.concatenate(parts).astype(np.float32)

    def _place_fruit(self, position: np.ndarray) -> None:
        self._fruit_position = np.asarray(position, dtype=np.float64).copy()
        self.client.resetBasePositionAndOrientation(self.fruit, self._fruit_position.tolist(), (0.0, 0.0, 0.0, 1.0))

    def _apply_targets(self) -> None:
        self.client.setJointMotorControlArray(
            self.robot,
            self._joint_list,
            self.client.POSITION_CONTROL,
            targetPositions=self._targets.tolist(),
            forces=self.forces.tolist(),
            positionGains=[self.position_gain] * NUM_JOINTS,
        )

    def _reward_info(self) -> tuple[float, dict[str, Any]]:
        distance = float(np.linalg.norm(self.fingertip_position() - self._fruit_position))
        return -distance, {"distance": distance, "is_success": distance < self.success_distance}

    # -- fruit hooks (overridden by the moving variant) ------------------------

    def _start_fruit(self, position: np.ndarray | None) -> np.ndarray:
        """The fruit's position at reset: ``position`` if given, else uniform in the box."""
        if position is None:
            return self.np_random.uniform(self.fruit_low, self.fruit_high)
        return position

    def _advance_fruit(self) -> None:
        """Move the fruit after each env step (the static fruit stays put)."""

    # -- gymnasium API ---------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the robot in its rest pose and the fruit at a random (or given) place.

        Args:
            seed: Seeds ``self.np_random`` (the only randomness used).
            options: ``{"fruit_position": (x, y, z)}`` places the fruit there; it
                must lie inside the fruit box.

        Returns:
            The first observation and ``info`` (``distance``, ``is_success``).
        """
        super().reset(seed=seed)
        if self.client is None:
            raise DgacError("the environment is closed; create a new one")
        position = None
        if options and options.get("fruit_position") is not None:
            position = np.asarray(options["fruit_position"], dtype=np.float64)
            if position.shape != (3,) or not np.all((position >= self.fruit_low) & (position <= self.fruit_high)):
                raise DgacError(
                    f"fruit_position must be an (x, y, z) inside {FRUIT_BOX_LOW}..{FRUIT_BOX_HIGH}, got {options['fruit_position']!r}"
                )
        # Teleporting is for resets only; steps move the joints with the motors.
        for index, angle in zip(self._joint_list, self.rest, strict=True):
            self.client.resetJointState(self.robot, index, float(angle), 0.0)
        self._targets = self.rest.copy()
        self._apply_targets()
        self._place_fruit(self._start_fruit(position))
        self._needs_reset = False
        _, info = self._reward_info()
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Shift the joint targets by ``action * max_joint_delta`` and simulate ``frame_skip`` steps.

        Args:
            action: 53 values; values outside ``[-1, 1]`` are clipped.

        Returns:
            ``(observation, reward, terminated, truncated, info)``; ``truncated`` is
            always False (the time limit is the ``TimeLimit`` wrapper's).
        """
        if self._needs_reset or self.client is None:
            raise DgacError("call reset() before step() (and do not step a closed environment)")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (NUM_JOINTS,) or not np.all(np.isfinite(action)):
            raise DgacError(f"action must be {NUM_JOINTS} finite numbers, got shape {action.shape}")
        self._targets = np.clip(
            self._targets + np.clip(action, -1.0, 1.0) * self.max_joint_delta, self.lower, self.upper
        )
        self._apply_targets()
        for _ in range(self.frame_skip):
            self.client.stepSimulation()
        self._advance_fruit()
        reward, info = self._reward_info()
        terminated = bool(self.terminate_on_success and info["is_success"])
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """An ``(H, W, 3)`` uint8 image from the front-right side, or None without ``rgb_array``."""
        if self.render_mode != "rgb_array":
            return None
        if self.client is None:
            raise DgacError("the environment is closed; create a new one")
        view = self.client.computeViewMatrix(
            cameraEyePosition=(1.55, -1.25, 1.6), cameraTargetPosition=(0.1, -0.1, 1.1), cameraUpVector=(0, 0, 1)
        )
        projection = self.client.computeProjectionMatrixFOV(
            fov=45.0, aspect=self.render_width / self.render_height, nearVal=0.1, farVal=10.0
        )
        _, _, rgba, _, _ = self.client.getCameraImage(
            self.render_width,
            self.render_height,
            viewMatrix=view,
            projectionMatrix=projection,
            renderer=self.client.ER_TINY_RENDERER,
            shadow=0,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(self.render_height, self.render_width, 4)
        return np.ascontiguousarray(image[:, :, :3])

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if getattr(self, "client", None) is not None:
            self.client.disconnect()
            self.client = None


class InMoovReachMovingEnv(InMoovReachEnv):
    """:class:`InMoovReachEnv` with a fruit that moves smoothly inside the fruit box.

    Each coordinate follows ``centre + half_size * sin(phase + rate * t)`` with a
    phase drawn uniformly at reset and a rate drawn so that the fruit's speed never
    exceeds ``fruit_speed``; the path is smooth and never leaves the box.

    Args:
        fruit_speed: Upper bound on the fruit's speed (m/s).
        **kwargs: Keyword arguments of :class:`InMoovReachEnv`.
    """

    def __init__(self, *, fruit_speed: float = 0.1, **kwargs: Any) -> None:
        _check_positive("fruit_speed", fruit_speed)
        super().__init__(**kwargs)
        self.fruit_speed = float(fruit_speed)
        self._centre = (self.fruit_low + self.fruit_high) / 2
        self._half = (self.fruit_high - self.fruit_low) / 2
        self._phase = np.zeros(3)
        self._rate = np.zeros(3)
        self._time = 0.0

    def _start_fruit(self, position: np.ndarray | None) -> np.ndarray:
        # Rates in [0.5, 1] of the bound keep each axis's speed under fruit_speed / sqrt(3),
        # hence the speed under fruit_speed; distinct rates make the path wander in 3-D.
        self._rate = self.fruit_speed * self.np_random.uniform(0.5, 1.0, 3) / (math.sqrt(3) * self._half)
        if position is None:
            self._phase = self.np_random.uniform(0.0, 2 * math.pi, 3)
        else:
            self._phase = np.arcsin(np.clip((position - self._centre) / self._half, -1.0, 1.0))
        self._time = 0.0
        return self._path(0.0)

    def _path(self, time: float) -> np.ndarray:
        return self._centre + self._half * np.sin(self._phase + self._rate * time)

    def _advance_fruit(self) -> None:
        self._time += self.dt
        # Clip against float rounding so the observation never leaves its box.
        self._place_fruit(np.clip(self._path(self._time), self.fruit_low, self.fruit_high))
