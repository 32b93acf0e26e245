"""MuJoCo scene pieces every task's world shares: a body's inertial, a positioned tool's part bodies, the
solver and the held tool, the check that a run went wrong, and a rotation's quaternion."""

from __future__ import annotations

import mujoco
import numpy as np

from affordance_core.arm import Arm, grip_m
from affordance_core.model import ToolModel


def set_inertial(body: mujoco.MjsBody, mass_kg: float, centre_m, inertia_kg_m2: np.ndarray) -> None:
    """Give ``body`` an explicit inertial: mass (kg), centre of mass in its frame (m), full 3x3 inertia about
    that centre (kg*m^2)."""
    body.explicitinertial = True
    body.mass = mass_kg
    body.ipos = list(map(float, centre_m))
    i = inertia_kg_m2
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def tool_part_bodies(tool: mujoco.MjsBody, model: ToolModel) -> dict[int, mujoco.MjsBody]:
    """One body per part of a positioned tool, each with its superquadric's mass and inertia at the tool's
    density: the grasp part in ``tool`` itself (a massless root would be rejected), the others in welded
    children named ``part_<label>``. Label -> body, for the task to add its collision geoms to."""
    labels = [model.grasp_label] + sorted(set(model.parts) - {model.grasp_label})
    bodies = {}
    for i, label in enumerate(labels):
        props = model.parts[label].mass_properties()
        body = tool if i == 0 else tool.add_body(name=f"part_{label}")
        set_inertial(body, model.density_kg_m3 * props.volume_m3, props.centroid_m,
                     props.inertia_kg_m2(model.density_kg_m3))
        bodies[label] = body
    return bodies


def world_spec(name: str, timestep_s: float, solver_iterations: int, newton: bool = False) -> mujoco.MjSpec:
    """A task's world: gravity, implicit-fast integration, a light and its solver: projected Gauss-Seidel
    with ``solver_iterations`` (MuJoCo's Newton solver slows to a crawl on a hundred touching bodies, a box of
    grains), or with ``newton`` Newton's on sparse Jacobians (a pancake of 15 welded tiles: 2.4 times PGS's
    speed, whose dense projection and solve of ~200 constraint rows took three quarters of each step)."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.option.timestep = timestep_s
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON if newton else mujoco.mjtSolver.mjSOL_PGS
    if newton:
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    spec.option.iterations = solver_iterations
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0.0, -1.0, 2.0],
                             dir=[0.0, 0.5, -1.0], diffuse=[0.8, 0.8, 0.8])
    return spec


def held_tool(spec: mujoco.MjSpec, model: ToolModel, pieces: dict[int, list[np.ndarray]], grip_timeconst_s: float,
              hand: Arm | None = None, **collision) -> None:
    """A kinematic forearm (the mocap body ``hand``) and the tool, a free body ``tool`` of its own mass welded to it
    (time constant ``grip_timeconst_s``; the frames coincide), its parts' collision ``pieces`` (label -> convex
    vertex sets in the positioned frame, m) as meshes ``part_<label>_<i>`` with the ``collision`` attributes.
    With a ``hand`` (an :class:`Arm`), the tool carries that arm's hand (de Leva's mass and inertia, no
    geometry), its centre at the arm's grip (``arm.grip_m``): the weld is the wrist, and the hand's fingers
    hold the tool rigidly.

    The tool is not itself the mocap body: a mocap body has no velocity in its contacts, so friction would act
    on what it touches as if it stood still. The hand rides with the tool because MuJoCo's soft weld pulls
    with an acceleration, not a force: its give under a load goes as the load over the welded body's mass, so
    a 4 g chopstick welded alone gave under a 40 g pancake as a 0.45 kg hand holding it does not."""
    world = spec.worldbody
    world.add_body(name="hand", mocap=True)
    tool = world.add_body(name="tool")
    tool.add_freejoint(name="tool_free")
    for label, body in tool_part_bodies(tool, model).items():
        for i, vertices in enumerate(pieces[label]):
            name = f"part_{label}_{i}"
            spec.add_mesh(name=name, uservert=np.asarray(vertices).ravel().tolist())
            body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, **collision,
                          rgba=[0.8, 0.3, 0.2, 1.0] if label == model.action_label else [0.6, 0.5, 0.3, 1.0])
    if hand is not None:
        # The hand's long axis across the grasp axis (+Z), its flexion axis the third.
        palm = tool.add_body(name="held_hand")
        set_inertial(palm, hand.hand.mass_kg(hand.body_mass_kg), grip_m(model, hand),
                     hand.hand.inertia_kg_m2(hand.body_mass_kg, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])))
    # data: anchor, relative position and quaternion (the frames coincide), torque scale.
    spec.add_equality(name="grip", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY, name1="hand",
                      name2="tool", solref=[grip_timeconst_s, 1.0],
                      data=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])


def diverged(data: mujoco.MjData) -> bool:
    """Whether a simulation has gone wrong: a MuJoCo warning was raised, or a position or velocity is not finite."""
    return bool(data.warning.number.any()) or not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all())


def quaternion(rotation: np.ndarray) -> np.ndarray:
    """MuJoCo's unit quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation).ravel())
    return quat
