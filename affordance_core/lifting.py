"""The lifting task in MuJoCo: the held tool slides flat along a pan under a pancake and lifts it; the share
of the pancake's mass lifted clear.

After the group's Gazebo world (issue 20): the tool moves along X, then up
along Z, and the pancake's particles above a height are counted. The pancake
is a disc of spheres in a square lattice, grouped in tiles of 3 x 3 (each a
rigid body) welded softly to their neighbours, so it bends under its own
weight where it overhangs the tool, and drapes over a narrow one. The tool
is held by its grasp part (the forearm, kinematic, is a mocap body; the tool
is a free body of its own mass, carrying the hand's, welded to it; a person's
arm does not slow for a pancake of 40 g, so the arm's inertia does not enter)
with its action part laid flat on the pan (its thinnest axis upright, an
open part's mouth up, the handle rising behind) and its front tipped down
5 degrees, more if another part would lie lower or its leading edge (a
spoon's rim) is not yet on the pan. A person jabs the tool under the pancake: the
hand speeds up, slides until the action part's centre is under the
pancake's, brakes gently, waits, lifts, levelling the tool about that
centre, and holds.

Whether a tool gets under is physics: a sphere of the pancake rides up an
edge thinner than its radius (the contact pushes up more than along) and is
pushed ahead by a thicker one, so a thin blade lifts, a bottle pushes the
pancake across the pan. Once part of the pancake lies on the blade, the
blade drags it; it slides under only while the pan holds the rest harder
(the pancake grips the pan better than the blade). The jab is closed-loop:
the hand follows a pancake pushed ahead, up to a diameter past where it
lay, and brakes to stop with the action part's centre under it.

World frame: the pan's surface at z = 0, the approach along +X, the
pancake's near edge at x = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from affordance_core import shells
from affordance_core.arm import Arm, axis_rotation
from affordance_core.mjcf import diverged, held_tool, quaternion, world_spec
from affordance_core.model import ToolModel
from affordance_core.trials import stable_seed

FRAME_INTERVAL_S = 0.05
SIM_VERSION = "3"
"""Bumped whenever a change here can change a trial's share (the calibration's trials were read at every
candidate clear height, so choosing one did not)."""


CLEAR_GRID_M = (0.012, 0.02, 0.03, 0.04, 0.05)
"""Candidate heights of "lifted clear", m: from the pancake's underside a thickness off the pan to the blade's
height less a pancake's radius. A pancake draped over a fork hangs lower than one lying on a spatula; how high
counts as lifted is the task's second calibrated constant."""


def share_above(heights_m, clear_m: float) -> float:
    """The share of the pancake's spheres whose centres lie above ``clear_m`` (equal masses: of its mass)."""
    return float(np.mean(np.asarray(heights_m) > clear_m))


OUTCOME_CHOICES: dict[str, Callable[["Trial"], float]] = {
    f"clear {1000 * h:g} mm": (lambda trial, h=h: share_above(trial.heights_m, h)) for h in CLEAR_GRID_M}
"""A trial's outcome at each candidate clear height, for the calibration to choose among."""


