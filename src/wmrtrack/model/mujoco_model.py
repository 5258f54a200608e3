"""The MuJoCo robot of ``[plant] type = "mujoco"``: its MJCF and what the
controller's nominal model takes from it (extra ``mujoco``, imported here only).

The generated robot (:func:`mjcf_text`) is a differential drive: a box
chassis whose centre is on the wheel axle, two wheels on hinge joints (axis
+y of the chassis, so a positive torque drives forward) at y = +/- L, two
casters on the chassis's long axis.  Facts measured with MuJoCo 4.0 decide
the contacts: each wheel collides as a sphere of the wheel radius (one
contact point; a cylinder makes two across the tread and a scrub torque
that cuts the yaw response about 6 times), each caster as a small sphere
with ``friction="0 0 0" condim="1" priority="1"`` (frictionless: its
condim and priority win over the floor's).  A wheel's inertia is a solid
disc's (spin m r^2 / 2); the physics step is ``[simulation] dt``, with the
RK4 integrator.  Contacts: pyramidal friction cones with ``impratio = 10``
(friction constraints 10 times stiffer than the normal ones; elliptic cones
change the result by 1 % and cost 40 % more) and, for every geom, ``solref = "tc 1"`` (time constant tc =
``contact_time_constant``, critically damped) and ``solimp = "0.99 0.999
0.0005"``: MuJoCo's soft contacts let a wheel creep under load, and with its
default softness (tc = 0.02 s, solimp 0.9 0.95) the creep alone puts the
RMS position error on the paper's path at 3.7 mm; with these, 0.6 mm
(docs/mujoco.md).  MuJoCo keeps tc >= 2 h by itself.

The controller's nominal robot (:func:`effective_robot`) is the rigid-body
model of Eq 3 with the wheels' spin inertia J_w folded in: rolling without
slip, the wheel speeds are (v -/+ L omega) / r, so the kinetic energy is
that of a body of mass M_eff = M + 2 J_w / r^2 and yaw inertia
I_eff = I + 2 J_w L^2 / r^2, where M is the whole robot's mass and I its
yaw inertia about the vertical through the axle midpoint (wheels included).
"""

from __future__ import annotations

import functools
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeAlias, cast

if TYPE_CHECKING:
    from wmrtrack.model.robot import Robot

# wmrtrack.model.mujoco_spec.MujocoPlant: that module imports this one
MujocoPlant: TypeAlias = Any


# wmrtrack.scenario.tables.Simulation: that module imports this one
Simulation: TypeAlias = Any


__all__ = ["MujocoError", "MujocoHandles", "effective_robot", "load_model", "mjcf_text", "physics_steps"]


class MujocoError(ValueError):
    """The MuJoCo model cannot be used; the message is one line, naming the key."""


def _mujoco() -> Any:
    """The ``mujoco`` module, imported on first use; typed Any: its compiled
    bindings (MjModel, MjData, the mj_* functions and mjt* enums) carry no stubs."""
    import mujoco

    return mujoco


def _f(x: float) -> str:
    return repr(float(x))


def mjcf_text(spec: MujocoPlant, timestep: float) -> str:
    """The MJCF of the generated robot of ``spec`` (a ``MujocoPlant``) with
    physics step ``timestep`` [s]."""
    lx, ly, lz = spec.chassis_size
    r, w, L = spec.wheel_radius, spec.wheel_width, spec.half_axle
    mw, rc = spec.wheel_mass, spec.caster_radius
    spin = 0.5 * mw * r * r
    across = mw * (3.0 * r * r + w * w) / 12.0
    xc = 0.5 * lx - rc
    zc = rc - r  # caster centre, relative to the axle (the chassis origin at height r)
    mu = spec.friction
    return f"""<mujoco model="wmrtrack differential drive">
  <compiler angle="radian"/>
  <option timestep="{_f(timestep)}" integrator="RK4" impratio="10"/>
  <default>
    <geom solref="{_f(spec.contact_time_constant)} 1" solimp="0.99 0.999 0.0005"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="{_f(mu)} 0.005 0.0001"/>
    <body name="base" pos="0 0 {_f(r)}">
      <freejoint name="base"/>
      <geom name="chassis" type="box" size="{_f(lx / 2)} {_f(ly / 2)} {_f(lz / 2)}"
            mass="{_f(spec.chassis_mass)}" contype="0" conaffinity="0"/>
      <geom name="caster_front" type="sphere" size="{_f(rc)}" pos="{_f(xc)} 0 {_f(zc)}"
            mass="{_f(spec.caster_mass)}" friction="0 0 0" condim="1" priority="1"/>
      <geom name="caster_back" type="sphere" size="{_f(rc)}" pos="{_f(-xc)} 0 {_f(zc)}"
            mass="{_f(spec.caster_mass)}" friction="0 0 0" condim="1" priority="1"/>
      <body name="left_wheel" pos="0 {_f(L)} 0">
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{_f(mw)}" diaginertia="{_f(across)} {_f(spin)} {_f(across)}"/>
        <geom name="left_wheel" type="sphere" size="{_f(r)}" friction="{_f(mu)} 0.005 0.0001"/>
      </body>
      <body name="right_wheel" pos="0 {_f(-L)} 0">
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{_f(mw)}" diaginertia="{_f(across)} {_f(spin)} {_f(across)}"/>
        <geom name="right_wheel" type="sphere" size="{_f(r)}" friction="{_f(mu)} 0.005 0.0001"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="left_motor" joint="left_wheel"/>
    <motor name="right_motor" joint="right_wheel"/>
  </actuator>
</mujoco>
"""


