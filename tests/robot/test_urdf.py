"""The generated humanoid URDF: joint layout, limits, inertias, determinism, PyBullet loading, caching."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from dgac.robot import urdf
from dgac.robot.kinematics import RobotKinematics, joint_indices, load_robot


@pytest.fixture(scope="module")
def tree() -> ET.Element:
    return ET.fromstring(urdf.humanoid_urdf())


def test_joint_layout_is_inmoovs() -> None:
    assert len(urdf.JOINT_NAMES) == urdf.NUM_JOINTS == 53
    assert len(set(urdf.JOINT_NAMES)) == 53
    groups = Counter(spec.group for spec in urdf.JOINT_SPECS)
    assert groups == {"torso": 2, "head": 3, "jaw": 1, "eyes": 3, "right_arm": 22, "left_arm": 22}
    for side in ("right", "left"):
        arm = [
            name.removeprefix(f"{side}_")
            for name in urdf.JOINT_NAMES
            if name.startswith(f"{side}_") and "eye" not in name
        ]
        per_part = Counter(name.split("_")[0] for name in arm)
        assert per_part["thumb"] == 3 and per_part["index"] == 3 and per_part["middle"] == 3
        assert per_part["ring"] == 4 and per_part["pinky"] == 4
        assert {
            "shoulder_flexion",
            "shoulder_abduction",
            "upper_arm_rotation",
            "elbow_flexion",
            "wrist_rotation",
        } <= set(arm)
    assert all(name in urdf.JOINT_NAMES for name in urdf.RIGHT_ARM_CHAIN)


def test_limits_and_rest_pose_are_valid() -> None:
    assert len(urdf.JOINT_LIMITS) == len(urdf.REST_POSITIONS) == 53
    for spec in urdf.JOINT_SPECS:
        assert -np.pi <= spec.lower < spec.upper <= np.pi, spec
        assert spec.lower <= spec.rest <= spec.upper, spec
        assert spec.effort > 0 and spec.velocity > 0, spec


def test_text_is_deterministic_and_joint_order_matches(tree: ET.Element) -> None:
    assert urdf.humanoid_urdf() == urdf.humanoid_urdf()
    revolute = [joint for joint in tree.iter("joint") if joint.get("type") == "revolute"]
    fixed = [joint for joint in tree.iter("joint") if joint.get("type") == "fixed"]
    assert tuple(joint.get("name") for joint in revolute) == urdf.JOINT_NAMES
    assert [joint.find("child").get("link") for joint in fixed] == [urdf.FINGERTIP_LINK]  # type: ignore[union-attr]
    for joint, (lower, upper) in zip(revolute, urdf.JOINT_LIMITS, strict=True):
        limit = joint.find("limit")
        assert limit is not None
        assert float(limit.get("lower")) == pytest.approx(lower) and float(limit.get("upper")) == pytest.approx(upper)


def test_every_link_has_a_physical_inertial(tree: ET.Element) -> None:
    links = list(tree.iter("link"))
    assert len({link.get("name") for link in links}) == len(links) == 55  # base + 53 moving + fingertip
    for link in links:
        inertial = link.find("inertial")
        assert inertial is not None, link.get("name")
        assert float(inertial.find("mass").get("value")) > 0, link.get("name")  # type: ignore[union-attr]
        attrs = inertial.find("inertia").attrib  # type: ignore[union-attr]
        moments = np.array(
            [
                [float(attrs["ixx"]), float(attrs["ixy"]), float(attrs["ixz"])],
                [float(attrs["ixy"]), float(attrs["iyy"]), float(attrs["iyz"])],
                [float(attrs["ixz"]), float(attrs["iyz"]), float(attrs["izz"])],
            ]
        )
        assert np.all(np.linalg.eigvalsh(moments) > 0), link.get("name")
        ixx, iyy, izz = np.diag(moments)
        # The triangle inequality holds for every real rigid body.
        assert ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy, link.get("name")
    tip = next(link for link in links if link.get("name") == urdf.FINGERTIP_LINK)
    assert float(tip.find("inertial/mass").get("value")) < 0.01  # type: ignore[union-attr]


def test_pybullet_loads_53_revolute_joints_and_the_fingertip(tmp_path: Path) -> None:
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = load_robot(client, urdf.write_humanoid_urdf(tmp_path / "robot.urdf"))
        infos = [client.getJointInfo(body, j) for j in range(client.getNumJoints(body))]
        revolute = [info for info in infos if info[2] == pybullet.JOINT_REVOLUTE]
        assert len(infos) == 54 and len(revolute) == 53
        assert tuple(info[1].decode() for info in revolute) == urdf.JOINT_NAMES
        for info, (lower, upper) in zip(revolute, urdf.JOINT_LIMITS, strict=True):
            assert info[8] == pytest.approx(lower) and info[9] == pytest.approx(upper)
        _, tip = joint_indices(client, body)
        assert infos[tip][12].decode() == urdf.FINGERTIP_LINK and infos[tip][2] == pybullet.JOINT_FIXED
        masses = [client.getDynamicsInfo(body, j)[0] for j in range(len(infos))]
        assert all(mass > 0 for mass in masses)
        # An upper body of roughly human mass (the pedestal is the fixed base).
        assert 35.0 < sum(masses) < 60.0
    finally:
        client.disconnect()


def test_human_proportions() -> None:
    with RobotKinematics() as kinematics:
        zero = np.zeros(urdf.NUM_JOINTS)
        tip = kinematics.fingertip_position(zero)
        client, body = kinematics._client, kinematics.body
        names = {client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))}

        def origin(name: str) -> np.ndarray:
            return np.array(client.getLinkState(body, names[name], computeForwardKinematics=True)[4])

        shoulder, elbow, wrist = origin("right_shoulder"), origin("right_forearm"), origin("right_palm")
    assert shoulder[2] == pytest.approx(1.40, abs=0.02) and shoulder[1] < 0  # the right side is -y
    assert np.linalg.norm(elbow - shoulder) == pytest.approx(0.29, abs=1e-6)
    assert np.linalg.norm(wrist - elbow) == pytest.approx(0.27, abs=1e-6)
    assert np.linalg.norm(tip - wrist) == pytest.approx(0.18, abs=0.01)


def test_robot_urdf_path_caches_and_regenerates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = urdf.robot_urdf_path(tmp_path)
    assert path.parent == tmp_path and path.read_text() == urdf.humanoid_urdf()
    path.write_text("stale")
    assert urdf.robot_urdf_path(tmp_path).read_text() == urdf.humanoid_urdf()
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary files left behind
    monkeypatch.setenv(urdf.CACHE_ENV_VAR, str(tmp_path / "env"))
    assert urdf.default_cache_dir() == tmp_path / "env"
    assert urdf.robot_urdf_path() == tmp_path / "env" / urdf.URDF_FILE_NAME
    monkeypatch.delenv(urdf.CACHE_ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert urdf.default_cache_dir() == tmp_path / "xdg" / "dgac"
