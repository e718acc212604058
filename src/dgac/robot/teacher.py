"""Scripted and steered experts for the reaching task: inverse kinematics plus the env's action scaling.

:class:`IKTeacher` is the one IK-following core: given a point for the fingertip,
it solves the right arm's inverse kinematics from the observed joint angles and
steers the joints there, while every other joint goes back to its rest pose. Its
variants differ only in *which* point they follow (the :meth:`IKTeacher._goal`
hook): :class:`IKReachTeacher` follows the fruit read from the observation;
:class:`dgac.robot.teleop.Teleoperator` follows a target a person moves with the
keyboard.

Every variant records with injected action noise (:class:`ActionNoise`, DART:
Laskey et al. 2017, "DART: Noise Injection for Robust Imitation Learning"): the
environment executes the teacher's action plus Gaussian noise while the
recording keeps the teacher's own action. A noiseless teacher's episodes all run
from the rest pose straight to the goal, so they never show what to do a little
off that path, and a policy fitted to them has no reason to steer back when its
own small errors put it there (measured in docs/teach-closely.md, "The robot").
A person steering the target is no exception: their hand follows the same IK
core, so a noiseless recording of it shows the same single path.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Self

import gymnasium as gym
import numpy as np

from dgac.errors import DgacError
from dgac.robot.kinematics import RobotKinematics
from dgac.robot.urdf import NUM_JOINTS, RIGHT_ARM_CHAIN

if TYPE_CHECKING:
    from dgac.envs.inmoov import InMoovReachEnv

ACTION_NOISE = 0.3
"""Std of the noise an :class:`IKTeacher` recording adds to the executed actions, as a share of half the action range.

