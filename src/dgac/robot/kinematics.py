"""Forward and inverse kinematics of the humanoid, in a private PyBullet client.

The kinematic model lives in its own DIRECT physics client and is only ever posed
with ``resetJointState``-style teleports, never simulated, so querying it cannot
disturb an environment's simulation. It serves the scripted teacher and the
reachability analysis that fixed the environment's fruit region.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np

from dgac.errors import DgacError
from dgac.robot.bullet import direct_client
from dgac.robot.urdf import (
    FINGERTIP_LINK,
    JOINT_LIMITS,
    JOINT_NAMES,
    NUM_JOINTS,
    REST_POSITIONS,
    RIGHT_ARM_CHAIN,
    robot_urdf_path,
)

# Damping of PyBullet's damped-least-squares IK: joints outside the chain get a huge
# value so the solver leaves them where they are (we also overwrite them afterwards).
_FREE_DAMPING = 0.01
_HELD_DAMPING = 1e6


@dataclass(frozen=True)
class IKSolution:
    """The result of :meth:`RobotKinematics.inverse_kinematics`.

    Attributes:
        positions: All 53 joint positions (rad), in ``JOINT_NAMES`` order.
        error: Distance (m) between the fingertip at ``positions`` and the target.
    """

    positions: np.ndarray
    error: float


def load_robot(client: Any, urdf_path: Path | None = None, *, self_collision: bool = False) -> int:
    """Load the humanoid into a PyBullet client with a fixed base and the URDF's inertias.

    Args:
        client: A ``BulletClient``.
        urdf_path: The URDF; defaults to :func:`~dgac.robot.urdf.robot_urdf_path`.
        self_collision: Whether links of the robot collide with each other.

    Returns:
        The body id.
    """
    # Without URDF_USE_INERTIA_FROM_FILE PyBullet recomputes inertias from the
    # collision shapes, which the fingertip frame and the eyes do not have.
    flags = client.URDF_USE_INERTIA_FROM_FILE
    if self_collision:
        flags |= client.URDF_USE_SELF_COLLISION | client.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
    path = urdf_path if urdf_path is not None else robot_urdf_path()
    return int(client.loadURDF(str(path), basePosition=(0, 0, 0), useFixedBase=True, flags=flags))


def joint_indices(client: Any, body: int) -> tuple[tuple[int, ...], int]:
    """Map the model's joints to PyBullet indices.

    Args:
        client: A ``BulletClient`` holding the body.
        body: The humanoid's body id.

    Returns:
        ``(indices, tip)``: the PyBullet joint indices of ``JOINT_NAMES`` in that order,
        and the link index of ``right_index_tip``.
    """
    by_joint: dict[str, int] = {}
    tip = -1
    for index in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, index)
        by_joint[info[1].decode()] = index
        if info[12].decode() == FINGERTIP_LINK:
            tip = index
    missing = [name for name in JOINT_NAMES if name not in by_joint]
    if missing or tip < 0:
        raise DgacError(
            f"the loaded URDF is not the dgac humanoid (missing {missing or FINGERTIP_LINK}); delete the cached file"
        )
    return tuple(by_joint[name] for name in JOINT_NAMES), tip


class RobotKinematics:
    """Kinematic queries on the humanoid, in a DIRECT client of its own.

    Args:
        urdf_path: The URDF; defaults to the cached generated model.
    """

    def __init__(self, *, urdf_path: Path | None = None) -> None:
        self._client = direct_client()
        self.body = load_robot(self._client, urdf_path)
        self.joint_indices, self.tip_link = joint_indices(self._client, self.body)
        self.lower = np.array([low for low, _ in JOINT_LIMITS])
        self.upper = np.array([high for _, high in JOINT_LIMITS])
        self.rest = np.array(REST_POSITIONS)

    def close(self) -> None:
        """Disconnect the private client (idempotent)."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None  # type: ignore[assignment]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def chain_indices(self, chain: tuple[str, ...] = RIGHT_ARM_CHAIN) -> np.ndarray:
        """Positions of ``chain``'s joints in ``JOINT_NAMES`` order."""
        unknown = [name for name in chain if name not in JOINT_NAMES]
        if unknown:
            raise DgacError(f"unknown joint names {unknown}; see dgac.robot.JOINT_NAMES")
        return np.array([JOINT_NAMES.index(name) for name in chain])

    def set_positions(self, positions: np.ndarray) -> None:
        """Pose the kinematic model (53 angles in ``JOINT_NAMES`` order)."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (NUM_JOINTS,):
            raise DgacError(f"expected {NUM_JOINTS} joint positions, got shape {positions.shape}")
        self._client.resetJointStatesMultiDof(self.body, list(self.joint_indices), [[q] for q in positions])

    def fingertip_position(self, positions: np.ndarray) -> np.ndarray:
        """World position (m) of ``right_index_tip`` for the given joint angles."""
        self.set_positions(positions)
        state = self._client.getLinkState(self.body, self.tip_link, computeForwardKinematics=True)
        return np.array(state[4])

    def inverse_kinematics(
        self,
        target: np.ndarray,
        initial: np.ndarray | None = None,
        *,
        chain: tuple[str, ...] = RIGHT_ARM_CHAIN,
        max_rounds: int = 10,
        tolerance: float = 1e-3,
    ) -> IKSolution:
        """Joint angles that put the fingertip at ``target``, moving only ``chain``.

        Each round poses the model, runs PyBullet's ``calculateInverseKinematics``
        (damped least squares) with the joints outside ``chain`` damped still, keeps
        the chain's angles clipped to their limits and re-measures the error.

        Args:
            target: World position (m).
            initial: Starting angles (53); the rest pose by default. Joints outside
                ``chain`` keep these values.
            chain: Joints the solver may move.
            max_rounds: Rounds of IK at most.
            tolerance: Stop once the fingertip is this close (m).

        Returns:
            The best solution found.
        """
        target = np.asarray(target, dtype=np.float64)
        q = (self.rest if initial is None else np.asarray(initial, dtype=np.float64)).copy()
        idx = self.chain_indices(chain)
        damping = np.full(NUM_JOINTS, _HELD_DAMPING)
        damping[idx] = _FREE_DAMPING
        best = IKSolution(q.copy(), float(np.linalg.norm(self.fingertip_position(q) - target)))
        for _ in range(max_rounds):
            if best.error < tolerance:
                break
            self.set_positions(q)
            solution = self._client.calculateInverseKinematics(
                self.body,
                self.tip_link,
                target.tolist(),
                jointDamping=damping.tolist(),
                maxNumIterations=20,
                residualThreshold=tolerance / 10,
            )
            q[idx] = np.clip(np.asarray(solution)[idx], self.lower[idx], self.upper[idx])
            error = float(np.linalg.norm(self.fingertip_position(q) - target))
            if error < best.error:
                best = IKSolution(q.copy(), error)
        return best

    def sample_fingertip_positions(
        self, num: int, rng: np.random.Generator, *, chain: tuple[str, ...] = RIGHT_ARM_CHAIN
    ) -> np.ndarray:
        """Fingertip positions of ``num`` random poses, ``chain`` uniform within its limits.

        Args:
            num: Number of samples.
            rng: Random generator.
            chain: The joints to randomise; the others stay at rest.

        Returns:
            An array of shape ``(num, 3)``.
        """
        idx = self.chain_indices(chain)
        points = np.empty((num, 3))
        q = self.rest.copy()
        for i in range(num):
            q[idx] = rng.uniform(self.lower[idx], self.upper[idx])
            points[i] = self.fingertip_position(q)
        return points


def box_points(low: np.ndarray, high: np.ndarray, *, num_random: int, rng: np.random.Generator) -> np.ndarray:
    """The 8 corners, the centre and ``num_random`` uniform points of a box, shape ``(9 + n, 3)``."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    corners = np.array([[(high if (k >> axis) & 1 else low)[axis] for axis in range(3)] for k in range(8)])
    return np.concatenate([corners, ((low + high) / 2)[None], rng.uniform(low, high, size=(num_random, 3))])


def reach_errors(kinematics: RobotKinematics, points: np.ndarray) -> np.ndarray:
    """IK error (m) for each point, solving from the rest pose with the right arm."""
    return np.array([kinematics.inverse_kinematics(point, tolerance=1e-3).error for point in points])