@dataclass(frozen=True)
class MujocoHandles:
    """Where the robot is in a compiled model: the free joint's qpos / qvel
    addresses, each wheel joint's dof, and the control index of a motor on
    it with its gear (-1: torques go to ``qfrc_applied``)."""

    base_body: int
    qpos: int
    qvel: int
    left_dof: int
    right_dof: int
    left_ctrl: int
    right_ctrl: int
    left_gear: float
    right_gear: float


def _motor_on(model: Any, joint: int) -> tuple[int, float]:
    mujoco = _mujoco()

    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == joint:
            return a, float(model.actuator_gear[a, 0])
    return -1, 1.0


def load_model(spec: MujocoPlant, timestep: float) -> tuple[Any, MujocoHandles]:
    """(MjModel, MujocoHandles) of ``spec``: the generated robot with physics
    step ``timestep``, or ``spec.mjcf`` (its own timestep); MujocoError
    naming the key for a file that cannot be read or lacks the named parts."""
    mujoco = _mujoco()

    if spec.mjcf is None:
        model = mujoco.MjModel.from_xml_string(mjcf_text(spec, timestep))
    else:
        try:
            model = mujoco.MjModel.from_xml_path(str(spec.mjcf))
        except ValueError as err:
            text = " ".join(str(err).split())
            if "Error opening file" in text:
                raise MujocoError(f"mjcf = {spec.mjcf!r}: no such file") from None
            raise MujocoError(f"mjcf = {spec.mjcf!r}: MuJoCo cannot load it: {text}") from None
    where = f"{spec.mjcf!r}" if spec.mjcf else "the generated robot"

    def named(kind: Any, name: str, key: str) -> int:
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise MujocoError(f"{key} = {name!r}: {where} has no {kind.name[6:].lower()} of that name")
        return i

    body = named(mujoco.mjtObj.mjOBJ_BODY, spec.base_body, "base_body")
    free = [
        j
        for j in range(model.njnt)
        if model.jnt_bodyid[j] == body and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
    ]
    if not free:
        raise MujocoError(f"base_body = {spec.base_body!r}: the body has no free joint in {where}")
    dofs = []
    for key in ("left_joint", "right_joint"):
        j = named(mujoco.mjtObj.mjOBJ_JOINT, getattr(spec, key), key)
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise MujocoError(f"{key} = {getattr(spec, key)!r}: not a hinge joint in {where}")
        dofs.append((j, int(model.jnt_dofadr[j])))
    (lj, ld), (rj, rd) = dofs
    lc, lg = _motor_on(model, lj)
    rc, rg = _motor_on(model, rj)
    handles = MujocoHandles(
        body, int(model.jnt_qposadr[free[0]]), int(model.jnt_dofadr[free[0]]), ld, rd, lc, rc, lg, rg
    )
    return model, handles


