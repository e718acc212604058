"""A scripted expert for the reaching task: inverse kinematics plus the env's action scaling.

:class:`IKReachTeacher` records demonstrations for :class:`dgac.envs.inmoov.InMoovReachEnv`
(and its moving-fruit variant): at each step it solves the right arm's inverse
kinematics for the fruit and steers the joint targets there as fast as the
environment allows, while every other joint goes back to its rest target.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Self

import numpy as np

from dgac.errors import DgacError
from dgac.robot.kinematics import RobotKinematics
from dgac.robot.urdf import NUM_JOINTS, RIGHT_ARM_CHAIN

if TYPE_CHECKING:
    from dgac.envs.inmoov import InMoovReachEnv


class IKReachTeacher:
    """Map an observation of the reaching env to an action that moves the fingertip to the fruit.

    The teacher reads two things: the fruit's position from the observation (its
    last three values) and the environment's current joint *targets*
    (``env.joint_targets``), which the observation does not contain. It solves
    PyBullet's inverse kinematics for ``chain`` from those targets in a private
    kinematic copy of the robot (so the simulation is never touched), keeps every
    other joint at its rest target, and returns the action that moves the targets
    toward that pose: ``(desired - targets) / env.max_joint_delta``, times ``gain``,
    clipped to ``[-1, 1]``.

    Args:
        env: The environment (wrappers are looked through with ``.unwrapped``).
        chain: Joints the inverse kinematics may move.
        gain: Fraction of the remaining joint error to close per step (before clipping).
        ik_rounds: Rounds of inverse kinematics per call.
    """

    def __init__(
        self,
        env: Any,
        *,
        chain: tuple[str, ...] = RIGHT_ARM_CHAIN,
        gain: float = 1.0,
        ik_rounds: int = 5,
    ) -> None:
        base = getattr(env, "unwrapped", env)
        if not all(hasattr(base, name) for name in ("joint_targets", "max_joint_delta", "rest")):
            raise DgacError(f"IKReachTeacher needs an InMoovReachEnv, got {type(base).__name__}")
        if not gain > 0:
            raise DgacError(f"gain must be positive, got {gain!r}")
        if not (isinstance(ik_rounds, int) and ik_rounds >= 1):
            raise DgacError(f"ik_rounds must be a positive integer, got {ik_rounds!r}")
        self.env: InMoovReachEnv = base
        self.chain = chain
        self.gain = float(gain)
        self.ik_rounds = ik_rounds
        self.kinematics = RobotKinematics(urdf_path=getattr(base, "urdf_path", None))
        self._chain_idx = self.kinematics.chain_indices(chain)

    def desired_positions(self, fruit: np.ndarray) -> np.ndarray:
        """The 53 joint targets the teacher heads for: rest pose, with ``chain`` solved for ``fruit``."""
        start = self.env.rest.copy()
        # Start the search from where the arm is heading, so successive solutions stay
        # on one branch and the teacher does not dither between IK solutions.
        start[self._chain_idx] = self.env.joint_targets[self._chain_idx]
        solution = self.kinematics.inverse_kinematics(fruit, start, chain=self.chain, max_rounds=self.ik_rounds)
        return solution.positions

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (float32, 53 values in ``[-1, 1]``) for this observation."""
        observation = np.asarray(observation, dtype=np.float64)
        if observation.shape != (NUM_JOINTS + 3,):
            raise DgacError(f"expected an observation of {NUM_JOINTS + 3} values, got shape {observation.shape}")
        desired = self.desired_positions(observation[NUM_JOINTS:])
        step = (desired - self.env.joint_targets) / self.env.max_joint_delta
        return np.clip(self.gain * step, -1.0, 1.0).astype(np.float32)

    def close(self) -> None:
        """Release the private kinematics client."""
        self.kinematics.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
