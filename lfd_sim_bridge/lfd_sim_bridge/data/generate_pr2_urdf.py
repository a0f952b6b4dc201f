"""Write ``pr2.urdf`` (beside this file): a simplified PR2 for PyBullet and Pinocchio.

Run ``python generate_pr2_urdf.py`` to regenerate; the URDF is committed, this script documents
where every number comes from.

Source of the kinematic numbers (joint origins, axes, limits, link masses): the published PR2
description, PR2/pr2_common ``pr2_description`` (version 1.13.1):

* ``robots/pr2.urdf.xacro``: torso_lift_joint origin (-0.05, 0, 0.739675) from base_link;
  head_pan_joint origin (-0.01707, 0, 0.38145) from torso_lift_link; shoulders at
  (0, +-0.188, 0) from torso_lift_link (reflect = +1 left, -1 right).
* ``urdf/base_v0/base.urdf.xacro``: base_footprint -> base_link at z = 0.051; base 0.668 m square.
* ``urdf/torso_v0/torso.urdf.xacro``: torso lift prismatic z, 0 .. 0.33 m; mass 36.248 kg.
* ``urdf/head_v0/head.urdf.xacro``: head_pan z, +-3.007 rad, 6.339 kg; head_tilt origin
  (0.068, 0, 0), axis y, -0.471238 .. 1.39626 rad, 4.479 kg; head_plate_frame (0.0232, 0, 0.0645).
* ``urdf/sensors/head_sensor_package.urdf.xacro``: high-def camera (0.046457, -0.110, 0.0546) from
  the head plate; our single head camera uses its x and z and sits on the head's centre line.
* ``urdf/shoulder_v0/shoulder.urdf.xacro``: shoulder_pan z, reflect*pi/4 -+ 1.5 rad, 25.799 kg;
  shoulder_lift origin (0.1, 0, 0), axis y, -0.5236 .. 1.3963 rad, 2.750 kg; upper_arm_roll axis x,
  reflect*1.55 -+ 2.35 rad.
* ``urdf/upper_arm_v0/upper_arm.urdf.xacro``: upper arm 6.018 kg; elbow_flex origin (0.4, 0, 0),
  axis y, -2.3213 .. 0 rad, 1.903 kg; forearm_roll axis x, continuous.
* ``urdf/forearm_v0/forearm.urdf.xacro``: forearm 2.580 kg; wrist_flex origin (0.321, 0, 0),
  axis y, -2.18 .. 0 rad, 0.614 kg; wrist_roll axis x, continuous.
* ``urdf/gripper_v0/gripper.urdf.xacro``: palm 0.580 kg; gripper_tool_frame (0.18, 0, 0) from the
  palm; fingers at palm x 0.07691 (+0.09137 to the tips); gripper opening 0 .. 0.09 m; finger
  plus tip mass 0.171 + 0.044 kg.
* Joint velocity limits: the "alpha tested" values in the same files (3.48, 3.47, 5.45, 5.5, 6,
  5.13, 6 rad/s); efforts as published (30 N m shoulder/elbow, 10 N m wrist).

Simplifications (ours): the PR2's four-bar finger linkage is replaced by a parallel-jaw gripper of
two prismatic pads (``<side>_gripper_l_finger_joint`` / ``<side>_gripper_r_finger_joint``, each
0 .. 0.045 m, the opening is their sum, as PR2's ``<side>_gripper_joint`` 0 .. 0.09 m); meshes are
replaced by boxes and cylinders roughly enclosing the real links; inertias are those of the
simple shapes with the published masses; the base is fixed (no casters).
"""
from __future__ import annotations

import math
from pathlib import Path

HALF_PI = math.pi / 2


def _inertia_box(m, sx, sy, sz):
    return (m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12, m * (sx * sx + sy * sy) / 12)


def _inertia_cyl(m, r, h, axis):
    a = m * r * r / 2
    b = m * (3 * r * r + h * h) / 12
    return {"x": (a, b, b), "y": (b, a, b), "z": (b, b, a)}[axis]


CYL_RPY = {"x": (0, HALF_PI, 0), "y": (HALF_PI, 0, 0), "z": (0, 0, 0)}


