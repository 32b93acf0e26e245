"""The scooping task in MuJoCo: the tool, held as a person holds a spoon, dips into a box of grains and
lifts; the grains it holds.

From the group's Gazebo world (issue 20): spheres of radius 14.5 mm and 0.1 g,
friction 0.1, five layers deep; the tool turns about an elbow at 1 rad/s
through 90 degrees into the box, waits, and turns back up; the outcome is the
number of grains held above the action part's lowest point after the lift.
Here the forearm turns from level (pointing +X) to hanging straight down and
back, and on the way up the wrist levels the tool's mouth as a person levels a
spoon, by the time it leaves the grains (version 6; the group's tool rose with
its mouth tipped and spilt a spoon's grains). The hand is driven kinematically
(a mocap body: a person's arm does not slow down for grains of 0.1 g) and the
tool, a free body of its own mass, is welded to it softly, so grains meet a
moving tool and a jam gives a little; the tool carries the hand's mass and
inertia (version 3), so the grains do not turn a light spoon in the grip.

How the tool is held: a superquadric is convex, so a part whose points leave
some of its surface bare (a mug's mouth, a spoon's hollow) is built as a wall
over the covered cells (``shells``), open where the points are not. The hand
turns the tool about its grasp axis (pronation) and tilts it in the swing
plane (the wrist) so that the action part's mouth faces up when the forearm
is level: a spoon is held flat, a mug upright, a ladle with its bowl hanging
below the hand. A closed tool is held as positioned, its -X side up. On the
way down the mouth trails; on the way up it leads, so the grains it meets
fall in. The box is as wide as one side of the world's (5 x 7 x 5 grains;
7 grains, 21 cm, across the swing), runs the
length of the action part's sweep and is filled three layers deep; where the
sweep is longer than 300 grains allow, the box is cut at the shallow end. A
tool wider than the box rests on its side walls: the elbow rises until no
point of the tool beside the box is below the walls' top (as held, before a
trial's draws), the box moved across by up to half its width to where the
tool's points beside it lie lowest (version 4;
until then the box was as wide as the tool, and a frying pan scooped more
than a bowl).

World frame: table top (the box's floor) at z = 0, the elbow at x = y = 0,
the swing about +Y.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from affordance_core import shells
from affordance_core.arm import Arm, axis_rotation, grip_m
from affordance_core.mjcf import diverged, held_tool, quaternion, world_spec
from affordance_core.model import ToolModel
from affordance_core.trials import stable_seed

FRAME_INTERVAL_S = 0.1
"""A frame every 0.1 s: the forearm turns 6 degrees between frames, 46 frames a trial."""
SIM_VERSION = "6"
"""Bumped whenever a change here can change a trial's count."""
BOX_WIDTHS_GRAINS = (7,)
"""The world's box was 5 x 7 grains, and 7 lies across the swing (``WORLD_CHOICES``). Through version 5 which side
did was the task's second calibrated constant, chosen on all families: 7 (in version 4, with every bowl closed,
5). Version 6 calibrates only the category edges, in the one world."""


