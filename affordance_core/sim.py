"""The hammering task in MuJoCo: scene, randomised trials and their score.

../shared/DESIGN.md "Hammering task"; thesis 4.6-4.7 and 5.3-5.4. A wood box
stands on a table with a nail in it; the nail slides on a prismatic joint
whose wood resistance is the joint's own Coulomb ``frictionloss`` plus
damping, both solved implicitly by MuJoCo (no Python forces). The positioned
tool swings on a hinge about the world Y axis through its base, driven by a
constant torque until it first touches the nail, then released; the nail's
depth 0.5 s later is the trial's outcome. Every superquadric part collides as
its own convex mesh with its own analytic mass and inertia.

World frame: table top at z = 0, the nail on the X axis at the target
distance, the tool's base (its pivot) at the X-offset of thesis Algorithm 7,
``target_height_m`` above the nail head. A hinge angle of 0 is the tool
upright; positive angles swing its +X face down towards the nail.

Energy bounds the outcome: the friction's work, F x depth, cannot exceed what
the swing supplies (2 N*m x the angle swept, plus gravity), a few joules. The
nail friction F is therefore calibrated (see ``SceneParams.nail_friction_n``).
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from affordance_core.model import ToolModel, x_offset_m

SIM_VERSION = "2"
"""Bumped whenever a change here can change a trial's depth (it is part of variant ids)."""

TRIAL_STATUSES = ("ok", "miss", "negative", "unstable")
"""ok: the nail was struck and the depth read; miss: no tool-nail contact in the contact window;
negative: the nail came out; unstable: NaN state or a MuJoCo warning."""


@dataclass(frozen=True)
class SceneParams:
    """Everything physical about the hammering world but the tool. SI units.

    Given (DESIGN.md): nail mass, its total Coulomb friction and damping,
    the torque, the target distance and box height, the 2 s contact window and
    the 0.5 s read-out. Calibrated (not given): the contact stiffness (tied to
    the timestep), the tool-nail friction, the nail's size, the start angles
    and the jitter of a trial.
    """

    timestep_s: float = 2e-4
    """Largest timestep; each chunk of steps takes a shorter one where the tool moves fast."""
    min_timestep_s: float = 2e-6
    step_travel_m: float = 5e-4
    """Most any tool point may move relative to the nail in one step: no tunnelling through a 4 mm nail head."""
    target_distance_m: float = 0.325
    box_height_m: float = 0.05
    box_half_size_m: tuple[float, float] = (0.06, 0.06)
    target_height_m: float = 0.05
    """Height of the pivot above the nail head (thesis Algorithm 7)."""
    nail_mass_kg: float = 0.1
    nail_friction_n: float = 300.0
    """Calibrated, not the Gazebo world's nominal "total 1200 N". The friction's work, F x depth,
    is bounded by the swing's energy (2 N*m over ~1.3 rad plus gravity: 3-5 J for a 0.7-1 kg tool),
    so at 1200 N no tool passes ~4 mm, while the same group's Gazebo runs put hammers at 8-22 mm and
    pans at 9-19 mm. 300 N reproduces those class ranges (benchmarks/calibration.md); a "total"
    over several prismatic joints in series, each slipping at its share, would act so."""
    nail_damping_n_s_m: float = 40.0
    nail_protrusion_m: float = 0.03
    """Nail standing out of the box, head included, before the blow."""
    nail_head_radius_m: float = 0.006
    nail_head_height_m: float = 0.004
    nail_shank_radius_m: float = 0.0025
    nail_length_m: float = 0.1
    torque_n_m: float = 2.0
    contact_timeconst_steps: float = 2.0
    """Time constant of contacts, the nail's friction and limit, in timesteps: 2 is the stiffest MuJoCo
    allows. Set for the shortest step; MuJoCo's ``refsafe`` raises it to 2 steps of the step in use."""
    contact_dampratio: float = 1.0
    contact_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    friction_solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001)
    """Impedance of the nail's friction: near 1, or the soft constraint lets the nail creep under a resting tool."""
    tool_nail_friction: float = 0.4
    """Sliding friction of steel on steel, dry."""
    start_angle_rad: tuple[float, float] = (-0.3, 0.0)
    """Uniform range of the start angle (0 = upright, negative = raised further back)."""
    torque_jitter: float = 0.05
    """Relative half-range of the uniform torque jitter."""
    pivot_jitter_m: tuple[float, float, float] = (0.004, 0.002, 0.002)
    """Half-ranges of the uniform pivot jitter along X, Y, Z."""
    contact_window_s: float = 2.0
    readout_s: float = 0.5
    mesh_n_eta: int = 16
    mesh_n_omega: int = 32
    chunk_steps: int = 10
    """Steps between Python checks (contact, rest, NaN): the torque outlives first contact by at most this."""
    rest_speed_m_s: float = 1e-3
    rest_energy_j: float = 0.05
    """The nail has stopped when it moves slower than rest_speed and the tool's kinetic energy is below this
    (0.05 J could push the nail 0.04 mm against its friction)."""
    rest_duration_s: float = 0.02
    stall_speed_rad_s: float = 0.05
    stall_duration_s: float = 0.2
    """Before contact, a tool turning slower than stall_speed for this long has missed."""


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled hammering world for one tool: the spec, its model and the ids a trial needs."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    params: SceneParams
    pivot_m: np.ndarray
    tool_body: int
    hinge_qpos: int
    hinge_dof: int
    nail_qpos: int
    nail_dof: int
    actuator: int
    tool_geoms: np.ndarray
    nail_geoms: np.ndarray
    tool_radius_m: float
    """Farthest tool point from the hinge axis."""

    def xml(self) -> str:
        """The scene as MJCF."""
        return self.spec.to_xml()


