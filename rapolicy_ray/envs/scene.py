"""MJCF for the shared bench: table, mocap-welded parallel gripper, two cameras.

Every task scene is this bench plus the task's own bodies (``objects_xml``).
Geoms are primitives and shadows are off: software rendering (EGL on llvmpipe)
stays fast only with a few hundred faces per scene (RESEARCH.md, MuJoCo 4.0.1).

Frames: the table top is the plane z = 0, +x points away from the robot, the
robot base sits behind the table at x < -0.45. The gripper's tool centre point
(TCP) is the middle of the finger pads; the mocap body is driven to the TCP
target and a weld pulls the (gravity-compensated) hand along with it, so
contact forces stay bounded when the hand presses on something.
"""

from __future__ import annotations

import numpy as np

TABLE_HALF = (0.45, 0.35)
#: Finger slide range per finger (m); the opening is twice the joint position.
FINGER_RANGE = 0.045
#: Half thickness of a finger pad (m).
FINGER_HALF_THICK = 0.007
#: Fingertip bottom below the TCP (m): the TCP must stay this far above the table.
FINGERTIP_BELOW_TCP = 0.005


def lookat_xyaxes(pos, target, up=(0.0, 0.0, 1.0)) -> str:
    """MJCF ``xyaxes`` for a camera at ``pos`` looking at ``target`` (cameras look along -z)."""
    pos, target, up = (np.asarray(v, dtype=float) for v in (pos, target, up))
    z = pos - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return " ".join(f"{v:.5f}" for v in (*x, *y))


def fmt(values) -> str:
    return " ".join(f"{float(v):.5g}" for v in values)


def _gripper_xml() -> str:
    wrist_cam = lookat_xyaxes((0.05, 0.0, 0.09), (0.0, 0.0, -0.06), up=(1.0, 0.0, 0.0))
    fingers = []
    for side, sign in (("left", 1), ("right", -1)):
        fingers.append(f"""
      <body name="finger_{side}" gravcomp="1">
        <joint name="finger_{side}" type="slide" axis="0 {sign} 0" range="0 {FINGER_RANGE}"
               damping="6" armature="0.01"/>
        <geom name="finger_{side}" type="box" pos="0 {sign * FINGER_HALF_THICK} 0.045"
              size="0.011 {FINGER_HALF_THICK} 0.05" mass="0.05" rgba="0.15 0.15 0.17 1"
              friction="1.6 0.02 0.002" condim="4" solref="0.005 1"/>
      </body>""")
    return f"""
    <body name="mocap" mocap="true" pos="0 0 0.2">
      <geom type="sphere" size="0.004" contype="0" conaffinity="0" rgba="0 0 0 0"/>
    </body>
    <body name="hand" pos="0 0 0.2" gravcomp="1">
      <freejoint name="hand_free"/>
      <inertial pos="0 0 0.11" mass="0.8" diaginertia="0.003 0.003 0.003"/>
      <geom name="palm" type="box" pos="0 0 0.108" size="0.022 0.06 0.013" rgba="0.92 0.92 0.94 1"/>
      <geom name="flange" type="cylinder" pos="0 0 0.15" size="0.032 0.03" rgba="0.35 0.35 0.38 1"/>
      <camera name="wrist" pos="0.05 0 0.09" xyaxes="{wrist_cam}" fovy="80"/>
      {''.join(fingers)}
    </body>"""


def build_mjcf(name: str, objects_xml: str, *, timestep: float, extra_contact: str = "", assets: str = "") -> str:
    """The whole scene for one task.

    Args:
        name: model name (the task id).
        objects_xml: the task's bodies, inserted into the worldbody.
        timestep: physics step (s); the env runs ``control_period / timestep`` of them per action.
        extra_contact: extra ``<contact>`` children (pair/exclude) the task needs.
        assets: extra ``<asset>`` children (textures, materials).
    """
    scene_cam = lookat_xyaxes((0.5, 0.0, 0.42), (-0.03, 0.0, 0.02))
    return f"""
<mujoco model="{name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic" impratio="3"/>
  <visual>
    <!-- Coarse tessellation of round geoms: software rendering cost scales with triangles. -->
    <quality shadowsize="0" numslices="12" numstacks="8"/>
    <global offwidth="640" offheight="640"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.55 0.55 0.55" specular="0 0 0"/>
  </visual>
  <asset>{assets}</asset>
  <default>
    <geom friction="1.0 0.01 0.001" solref="0.004 1"/>
  </default>
  <worldbody>
    <light name="top" pos="0.2 0 1.2" dir="-0.2 0 -1" directional="true" castshadow="false"
           diffuse="0.35 0.35 0.35"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="2 2 0.1" rgba="0.35 0.37 0.4 1"/>
    <!-- A backdrop instead of a skybox: one quad is cheaper to render than the sky's cube map. -->
    <geom name="backdrop" type="box" pos="-1.0 0 0.2" size="0.01 2 1" rgba="0.7 0.75 0.82 1"
          contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="{TABLE_HALF[0]} {TABLE_HALF[1]} 0.02"
          rgba="0.62 0.5 0.38 1"/>
    <camera name="scene" pos="0.5 0 0.42" xyaxes="{scene_cam}" fovy="55"/>
    {_gripper_xml()}
    {objects_xml}
  </worldbody>
  <contact>
    <exclude body1="finger_left" body2="finger_right"/>
    {extra_contact}
  </contact>
  <equality>
    <weld name="hand_weld" body1="mocap" body2="hand" relpose="0 0 0 1 0 0 0" solref="0.02 1"/>
    <!-- Fingers move together, as in a Franka hand: a held object cannot slide along the finger axis. -->
    <joint name="finger_coupling" joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>
  <actuator>
    <position name="finger_left" joint="finger_left" kp="1200" ctrlrange="0 {FINGER_RANGE}"
              forcerange="-40 40"/>
    <position name="finger_right" joint="finger_right" kp="1200" ctrlrange="0 {FINGER_RANGE}"
              forcerange="-40 40"/>
  </actuator>
</mujoco>
"""


def free_box(name: str, half, rgba, mass: float, friction: float = 1.2) -> str:
    """A free-floating box body; its pose is set at reset."""
    return f"""
    <body name="{name}" pos="0 0 0.5">
      <freejoint name="{name}_free"/>
      <geom name="{name}" type="box" size="{fmt(half)}" rgba="{fmt(rgba)}" mass="{mass}"
            friction="{friction} 0.01 0.001" condim="4"/>
    </body>"""


def basket_xml(name: str = "basket", inner_half=(0.075, 0.075), wall_h: float = 0.055) -> str:
    """An open box fixed to the table; its position is set at reset through ``model.body_pos``."""
    ix, iy = inner_half
    t = 0.006
    h = wall_h / 2
    rgba = "0.55 0.35 0.2 1"
    walls = [
        (0, iy + t, ix + 2 * t, t),
        (0, -(iy + t), ix + 2 * t, t),
        (ix + t, 0, t, iy),
        (-(ix + t), 0, t, iy),
    ]
    geoms = "".join(
        f'<geom name="{name}_wall{i}" type="box" pos="{x} {y} {h}" size="{sx} {sy} {h}" rgba="{rgba}"/>'
        for i, (x, y, sx, sy) in enumerate(walls)
    )
    return f"""
    <body name="{name}" pos="0.15 0.15 0">
      <geom name="{name}_floor" type="box" pos="0 0 0.003" size="{ix} {iy} 0.003" rgba="{rgba}"/>
      {geoms}
    </body>"""
