"""A life-size humanoid upper body with the InMoov joint layout, as a URDF built from primitives.

The paper's robot is InMoov, whose meshes are licensed CC BY-NC and so cannot ship
with this library. We generate an equivalent model instead: the same 53 actively
controlled revolute joints (torso 2, head 3, jaw 1, eyes 3, and 22 per arm), human
proportions (shoulders 1.40 m above the floor, upper arm 0.29 m, forearm 0.27 m,
hand about 0.18 m), realistic joint limits and masses, and only boxes, cylinders and
spheres as geometry. Each link's inertia is its primitive's solid-body formula plus
a small actuator armature (``ARMATURE``). The pedestal is the root link; load the
model with ``useFixedBase=True`` and ``URDF_USE_INERTIA_FROM_FILE``.

Frames: the world's ``+x`` is the robot's front, ``+y`` its left and ``+z`` up. In
the zero pose the robot stands upright with its arms hanging at its sides, palms
facing the thighs and all fingers straight.

Joint order (``JOINT_NAMES``, the order of the revolute joints in the URDF and hence
in PyBullet's joint indices, which also count the one fixed joint):

* ``torso_yaw``, ``torso_pitch`` (positive leans forward);
* ``neck_yaw``, ``neck_pitch`` (positive nods down), ``neck_roll``;
* ``jaw`` (positive opens);
* ``eyes_yaw``, ``left_eye_pitch``, ``right_eye_pitch``;
* the right arm, then the left arm, each as ``{side}_`` followed by
  ``shoulder_flexion`` (positive raises the arm forward), ``shoulder_abduction``
  (positive raises it sideways), ``upper_arm_rotation`` (positive rotates
  internally), ``elbow_flexion``, ``wrist_rotation`` (pronation/supination),
  ``thumb_cmc`` (opposition), ``thumb_mcp``, ``thumb_ip``, ``index_mcp``,
  ``index_pip``, ``index_dip``, ``middle_mcp``, ``middle_pip``, ``middle_dip``,
  ``ring_spread``, ``ring_mcp``, ``ring_pip``, ``ring_dip``, ``pinky_spread``,
  ``pinky_mcp``, ``pinky_pip``, ``pinky_dip`` (finger flexion is positive towards
  the palm).

A fixed, nearly massless link ``right_index_tip`` sits at the right index fingertip
(its joint, ``right_index_tip_joint``, follows ``right_index_dip`` in PyBullet's
joint order).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from dgac._io import write_text

#: Name of the fixed frame at the right index fingertip.
FINGERTIP_LINK = "right_index_tip"
#: Name of the root (pedestal) link.
BASE_LINK = "pedestal"
#: Environment variable that overrides the default cache directory.
CACHE_ENV_VAR = "DGAC_CACHE_DIR"
#: File name of the generated model inside the cache directory.
URDF_FILE_NAME = "dgac_humanoid.urdf"

# Body dimensions (metres). The shoulder joints end up at 0.93 + 0.05 + 0.42 = 1.40 m.
_PEDESTAL_HEIGHT = 0.93
_WAIST_HEIGHT = 0.05
_SHOULDER_Z = 0.42  # above the torso pitch joint
_SHOULDER_Y = 0.22
_CHEST = (0.24, 0.40, 0.46)
_UPPER_ARM = 0.29
_FOREARM = 0.27
_PALM = (0.085, 0.03, 0.10)  # across the knuckles (x), thickness (y), length (z)
# Phalanx lengths, proximal to distal; the middle finger plus the palm is 0.184 m.
_FINGERS: dict[str, tuple[float, ...]] = {
    "index": (0.038, 0.022, 0.018),
    "middle": (0.042, 0.024, 0.018),
    "ring": (0.040, 0.023, 0.017),
    "pinky": (0.032, 0.018, 0.016),
}
_FINGER_X = {"index": 0.030, "middle": 0.010, "ring": -0.010, "pinky": -0.030}
_FINGER_RADIUS = {"index": 0.009, "middle": 0.009, "ring": 0.0085, "pinky": 0.008}
_THUMB = (0.040, 0.032, 0.025)  # metacarpal, proximal, distal
_THUMB_TILT = 0.8  # rad: the thumb points forward and down from the palm's front edge
# Reflected actuator ("armature") inertia added to every principal moment of every
# link, kg m^2. A 10 g phalanx has a solid-body moment of about 1e-6 kg m^2, far too
# little for PyBullet's iterative constraint solver: without this term the fingers of
# a moving hand fly about by tenths of a radian per step. Real servo-driven joints
# carry the rotor's inertia times the squared gear ratio, which is of this order.
ARMATURE = 1e-4


@dataclass(frozen=True)
class JointSpec:
    """One actively controlled revolute joint.

    Attributes:
        name: Joint name in the URDF.
        group: ``torso``, ``head``, ``jaw``, ``eyes``, ``right_arm`` or ``left_arm``.
        lower: Lower position limit (rad).
        upper: Upper position limit (rad).
        effort: Motor force limit (N m), also what the environments apply.
        velocity: Velocity limit (rad/s).
        rest: The rest (reset) position (rad), inside the limits.
    """

    name: str
    group: str
    lower: float
    upper: float
    effort: float
    velocity: float
    rest: float = 0.0


# Arm joints, per side: (suffix, lower, upper, effort, velocity, rest). The rest pose
# hangs the arm slightly bent with the thumb, middle, ring and little fingers curled
# and the index finger straight: a pointing hand, as suits a reaching task.
_ARM_JOINTS: tuple[tuple[str, float, float, float, float, float], ...] = (
    ("shoulder_flexion", -0.70, 3.00, 120.0, 4.0, 0.20),
    ("shoulder_abduction", -0.20, 1.70, 120.0, 4.0, 0.10),
    ("upper_arm_rotation", -1.20, 1.20, 60.0, 4.0, 0.00),
    ("elbow_flexion", 0.00, 2.40, 80.0, 4.0, 0.30),
    ("wrist_rotation", -1.50, 1.50, 20.0, 6.0, 0.00),
    ("thumb_cmc", -0.20, 1.40, 3.0, 8.0, 1.00),
    ("thumb_mcp", 0.00, 1.20, 3.0, 8.0, 0.60),
    ("thumb_ip", 0.00, 1.30, 2.0, 8.0, 0.60),
    ("index_mcp", -0.20, 1.60, 3.0, 8.0, 0.00),
    ("index_pip", 0.00, 1.75, 2.0, 8.0, 0.00),
    ("index_dip", 0.00, 1.30, 1.0, 8.0, 0.00),
    ("middle_mcp", -0.20, 1.60, 3.0, 8.0, 1.40),
    ("middle_pip", 0.00, 1.75, 2.0, 8.0, 1.50),
    ("middle_dip", 0.00, 1.30, 1.0, 8.0, 0.90),
    ("ring_spread", -0.30, 0.30, 2.0, 8.0, 0.00),
    ("ring_mcp", -0.20, 1.60, 3.0, 8.0, 1.40),
    ("ring_pip", 0.00, 1.75, 2.0, 8.0, 1.50),
    ("ring_dip", 0.00, 1.30, 1.0, 8.0, 0.90),
    ("pinky_spread", -0.30, 0.30, 2.0, 8.0, 0.00),
    ("pinky_mcp", -0.20, 1.60, 3.0, 8.0, 1.40),
    ("pinky_pip", 0.00, 1.75, 2.0, 8.0, 1.50),
    ("pinky_dip", 0.00, 1.30, 1.0, 8.0, 0.90),
)

_BODY_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("torso_yaw", "torso", -0.80, 0.80, 300.0, 2.0),
    JointSpec("torso_pitch", "torso", -0.25, 0.50, 400.0, 2.0),
    JointSpec("neck_yaw", "head", -1.20, 1.20, 20.0, 4.0),
    JointSpec("neck_pitch", "head", -0.50, 0.70, 30.0, 4.0),
    JointSpec("neck_roll", "head", -0.40, 0.40, 20.0, 4.0),
    JointSpec("jaw", "jaw", 0.00, 0.40, 5.0, 4.0),
    JointSpec("eyes_yaw", "eyes", -0.60, 0.60, 1.0, 8.0),
    JointSpec("left_eye_pitch", "eyes", -0.50, 0.50, 1.0, 8.0),
    JointSpec("right_eye_pitch", "eyes", -0.50, 0.50, 1.0, 8.0),
)

#: All 53 joints in URDF (and PyBullet) order.
JOINT_SPECS: tuple[JointSpec, ...] = _BODY_JOINTS + tuple(
    JointSpec(f"{side}_{suffix}", f"{side}_arm", lower, upper, effort, velocity, rest)
    for side in ("right", "left")
    for suffix, lower, upper, effort, velocity, rest in _ARM_JOINTS
)
#: The 53 joint names in URDF order.
JOINT_NAMES: tuple[str, ...] = tuple(spec.name for spec in JOINT_SPECS)
#: ``(lower, upper)`` limits in radians, in ``JOINT_NAMES`` order.
JOINT_LIMITS: tuple[tuple[float, float], ...] = tuple((spec.lower, spec.upper) for spec in JOINT_SPECS)
#: Rest (reset) positions in radians, in ``JOINT_NAMES`` order.
REST_POSITIONS: tuple[float, ...] = tuple(spec.rest for spec in JOINT_SPECS)
#: The right arm's joints that move the hand (shoulder, upper arm, elbow, wrist).
RIGHT_ARM_CHAIN: tuple[str, ...] = tuple(
    f"right_{suffix}"
    for suffix in ("shoulder_flexion", "shoulder_abduction", "upper_arm_rotation", "elbow_flexion", "wrist_rotation")
)
NUM_JOINTS = len(JOINT_SPECS)
assert NUM_JOINTS == 53, NUM_JOINTS  # the InMoov layout: 2 + 3 + 1 + 3 + 2 * 22

_SPECS_BY_NAME = {spec.name: spec for spec in JOINT_SPECS}

_MATERIALS = {
    "shell": (0.92, 0.91, 0.87, 1.0),
    "joint": (0.30, 0.32, 0.36, 1.0),
    "pedestal": (0.45, 0.45, 0.50, 1.0),
    "eye": (0.05, 0.05, 0.08, 1.0),
    "tip": (0.90, 0.55, 0.10, 1.0),
}


@dataclass(frozen=True)
class _Shape:
    """A primitive with its pose in the link frame, its mass and its material."""

    kind: str  # "box" (size x y z), "cylinder" (radius, length along local z) or "sphere" (radius,)
    dims: tuple[float, ...]
    xyz: tuple[float, float, float]
    mass: float
    material: str
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    collision: bool = True

    def principal_inertia(self) -> tuple[float, float, float]:
        """Solid-body inertia about the shape's own centre and axes (kg m^2), without armature."""
        m = self.mass
        if self.kind == "box":
            x, y, z = self.dims
            return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)
        if self.kind == "cylinder":
            r, h = self.dims
            side = m * (3 * r * r + h * h) / 12
            return (side, side, m * r * r / 2)
        (r,) = self.dims
        i = 2 * m * r * r / 5
        return (i, i, i)