@dataclass(frozen=True)
class TrialSetup:
    """The random draws of one trial."""

    pivot_offset_m: tuple[float, float, float]
    start_angle_rad: float
    torque_n_m: float


@dataclass(frozen=True)
class Trial:
    """One trial's outcome: depth (m, 0 unless ok), status, first contact time and hinge angle
    (s, rad; NaN on a miss), the raw nail displacement (m) and the time simulated (s)."""

    depth_m: float
    status: str
    contact_time_s: float
    contact_angle_rad: float
    nail_displacement_m: float
    simulated_s: float
    setup: TrialSetup


@dataclass(frozen=True)
class TrialsResult:
    """A variant's trials and their score (thesis 4.7.1)."""

    depths_m: tuple[float, ...]
    statuses: tuple[str, ...]
    mode_m: float
    category: int
    trials: tuple[Trial, ...] = field(default=(), repr=False)


# ------------------------------------------------------------------ scene
def _contact_solref(params: SceneParams) -> list[float]:
    return [params.contact_timeconst_steps * params.min_timestep_s, params.contact_dampratio]


def build_spec(model: ToolModel, params: SceneParams = SceneParams()) -> tuple[mujoco.MjSpec, np.ndarray]:
    """The hammering world of a positioned tool as an ``MjSpec``, and its pivot (3,) in the world, m."""
    p = params
    solref = _contact_solref(p)
    spec = mujoco.MjSpec()
    spec.modelname = f"hammering_{model.name}"
    spec.option.timestep = p.timestep_s
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    world = spec.worldbody
    # Collision groups: the tool (contype 2) meets the world and nail (conaffinity 2); nothing else
    # collides, so the nail's shank slides through the box (the joint is the wood) and parts don't
    # collide with each other.
    static = dict(contype=1, conaffinity=2, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0])
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01], **static)
    bx, by = p.box_half_size_m
    world.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[bx, by, p.box_height_m / 2],
                   pos=[p.target_distance_m, 0.0, p.box_height_m / 2], rgba=[0.6, 0.4, 0.2, 1.0],
                   friction=[0.5, 0.005, 0.0001], **static)

    head_top_z = p.box_height_m + p.nail_protrusion_m
    nail = world.add_body(name="nail", pos=[p.target_distance_m, 0.0, head_top_z])
    # Inertia of a solid rod about its centre, which lies half a nail length below the head top.
    rod = p.nail_mass_kg * p.nail_length_m**2 / 12.0
    nail.explicitinertial = True
    nail.mass = p.nail_mass_kg
    nail.ipos = [0.0, 0.0, -p.nail_length_m / 2]
    nail.inertia = [rod, rod, p.nail_mass_kg * p.nail_shank_radius_m**2 / 2]
    # Axis down: qpos is the depth driven in. The upper limit is the head flush with the box.
    nail.add_joint(name="nail_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0.0, 0.0, -1.0],
                   frictionloss=p.nail_friction_n, damping=p.nail_damping_n_s_m,
                   solref_friction=solref, solref_limit=solref,
                   solimp_friction=list(p.friction_solimp) + [0.5, 2.0],
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   range=[-p.nail_protrusion_m, p.nail_protrusion_m - p.nail_head_height_m])
    metal = dict(contype=1, conaffinity=2, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0],
                 friction=[p.tool_nail_friction, 0.005, 0.0001], rgba=[0.7, 0.7, 0.75, 1.0])
    nail.add_geom(name="nail_head", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[p.nail_head_radius_m, p.nail_head_height_m / 2, 0.0],
                  pos=[0.0, 0.0, -p.nail_head_height_m / 2], **metal)
    shank = p.nail_length_m - p.nail_head_height_m
    nail.add_geom(name="nail_shank", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[p.nail_shank_radius_m, shank / 2, 0.0],
                  pos=[0.0, 0.0, -p.nail_head_height_m - shank / 2], **metal)

    reach_x = x_offset_m(model, p.target_distance_m, p.target_height_m)
    pivot = np.array([reach_x, 0.0, head_top_z + p.target_height_m])
    tool = world.add_body(name="tool", pos=pivot.tolist())
    tool.add_joint(name="swing", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0])
    # A massless root would be rejected; it carries the grasp part, the other parts ride in welded children.
    labels = [model.grasp_label] + sorted(set(model.parts) - {model.grasp_label})
    for i, label in enumerate(labels):
        sq = model.parts[label]
        props = sq.mass_properties()
        body = tool if i == 0 else tool.add_body(name=f"part_{label}")
        inertia = props.inertia_kg_m2(model.density_kg_m3)
        body.explicitinertial = True
        body.mass = model.density_kg_m3 * props.volume_m3
        body.ipos = props.centroid_m.tolist()
        body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        vertices, faces = sq.mesh(p.mesh_n_eta, p.mesh_n_omega)
        spec.add_mesh(name=f"part_{label}", uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist())
        body.add_geom(name=f"part_{label}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"part_{label}",
                      contype=2, conaffinity=1, solref=solref, solimp=list(p.contact_solimp) + [0.5, 2.0],
                      friction=[p.tool_nail_friction, 0.005, 0.0001],
                      rgba=[0.8, 0.3, 0.2, 1.0] if label == model.action_label else [0.6, 0.5, 0.3, 1.0])
    spec.add_actuator(name="swing_torque", target="swing", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      gear=[1.0, 0, 0, 0, 0, 0], ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE)
    return spec, pivot