@dataclass(frozen=True)
class SceneParams:
    """Everything about the lifting world but the tool. SI units.

    Chosen, not fitted (docs/tasks.md): a pancake of 11 cm and 40 g, 8 mm
    thick (a griddle pancake); its friction on the pan and on the tool; a
    person's jab and lift.
    """

    pancake_radius_m: float = 0.055
    pancake_mass_kg: float = 0.04
    sphere_radius_m: float = 0.004
    """Half the pancake's thickness: an edge thinner than this gets under it."""
    lattice_m: float = 0.010
    tile_cells: int = 3
    """Spheres along a tile's side: each tile is rigid, so the pancake bends only between tiles."""
    bend_timeconst_s: float = 0.05
    """Time constant of the welds between tiles: softer bends more. At 0.02 s an 11 cm pancake stays flat on a
    2.4 cm box blade; at 0.1 s its sides droop a tile's width."""
    pan_friction: float = 0.6
    """The pancake on the pan (and the tool on the pan, the larger of the two): a cooked pancake's dry skin on
    a hot pan."""
    tool_friction: float = 0.3
    """The pancake on the tool, a cool steel or nylon blade: half its grip on the pan, so the pan holds what the
    blade has not yet reached while the blade slides under it. At 0.3 on both the built-in spatula lifted
    40-91% of the pancake over four trials (100% at these values; both read at 12 mm); at 0.15 on the blade
    the pancake slid off it as it rose."""
    approach_gap_m: float = 0.02
    """The tool's front starts this far short of the pancake's near edge."""
    jab_speed_m_s: float = 0.5
    jab_accel_m_s2: float = 5.0
    """Speeding up faster than the blade's friction can drag the pancake (0.3 g), so the blade slides under."""
    jab_brake_m_s2: float = 1.0
    """Braking slower than friction can hold the pancake on a blade tipped 10 degrees (0.3 g cos 10 - g sin 10
    = 1.2 m/s^2, more at the usual 5), so it stays on."""
    lift_m: float = 0.06
    lift_speed_m_s: float = 0.1
    """The hand rises at this speed and the tool levels on the way (its tip down no more)."""
    clear_m: float = 0.05
    """A sphere is lifted clear when its centre is this high above the pan after the hold (the blade rises
    6 cm): what lies on the blade counts, what hangs from it does not. Calibrated: chosen from
    ``CLEAR_GRID_M`` with the category edges (benchmarks/task_calibration.py), by every family's fold."""
    settle_s: float = 0.2
    wait_s: float = 0.2
    hold_s: float = 0.5
    max_trial_s: float = 4.0
    """A cap on a trial's simulated time: one still going then (the longest slide at top speed, the lift and
    the hold take under 3 s) is read as it stands."""
    min_tilt_rad: float = math.radians(5.0)
    max_tilt_rad: float = math.radians(30.0)
    """The tool tips its front down towards the pan by at least 5 degrees, so the front edge meets the pan
    first; more if another part would lie lower than the action part or its leading edge is not yet on the
    pan, at most 30."""
    edge_height_m: float = 0.002
    """The leading edge is on the pan when it lies at most this far above the tool's lowest point: half the
    spheres' radius, so a sphere it meets rides up onto it."""
    wall_m: float = 0.003
    """Wall of an open action part (a spoon's bowl) built from its covered cells."""
    clearance_m: float = 0.0005
    """Gap under the tool's lowest point as the hand places it; the tool's weight on the soft grip closes it."""
    grip_timeconst_s: float = 0.005
    """Time constant of the hand's weld to the tool, 2.5 steps (MuJoCo's least stable value is 2). At
    scooping's 20 ms a 49 g spatula held at its end sagged 8 degrees and tipped its blade into the pan."""
    arm: Arm = Arm()
    """Whose hand holds the tool (the arm's own inertia does not enter: the forearm is kinematic)."""
    hand_held: bool = True
    """The hand rides with the tool, its mass and inertia (``mjcf.held_tool``), so a light tool does not give
    under the pancake. False: the tool welded alone (as until version 3)."""
    n_eta: int = shells.N_ETA
    n_omega: int = shells.N_OMEGA
    """Surface grid of every part: an open part's cells, a closed part's mesh."""
    timestep_s: float = 0.002
    solver_iterations: int = 100
    """Newton's iterations at most (MuJoCo's default; it stops at its tolerance, after 1-8 a step here,
    median 4). Until version 2, 20 of projected Gauss-Seidel, at 2.4 times the time of a trial."""
    side_jitter_m: float = 0.01
    """Half-range of the uniform trial-to-trial shift of the approach across it (Y)."""
    yaw_jitter_rad: float = 0.1
    """Half-range of the uniform error of the hold's heading about the vertical (about 6 degrees): the tool
    meets the pancake a little askew. The blade is not rolled: a person keeps it flat on the pan by feel (at
    +-0.1 rad of roll a 7.5 cm blade's edge stands up to 7 mm off the pan on one side and rides over the
    pancake)."""


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled lifting world: the model, how the tool is held and where the pancake lies."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    params: SceneParams
    level: np.ndarray
    """Rotation of the positioned tool into the world before it tips towards the pan (3, 3)."""
    tilt_rad: float
    """How far the tool tips its front down towards the pan as it slides; it levels as it lifts."""
    tool_vertices_m: np.ndarray
    """Every collision vertex of the tool in the positioned frame (n, 3), m."""
    action_vertices_m: np.ndarray
    action_centre_m: np.ndarray
    """The action part's centre in the positioned frame (3,), m: the pancake is centred on it and the tool
    levels about it."""
    travel_m: float
    """The longest slide of the hand, m: until the action part's centre is a pancake's diameter past the far
    edge of the pancake as it was laid."""
    tool_body: int
    pancake_geoms: np.ndarray

    def xml(self) -> str:
        return self.spec.to_xml()


@dataclass(frozen=True)
class TrialSetup:
    """A trial's draws: the approach's shift across it (m) and the hold's heading error (rad)."""

    side_shift_m: float
    yaw_error_rad: float