@dataclass(frozen=True)
class SceneParams:
    """Everything about the scooping world but the tool. SI units.

    From the world: the grains' radius, mass and friction, the swing's speed
    and arc. Chosen: the waits, the clearance under the tool, the
    wall of an open part and the trial-to-trial spread of the hold.
    """

    grain_radius_m: float = 0.0145
    grain_mass_kg: float = 1e-4
    grain_friction: float = 0.1
    layers: int = 3
    """The world's box was 5 grains deep and 7 long; here the box runs the length of the tool's sweep below
    the grains' top, and 3 layers keep its count near the world's 175."""
    min_footprint_grains: tuple[int, int] = (5, 5)
    max_grains: int = 300
    swing_speed_rad_s: float = 1.0
    swing_arc_rad: float = 0.5 * math.pi
    settle_s: float = 0.4
    """Grains fall into place before the tool moves."""
    wait_s: float = 0.5
    hold_s: float = 0.5
    """The lifted tool is held still this long before the grains are counted."""
    clearance_m: float = 0.01
    """Gap between the box's floor and the lowest point the tool's action part reaches."""
    wall_m: float = 0.003
    """Wall of an open part built from its covered cells."""
    grip_timeconst_s: float = 0.02
    """Time constant of the hand's weld to the tool (MuJoCo's default stiffness for a soft constraint)."""
    wrist_scoop: bool = False
    """On the way up the wrist turns the tool up at the forearm's speed until it is level, and keeps it level
    while the forearm lifts it, as a person levels a spoon. Off: the group's world turned the tool with the
    forearm alone, its mouth some 35 degrees short of level as it leaves the grains. On a panel of 29 rated
    tools (``benchmarks/scooping_world.py``) the wrist kept a pan's grains, spilt a mug's and moved Spearman
    from 0.33 to 0.31. Needs ``level_in_grains`` off: they are two ways of levelling."""
    level_in_grains: bool = True
    """A person's scoop (version 6): from the bottom of the swing the wrist turns the tool's mouth up about the
    action part's middle, which keeps to the world's arc through the grains, at the speed that makes the mouth level
    as the action part's lowest point rises out of them, and keeps it level while the forearm rises on; at most at
    ``level_speed_max_rad_s``. A closed tool, with no mouth to level, turns back up with the forearm. Off (version
    5): the group's swing, which lifts a spoon out of the grains with its mouth tipped 50-60 degrees from level. On
    ToolWeb, held out by family, 76% exact and Spearman 0.62 against version 5's 61% and 0.38 (docs/tasks.md)."""
    level_speed_max_rad_s: float = 3.0
    """The levelling wrist's fastest turn (rad/s; chosen, not calibrated): a tool whose action part leaves the
    grains at once levels at this speed from the bottom of the swing."""
    hand_held: bool = True
    """The arm's hand rides with the tool, its mass and inertia (``mjcf.held_tool``), so the grains do not turn
    a light spoon in the grip. False: the tool welded alone (as until version 3)."""
    timestep_s: float = 0.004
    """The hand moves 2 mm a step 0.5 m from the elbow at 1 rad/s, a seventh of a grain."""
    solver_iterations: int = 20
    """Projected Gauss-Seidel sweeps a step: MuJoCo's Newton solver slows to 80 ms a step on a settled pile."""
    box_width_grains: int | None = BOX_WIDTHS_GRAINS[0]
    """The box's width across the swing in grains (the world's box: 5 x 7), and the tool lowered only as far as
    its side walls let it: no point of the tool beside the box, between its ends, below the walls' top (a
    person does not push a pan through a box's sides). None: the box as wide as the tool's sweep, at least
    ``min_footprint_grains`` (until version 4). Along the swing the box always runs the sweep's length: a
    box's end in the swing's path would strip the grains off a rising tool."""
    arm: Arm = Arm()
    elbow_jitter_m: float = 0.01
    """Half-range of the uniform trial-to-trial shift of the elbow, along X and Y."""
    roll_jitter_rad: float = 0.15
    """Half-range of the uniform error of the hold's turn about the grasp axis (about 9 degrees)."""
    n_eta: int = shells.N_ETA
    n_omega: int = shells.N_OMEGA
    """Surface grid of every part: an open part's cells, a closed part's mesh."""
    join_split_action: bool = True
    """The action part is built as the surface it belongs to (``ToolModel.joined``): a ToolWeb bowl's two
    halves, each fitted out to a whole bowl, make one open bowl, where each half's superquadric covered the
    other's mouth (version 5; until then every bowl was a closed ball and held 0-1 grains)."""

    def __post_init__(self):
        if self.wrist_scoop and self.level_in_grains:
            raise ValueError("wrist_scoop and level_in_grains are two ways of levelling: choose one "
                             "(SceneParams(wrist_scoop=True, level_in_grains=False))")


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scooping world: the model, the tool's pose at each forearm angle and the grains."""

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    params: SceneParams
    tool_vertices_m: np.ndarray
    """Every collision vertex of the held tool relative to the elbow, forearm level, as held (n, 3), m."""
    action_vertices_m: np.ndarray
    """The action part's collision vertices in the positioned frame (n, 3), m."""
    mouth: np.ndarray | None
    """The action part's mouth in the positioned frame (3,), None when it is closed."""
    grip_m: np.ndarray
    """The hand's centre in the positioned frame (3,), m."""
    action_middle_m: np.ndarray
    """The middle of the action part's bounding box in the positioned frame (3,), m: where the levelling wrist
    (``SceneParams.level_in_grains``) turns it about."""
    level_speed_rad_s: float | None
    """The levelling wrist's speed (rad/s, on top of the forearm's; ``level_rad``), set from the scene: None
    where nothing is levelled (``level_in_grains`` off, or a closed tool)."""
    elbow_m: np.ndarray
    """The elbow in the world (3,), m."""
    grain_lattice_m: np.ndarray
    tool_body: int
    grain_bodies: np.ndarray
    open_parts: tuple[int, ...]

    def xml(self) -> str:
        return self.spec.to_xml()