def tool_radius_m(model: ToolModel, params: SceneParams = SceneParams()) -> float:
    """Farthest distance of the tool's collision meshes from the hinge axis (Y through the base), m."""
    vertices = np.vstack([sq.mesh(params.mesh_n_eta, params.mesh_n_omega)[0] for sq in model.parts.values()])
    return float(np.max(np.hypot(vertices[:, 0], vertices[:, 2])))


def build_scene(model: ToolModel, params: SceneParams = SceneParams()) -> Scene:
    """Build and compile the hammering world of a positioned tool."""
    spec, pivot = build_spec(model, params)
    m = spec.compile()
    tool_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "tool")
    hinge = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "swing")
    slide = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "nail_slide")
    nail_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "nail")
    tool_geoms = np.array([g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH])
    nail_geoms = np.flatnonzero(m.geom_bodyid == nail_body)
    return Scene(spec=spec, model=m, params=params, pivot_m=pivot, tool_body=tool_body,
                 hinge_qpos=int(m.jnt_qposadr[hinge]), hinge_dof=int(m.jnt_dofadr[hinge]),
                 nail_qpos=int(m.jnt_qposadr[slide]), nail_dof=int(m.jnt_dofadr[slide]),
                 actuator=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "swing_torque"),
                 tool_geoms=tool_geoms, nail_geoms=nail_geoms, tool_radius_m=tool_radius_m(model, params))


