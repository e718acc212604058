"""The humanoid robot: a generated URDF, its kinematics and a scripted reaching teacher.

``dgac.robot.urdf`` writes a primitive-shape humanoid with the InMoov joint layout
(53 revolute joints); ``dgac.robot.kinematics`` does forward and inverse kinematics
on it in a private PyBullet client; ``dgac.robot.teacher`` drives
:class:`dgac.envs.inmoov.InMoovReachEnv` to the fruit with inverse kinematics.
"""

from __future__ import annotations

from dgac.robot.urdf import (
    FINGERTIP_LINK,
    JOINT_LIMITS,
    JOINT_NAMES,
    JOINT_SPECS,
    NUM_JOINTS,
    REST_POSITIONS,
    RIGHT_ARM_CHAIN,
    JointSpec,
    humanoid_urdf,
    robot_urdf_path,
    write_humanoid_urdf,
)

__all__ = [
    "FINGERTIP_LINK",
    "JOINT_LIMITS",
    "JOINT_NAMES",
    "JOINT_SPECS",
    "NUM_JOINTS",
    "REST_POSITIONS",
    "RIGHT_ARM_CHAIN",
    "JointSpec",
    "humanoid_urdf",
    "robot_urdf_path",
    "write_humanoid_urdf",
]