@dataclass(frozen=True)
class TrialSetup:
    """A trial's draws: the elbow's shift (m, X and Y), the hold's roll error (rad), the grains' jitter (n, 3) m."""

    elbow_shift_m: tuple[float, float]
    roll_error_rad: float
    grain_jitter_m: np.ndarray


@dataclass(frozen=True)
class Trial:
    """One scoop: the grains held after the lift, status ("ok" or "unstable") and the time simulated (s)."""

    grains_held: int
    status: str
    simulated_s: float
    setup: TrialSetup

    @property
    def outcome(self) -> float:
        return float(self.grains_held)


def forearm_rotation(angle_rad: float) -> np.ndarray:
    """The swing about +Y: 0 leaves the forearm level along +X; pi/2 hangs it straight down."""
    return axis_rotation(1, angle_rad)


def hold_rotation(mouth: np.ndarray | None, roll_error_rad: float = 0.0) -> np.ndarray:
    """The hand's rotation of the positioned tool (grasp axis +Z, action part up) into the level forearm's
    frame (forearm along +X): turned about the grasp axis so the mouth lies in the swing plane on the -X
    side, then tilted in that plane so the mouth faces +Z. A closed tool (``mouth`` None) lies along the
    forearm, its -X side up."""
    if mouth is None:
        return forearm_rotation(0.5 * math.pi) @ axis_rotation(2, roll_error_rad)
    roll = math.pi - math.atan2(mouth[1], mouth[0])
    turned = axis_rotation(2, roll) @ mouth  # (-sin phi, 0, cos phi): phi from +Z towards -X
    phi = math.atan2(-turned[0], turned[2])
    # Tilting by phi about +Y takes the mouth to +Z; phi = pi/2 lays the tool along the forearm.
    return forearm_rotation(phi) @ axis_rotation(2, roll + roll_error_rad)


def _held(points_m: np.ndarray, grip_at_m: np.ndarray, hold: np.ndarray, arm: Arm,
          pose: tuple[float, ...] = (0.0, 0.0), middle_m: np.ndarray | None = None) -> np.ndarray:
    """Positioned-frame points (n, 3) relative to the elbow, the forearm and the wrist at ``pose`` (``pose_rad``;
    level along +X by default), then turned about the action part's ``middle_m`` (positioned frame) by a
    levelling pose's third entry (``level_rad``)."""
    # In this order a level wrist (the identity) leaves the points bit for bit as before there was one.
    level = np.array([arm.elbow_to_grip_m, 0.0, 0.0]) + (points_m - grip_at_m) @ (forearm_rotation(pose[1]) @ hold).T
    swung = level @ forearm_rotation(pose[0]).T
    if len(pose) == 2 or pose[2] == 0.0:
        return swung
    pivot = _held(middle_m[None, :], grip_at_m, hold, arm, pose[:2])[0]
    return pivot + (swung - pivot) @ forearm_rotation(pose[2]).T