def save_mjcf(model: ToolModel, path: str | os.PathLike[str], params: SceneParams = SceneParams()) -> str:
    """Write the tool's hammering world as MJCF to ``path`` (meshes inline) and return the XML."""
    from affordance_core.io import atomic_path

    xml = build_spec(model, params)[0].to_xml()
    with atomic_path(path) as tmp:
        tmp.write_text(xml, encoding="utf-8")
    return xml


# ------------------------------------------------------------------ trials
def stable_seed(seed: str | int, trial: int) -> np.random.Generator:
    """A generator seeded from a stable id (a variant id string or an int) and the trial index."""
    digest = hashlib.sha256(f"{seed}".encode()).digest()
    return np.random.default_rng([int.from_bytes(digest[:8], "little"), int(trial)])


def trial_setup(seed: str | int, trial: int, params: SceneParams = SceneParams()) -> TrialSetup:
    """The random draws of trial ``trial`` of the variant ``seed``."""
    rng = stable_seed(seed, trial)
    offset = rng.uniform(-1.0, 1.0, 3) * np.asarray(params.pivot_jitter_m)
    lo, hi = params.start_angle_rad
    angle = float(rng.uniform(lo, hi))
    torque = params.torque_n_m * float(1.0 + params.torque_jitter * rng.uniform(-1.0, 1.0))
    return TrialSetup(pivot_offset_m=tuple(float(v) for v in offset), start_angle_rad=angle, torque_n_m=torque)


def trial_status(depth_m: float, touched: bool, unstable: bool) -> str:
    """A trial's status from its end state (precedence: unstable, miss, negative, ok)."""
    if unstable or not math.isfinite(depth_m):
        return "unstable"
    if not touched:
        return "miss"
    if depth_m < 0.0:
        return "negative"
    return "ok"


def run_trial(scene: Scene, setup: TrialSetup,
              observer: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None) -> Trial:
    """Simulate one trial in a private copy of the scene's model (thread-safe; stepped in chunks).

    ``observer(model, data)``, if given, is called at the start and after every chunk
    of steps (to record frames, say); it must not change the state.
    """
    p = scene.params
    m = copy.copy(scene.model)
    m.body_pos[scene.tool_body] = scene.pivot_m + np.asarray(setup.pivot_offset_m)
    d = mujoco.MjData(m)
    d.qpos[scene.hinge_qpos] = setup.start_angle_rad
    d.ctrl[scene.actuator] = setup.torque_n_m
    mujoco.mj_forward(m, d)
    if observer is not None:
        observer(m, d)
    nail_geoms = scene.nail_geoms
    hinge_dof, nail_dof = scene.hinge_dof, scene.nail_dof
    # The tool's moment of inertia about the pivot (its mass-matrix diagonal, constant: one hinge).
    unit, column = np.zeros(m.nv), np.zeros(m.nv)
    unit[scene.hinge_dof] = 1.0
    mujoco.mj_mulM(m, d, column, unit)
    tool_inertia = float(column[scene.hinge_dof])
    contact_time = contact_angle = math.nan
    still_since = math.nan
    unstable = False
    while True:
        # The step for this chunk: short enough that no tool point moves past step_travel_m.
        speed = abs(d.qvel[hinge_dof]) * scene.tool_radius_m + abs(d.qvel[nail_dof])
        step = p.step_travel_m / speed if speed > 0 else p.timestep_s
        m.opt.timestep = min(p.timestep_s, max(p.min_timestep_s, step))
        mujoco.mj_step(m, d, nstep=p.chunk_steps)
        if observer is not None:
            observer(m, d)
        t = d.time
        if d.warning.number.any() or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            unstable = True
            break
        omega = d.qvel[hinge_dof]
        if math.isnan(contact_time):
            if d.ncon and _touches(d, nail_geoms):
                contact_time, contact_angle, still_since = t, float(d.qpos[scene.hinge_qpos]), math.nan
                d.ctrl[scene.actuator] = 0.0
                continue
            if t >= p.contact_window_s - 0.5 * p.min_timestep_s:
                break
            # A tool held up by the table or box, or too heavy for the torque, will never reach the nail.
            still, wait = abs(omega) < p.stall_speed_rad_s, p.stall_duration_s
        else:
            if t - contact_time >= p.readout_s - 0.5 * p.min_timestep_s:
                break
            # The nail has stopped for good once it is still and the tool has too little energy to move it.
            still = abs(d.qvel[nail_dof]) < p.rest_speed_m_s and 0.5 * tool_inertia * omega * omega < p.rest_energy_j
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
                 contact_angle_rad=contact_angle, nail_displacement_m=depth, simulated_s=float(d.time), setup=setup)


