"""The hammering task in MuJoCo: a person's arm swings the tool at a nail, in seeded, randomised trials.

../shared/DESIGN.md "Hammering task"; thesis 4.6-4.7 and 5.3-5.4; the strike
model is docs/strike.md. A wood box stands on a table with a common nail in
it; the nail slides on a prismatic joint whose wood resistance is the joint's
own Coulomb ``frictionloss`` plus damping, both solved implicitly by MuJoCo.
The tool is held in a forearm and hand of adult anthropometry
(``affordance_core.arm``), hinged at the elbow and driven by a Hill-type
extensor torque that falls with joint speed. At the first touch of the nail
the drive stops and the grip lets the tool carry its own momentum into the
blow: a hand's grip is soft over the few milliseconds a blow lasts, so the
arm behind it adds little (without this a spoon would drive a nail with the
arm's energy). The nail's depth 0.5 s later is the trial's outcome. Each
trial aims with a person's error, sideways and along the swing, so a narrow
or rounded striking end can glance off or miss the 7 mm nail head. Every
superquadric part collides as its own convex mesh with its own analytic mass
and inertia.

World frame: table top at z = 0, the nail on the X axis at the target
distance. The tool is positioned as the thesis does (grasp axis +Z, striking
face +X, base at the origin), the forearm in line with the handle behind it,
and the elbow placed so that the nominal blow (``nominal_blow``: the action
part's centre level with the elbow) lands the action part's lowest point on
the nail head. An elbow angle of 0 holds the tool upright; positive angles
swing its +X face down towards the nail.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from affordance_core.arm import axis_rotation, hill_torque_n_m
from affordance_core.mjcf import diverged, set_inertial, tool_part_bodies
from affordance_core.model import ToolModel
from affordance_core.strike import Blow, SceneParams, nail_mass_kg, nail_travel_m, nominal_blow
from affordance_core.trials import stable_seed

FRAME_INTERVAL_S = 0.01
SIM_VERSION = "3"
"""Bumped whenever a change here can change a trial's depth (it is part of variant ids)."""


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled hammering world for one tool: the spec, its model and the ids a trial needs.

    pivot_m: the elbow (3,), m. tool_base_m: the tool frame's origin with the
    elbow at 0 (3,), m. contact_angle_rad: the nominal blow's elbow angle
    (:func:`nominal_blow`). tool_radius_m: farthest collision-mesh vertex from the
    elbow, m; tool_size_m: from the tool's centre of mass, m.
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    params: SceneParams
    pivot_m: np.ndarray
    tool_base_m: np.ndarray
    tool_body: int
    arm_bodies: np.ndarray
    hinge_qpos: int
    hinge_dof: int
    tool_qpos: int
    nail_qpos: int
    nail_dof: int
    actuator: int
    grip: int
    tool_geoms: np.ndarray
    nail_geoms: np.ndarray
    contact_angle_rad: float
    tool_radius_m: float
    tool_size_m: float
    tool_mass_kg: float
    tool_inertia_max_kg_m2: float

    def xml(self) -> str:
        """The scene as MJCF."""
        return self.spec.to_xml()


@dataclass(frozen=True)
class TrialSetup:
    """The random draws of one trial: the aim error at the nail head (m, along the swing and sideways),
    the arc swung to the nominal blow (rad) and this blow's peak torque (N*m)."""

    aim_offset_m: tuple[float, float]
    swing_arc_rad: float
    peak_torque_n_m: float


@dataclass(frozen=True)
class Trial:
    """One trial's outcome: depth (m, 0 unless ok), status, first contact time, elbow angle and elbow speed
    (s, rad, rad/s; NaN on a miss), the raw nail displacement (m) and the time simulated (s)."""

    depth_m: float
    status: str
    contact_time_s: float
    contact_angle_rad: float
    contact_speed_rad_s: float
    nail_displacement_m: float
    simulated_s: float
    setup: TrialSetup

    @property
    def outcome(self) -> float:
        """The task's outcome: the nail depth, m."""
        return self.depth_m