Measured on the static reach (docs/teach-closely.md, "The robot"): ``dgac
pretrain``'s defaults on 100 episodes recorded at 0.3 succeeded on 18 of 20
unseen reset seeds, on 100 noiseless episodes on none."""

OBSERVATION_SHAPES: tuple[tuple[int], ...] = ((NUM_JOINTS + 3,), (NUM_JOINTS + 6,))
"""The reaching observations a teacher reads: joint angles and fruit (``-v0``), plus fruit minus fingertip (``-v1``)."""

NOISE_SEED_KEY = 0x0DA47
"""Mixed into each reset seed for the noise, so the noise draws are not the env's own (the fruit's)."""


class ActionNoise(gym.ActionWrapper):
    """Execute each action plus Gaussian noise, clipped to the action bounds (the caller keeps its own action).

    The noise of an episode reset with seed ``s`` is drawn from
    ``numpy.random.default_rng((s, NOISE_SEED_KEY))``, so a seeded recording is
    the same every time; a reset without a seed continues the current stream.

    Args:
        env: An environment with a bounded ``Box`` action space.
        std: Noise std as a share of half of each dimension's range (0: none).
    """

    def __init__(self, env: gym.Env, std: float) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or not np.all(np.isfinite(space.low) & np.isfinite(space.high)):
            raise DgacError(f"action noise needs a bounded Box action space, got {space}")
        self.std = check_action_noise(std)
        self._half = (space.high.astype(np.float64) - space.low.astype(np.float64)) / 2
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self.reseed(seed)
        return super().reset(seed=seed, options=options)

    def reseed(self, seed: int) -> None:
        """Start the noise stream of an episode reset with ``seed`` (for an env reset by someone else)."""
        self._rng = np.random.default_rng((seed, NOISE_SEED_KEY))

    def action(self, action: np.ndarray) -> np.ndarray:
        space = self.action_space
        noisy = np.asarray(action, dtype=np.float64) + self.std * self._half * self._rng.standard_normal(space.shape)
        return np.clip(noisy, space.low, space.high).astype(space.dtype)


def check_action_noise(action_noise: Any) -> float:
    """``action_noise`` as a float if it is a finite number of 0 or more, else a one-line DgacError."""
    if isinstance(action_noise, bool) or not (
        isinstance(action_noise, (int, float)) and math.isfinite(action_noise) and action_noise >= 0
    ):
        raise DgacError(f"action_noise must be a number of 0 or more, got {action_noise!r}")
    return float(action_noise)


def with_action_noise(env: Any, action_noise: float) -> Any:
    """``env`` executing its actions with :class:`ActionNoise` of std ``action_noise`` (``env`` itself at 0)."""
    return ActionNoise(env, action_noise) if check_action_noise(action_noise) > 0 else env


def reach_env(env: Any, who: str) -> InMoovReachEnv:
    """``env.unwrapped`` if it is a reaching env (it has joint targets), else a one-line DgacError."""
    base = getattr(env, "unwrapped", env)
    if not all(hasattr(base, name) for name in ("joint_targets", "max_joint_delta", "rest")):
        spec = getattr(getattr(env, "spec", None), "id", None)
        raise DgacError(
            f"{who} needs a robot reaching env (dgac/InMoovReach-v1 or dgac/InMoovReachMoving-v1, or their -v0), "
            f"got {spec or type(base).__name__}"
        )
    return base


class IKTeacher:
    """Map an observation of the reaching env to an action that moves the fingertip to a goal point.

    The goal comes from :meth:`_goal` (subclasses say which point). The teacher
    solves PyBullet's inverse kinematics for ``chain`` from the joint angles the
    observation holds, in a private kinematic copy of the robot (so the simulation
    is never touched), keeps every other joint at its rest pose, and returns the
    action that moves the joints toward that pose:
    ``gain * (desired - angles) / env.max_joint_delta``, clipped to ``[-1, 1]``.

    The action is a function of the observation alone, so that a policy that sees
    the same observation can learn it: steering from the env's joint *targets*
    (which the observation does not hold, and which the angles lag by up to two
    steps of ``max_joint_delta`` while the arm moves) made the recorded action
    depend on a state the imitating policy never sees. Because the targets
    accumulate the actions, steering the angles is an integral controller, which
    also removes the motors' steady sag under gravity.

    Recorded through :meth:`recording_env`, the env executes the teacher's actions
    with :class:`ActionNoise` of std ``action_noise`` while the recording keeps the
    clean ones; anywhere else (rendering, evaluation, the live view's teacher) it
    acts without noise.

    Args:
        env: The environment (wrappers are looked through with ``.unwrapped``).
        action_noise: Std of the noise the recording env adds (share of half the action range; 0: none).
        chain: Joints the inverse kinematics may move.
        gain: Fraction of the remaining joint error to close per step (before
            clipping). 0.5: the angles lag the targets, so closing all of it each
            step overshoots (measured over reset seeds 0-19 of the static reach:
            gain 0.5 ended all 20 episodes within 1 mm, gain 1 19 of 20 within 3 cm).
        ik_rounds: Rounds of inverse kinematics per call.
    """

    name = "ik-core"
    """The teacher's registered name (``dgac record --teacher NAME``)."""

    def __init__(
        self,
        env: Any,
        *,
        action_noise: float = ACTION_NOISE,
        chain: tuple[str, ...] = RIGHT_ARM_CHAIN,
        gain: float = 0.5,
        ik_rounds: int = 5,
    ) -> None:
        self.action_noise = check_action_noise(action_noise)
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

    def desired_positions(self, point: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """The 53 joint angles the teacher heads for: rest pose, with ``chain`` solved for ``point``.

        Args:
            point: Where the fingertip should go (world xyz, m).
            angles: The current joint angles (the observation's first 53 values).
        """
        start = self.env.rest.copy()
        # Start the search from where the arm is, so successive solutions stay on
        # one branch and the teacher does not dither between IK solutions.
        start[self._chain_idx] = angles[self._chain_idx]
        solution = self.kinematics.inverse_kinematics(point, start, chain=self.chain, max_rounds=self.ik_rounds)
        return solution.positions

    def action_toward(self, point: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """The action (float32, 53 values in ``[-1, 1]``) that steers the fingertip from ``angles`` toward ``point``."""
        angles = np.asarray(angles, dtype=np.float64)
        desired = self.desired_positions(np.asarray(point, dtype=np.float64), angles)
        step = (desired - angles) / self.env.max_joint_delta
        return np.clip(self.gain * step, -1.0, 1.0).astype(np.float32)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (float32, 53 values in ``[-1, 1]``) for this observation.

        Args:
            observation: The reaching env's observation: 53 joint angles, the fruit's
                xyz, and (``-v1``) fruit minus fingertip, which the teacher does not
                need: it solves the kinematics from the angles itself.
        """
        observation = np.asarray(observation, dtype=np.float64)
        if observation.shape not in OBSERVATION_SHAPES:
            raise DgacError(
                f"expected a reaching observation of {' or '.join(str(s[0]) for s in OBSERVATION_SHAPES)} values, "
                f"got shape {observation.shape}"
            )
        return self.action_toward(self._goal(observation), observation[:NUM_JOINTS])

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        """Where the fingertip should go, given a validated observation (world xyz, m)."""
        raise NotImplementedError

    def wrap(self, env: Any) -> Any:
        """The environment to run this teacher in: ``env`` itself unless the teacher needs episode events."""
        return env

    def recording_env(self, env: Any) -> Any:
        """:meth:`wrap`'s environment executing actions with :class:`ActionNoise` (without it at ``action_noise`` 0)."""
        return with_action_noise(self.wrap(env), self.action_noise)

    @property
    def stop_requested(self) -> bool:
        """Whether the teacher asked to stop recording after the current episode (a script never does)."""
        return False

    @property
    def metadata(self) -> dict[str, object]:
        """Facts about this teacher to store with its recordings (``teacher``: its name; ``action_noise``)."""
        return {"teacher": self.name, "action_noise": self.action_noise}

    def close(self) -> None:
        """Release the private kinematics client."""
        self.kinematics.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class IKReachTeacher(IKTeacher):
    """The scripted expert (registered as ``ik``): follow the fruit, the observation's values 53 to 55.

    Args:
        env: The environment (wrappers are looked through with ``.unwrapped``).
        **options: ``action_noise``, ``chain``, ``gain``, ``ik_rounds`` of :class:`IKTeacher`.
    """

    name = "ik"

    def _goal(self, observation: np.ndarray) -> np.ndarray:
        return observation[NUM_JOINTS : NUM_JOINTS + 3]