def _touches(d: mujoco.MjData, nail_geoms: np.ndarray) -> bool:
    # Only tool geoms collide with anything, so any contact with a nail geom is the tool on the nail.
    geom = d.contact.geom[: d.ncon]
    return bool(np.any(np.isin(geom[:, 0], nail_geoms) | np.isin(geom[:, 1], nail_geoms)))


def simulate_trials(model: ToolModel, n_trials: int = 10, seed: str | int = 0,
                    params: SceneParams = SceneParams(), scene: Scene | None = None) -> TrialsResult:
    """Run ``n_trials`` randomised trials of a tool and score them (mode with epsilon 1 mm, category).

    ``seed`` is the variant's stable id; a prebuilt ``scene`` (of this model) replaces ``params``.
    """
    scene = scene or build_scene(model, params)
    trials = tuple(run_trial(scene, trial_setup(seed, i, scene.params)) for i in range(n_trials))
    depths = tuple(t.depth_m for t in trials)
    mode = mode_depth_m(depths, n_trials)
    return TrialsResult(depths_m=depths, statuses=tuple(t.status for t in trials), mode_m=mode,
                        category=depth_category(mode), trials=trials)


# ------------------------------------------------------------------ score
def mode_depth_m(depths_m: Sequence[float], n_trials: int | None = None) -> float:
    """Mode with epsilon 1 mm (thesis 4.7.1): the most common whole millimetre, m.

    Depths are rounded to integer millimetre bins; non-finite and negative
    depths count 0, and so does every missing trial up to ``n_trials``. Ties
    go to the smallest bin, as Matlab's ``mode`` does.
    """
    mm = [int(round(d * 1000.0)) if math.isfinite(d) and d > 0 else 0 for d in depths_m]
    mm += [0] * max(0, (n_trials or 0) - len(mm))
    if not mm:
        return 0.0
    values, counts = np.unique(np.array(mm), return_counts=True)
    return float(values[np.argmax(counts)]) / 1000.0  # np.unique sorts, argmax takes the first (smallest) tie


CATEGORY_NAMES = {1: "no good", 2: "slightly effective", 3: "good with effort", 4: "very good"}
"""Names of the depth categories (DESIGN.md), as the human ratings use them."""


def depth_category(depth_m: float) -> int:
    """DESIGN.md depth category: >= 10 mm 4 (very good), > 5 mm 3, > 1 mm 2, else 1 (no good)."""
    mm = round(depth_m * 1000.0, 6)  # 0.01 m is 10 mm, not 9.999...
    if mm >= 10.0:
        return 4
    if mm > 5.0:
        return 3
    if mm > 1.0:
        return 2
    return 1