# ------------------------------------------------------------------ scene
def _contact_solref(params: SceneParams) -> list[float]:
    return [params.contact_timeconst_steps * params.min_timestep_s, params.contact_dampratio]


def build_spec(model: ToolModel, params: SceneParams = SceneParams()) -> tuple[mujoco.MjSpec, np.ndarray]:
    """The hammering world of a positioned tool as an ``MjSpec``, and its elbow (3,) in the world, m."""
    spec, pivot, _, _ = _build_spec(model, params)
    return spec, pivot


def _build_spec(model: ToolModel, params: SceneParams) -> tuple[mujoco.MjSpec, np.ndarray, Blow, np.ndarray]:
    """``build_spec``'s spec and elbow, the nominal blow and the tool's collision-mesh vertices (n, 3) in its frame."""
    p, arm = params, params.arm
    solref = _contact_solref(p)
    spec = mujoco.MjSpec()
    spec.modelname = f"hammering_{model.name}"
    spec.option.timestep = p.timestep_s
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    world = spec.worldbody
    # Collision groups: the tool (contype 2) meets the world and nail (conaffinity 2); nothing else
    # collides, so the nail's shank slides through the box (the joint is the wood), parts don't collide
    # with each other and the arm with nothing.
    static = dict(contype=1, conaffinity=2, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0])
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01], **static)
    bx, by = p.box_half_size_m
    world.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[bx, by, p.box_height_m / 2],
                   pos=[p.target_distance_m, 0.0, p.box_height_m / 2], rgba=[0.6, 0.4, 0.2, 1.0],
                   friction=[0.5, 0.005, 0.0001], **static)

    head_top_z = p.box_height_m + p.nail_protrusion_m
    nail = world.add_body(name="nail", pos=[p.target_distance_m, 0.0, head_top_z])
    nail.explicitinertial = True
    nail.mass = nail_mass_kg(p)
    nail.ipos = [0.0, 0.0, -p.nail_length_m / 2]
    rod = nail.mass * p.nail_length_m**2 / 12.0  # a solid rod about its centre
    nail.inertia = [rod, rod, nail.mass * p.nail_shank_radius_m**2 / 2]
    # Axis down: qpos is the depth driven in. The upper limit is the head flush with the box.
    nail.add_joint(name="nail_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, -1.0],
                   frictionloss=p.nail_friction_n, damping=p.nail_damping_n_s_m,
                   solref_friction=solref, solref_limit=solref,
                   solimp_friction=list(p.friction_solimp) + [0.5, 2.0],
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   range=[-p.nail_protrusion_m, nail_travel_m(p)])
    metal = dict(contype=1, conaffinity=2, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0],
                 friction=[p.tool_nail_friction, 0.005, 0.0001], rgba=[0.7, 0.7, 0.75, 1.0])
    nail.add_geom(name="nail_head", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[p.nail_head_radius_m, p.nail_head_height_m / 2, 0.0],
                  pos=[0.0, 0.0, -p.nail_head_height_m / 2], **metal)
    shank = p.nail_length_m - p.nail_head_height_m
    nail.add_geom(name="nail_shank", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[p.nail_shank_radius_m, shank / 2, 0.0],
                  pos=[0.0, 0.0, -p.nail_head_height_m - shank / 2], **metal)

    # The elbow, placed so the nominal blow's striking point lands on the nail head's centre.
    blow = nominal_blow(model, p)
    pivot = np.array([p.target_distance_m, 0.0, head_top_z]) - blow.strike_from_elbow_m
    base = pivot - blow.elbow_m

    along = np.array([0.0, 0.0, 1.0])  # from the elbow up the forearm to the hand, in line with the grasp axis
    swing_axis = np.array([0.0, 1.0, 0.0])
    forearm = world.add_body(name="forearm", pos=pivot.tolist())
    forearm.add_joint(name="elbow", type=mujoco.mjtJoint.mjJNT_HINGE, axis=swing_axis.tolist())
    hand = forearm.add_body(name="hand", pos=(arm.forearm.length_m * along).tolist())
    skin = dict(contype=0, conaffinity=0, rgba=[0.85, 0.7, 0.6, 0.6])
    for body, segment, radius in ((forearm, arm.forearm, 0.03), (hand, arm.hand, 0.025)):
        set_inertial(body, segment.mass_kg(arm.body_mass_kg), segment.com_share * segment.length_m * along,
                     segment.inertia_kg_m2(arm.body_mass_kg, along, swing_axis))
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0.0, 0.0],
                      fromto=[0.0, 0.0, 0.0, *(segment.length_m * along)], **skin)

    tool = world.add_body(name="tool", pos=base.tolist())
    tool.add_freejoint(name="tool_free")
    meshes = []
    for label, body in tool_part_bodies(tool, model).items():
        sq = model.parts[label]
        vertices, faces = sq.mesh(p.mesh_n_eta, p.mesh_n_omega)
        meshes.append(vertices)
        spec.add_mesh(name=f"part_{label}", uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist())
        body.add_geom(name=f"part_{label}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"part_{label}",
                      contype=2, conaffinity=1, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0],
                      friction=[p.tool_nail_friction, 0.005, 0.0001],
                      rgba=[0.8, 0.3, 0.2, 1.0] if label == model.action_label else [0.6, 0.5, 0.3, 1.0])
    # The grip: the tool welded to the hand in their pose at qpos0, released at the blow.
    # data: the anchor on the tool (its origin), the tool's position and orientation in the hand's frame
    # (both frames keep the world's axes at qpos0), and a torque scale of 1.
    hand_origin = pivot + arm.forearm.length_m * along
    spec.add_equality(name="grip", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      name1="hand", name2="tool", solref=solref, solimp=list(p.grip_solimp) + [0.5, 2.0],
                      data=[0.0, 0.0, 0.0, *(base - hand_origin), 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    # The extensors: torque = biasprm[0] + biasprm[2] * speed, the tangent of Hill's curve that run_trial
    # sets at each chunk's speed.
    spec.add_actuator(name="extensors", target="elbow", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      gear=[1.0, 0, 0, 0, 0, 0], ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
                      gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[0.0] * 10,
                      biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0.0] * 10)
    return spec, pivot, blow, np.vstack(meshes)


def build_scene(model: ToolModel, params: SceneParams = SceneParams()) -> Scene:
    """Build and compile the hammering world of a positioned tool."""
    spec, pivot, blow, vertices = _build_spec(model, params)
    m = spec.compile()
    body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
    joint = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
    tool_body, nail_body = body("tool"), body("nail")
    tool_geoms = np.array([g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH])
    return Scene(spec=spec, model=m, params=params, pivot_m=pivot, tool_base_m=pivot - blow.elbow_m,
                 tool_body=tool_body, arm_bodies=np.array([body("forearm"), body("hand")]),
                 hinge_qpos=int(m.jnt_qposadr[joint("elbow")]), hinge_dof=int(m.jnt_dofadr[joint("elbow")]),
                 tool_qpos=int(m.jnt_qposadr[joint("tool_free")]),
                 nail_qpos=int(m.jnt_qposadr[joint("nail_slide")]), nail_dof=int(m.jnt_dofadr[joint("nail_slide")]),
                 actuator=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "extensors"),
                 grip=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grip"),
                 tool_geoms=tool_geoms, nail_geoms=np.flatnonzero(m.geom_bodyid == nail_body),
                 contact_angle_rad=blow.contact_angle_rad,
                 tool_radius_m=float(np.max(np.linalg.norm(vertices - blow.elbow_m, axis=1))),
                 tool_size_m=float(np.max(np.linalg.norm(vertices - model.center_of_mass_m, axis=1))),
                 tool_mass_kg=float(model.mass_kg),
                 tool_inertia_max_kg_m2=float(np.max(model.principal_inertia_kg_m2)))