@dataclass(frozen=True)
class Trial:
    """One lift: the share of the pancake lifted clear, status ("ok" or "unstable"), the time simulated (s) and
    the height of each of the pancake's spheres at the end (m; empty when unstable)."""

    share_lifted: float
    status: str
    simulated_s: float
    setup: TrialSetup
    heights_m: tuple[float, ...] = field(default=(), repr=False)

    @property
    def outcome(self) -> float:
        return self.share_lifted


def level_rotation(model: ToolModel, action_m: np.ndarray, mouth: np.ndarray | None = None) -> np.ndarray:
    """The rotation (3, 3) of the positioned tool that lays its action part flat, before it tips towards the
    pan: the action part's thinnest principal axis (``action_m``, its vertices) upright, its ``mouth`` (an open
    part's, positioned frame) up or else the grasp part above it, and the way from the grasp part to the action
    part, in that plane, along +X. A spatula's blade lies on the pan and its cranked handle rises behind."""
    centred = action_m - action_m.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1]  # ascending spread: thinnest first, longest last
    up = axes[:, 0]
    grasp, action = model.parts[model.grasp_label].centroid, model.parts[model.action_label].centroid
    facing = mouth if mouth is not None else grasp - action
    if up @ facing < 0.0:
        up = -up
    ahead = (action - grasp) - ((action - grasp) @ up) * up
    if np.linalg.norm(ahead) < 1e-9:  # the grasp part straight above: ahead along the action part's length
        ahead = axes[:, 2]
    ahead = ahead / np.linalg.norm(ahead)
    return np.vstack([ahead, np.cross(up, ahead), up])


def tilt_rad(vertices_m: np.ndarray, action_m: np.ndarray, level: np.ndarray, params: SceneParams) -> float:
    """The least tip towards the pan (about +Y, the front down) from ``min_tilt_rad`` that leaves the action
    part lowest (within a millimetre) with its leading edge on the pan: the lowest of its vertices within a
    sphere's radius of its front no higher than ``edge_height_m`` above its lowest point. A spoon's curved
    bowl tips further than a flat blade, as a person tips it, so its rim meets the pancake's edge below the
    spheres' centres. Where no tip gives such an edge (a mug's), the least that leaves the action part
    lowest; ``max_tilt_rad`` when none does."""
    lowest_only = None
    for tilt in np.linspace(params.min_tilt_rad, params.max_tilt_rad, 9):
        rotation = axis_rotation(1, tilt) @ level
        action = action_m @ rotation.T
        floor = action[:, 2].min()
        if floor > (vertices_m @ rotation.T)[:, 2].min() + 0.001:
            continue
        front = action[action[:, 0] >= action[:, 0].max() - params.sphere_radius_m]
        if front[:, 2].min() - floor <= params.edge_height_m:
            return float(tilt)
        if lowest_only is None:
            lowest_only = float(tilt)
    return params.max_tilt_rad if lowest_only is None else lowest_only


def tool_pieces(model: ToolModel,
                params: SceneParams = SceneParams()) -> tuple[dict[int, list[np.ndarray]], np.ndarray | None]:
    """The tool's collision pieces (label -> vertex sets in the positioned frame, m) and the action part's mouth
    (None unless it is built open).

    Parts are solid, but an open action part (``shells``) thicker than the pancake's spheres' radius is its
    wall, so a spoon's or a ladle's bowl meets the pancake with its rim, as thin as the wall. A thin part stays
    solid: a flat blade's outline seldom fills its superquadric, and its bare cells would leave it full of
    holes.
    """
    p = params
    pieces = {label: [sq.mesh(p.n_eta, p.n_omega)[0]] for label, sq in model.parts.items()}
    action = model.parts[model.action_label]
    if min(action.a1, action.a2, action.a3) <= p.sphere_radius_m:
        return pieces, None
    shapes = shells.tool_shapes(model, p.n_eta, p.n_omega, p.wall_m)
    if model.action_label not in shapes.open_parts or shapes.mouth is None:
        return pieces, None
    pieces[model.action_label] = shapes.pieces[model.action_label]
    return pieces, shapes.mouth


def _pancake_lattice(p: SceneParams) -> np.ndarray:
    """Sphere centres (n, 2) of the pancake, m, its centre at the origin."""
    n = int(p.pancake_radius_m / p.lattice_m)
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    cells = np.column_stack([i.ravel(), j.ravel()])
    return cells[np.sum((cells * p.lattice_m) ** 2, axis=1) <= p.pancake_radius_m**2]