def _fmt(v):
    return " ".join(f"{x:.6g}" for x in v)


def link(name, mass, shape=None, xyz=(0, 0, 0), colour="grey", comment=""):
    """A link with one simple shape used for visual and collision; shape = ("box", sx, sy, sz) or
    ("cyl", r, h, axis)."""
    out = [f'  <link name="{name}">' + (f"  <!-- {comment} -->" if comment else "")]
    # PyBullet gives a link without <inertial> a mass of 1 kg: frames get 1 g instead.
    mass = max(mass, 1e-3)
    if True:
        if shape is None:
            inertia = (1e-5, 1e-5, 1e-5)
        elif shape[0] == "box":
            inertia = _inertia_box(mass, *shape[1:])
        else:
            inertia = _inertia_cyl(mass, shape[1], shape[2], shape[3])
        out.append(f'    <inertial><origin xyz="{_fmt(xyz)}"/><mass value="{mass:.6g}"/>'
                   f'<inertia ixx="{inertia[0]:.6g}" ixy="0" ixz="0" iyy="{inertia[1]:.6g}" iyz="0" '
                   f'izz="{inertia[2]:.6g}"/></inertial>')
    if shape is not None:
        if shape[0] == "box":
            geom = f'<box size="{_fmt(shape[1:])}"/>'
            rpy = (0, 0, 0)
        else:
            geom = f'<cylinder radius="{shape[1]:.6g}" length="{shape[2]:.6g}"/>'
            rpy = CYL_RPY[shape[3]]
        origin = f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
        out.append(f'    <visual>{origin}<geometry>{geom}</geometry><material name="{colour}"/></visual>')
        out.append(f'    <collision>{origin}<geometry>{geom}</geometry></collision>')
    out.append("  </link>")
    return "\n".join(out)


def joint(name, jtype, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None, lower=None,
          upper=None, effort=None, velocity=None, comment=""):
    out = [f'  <joint name="{name}" type="{jtype}">' + (f"  <!-- {comment} -->" if comment else ""),
           f'    <parent link="{parent}"/><child link="{child}"/>',
           f'    <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>']
    if axis is not None:
        out.append(f'    <axis xyz="{_fmt(axis)}"/>')
    if jtype in ("revolute", "prismatic"):
        out.append(f'    <limit lower="{lower:.6g}" upper="{upper:.6g}" effort="{effort:.6g}" '
                   f'velocity="{velocity:.6g}"/>')
    elif jtype == "continuous":
        out.append(f'    <limit effort="{effort:.6g}" velocity="{velocity:.6g}"/>')
    out.append("  </joint>")
    return "\n".join(out)