def geometry(model: Any, handles: MujocoHandles) -> tuple[float, float, float, float, float]:
    """(M [kg], I [kg m^2], r [m], L [m], J_w [kg m^2]) of a compiled model
    at its reference pose: whole mass of the base body's subtree, yaw inertia
    about the vertical through the midpoint of the wheel joints, the wheel
    radius (size of the first geom of the left wheel's body), half the distance
    between the wheel joints, a wheel's inertia about its joint axis (with
    armature), the mean of the two wheels."""
    import numpy as np

    mujoco = _mujoco()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    base = handles.base_body
    subtree = [b for b in range(model.nbody) if _in_subtree(model, b, base)]
    wheels = [int(model.dof_bodyid[d]) for d in (handles.left_dof, handles.right_dof)]
    anchors = [data.xanchor[int(model.dof_jntid[d])] for d in (handles.left_dof, handles.right_dof)]
    centre = 0.5 * (anchors[0] + anchors[1])
    mass = float(sum(model.body_mass[b] for b in subtree))
    yaw = 0.0
    for b in subtree:
        R = data.ximat[b].reshape(3, 3)
        Iw = R @ np.diag(model.body_inertia[b]) @ R.T
        d = data.xipos[b] - centre
        yaw += Iw[2, 2] + model.body_mass[b] * (d[0] ** 2 + d[1] ** 2)
    half_axle = 0.5 * float(np.linalg.norm(anchors[0][:2] - anchors[1][:2]))
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == wheels[0]]
    if not geoms:
        raise MujocoError("left_joint: its body has no geom, so the wheel radius is unknown")
    radius = float(model.geom_size[geoms[0], 0])
    spins = []
    for d, b in zip((handles.left_dof, handles.right_dof), wheels):
        axis = data.xaxis[int(model.dof_jntid[d])]
        R = data.ximat[b].reshape(3, 3)
        Iw = R @ np.diag(model.body_inertia[b]) @ R.T
        spins.append(float(axis @ Iw @ axis) + float(model.dof_armature[d]))
    return mass, float(yaw), radius, half_axle, 0.5 * (spins[0] + spins[1])


def _in_subtree(model: Any, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = int(model.body_parentid[b])
    return root == 0


@functools.lru_cache(maxsize=32)
def effective_robot(spec: MujocoPlant) -> Robot:
    """The controller's nominal :class:`~wmrtrack.model.robot.Robot` of the MuJoCo
    robot: mass M_eff = M + 2 J_w / r^2, inertia I_eff = I + 2 J_w L^2 / r^2,
    its r and L, no constant friction."""
    from wmrtrack.model.robot import Robot

    model, handles = load_model(spec, 0.001)
    M, I, r, L, J = geometry(model, handles)  # noqa: E741  (I: the body's inertia, as in Eq 3)
    return Robot(
        mass=M + 2.0 * J / (r * r), inertia=I + 2.0 * J * L * L / (r * r), wheel_radius=r, half_axle=L
    )


def _whole(a: float, b: float) -> int:
    """a / b if a whole multiple of b (to 1e-9), else 0."""
    m = a / b
    n = round(m)
    return int(n) if n >= 1 and abs(m - n) <= 1e-9 * max(1.0, m) else 0


@functools.lru_cache(maxsize=32)
def _own_timestep(spec: MujocoPlant) -> float:
    return float(load_model(spec, 0.001)[0].opt.timestep)


def physics_steps(spec: MujocoPlant, simulation: Simulation, model: Any = None) -> tuple[float, int, int]:
    """(physics step h [s], steps per control period, steps per dt): h is
    ``[simulation] dt`` for the generated robot, the MJCF's timestep for
    ``mjcf``; a ScenarioError at the ``[simulation]`` key unless the control
    period (``control_period``, else ``dt``) and ``dt`` are whole multiples of h."""
    from wmrtrack.errors import Problem, ScenarioError

    sim = simulation
    if spec.mjcf is None:
        h = float(sim.dt)
    else:
        # frozen (Config), so hashable for the cache; pydantic's types do not say so
        h = float(model.opt.timestep) if model is not None else _own_timestep(cast("Hashable", spec))
    period = sim.control_period or sim.dt
    per_control, per_dt = _whole(period, h), _whole(sim.dt, h)
    src = f"the timestep {h:g} s of [plant] mjcf = {spec.mjcf!r}"
    if not per_control:
        key = "control_period" if sim.control_period else "dt"
        raise ScenarioError(
            [
                Problem(
                    ("simulation", key), f"[simulation] {key} = {period:g} is not a whole multiple of {src}"
                )
            ]
        )
    if not per_dt:
        raise ScenarioError(
            [Problem(("simulation", "dt"), f"[simulation] dt = {sim.dt:g} is not a whole multiple of {src}")]
        )
    return h, per_control, per_dt