def build_scene(model: ToolModel, params: SceneParams = SceneParams()) -> Scene:
    """Build and compile the lifting world of a positioned tool."""
    p = params
    pieces, mouth = tool_pieces(model, p)
    every = np.vstack([v for vs in pieces.values() for v in vs])
    action = np.vstack(pieces[model.action_label])
    level = level_rotation(model, action, mouth)
    tilt = tilt_rad(every, action, level, p)
    hold = axis_rotation(1, tilt) @ level
    held_action = action @ hold.T
    centre = np.asarray(model.parts[model.action_label].centroid, float)
    # The longest slide: the action part's centre from its start to a pancake's diameter past the far edge,
    # as far as a person follows a pancake pushed ahead.
    travel = p.approach_gap_m + 4.0 * p.pancake_radius_m + float(held_action[:, 0].max() - hold[0] @ centre)

    spec = world_spec(f"lifting_{model.name}", p.timestep_s, p.solver_iterations, newton=True)
    spec.memory = 64 << 20  # bytes: a tool under the pancake meets a hundred spheres at once
    world = spec.worldbody
    # Collision bits: the pan meets the tool and the pancake, the tool meets the pancake, the pancake's tiles
    # do not meet each other (their welds keep them apart) and a pair takes the larger friction, so the
    # pancake's spheres carry none of their own.
    world.add_geom(name="pan", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.01], contype=1, conaffinity=3,
                   condim=3, friction=[p.pan_friction, 0.005, 0.0001], rgba=[0.35, 0.35, 0.38, 1.0])
    held_tool(spec, model, pieces, p.grip_timeconst_s, p.arm if p.hand_held else None, contype=1, conaffinity=2,
              condim=3, friction=[p.tool_friction, 0.005, 0.0001])
    cells = _pancake_lattice(p)
    sphere_mass = p.pancake_mass_kg / len(cells)
    tile_of = (cells - cells.min(axis=0)) // p.tile_cells
    tiles = sorted({tuple(t) for t in tile_of})
    centres = {}
    for key in tiles:
        members = cells[np.all(tile_of == key, axis=1)] * p.lattice_m
        middle = members.mean(axis=0)
        centres[key] = middle
        body = world.add_body(name=f"tile_{key[0]}_{key[1]}",
                              pos=[p.pancake_radius_m + middle[0], middle[1], p.sphere_radius_m])
        body.add_freejoint()
        for k, (x, y) in enumerate(members - middle):
            body.add_geom(name=f"pancake_{key[0]}_{key[1]}_{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[p.sphere_radius_m, 0, 0], pos=[x, y, 0.0], mass=sphere_mass, contype=2,
                          conaffinity=1, condim=3, friction=[0.0, 0.0, 0.0], rgba=[0.93, 0.75, 0.42, 1.0])
    for key in tiles:
        for step in ((1, 0), (0, 1)):
            other = (key[0] + step[0], key[1] + step[1])
            if other not in centres:
                continue
            # Anchored halfway between the tiles' centres, in the second tile's frame; the relative pose is
            # the model's own (a zero quaternion asks MuJoCo to take it from the starting configuration).
            anchor = 0.5 * (centres[key] - centres[other])
            spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=f"tile_{key[0]}_{key[1]}", name2=f"tile_{other[0]}_{other[1]}",
                              solref=[p.bend_timeconst_s, 1.0],
                              data=[float(anchor[0]), float(anchor[1]), 0.0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.0])
    m = spec.compile()
    pancake = np.array([g for g in range(m.ngeom) if m.geom_contype[g] == 2])
    return Scene(model=m, spec=spec, params=p, level=level, tilt_rad=tilt, tool_vertices_m=every,
                 action_vertices_m=action, action_centre_m=centre, travel_m=travel,
                 tool_body=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "tool"),
                 pancake_geoms=pancake)


def trial_setup(seed: str | int, trial: int, params: SceneParams = SceneParams()) -> TrialSetup:
    """The random draws of trial ``trial`` of the variant ``seed``: the shift across the approach and the
    hold's heading error, both uniform."""
    rng = stable_seed(seed, trial)
    shift, yaw = rng.uniform(-1.0, 1.0, 2)
    return TrialSetup(side_shift_m=float(shift) * params.side_jitter_m,
                      yaw_error_rad=float(yaw) * params.yaw_jitter_rad)