def arm(side: str, reflect: int) -> list[str]:
    s = side
    q4 = math.pi / 4
    parts = [
        f"  <!-- ===== {('left' if reflect > 0 else 'right')} arm (reflect = {reflect:+d}) ===== -->",
        joint(f"{s}_shoulder_pan_joint", "revolute", "torso_lift_link", f"{s}_shoulder_pan_link",
              xyz=(0, reflect * 0.188, 0), axis=(0, 0, 1), lower=reflect * q4 - 1.5,
              upper=reflect * q4 + 1.5, effort=30, velocity=3.48,
              comment="pr2.urdf.xacro: (0, +-0.188, 0); shoulder.urdf.xacro: reflect*pi/4 -+ 1.5"),
        link(f"{s}_shoulder_pan_link", 25.799322, ("cyl", 0.10, 0.32, "z"), xyz=(0, 0, -0.08),
             colour="blue", comment="25.799322 kg (shoulder.urdf.xacro)"),
        joint(f"{s}_shoulder_lift_joint", "revolute", f"{s}_shoulder_pan_link", f"{s}_shoulder_lift_link",
              xyz=(0.1, 0, 0), axis=(0, 1, 0), lower=-0.5236, upper=1.3963, effort=30, velocity=3.47,
              comment="shoulder.urdf.xacro"),
        link(f"{s}_shoulder_lift_link", 2.74988, ("cyl", 0.075, 0.15, "y"), colour="grey"),
        joint(f"{s}_upper_arm_roll_joint", "revolute", f"{s}_shoulder_lift_link", f"{s}_upper_arm_roll_link",
              axis=(1, 0, 0), lower=reflect * 1.55 - 2.35, upper=reflect * 1.55 + 2.35, effort=30,
              velocity=5.45, comment="shoulder.urdf.xacro: reflect*1.55 -+ 2.35"),
        link(f"{s}_upper_arm_roll_link", 0.1, None),
        joint(f"{s}_upper_arm_joint", "fixed", f"{s}_upper_arm_roll_link", f"{s}_upper_arm_link"),
        link(f"{s}_upper_arm_link", 6.01769, ("cyl", 0.065, 0.30, "x"), xyz=(0.2, 0, 0), colour="green",
             comment="6.01769 kg (upper_arm.urdf.xacro)"),
        joint(f"{s}_elbow_flex_joint", "revolute", f"{s}_upper_arm_link", f"{s}_elbow_flex_link",
              xyz=(0.4, 0, 0), axis=(0, 1, 0), lower=-2.3213, upper=0.0, effort=30, velocity=5.5,
              comment="upper_arm.urdf.xacro"),
        link(f"{s}_elbow_flex_link", 1.90327, ("cyl", 0.055, 0.11, "y"), colour="grey"),
        joint(f"{s}_forearm_roll_joint", "continuous", f"{s}_elbow_flex_link", f"{s}_forearm_roll_link",
              axis=(1, 0, 0), effort=30, velocity=6.0, comment="upper_arm.urdf.xacro: continuous"),
        link(f"{s}_forearm_roll_link", 0.1, None),
        joint(f"{s}_forearm_joint", "fixed", f"{s}_forearm_roll_link", f"{s}_forearm_link"),
        link(f"{s}_forearm_link", 2.57968, ("cyl", 0.05, 0.22, "x"), xyz=(0.17, 0, 0), colour="blue",
             comment="2.57968 kg (forearm.urdf.xacro)"),
        joint(f"{s}_wrist_flex_joint", "revolute", f"{s}_forearm_link", f"{s}_wrist_flex_link",
              xyz=(0.321, 0, 0), axis=(0, 1, 0), lower=-2.18, upper=0.0, effort=10, velocity=5.13,
              comment="forearm.urdf.xacro"),
        link(f"{s}_wrist_flex_link", 0.61402, ("cyl", 0.035, 0.07, "y"), colour="grey"),
        joint(f"{s}_wrist_roll_joint", "continuous", f"{s}_wrist_flex_link", f"{s}_wrist_roll_link",
              axis=(1, 0, 0), effort=10, velocity=6.0, comment="forearm.urdf.xacro: continuous"),
        link(f"{s}_wrist_roll_link", 0.1, None),
        joint(f"{s}_gripper_palm_joint", "fixed", f"{s}_wrist_roll_link", f"{s}_gripper_palm_link"),
        link(f"{s}_gripper_palm_link", 0.58007, ("box", 0.10, 0.08, 0.05), xyz=(0.07, 0, 0), colour="grey",
             comment="0.58007 kg (gripper.urdf.xacro)"),
        joint(f"{s}_gripper_tool_joint", "fixed", f"{s}_gripper_palm_link", f"{s}_gripper_tool_frame",
              xyz=(0.18, 0, 0), comment="gripper.urdf.xacro: tool frame 0.18 m ahead of the palm"),
        link(f"{s}_gripper_tool_frame", 0.0, None),
        # Parallel-jaw pads: pad span x 0.13 .. 0.20 from the palm (finger tips at 0.07691 +
        # 0.09137 = 0.168 in the real gripper), so the tool frame lies between the pads.
        joint(f"{s}_gripper_l_finger_joint", "prismatic", f"{s}_gripper_palm_link", f"{s}_gripper_l_finger_link",
              xyz=(0.165, 0, 0), axis=(0, 1, 0), lower=0.0, upper=0.045, effort=200, velocity=0.2,
              comment="parallel jaw: half of PR2 gripper_joint 0..0.09 m (gripper.urdf.xacro)"),
        link(f"{s}_gripper_l_finger_link", 0.21545, ("box", 0.07, 0.012, 0.03), xyz=(0, 0.006, 0),
             colour="white", comment="finger + tip 0.17126 + 0.04419 kg"),
        joint(f"{s}_gripper_r_finger_joint", "prismatic", f"{s}_gripper_palm_link", f"{s}_gripper_r_finger_link",
              xyz=(0.165, 0, 0), axis=(0, -1, 0), lower=0.0, upper=0.045, effort=200, velocity=0.2),
        link(f"{s}_gripper_r_finger_link", 0.21808, ("box", 0.07, 0.012, 0.03), xyz=(0, -0.006, 0),
             colour="white", comment="finger + tip 0.17389 + 0.04419 kg"),
    ]
    return parts