def build_scene(model: ToolModel, params: SceneParams = SceneParams()) -> Scene:
    """Build and compile the scooping world of a positioned tool."""
    p = params
    shapes = shells.tool_shapes(model, p.n_eta, p.n_omega, p.wall_m,
                                model.joined if p.join_split_action else None)
    pieces = shapes.pieces
    hold = hold_rotation(shapes.mouth)
    grip = grip_m(model, p.arm)
    every = np.vstack([v for vs in pieces.values() for v in vs])
    action = np.vstack(pieces[model.action_label])
    middle = 0.5 * (action.min(axis=0) + action.max(axis=0))
    held_every = _held(every, grip, hold, p.arm)
    diameter = 2.0 * p.grain_radius_m
    fill_m = p.layers * diameter
    speed = None  # a closed tool has no mouth to level: it swings the world's way up
    if p.level_in_grains and shapes.mouth is not None:
        speed = _level_speed_rad_s(action, grip, hold, fill_m, p)
    poses = _poses(p, speed)
    swept = np.stack([_held(action, grip, hold, p.arm, pose, middle) for pose in poses])  # (poses, n, 3)
    wall_height = fill_m + 2 * diameter
    # The elbow so high that the action part's lowest point passes the clearance above the floor; the box
    # under every pose in which the action part is below the grains' top, a grain to spare, so a full
    # mouth rises out of the grains before it meets a wall.
    elbow = np.array([0.0, 0.0, p.clearance_m - float(swept[:, :, 2].min())])
    buried = swept[swept[:, :, 2].min(axis=1) + elbow[2] < fill_m + diameter]
    lo = buried[:, :, :2].min(axis=(0, 1)) - diameter
    hi = buried[:, :, :2].max(axis=(0, 1)) + diameter
    counts = np.maximum(np.ceil((hi - lo) / (1.02 * diameter)).astype(int), p.min_footprint_grains)
    if p.box_width_grains is not None:
        counts[1] = p.box_width_grains
    counts[0] = min(counts[0], p.max_grains // (p.layers * counts[1]))
    size = counts * 1.02 * diameter
    # A cut box keeps the end under the bottom of the swing, where the tool is deepest and scoops; the cut end
    # is where the tool skims the grains' top.
    centre = np.array([lo[0] + 0.5 * size[0], 0.5 * (lo[1] + hi[1])])
    if p.box_width_grains is not None:
        whole = np.stack([_held(every, grip, hold, p.arm, pose, middle) for pose in poses])
        centre[1], above = _across_side_walls(whole, centre, size, wall_height)
        elbow[2] = max(elbow[2], above)
    spec = world_spec(f"scooping_{model.name}", p.timestep_s, p.solver_iterations)
    world = spec.worldbody
    # Grains meet grains, the box and the tool; the box and the tool never meet (the box is built round the
    # sweep, and the hand keeps the tool on it).
    # Grains slide on grains and the box without friction (condim 1: a quarter of the solver's rows; at
    # 0.1 the world's friction barely holds a pile), and on the tool with it, which a flat blade needs.
    static = dict(contype=1, conaffinity=0, condim=1)
    rough = dict(contype=1, conaffinity=0, condim=3, friction=[p.grain_friction, 0.005, 0.0001])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.01], **static)
    for k, (axis, sign) in enumerate(((0, -1), (0, 1), (1, -1), (1, 1))):
        half = [0.5 * size[0] + 0.005, 0.5 * size[1] + 0.005, 0.5 * wall_height]
        half[axis] = 0.005
        pos = [centre[0], centre[1], 0.5 * wall_height]
        pos[axis] += sign * (0.5 * size[axis] + 0.005)
        world.add_geom(name=f"wall_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=pos,
                       rgba=[0.6, 0.4, 0.2, 0.3], **static)
    # The hand is kinematic (a mocap body); the tool is a free body of the tool's own mass welded to it, so
    # grains meet a tool that moves and that gives a little where grains jam.
    held_tool(spec, model, pieces, p.grip_timeconst_s, p.arm if p.hand_held else None, **rough)
    ix, iy, iz = np.meshgrid(*(np.arange(n) for n in (*counts, p.layers)), indexing="ij")
    lattice = np.column_stack([centre[0] - 0.5 * size[0] + (ix.ravel() + 0.5) * 1.02 * diameter,
                               centre[1] - 0.5 * size[1] + (iy.ravel() + 0.5) * 1.02 * diameter,
                               p.grain_radius_m + iz.ravel() * 1.02 * diameter])
    for i, position in enumerate(lattice):
        grain = world.add_body(name=f"grain_{i}", pos=position.tolist())
        grain.add_freejoint()
        grain.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[p.grain_radius_m, 0, 0], mass=p.grain_mass_kg,
                       contype=1, conaffinity=1, condim=1, friction=[p.grain_friction, 0.005, 0.0001],
                       rgba=[0.9, 0.85, 0.5, 1.0])
    m = spec.compile()
    body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
    return Scene(model=m, spec=spec, params=p, tool_vertices_m=held_every, action_vertices_m=action,
                 mouth=shapes.mouth, grip_m=grip, action_middle_m=middle, level_speed_rad_s=speed, elbow_m=elbow,
                 grain_lattice_m=lattice,
                 tool_body=body("tool"), grain_bodies=np.array([body(f"grain_{i}") for i in range(len(lattice))]),
                 open_parts=shapes.open_parts)