# ------------------------------------------------------------------ trials
def trial_setup(seed: str | int, trial: int, params: SceneParams = SceneParams()) -> TrialSetup:
    """The random draws of trial ``trial`` of the variant ``seed``: a Gaussian aim error, a uniform swing arc,
    a uniform effort."""
    rng = stable_seed(seed, trial)
    aim = rng.normal(0.0, 1.0, 2) * np.asarray(params.aim_sd_m)
    arc = float(rng.uniform(*params.swing_arc_rad))
    torque = params.arm.peak_torque_n_m * float(1.0 + params.effort_jitter * rng.uniform(-1.0, 1.0))
    return TrialSetup(aim_offset_m=(float(aim[0]), float(aim[1])), swing_arc_rad=arc, peak_torque_n_m=torque)


def trial_status(depth_m: float, touched: bool, unstable: bool) -> str:
    """A trial's status from its end state (precedence: unstable, miss, negative, ok)."""
    if unstable or not math.isfinite(depth_m):
        return "unstable"
    if not touched:
        return "miss"
    if depth_m < 0.0:
        return "negative"
    return "ok"


def _start(scene: Scene, setup: TrialSetup) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A private copy of the model and its data at the trial's start: arm raised, tool in the hand, aim applied."""
    m = copy.copy(scene.model)
    # Aim: the person's error moves the whole arm; along the swing is along X (the level tool's axis).
    shift = np.array([setup.aim_offset_m[0], setup.aim_offset_m[1], 0.0])
    pivot = scene.pivot_m + shift
    m.body_pos[scene.arm_bodies[0]] = pivot
    d = mujoco.MjData(m)
    angle = scene.contact_angle_rad - setup.swing_arc_rad
    d.qpos[scene.hinge_qpos] = angle
    q = scene.tool_qpos
    d.qpos[q:q + 3] = pivot + axis_rotation(1, angle) @ (scene.tool_base_m + shift - pivot)
    d.qpos[q + 3:q + 7] = [math.cos(0.5 * angle), 0.0, math.sin(0.5 * angle), 0.0]
    mujoco.mj_forward(m, d)
    return m, d


