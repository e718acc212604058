"""Scripted and steered experts for the reaching task: inverse kinematics plus the env's action scaling.

:class:`IKTeacher` is the one IK-following core: given a point for the fingertip,
it solves the right arm's inverse kinematics and steers the environment's joint
targets there as fast as the environment allows, while every other joint goes
back to its rest target. Its variants differ only in *which* point they follow
(the :meth:`IKTeacher._goal` hook): :class:`IKReachTeacher` follows the fruit
read from the observation; :class:`dgac.robot.teleop.Teleoperator` follows a
target a person moves with the keyboard.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Self

import numpy as np

from dgac.errors import DgacError
from dgac.robot.kinematics import RobotKinematics
from dgac.robot.urdf import NUM_JOINTS, RIGHT_ARM_CHAIN

if TYPE_CHECKING:
    from dgac.envs.inmoov import InMoovReachEnv


def reach_env(env: Any, who: str) -> InMoovReachEnv:
    """``env.unwrapped`` if it is a reaching env (it has joint targets), else a one-line DgacError."""
    base = getattr(env, "unwrapped", env)
    if not all(hasattr(base, name) for name in ("joint_targets", "max_joint_delta", "rest")):
        spec = getattr(getattr(env, "spec", None), "id", None)
        raise DgacError(
            f"{who} needs a robot reaching env (dgac/InMoovReach-v0 or dgac/InMoovReachMoving-v0), "
            f"got {spec or type(base).__name__}"
        )
    return base


class IKTeacher:
    """Map an observation of the reaching env to an action that moves the fingertip to a goal point.

    The goal comes from :meth:`_goal` (subclasses say which point). The teacher reads
    the environment's current joint *targets* (``env.joint_targets``), which the
    observation does not contain, solves PyBullet's inverse kinematics for ``chain``
    from those targets in a private kinematic copy of the robot (so the simulation
    is never touched), keeps every other joint at its rest target, and returns the
    action that moves the targets toward that pose:
    ``(desired - targets) / env.max_joint_delta``, times ``gain``, clipped to ``[-1, 1]``.

    Args:
        env: The environment (wrappers are looked through with ``.unwrapped``).
        chain: Joints the inverse kinematics may move.
        gain: Fraction of the remaining joint error to close per step (before clipping).
        ik_rounds: Rounds of inverse kinematics per call.
    """

    name = "ik-core"
    """The teacher's registered name (``dgac record --teacher NAME``)."""

    def __init__(
        self,
        env: Any,
        *,
        chain: tuple[str, ...] = RIGHT_ARM_CHAIN,
        gain: float = 1.0,
        ik_rounds: int = 5,
    ) -> None:
        base = reach_env(env, type(self).__name__)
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

    def desired_positions(self, point: np.ndarray) -> np.ndarray:
        """The 53 joint targets the teacher heads for: rest pose, with ``chain`` solved for ``point``."""
        start = self.env.rest.copy()
        # Start the search from where the arm is heading, so successive solutions stay
        # on one branch and the teacher does not dither between IK solutions.
        start[self._chain_idx] = self.env.joint_targets[self._chain_idx]
        solution = self.kinematics.inverse_kinematics(point, start, chain=self.chain, max_rounds=self.ik_rounds)
        return solution.positions

    def action_toward(self, point: np.ndarray) -> np.ndarray:
        """The action (float32, 53 values in ``[-1, 1]``) that steers the fingertip toward ``point``."""
        desired = self.desired_positions(np.asarray(point, dtype=np.float64))
        step = (desired - self.env.joint_targets) / self.env.max_joint_delta
        return np.clip(self.gain * step, -1.0, 1.0).astype(np.float32)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (float32, 53 values in ``[-1, 1]``) for this observation."""
        observation = np.asarray(observation, dtype=np.float64)
        if observation.shape != (NUM_JOINTS + 3,):
            raise DgacError(f"expected an observation of {NUM_JOINTS + 3} values, got shape {observation.shape}")
        return self.action_toward(self._goal(observation))

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        """Where the fingertip should go, given a validated observation (world xyz, m)."""
        raise NotImplementedError

    def wrap(self, env: Any) -> Any:
        """The environment to record this teacher in: ``env`` itself unless the teacher needs episode events."""
        return env

    @property
    def stop_requested(self) -> bool:
        """Whether the teacher asked to stop recording after the current episode (a script never does)."""
        return False

    @property
    def metadata(self) -> dict[str, object]:
        """Facts about this teacher to store with its recordings (``teacher``: its name)."""
        return {"teacher": self.name}

    def close(self) -> None:
        """Release the private kinematics client."""
        self.kinematics.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class IKReachTeacher(IKTeacher):
    """The scripted expert (registered as ``ik``): follow the fruit, the observation's last three values.

    Args:
        env: The environment (wrappers are looked through with ``.unwrapped``).
        chain: Joints the inverse kinematics may move.
        gain: Fraction of the remaining joint error to close per step (before clipping).
        ik_rounds: Rounds of inverse kinematics per call.
    """

    name = "ik"

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        return observation[NUM_JOINTS:]