def _level_speed_rad_s(action_m: np.ndarray, grip_at_m: np.ndarray, hold: np.ndarray, fill_m: float,
                       params: SceneParams) -> float:
    """The levelling wrist's speed (rad/s) that levels the mouth as the action part's lowest point rises through
    the grains' top (``fill_m`` above the floor) on the world's way up, the elbow as high as the world's swing
    puts it (measured on the swing unturned); at most ``level_speed_max_rad_s``."""
    p = params
    forearm = np.linspace(p.swing_arc_rad, 0.0, 91)  # the way up
    low = np.array([_held(action_m, grip_at_m, hold, p.arm, (float(f), 0.0))[:, 2].min() for f in forearm])
    height = low + p.clearance_m - low.min()
    out = np.flatnonzero(height >= fill_m)
    exit_rad = float(forearm[out[0]]) if len(out) else 0.0
    rise_s = (p.swing_arc_rad - exit_rad) / p.swing_speed_rad_s
    return p.level_speed_max_rad_s if rise_s <= 0.0 else min(p.level_speed_max_rad_s, exit_rad / rise_s)


def _across_side_walls(tool_m: np.ndarray, centre_m: np.ndarray, size_m: np.ndarray, wall_height_m: float,
                       candidates: int = 41) -> tuple[float, float]:
    """Where across the box goes and how high the elbow must be there for every point of the tool swept through
    the poses (poses, n, 3; relative to the elbow) that lies beside the box (inner ``size_m`` (2,), between its
    ends) to pass above its side walls' top (``wall_height_m``). The box may move across by up to half its
    width from ``centre_m``'s (the middle of the action part's buried sweep) to where the points beside it
    need the lowest elbow, even where the floor's clearance binds first: a person aims a tool where it fits
    (a tool wider on one side of its action part's middle than on the other). Ties (a millimetre) go to
    the place nearest the middle; the height is -inf where nothing is beside the box. The trials' draws (the
    elbow's shift, the hold's roll) are not in the poses: a trial may put the tool a little below a wall's
    top, through a wall it does not collide with."""
    points = tool_m.reshape(-1, 3)
    between = points[np.abs(points[:, 0] - centre_m[0]) < 0.5 * size_m[0]]
    ys = centre_m[1] + np.linspace(-0.5, 0.5, candidates) * size_m[1]
    beside = np.abs(between[None, :, 1] - ys[:, None]) >= 0.5 * size_m[1]
    above = np.where(beside, wall_height_m - between[None, :, 2], -np.inf).max(axis=1, initial=-np.inf)
    best = np.flatnonzero(above <= above.min() + 1e-3)  # a millimetre is a tie
    k = best[np.argmin(np.abs(ys[best] - centre_m[1]))]
    return float(ys[k]), float(above[k])