def run_trial(scene: Scene, setup: TrialSetup,
              observer: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None) -> Trial:
    """Simulate one trial in a private copy of the scene's model (thread-safe; stepped in chunks).

    ``observer(model, data)``, if given, is called at the start and after every chunk
    of steps (to record frames, say); it must not change the state.
    """
    p, arm = scene.params, scene.params.arm
    m, d = _start(scene, setup)
    if observer is not None:
        observer(m, d)
    nail_geoms = scene.nail_geoms
    hinge_dof, nail_dof, act = scene.hinge_dof, scene.nail_dof, scene.actuator
    contact_time = contact_angle = contact_speed = math.nan
    still_since = math.nan
    unstable = False
    while True:
        omega = float(d.qvel[hinge_dof])
        travel, nstep = p.step_travel_m, p.chunk_steps
        if math.isnan(contact_time):
            # Hill's torque, linearised at this chunk's speed (MuJoCo adds the velocity term each step).
            torque, slope = hill_torque_n_m(omega, setup.peak_torque_n_m, arm.max_speed_rad_s, arm.hill_curvature)
            m.actuator_biasprm[act, 0] = torque - slope * omega
            m.actuator_biasprm[act, 2] = slope
            speed = abs(omega) * scene.tool_radius_m
            # Far from the nail a chunk may cover half the gap; near it, single short steps.
            gap = _nail_gap_m(m, d, scene)
            if gap < p.near_nail_m:
                nstep = 1
            else:
                travel = max(travel, 0.5 * gap / p.chunk_steps)
        else:
            tool_w, tool_v = d.cvel[scene.tool_body, :3], d.cvel[scene.tool_body, 3:]
            speed = float(np.linalg.norm(tool_v) + np.linalg.norm(tool_w) * scene.tool_size_m)
        # The step for this chunk: short enough that no tool point moves past ``travel``.
        speed += abs(d.qvel[nail_dof])
        step = travel / speed if speed > 0 else p.timestep_s
        m.opt.timestep = min(p.timestep_s, max(p.min_timestep_s, step))
        mujoco.mj_step(m, d, nstep=nstep)
        if observer is not None:
            observer(m, d)
        t = d.time
        if diverged(d):
            unstable = True
            break
        touching = bool(d.ncon) and _touches(d, nail_geoms)
        if math.isnan(contact_time):
            if touching:
                contact_time, contact_angle, still_since = t, float(d.qpos[scene.hinge_qpos]), math.nan
                contact_speed = float(d.qvel[hinge_dof])
                _release(m, d, scene)
                continue
            if (t >= p.contact_window_s - 0.5 * p.min_timestep_s
                    or d.qpos[scene.hinge_qpos] > scene.contact_angle_rad + p.follow_through_rad):
                break
            # A tool held up by the table or box will never reach the nail.
            still, wait = abs(float(d.qvel[hinge_dof])) < p.stall_speed_rad_s, p.stall_duration_s
        else:
            if t - contact_time >= p.readout_s - 0.5 * p.min_timestep_s:
                break
            # The nail has stopped for good once it is still and the tool has left it or is nearly at rest.
            still = (abs(d.qvel[nail_dof]) < p.rest_speed_m_s
                     and (not touching or _tool_energy_j(d, scene) < p.rest_energy_j))
            wait = p.rest_duration_s
        if not still:
            still_since = math.nan
        elif math.isnan(still_since):
            still_since = t
        elif t - still_since >= wait:
            break
    touched = not math.isnan(contact_time)
    depth = float(d.qpos[scene.nail_qpos])
    status = trial_status(depth, touched, unstable)
    return Trial(depth_m=depth if status == "ok" else 0.0, status=status, contact_time_s=contact_time,
                 contact_angle_rad=contact_angle, contact_speed_rad_s=contact_speed, nail_displacement_m=depth,
                 simulated_s=float(d.time), setup=setup)


