"""A Pioneer-3DX-like differential-drive base: MJCF construction and the (v, omega) drive.

The body is a free-floating chassis with two velocity-servoed hinge wheels and a
frictionless caster sphere front and back (a single rear caster tips over). Robot geoms
live in geom group :data:`ROBOT_GROUP`, which the default renderer hides and the laser
ignores, so the robot's own cameras and rays never see it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.config import RobotConfig
from sim.errors import CommandError

ROBOT_GROUP = 4  # hidden in renders (vopt.geomgroup[4] = 0), excluded from laser rays
ROBOT_BODY = "robot"


@dataclass(frozen=True)
class RobotIds:
    """Indices of the robot's parts in a compiled model."""

    body: int
    chassis_geom: int
    free_qpos: int  # qpos address of the free joint (x y z qw qx qy qz)
    free_qvel: int
    left_qpos: int
    right_qpos: int
    left_act: int
    right_act: int
    geoms: np.ndarray  # every geom of the robot

    @staticmethod
    def from_model(model: mujoco.MjModel, prefix: str = ROBOT_BODY) -> "RobotIds":
        body = model.body(prefix).id
        free = model.joint(f"{prefix}_free")
        left = model.joint(f"{prefix}_left_wheel")
        right = model.joint(f"{prefix}_right_wheel")
        root = model.body_rootid
        geoms = np.flatnonzero(root[model.geom_bodyid] == body)
        return RobotIds(
            body=body,
            chassis_geom=model.geom(f"{prefix}_chassis").id,
            free_qpos=int(free.qposadr[0]),
            free_qvel=int(free.dofadr[0]),
            left_qpos=int(left.qposadr[0]),
            right_qpos=int(right.qposadr[0]),
            left_act=model.actuator(f"{prefix}_left_motor").id,
            right_act=model.actuator(f"{prefix}_right_motor").id,
            geoms=geoms,
        )


def add_robot(spec: mujoco.MjSpec, config: RobotConfig, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> mujoco.MjsBody:
    """Add the robot to ``spec.worldbody`` at ``pose`` = (x, y, theta); returns its body.

    The body frame sits on the wheel axle midpoint; sensor mounts are added by
    :mod:`sim.sensors` as sites and cameras of this body.
    """
    c = config
    x, y, theta = pose
    body = spec.worldbody.add_body(name=ROBOT_BODY, pos=[x, y, c.wheel_radius], quat=yaw_quat(theta))
    body.add_freejoint(name=f"{ROBOT_BODY}_free")
    chassis_mass = c.mass - 2 * c.wheel_mass
    clearance = 0.06
    half_w = c.track / 2 - c.wheel_width / 2 - 0.01
    body.add_geom(
        name=f"{ROBOT_BODY}_chassis",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[c.body_length / 2, half_w, c.body_height / 2],
        pos=[0, 0, clearance + c.body_height / 2 - c.wheel_radius],
        mass=chassis_mass,
        rgba=[0.7, 0.1, 0.1, 1],
        group=ROBOT_GROUP,
        contype=2,
        conaffinity=1,
    )
    caster_z = c.caster_radius - c.wheel_radius
    for name, sx in (("front", 1.0), ("rear", -1.0)):
        body.add_geom(
            name=f"{ROBOT_BODY}_{name}_caster",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[c.caster_radius, 0, 0],
            pos=[sx * c.caster_offset, 0, caster_z],
            mass=0.1,
            condim=1,
            priority=1,
            friction=[0, 0, 0],
            group=ROBOT_GROUP,
            contype=2,
            conaffinity=1,
        )
    for side, sy in (("left", 1.0), ("right", -1.0)):
        wheel = body.add_body(name=f"{ROBOT_BODY}_{side}_wheel", pos=[0, sy * c.track / 2, 0])
        wheel.add_joint(
            name=f"{ROBOT_BODY}_{side}_wheel",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            armature=c.wheel_armature,
            damping=c.wheel_damping,
        )
        # an ellipsoid (circular in the wheel plane) touches the floor in one point under the
        # axle: a cylinder touches at both rim edges and scrubs ~3 % of every turn away
        wheel.add_geom(
            name=f"{ROBOT_BODY}_{side}_tyre",
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[c.wheel_radius, c.wheel_width / 2, c.wheel_radius],
            mass=c.wheel_mass,
            friction=[c.wheel_friction, 0.005, 0.0001],
            rgba=[0.1, 0.1, 0.1, 1],
            group=ROBOT_GROUP,
            contype=2,
            conaffinity=1,
        )
        wheel.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[c.wheel_radius, c.wheel_width / 2, 0],
            quat=[math.sqrt(0.5), math.sqrt(0.5), 0, 0],  # cylinder axis along y
            mass=0.0,
            rgba=[0.1, 0.1, 0.1, 1],
            group=ROBOT_GROUP,
            contype=0,
            conaffinity=0,
        )
        spec.add_actuator(
            name=f"{ROBOT_BODY}_{side}_motor",
            target=f"{ROBOT_BODY}_{side}_wheel",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[c.wheel_kv] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0, 0, -c.wheel_kv] + [0] * 7,
            forcelimited=True,
            forcerange=[-c.wheel_torque, c.wheel_torque],
            ctrllimited=True,
            ctrlrange=[-c.max_speed / c.wheel_radius * 1.5, c.max_speed / c.wheel_radius * 1.5],
        )
    return body