def trial_setup(seed: str | int, trial: int, params: SceneParams = SceneParams()) -> TrialSetup:
    """The random draws of trial ``trial`` of the variant ``seed``: the elbow's shift, the hold's roll error
    and a jitter of the grains' starting lattice (a tenth of a radius), all uniform."""
    rng = stable_seed(seed, trial)
    shift = rng.uniform(-1.0, 1.0, 2) * params.elbow_jitter_m
    roll = float(rng.uniform(-1.0, 1.0)) * params.roll_jitter_rad
    jitter = rng.uniform(-0.1, 0.1, (params.max_grains, 3)) * params.grain_radius_m
    return TrialSetup(elbow_shift_m=(float(shift[0]), float(shift[1])), roll_error_rad=roll, grain_jitter_m=jitter)


def pose_rad(t_s: float, params: SceneParams = SceneParams()) -> tuple[float, float]:
    """The forearm's and the wrist's angles (rad, about +Y) at time ``t_s``: level while the grains settle,
    the forearm down at the swing's speed, a wait, back up at the same speed, level for the hold. With
    ``wrist_scoop`` the wrist turns the tool up as the forearm rises, at its speed, until the tool is level
    (the wrist at minus the forearm's angle), then holds it level."""
    p = params
    turn = p.swing_arc_rad / p.swing_speed_rad_s
    t = t_s - p.settle_s
    if t <= 0.0:
        return 0.0, 0.0
    if t < turn:
        return t * p.swing_speed_rad_s, 0.0
    t -= turn + p.wait_s
    if t < 0.0:
        return p.swing_arc_rad, 0.0
    forearm = max(0.0, p.swing_arc_rad - t * p.swing_speed_rad_s)
    return forearm, -min(t * p.swing_speed_rad_s, forearm) if p.wrist_scoop else 0.0


def level_rad(t_s: float, speed_rad_s: float | None, params: SceneParams = SceneParams()) -> float:
    """The levelling wrist's turn (rad about +Y, about the action part's middle) at time ``t_s``, turning at
    ``speed_rad_s`` (``Scene.level_speed_rad_s``): none until the way up starts, then up at that speed until the
    mouth is level (the turn at minus the forearm's angle), then level. 0 throughout with None."""
    p = params
    t = t_s - p.settle_s - p.swing_arc_rad / p.swing_speed_rad_s - p.wait_s
    if speed_rad_s is None or t <= 0.0:
        return 0.0
    return -min(t * speed_rad_s, pose_rad(t_s, p)[0])


def _poses(params: SceneParams, level_speed_rad_s: float | None = None) -> list[tuple[float, ...]]:
    """(forearm, wrist) poses 5 degrees of the forearm apart, down and back up (``pose_rad``): the elbow's height
    and the box are sized over them all, so with ``wrist_scoop`` the tool dips a few mm less deep. With a
    levelling speed (``level_rad``) the way back up is (forearm, wrist, turn about the action part's middle)."""
    p = params
    down = [(float(f), 0.0) for f in np.linspace(0.0, p.swing_arc_rad, 19)]
    if not p.wrist_scoop and level_speed_rad_s is None:
        return down
    # Back up, at the time the rising forearm passes each angle f.
    times = [p.settle_s + (2.0 * p.swing_arc_rad - f) / p.swing_speed_rad_s + p.wait_s for f, _ in down[1:]]
    if p.wrist_scoop:
        return down + [pose_rad(t, p) for t in times]
    return down + [(*pose_rad(t, p), level_rad(t, level_speed_rad_s, p)) for t in times]