def _release(m: mujoco.MjModel, d: mujoco.MjData, scene: Scene) -> None:
    """The blow: the drive stops, the grip lets go and the arm, which no longer matters, is held still."""
    m.actuator_biasprm[scene.actuator, [0, 2]] = 0.0
    d.eq_active[scene.grip] = 0
    m.body_gravcomp[scene.arm_bodies] = 1.0
    d.qvel[scene.hinge_dof] = 0.0


def _tool_energy_j(d: mujoco.MjData, scene: Scene) -> float:
    """An upper bound of the free tool's kinetic energy, J (``cvel`` is taken at its centre of mass)."""
    w, v = d.cvel[scene.tool_body, :3], d.cvel[scene.tool_body, 3:]
    return 0.5 * (scene.tool_mass_kg * float(v @ v) + scene.tool_inertia_max_kg_m2 * float(w @ w))


def _touches(d: mujoco.MjData, nail_geoms: np.ndarray) -> bool:
    # Only tool geoms collide with anything, so any contact with a nail geom is the tool on the nail.
    geom = d.contact.geom[: d.ncon]
    return bool(np.any(np.isin(geom[:, 0], nail_geoms) | np.isin(geom[:, 1], nail_geoms)))


def _nail_gap_m(m: mujoco.MjModel, d: mujoco.MjData, scene: Scene, reach_m: float = 0.2) -> float:
    """Distance from the tool's nearest part to the nail head, m (``reach_m`` when farther)."""
    head = int(scene.nail_geoms[0])
    return min(mujoco.mj_geomDistance(m, d, int(g), head, reach_m, None) for g in scene.tool_geoms)


def camera(scene: Scene) -> dict:
    """Where a side view of the blow looks from (-Y, so the swing is seen in profile): MuJoCo free-camera
    settings. The elbow sits level with the nail head; the raised tool reaches tool_radius_m above it."""
    nail_x = scene.params.target_distance_m
    return {"lookat": [0.5 * (nail_x + scene.pivot_m[0]), 0.0, scene.pivot_m[2] + 0.3 * scene.tool_radius_m],
            "distance": 2.6 * max(scene.tool_radius_m, 0.15), "azimuth": 90.0, "elevation": -8.0}