def yaw_quat(theta: float) -> list[float]:
    """MuJoCo quaternion (w, x, y, z) of a rotation by ``theta`` about z."""
    return [math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]


def quat_yaw(q: np.ndarray) -> float:
    """Heading (rotation about z) of a MuJoCo quaternion (w, x, y, z)."""
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass
class DriveState:
    """What the drive actually applies after limits: speed, turn rate, clipping flag."""

    v: float = 0.0
    omega: float = 0.0
    clipped: bool = False


class DiffDrive:
    """Turns (v, omega) commands into wheel speed targets within speed and acceleration limits.

    ``command`` validates and clips to the speed limits (a wheel never exceeds
    ``max_speed`` either); ``advance`` ramps the applied speeds toward the command
    at the acceleration limits, once per physics step.
    """

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self.state = DriveState()
        self._target = (0.0, 0.0)

    def reset(self) -> None:
        self.state = DriveState()
        self._target = (0.0, 0.0)

    def command(self, v: float, omega: float) -> bool:
        """Set the target; returns True when it had to be clipped. NaN/inf raise CommandError."""
        try:
            v = float(v)
            omega = float(omega)
        except (TypeError, ValueError) as exc:
            raise CommandError("command must be two numbers", field="(v, omega)", value=(v, omega)) from exc
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise CommandError("command is not finite", field="(v, omega)", value=(v, omega))
        c = self.config
        vc = min(max(v, -c.max_speed), c.max_speed)
        wc = min(max(omega, -c.max_omega), c.max_omega)
        # keep each wheel within max_speed, preserving the turn rate first
        half = abs(wc) * c.track / 2
        vmax = max(c.max_speed - half, 0.0)
        vc = min(max(vc, -vmax), vmax)
        clipped = not (math.isclose(vc, v, abs_tol=1e-12) and math.isclose(wc, omega, abs_tol=1e-12))
        self._target = (vc, wc)
        self.state.clipped = clipped
        return clipped

    def advance(self, dt: float) -> tuple[float, float]:
        """Ramp toward the target for ``dt`` seconds; returns (left, right) wheel rad/s."""
        c = self.config
        s = self.state
        tv, tw = self._target
        dv = c.max_accel * dt
        dw = c.max_alpha * dt
        s.v = min(max(tv, s.v - dv), s.v + dv)
        s.omega = min(max(tw, s.omega - dw), s.omega + dw)
        half = s.omega * c.track / 2
        return (s.v - half) / c.wheel_radius, (s.v + half) / c.wheel_radius