def trial_duration_s(params: SceneParams = SceneParams()) -> float:
    p = params
    return p.settle_s + 2.0 * p.swing_arc_rad / p.swing_speed_rad_s + p.wait_s + p.hold_s


def run_trial(scene: Scene, setup: TrialSetup,
              observer: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None) -> Trial:
    """Simulate one scoop in a fresh ``MjData`` of the scene's model (thread-safe) and count the grains held.

    ``observer(model, data)``, if given, is called at the start and after every step.
    """
    p, m = scene.params, scene.model
    d = mujoco.MjData(m)
    hold = hold_rotation(scene.mouth, setup.roll_error_rad)
    elbow = scene.elbow_m + np.array([*setup.elbow_shift_m, 0.0])
    along = np.array([p.arm.elbow_to_grip_m, 0.0, 0.0])
    n = len(scene.grain_bodies)
    d.qpos[7:].reshape(n, 7)[:, :3] += setup.grain_jitter_m[:n]  # the tool's free joint, then the grains'

    def place(pose: tuple[float, float], level: float = 0.0) -> None:
        forearm = forearm_rotation(pose[0])
        turned = forearm @ forearm_rotation(pose[1]) @ hold
        origin = forearm @ along - turned @ scene.grip_m  # the tool's origin, from the elbow
        if level != 0.0:
            pivot = origin + turned @ scene.action_middle_m
            turned = forearm_rotation(level) @ turned
            origin = pivot - turned @ scene.action_middle_m
        d.mocap_pos[0] = elbow + origin
        d.mocap_quat[0] = quaternion(turned)

    place((0.0, 0.0))
    d.qpos[:3], d.qpos[3:7] = d.mocap_pos[0], d.mocap_quat[0]
    mujoco.mj_forward(m, d)
    if observer is not None:
        observer(m, d)
    end = trial_duration_s(p)
    unstable = False
    while d.time < end - 0.5 * p.timestep_s:
        place(pose_rad(d.time + p.timestep_s, p), level_rad(d.time + p.timestep_s, scene.level_speed_rad_s, p))
        mujoco.mj_step(m, d)
        if observer is not None:
            observer(m, d)
        if diverged(d):
            unstable = True
            break
    if unstable:
        return Trial(grains_held=0, status="unstable", simulated_s=float(d.time), setup=setup)
    # The action part's lowest point as the lift ends, where the tool is.
    pose = d.xmat[scene.tool_body].reshape(3, 3)
    lowest = float((d.xpos[scene.tool_body] + scene.action_vertices_m @ pose.T)[:, 2].min())
    held = int(np.sum(d.xpos[scene.grain_bodies, 2] > lowest))
    return Trial(grains_held=held, status="ok", simulated_s=float(d.time), setup=setup)


def camera(scene: Scene) -> dict:
    """A side view (-Y) of the swing and the box: MuJoCo free-camera settings."""
    reach = float(np.max(np.linalg.norm(scene.tool_vertices_m, axis=1)))
    return {"lookat": [0.4 * reach, 0.0, 0.45 * scene.elbow_m[2]], "distance": 2.0 * max(reach, 0.25),
            "azimuth": 90.0, "elevation": -12.0}


WORLD_CHOICES: dict[str, SceneParams] = {f"box {w} grains wide": SceneParams(box_width_grains=w)
                                         for w in BOX_WIDTHS_GRAINS}
"""The candidate worlds, the shipped one first, for the calibration to simulate every tool in and choose among."""