def build() -> str:
    doc = __doc__.replace("--", "- -")
    parts = [
        '<?xml version="1.0"?>',
        "<!-- Generated by generate_pr2_urdf.py; edit that script, not this file.",
        doc,
        "-->",
        '<robot name="pr2">',
        '  <material name="grey"><color rgba="0.55 0.55 0.58 1"/></material>',
        '  <material name="blue"><color rgba="0.25 0.35 0.60 1"/></material>',
        '  <material name="green"><color rgba="0.45 0.55 0.45 1"/></material>',
        '  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>',
        '  <material name="black"><color rgba="0.12 0.12 0.12 1"/></material>',
        link("base_footprint", 0.0, None),
        joint("base_footprint_joint", "fixed", "base_footprint", "base_link", xyz=(0, 0, 0.051),
              comment="base.urdf.xacro"),
        link("base_link", 116.0, ("box", 0.668, 0.668, 0.30), xyz=(0, 0, 0.10), colour="grey",
             comment="0.668 m square base (simplified)"),
        joint("torso_lift_joint", "prismatic", "base_link", "torso_lift_link", xyz=(-0.05, 0, 0.739675),
              axis=(0, 0, 1), lower=0.0, upper=0.33, effort=10000, velocity=0.013,
              comment="pr2.urdf.xacro origin; torso.urdf.xacro limits 0..0.33 m"),
        link("torso_lift_link", 36.248046, ("box", 0.28, 0.26, 0.80), xyz=(-0.10, 0, -0.25),
             colour="grey", comment="36.248046 kg (torso.urdf.xacro)"),
        joint("head_pan_joint", "revolute", "torso_lift_link", "head_pan_link", xyz=(-0.01707, 0, 0.38145),
              axis=(0, 0, 1), lower=-3.007, upper=3.007, effort=2.645, velocity=6,
              comment="pr2.urdf.xacro origin; head.urdf.xacro limits"),
        link("head_pan_link", 6.339, ("cyl", 0.06, 0.10, "z"), xyz=(0, 0, 0.0), colour="black",
             comment="6.339 kg (head.urdf.xacro)"),
        joint("head_tilt_joint", "revolute", "head_pan_link", "head_tilt_link", xyz=(0.068, 0, 0),
              axis=(0, 1, 0), lower=-0.471238, upper=1.39626, effort=18, velocity=5,
              comment="head.urdf.xacro"),
        link("head_tilt_link", 4.479, ("box", 0.10, 0.26, 0.10), xyz=(-0.02, 0, 0.05), colour="black",
             comment="4.479 kg (head.urdf.xacro)"),
        joint("head_plate_frame_joint", "fixed", "head_tilt_link", "head_plate_frame",
              xyz=(0.0232, 0, 0.0645), comment="head.urdf.xacro"),
        link("head_plate_frame", 0.0, None),
        joint("head_camera_joint", "fixed", "head_plate_frame", "head_camera_link",
              xyz=(0.046457, 0, 0.0546),
              comment="x, z of the high-def camera mount (head_sensor_package.urdf.xacro), on the centre line"),
        link("head_camera_link", 0.0, None),
        joint("head_camera_optical_joint", "fixed", "head_camera_link", "head_camera_optical_frame",
              rpy=(-HALF_PI, 0, -HALF_PI), comment="REP 103 optical frame: z forward, x right, y down"),
        link("head_camera_optical_frame", 0.0, None),
    ]
    parts += arm("l", +1)
    parts += arm("r", -1)
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    out = Path(__file__).with_name("pr2.urdf")
    out.write_text(build())
    print(f"wrote {out}")