def _f(x: float) -> str:
    # A fixed format keeps the text byte-identical across runs and platforms; -0 is
    # folded into 0 so mirrored sides print alike.
    text = f"{x:.6g}"
    return "0" if text == "-0" else text


def _v(values: tuple[float, ...]) -> str:
    return " ".join(_f(v) for v in values)


def _geometry(shape: _Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_v(shape.dims)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{_f(shape.dims[0])}" length="{_f(shape.dims[1])}"/>'
    return f'<sphere radius="{_f(shape.dims[0])}"/>'


def _link(name: str, shapes: tuple[_Shape, ...]) -> str:
    """A link whose inertial is its first (main) shape's, plus ``ARMATURE``; extra shapes are mass-free trim."""
    main = shapes[0]
    ixx, iyy, izz = (moment + ARMATURE for moment in main.principal_inertia())
    origin = f'<origin xyz="{_v(main.xyz)}" rpy="{_v(main.rpy)}"/>'
    lines = [
        f'  <link name="{name}">',
        "    <inertial>",
        f"      {origin}",
        f'      <mass value="{_f(main.mass)}"/>',
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>',
        "    </inertial>",
    ]
    for shape in shapes:
        shape_origin = f'<origin xyz="{_v(shape.xyz)}" rpy="{_v(shape.rpy)}"/>'
        lines += [
            "    <visual>",
            f"      {shape_origin}",
            f"      <geometry>{_geometry(shape)}</geometry>",
            f'      <material name="{shape.material}"/>',
            "    </visual>",
        ]
        if shape.collision:
            lines += [
                "    <collision>",
                f"      {shape_origin}",
                f"      <geometry>{_geometry(shape)}</geometry>",
                "    </collision>",
            ]
    lines.append("  </link>")
    return "\n".join(lines)


def _joint(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    axis: tuple[float, float, float] | None,
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    """A revolute joint taking its limits from ``JOINT_SPECS``, or a fixed joint when ``axis`` is None."""
    lines = [
        f'  <joint name="{name}" type="{"fixed" if axis is None else "revolute"}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>',
    ]
    if axis is not None:
        spec = _SPECS_BY_NAME[name]
        lines += [
            f'    <axis xyz="{_v(axis)}"/>',
            (
                f'    <limit lower="{_f(spec.lower)}" upper="{_f(spec.upper)}" '
                f'effort="{_f(spec.effort)}" velocity="{_f(spec.velocity)}"/>'
            ),
        ]
    lines.append("  </joint>")
    return "\n".join(lines)


def _along(length: float, radius: float, mass: float, material: str) -> _Shape:
    """A cylinder hanging from the link origin along the local ``-z`` axis."""
    return _Shape("cylinder", (radius, length), (0.0, 0.0, -length / 2), mass, material)


def _body() -> list[str]:
    """Pedestal, waist, torso, neck, head, jaw and eyes, in URDF order."""
    parts = [
        _link(
            BASE_LINK,
            (
                _Shape(
                    "cylinder",
                    (0.08, _PEDESTAL_HEIGHT - 0.02),
                    (0, 0, 0.02 + (_PEDESTAL_HEIGHT - 0.02) / 2),
                    30.0,
                    "pedestal",
                ),
                _Shape("box", (0.8, 0.8, 0.02), (0, 0, 0.01), 0.0, "pedestal"),  # floor plate: trim
            ),
        ),
        _joint("torso_yaw", BASE_LINK, "waist", (0, 0, _PEDESTAL_HEIGHT), (0, 0, 1)),
        _link("waist", (_Shape("cylinder", (0.12, _WAIST_HEIGHT), (0, 0, _WAIST_HEIGHT / 2), 3.0, "joint"),)),
        _joint("torso_pitch", "waist", "torso", (0, 0, _WAIST_HEIGHT), (0, 1, 0)),
        _link("torso", (_Shape("box", _CHEST, (0, 0, _CHEST[2] / 2), 25.0, "shell"),)),
        _joint("neck_yaw", "torso", "neck", (0, 0, _CHEST[2]), (0, 0, 1)),
        _link("neck", (_Shape("cylinder", (0.05, 0.06), (0, 0, 0.03), 0.5, "joint"),)),
        _joint("neck_pitch", "neck", "neck_pitch_link", (0, 0, 0.06), (0, 1, 0)),
        _link("neck_pitch_link", (_Shape("sphere", (0.03,), (0, 0, 0), 0.2, "joint"),)),
        _joint("neck_roll", "neck_pitch_link", "head", (0, 0, 0), (1, 0, 0)),
        _link("head", (_Shape("sphere", (0.10,), (0, 0, 0.12), 4.0, "shell"),)),
        # The jaw hinges at the back of the mouth and opens downward.
        _joint("jaw", "head", "jaw_link", (0.03, 0, 0.06), (0, 1, 0)),
        _link("jaw_link", (_Shape("box", (0.08, 0.10, 0.03), (0.04, 0, -0.015), 0.3, "shell"),)),
        # Both eyes yaw together on one carrier and pitch separately, as in InMoov.
        _joint("eyes_yaw", "head", "eyes_carrier", (0.085, 0, 0.14), (0, 0, 1)),
        _link("eyes_carrier", (_Shape("box", (0.01, 0.08, 0.01), (0, 0, 0), 0.02, "joint", collision=False),)),
    ]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        parts += [
            _joint(f"{side}_eye_pitch", "eyes_carrier", f"{side}_eye", (0.01, sign * 0.035, 0), (0, 1, 0)),
            _link(f"{side}_eye", (_Shape("sphere", (0.015,), (0, 0, 0), 0.01, "eye", collision=False),)),
        ]
    return parts


def _finger(side: str, sign: float, finger: str, parent: str) -> list[str]:
    """A finger's joints and phalanges, hanging from the palm's lower edge."""
    flex_axis = (-sign, 0.0, 0.0)  # bends towards the palm, which faces the body
    radius = _FINGER_RADIUS[finger]
    lengths = _FINGERS[finger]
    knuckle = (_FINGER_X[finger], 0.0, -_PALM[2])
    parts: list[str] = []
    if finger in ("ring", "pinky"):
        # The fourth joint of InMoov's ring and little fingers: a spread about the palm normal.
        parts += [
            _joint(f"{side}_{finger}_spread", parent, f"{side}_{finger}_knuckle", knuckle, (0, 1, 0)),
            _link(
                f"{side}_{finger}_knuckle", (_Shape("sphere", (radius,), (0, 0, 0), 0.005, "joint", collision=False),)
            ),
        ]
        parent, knuckle = f"{side}_{finger}_knuckle", (0.0, 0.0, 0.0)
    offsets = (knuckle, (0.0, 0.0, -lengths[0]), (0.0, 0.0, -lengths[1]))
    masses = (0.020, 0.012, 0.008)
    for (phalanx, joint), offset, length, mass in zip(
        (("proximal", "mcp"), ("middle", "pip"), ("distal", "dip")), offsets, lengths, masses, strict=True
    ):
        link = f"{side}_{finger}_{phalanx}"
        parts += [
            _joint(f"{side}_{finger}_{joint}", parent, link, offset, flex_axis),
            _link(link, (_along(length, radius, mass, "shell"),)),
        ]
        parent = link
    if side == "right" and finger == "index":
        parts += [
            _joint(f"{FINGERTIP_LINK}_joint", parent, FINGERTIP_LINK, (0.0, 0.0, -lengths[2]), None),
            _link(FINGERTIP_LINK, (_Shape("sphere", (0.005,), (0, 0, 0), 1e-3, "tip", collision=False),)),
        ]
    return parts


def _thumb(side: str, sign: float, parent: str) -> list[str]:
    """The thumb: opposition about the hand's long axis, then two flexion joints."""
    tilt = (0.0, -_THUMB_TILT, 0.0)  # local -z points forward and down
    meta, prox, dist = _THUMB
    end = (meta * math.sin(_THUMB_TILT), 0.0, -meta * math.cos(_THUMB_TILT))
    mid = (end[0] / 2, 0.0, end[2] / 2)
    flex_axis = (-sign, 0.0, 0.0)
    return [
        _joint(f"{side}_thumb_cmc", parent, f"{side}_thumb_metacarpal", (0.035, -sign * 0.012, -0.02), (0, 0, -sign)),
        _link(f"{side}_thumb_metacarpal", (_Shape("cylinder", (0.011, meta), mid, 0.030, "shell", rpy=tilt),)),
        _joint(f"{side}_thumb_mcp", f"{side}_thumb_metacarpal", f"{side}_thumb_proximal", end, flex_axis, rpy=tilt),
        _link(f"{side}_thumb_proximal", (_along(prox, 0.010, 0.015, "shell"),)),
        _joint(f"{side}_thumb_ip", f"{side}_thumb_proximal", f"{side}_thumb_distal", (0, 0, -prox), flex_axis),
        _link(f"{side}_thumb_distal", (_along(dist, 0.009, 0.010, "shell"),)),
    ]


def _arm(side: str, sign: float) -> list[str]:
    """Shoulder to fingertips of one arm; ``sign`` is +1 for the left (``+y``) side."""
    p = f"{side}_"
    parts = [
        # Flexion about -y so that positive angles raise the arm forward (+x).
        _joint(p + "shoulder_flexion", "torso", p + "shoulder", (0, sign * _SHOULDER_Y, _SHOULDER_Z), (0, -1, 0)),
        _link(p + "shoulder", (_Shape("sphere", (0.055,), (0, 0, 0), 0.6, "joint"),)),
        # Abduction about +-x so that positive angles raise the arm away from the body on both sides.
        _joint(p + "shoulder_abduction", p + "shoulder", p + "shoulder_abduction_link", (0, 0, 0), (sign, 0, 0)),
        _link(
            p + "shoulder_abduction_link", (_Shape("sphere", (0.045,), (0, 0, -0.02), 0.3, "joint", collision=False),)
        ),
        # Positive internal rotation turns a bent forearm towards the midline on both sides.
        _joint(p + "upper_arm_rotation", p + "shoulder_abduction_link", p + "upper_arm", (0, 0, 0), (0, 0, -sign)),
        _link(p + "upper_arm", (_along(_UPPER_ARM, 0.045, 2.0, "shell"),)),
        _joint(p + "elbow_flexion", p + "upper_arm", p + "forearm", (0, 0, -_UPPER_ARM), (0, -1, 0)),
        _link(p + "forearm", (_along(_FOREARM, 0.038, 1.2, "shell"),)),
        _joint(p + "wrist_rotation", p + "forearm", p + "palm", (0, 0, -_FOREARM), (0, 0, -sign)),
        _link(p + "palm", (_Shape("box", _PALM, (0, 0, -_PALM[2] / 2), 0.4, "shell"),)),
    ]
    parts += _thumb(side, sign, p + "palm")
    for finger in ("index", "middle", "ring", "pinky"):
        parts += _finger(side, sign, finger, p + "palm")
    return parts


def humanoid_urdf() -> str:
    """Return the humanoid's URDF text (deterministic: byte-identical on every call).

    Returns:
        The URDF document, with the 53 revolute joints in ``JOINT_NAMES`` order.
    """
    materials = [
        f'  <material name="{name}"><color rgba="{_v(rgba)}"/></material>' for name, rgba in _MATERIALS.items()
    ]
    body = _body() + _arm("right", -1.0) + _arm("left", 1.0)
    header = [
        '<?xml version="1.0"?>',
        "<!-- Generated by dgac.robot.urdf: a primitive-shape humanoid with the InMoov joint layout. -->",
        '<robot name="dgac_humanoid">',
    ]
    return "\n".join([*header, *materials, *body, "</robot>"]) + "\n"


def write_humanoid_urdf(path: str | os.PathLike[str]) -> Path:
    """Write the URDF to ``path`` atomically (temporary file in the same directory, then rename).

    Args:
        path: Destination file; parent directories are created.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    write_text(path, humanoid_urdf())
    return path


def default_cache_dir() -> Path:
    """``$DGAC_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/dgac`` (by default ``~/.cache/dgac``)."""
    override = os.environ.get(CACHE_ENV_VAR)
    if override:
        return Path(override).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "dgac"


def robot_urdf_path(cache_dir: Path | None = None) -> Path:
    """Return the path of the generated URDF, writing it first if it is missing or stale.

    Args:
        cache_dir: Directory for the file; defaults to :func:`default_cache_dir`.

    Returns:
        The URDF's path, whose content equals :func:`humanoid_urdf`.
    """
    path = Path(cache_dir if cache_dir is not None else default_cache_dir()) / URDF_FILE_NAME
    text = humanoid_urdf()
    try:
        current = path.read_text(encoding="utf-8")
    except (FileNotFoundError, UnicodeDecodeError):
        current = None
    if current != text:
        # Regenerate when the model changed between library versions (or the file was edited).
        write_text(path, text)
    return path