def jab_speed_m_s(speed_m_s: float, ahead_m: float, left_m: float, dt_s: float,
                  params: SceneParams = SceneParams()) -> float:
    """The hand's speed one step on, m/s: it speeds up to the top speed and brakes, gently, just in time to
    stop where the pancake's centre is ``ahead_m`` ahead of the action part's, or where ``left_m`` of the
    longest slide runs out (a pancake pushed along is chased no further)."""
    p = params
    stop_m = min(ahead_m, left_m)
    if stop_m <= 0.5 * speed_m_s**2 / p.jab_brake_m_s2:
        return max(0.0, speed_m_s - p.jab_brake_m_s2 * dt_s)
    return min(p.jab_speed_m_s, speed_m_s + p.jab_accel_m_s2 * dt_s)


def rise_m(t_s: float, params: SceneParams = SceneParams()) -> float:
    """How far the hand has risen ``t_s`` after the lift began, m."""
    return min(params.lift_m, max(0.0, t_s) * params.lift_speed_m_s)


def run_trial(scene: Scene, setup: TrialSetup,
              observer: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None) -> Trial:
    """Simulate one lift in a fresh ``MjData`` of the scene's model (thread-safe) and measure the share of the
    pancake lifted clear.

    The jab is closed-loop, as a person's is: the hand brakes to stop with the action part's centre under
    the pancake's centre as it is now (a pancake pushed ahead is followed), within the longest slide.
    ``observer(model, data)``, if given, is called at the start and after every step.
    """
    p, m = scene.params, scene.model
    d = mujoco.MjData(m)
    # The heading error turns the tool about the vertical; the tip levels as the hand lifts, about the action
    # part's centre, so what lies on the blade neither slides off its front nor is tossed.
    def hold_at(risen_m: float) -> np.ndarray:
        tilt = scene.tilt_rad * (1.0 - risen_m / p.lift_m)
        return axis_rotation(2, setup.yaw_error_rad) @ axis_rotation(1, tilt) @ scene.level

    hold = hold_at(0.0)
    held = (scene.tool_vertices_m - scene.action_centre_m) @ hold.T
    front = float(((scene.action_vertices_m - scene.action_centre_m) @ hold.T)[:, 0].max())
    # Where the action part's centre starts: the tool's front the gap short of the pancake's near edge, its
    # lowest point just above the pan.
    start = np.array([-p.approach_gap_m - front, setup.side_shift_m, p.clearance_m - float(held[:, 2].min())])

    def place(slid_m: float, risen_m: float) -> None:
        # The hand's frame is the positioned tool's; the weld holds the two together.
        rotation = hold_at(risen_m)
        d.mocap_pos[0] = start + np.array([slid_m, 0.0, risen_m]) - rotation @ scene.action_centre_m
        d.mocap_quat[0] = quaternion(rotation)

    place(0.0, 0.0)
    d.qpos[:3], d.qpos[3:7] = d.mocap_pos[0], d.mocap_quat[0]
    mujoco.mj_forward(m, d)
    if observer is not None:
        observer(m, d)
    slid, speed, risen = 0.0, 0.0, 0.0
    phase, since = "settle", 0.0
    while True:
        if phase == "settle" and d.time >= p.settle_s - 1e-9:
            phase = "jab"
        elif phase == "jab":
            ahead = float(np.mean(d.geom_xpos[scene.pancake_geoms, 0])) - (start[0] + slid)
            speed = jab_speed_m_s(speed, ahead, scene.travel_m - slid, p.timestep_s, p)
            if speed == 0.0:
                phase, since = "wait", d.time
            slid += speed * p.timestep_s
        elif phase == "wait" and d.time - since >= p.wait_s - 1e-9:
            phase, since = "lift", d.time
        elif phase == "lift":
            risen = rise_m(d.time + p.timestep_s - since, p)
            if risen >= p.lift_m:
                phase, since = "hold", d.time
        elif phase == "hold" and d.time - since >= p.hold_s - 1e-9:
            break
        place(slid, risen)
        mujoco.mj_step(m, d)
        if observer is not None:
            observer(m, d)
        if diverged(d):
            return Trial(share_lifted=0.0, status="unstable", simulated_s=float(d.time), setup=setup)
        if d.time > p.max_trial_s:
            break
    heights = tuple(float(z) for z in d.geom_xpos[scene.pancake_geoms, 2])
    return Trial(share_lifted=share_above(heights, p.clear_m), status="ok", simulated_s=float(d.time), setup=setup,
                 heights_m=heights)


def camera(scene: Scene) -> dict:
    """A view from the side and above (-Y) of the pan, the pancake and the tool's approach."""
    r = scene.params.pancake_radius_m
    return {"lookat": [0.6 * r, 0.0, 0.02], "distance": 0.45, "azimuth": 70.0, "elevation": -20.0}
