"""The scooping world worked out by hand: its constants, where it holds the tool and puts the box, and the ideal
scoop, all numpy. ``scooping`` builds the MuJoCo world from these; scoring reads :func:`ideal_scoop_grains`
without importing MuJoCo.

The ideal scoop is the simulated one with grains that flow like a liquid:
at the pose of the way down that sinks most of the action part's inside
(its superquadric, open where its points leave its surface bare, ``shells``)
below the grains' top, with its rim below it too, that much fills; and the
levelling wrist carries out as much of that as the part holds below its rim,
mouth up. It leaves out only what grains do that a liquid does not (jam at
a narrow mouth, rest on a spoon, roll off as the wrist turns), so scooping's
ours learns on top of it rather than guess from a superquadric's sizes
whether a part is a bowl or a ball (the vector is the same for both), or
whether a pan too wide for the box can dip into it at all.

The rim is the lowest point of a hole a grain can pass: a hole of bare
cells smaller than a grain's cross-section lets no grain out, as in the
simulated world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from affordance_core import shells
from affordance_core.arm import Arm, axis_rotation, grip_m
from affordance_core.model import ToolModel
from affordance_core.superquadric import Superquadric

GRAIN_RADIUS_M = 0.0145
"""The group's Gazebo world's grains (issue 20)."""
SAMPLES = 48
"""Grid steps along each side of the action part's bounding box for what it holds below its rim: to about 1%."""
FILL_SAMPLES = 32
"""Grid steps along each side for what fills at each pose of the way down (19 poses)."""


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

    grain_radius_m: float = GRAIN_RADIUS_M
    grain_mass_kg: float = 1e-4
    grain_friction: float = 0.1
    layers: int = 5
    """The world's box was 5 grains deep and 7 long; here the box runs the length of the tool's sweep below
    the grains' top, 5 layers deep as the world's (version 7; through version 6, 3 layers, 87 mm, about a
    mug's height, and a mug came out of them nearly empty: ``benchmarks/scooping_world.py``'s deep world)."""
    min_footprint_grains: tuple[int, int] = (5, 5)
    max_grains: int = 500
    """The most grains a box holds (a long sweep cuts the box at its shallow end): 300 at 3 layers deep."""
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


@dataclass(frozen=True, eq=False)
class Layout:
    """Where the scooping world holds a tool and puts its box, before MuJoCo builds them (:func:`layout`): the
    tool's collision pieces (``shells.tool_shapes``), the hand's rotation of the positioned tool (``hold``), the
    grip and the action part's middle in the positioned frame (m), the levelling wrist's speed (rad/s; None where
    nothing is levelled), the elbow in the world (m), the box's grains along and across the swing, its inside
    (m) and its middle (m, X and Y), its walls' height and the grains' top above the floor (m), and the tool's
    vertices."""

    shapes: shells.ToolShapes
    hold: np.ndarray
    grip_m: np.ndarray
    action_middle_m: np.ndarray
    level_speed_rad_s: float | None
    elbow_m: np.ndarray
    box_counts: np.ndarray
    box_size_m: np.ndarray
    box_centre_m: np.ndarray
    wall_height_m: float
    fill_m: float
    action_vertices_m: np.ndarray
    """The action part's collision vertices in the positioned frame (n, 3), m."""
    tool_vertices_m: np.ndarray
    """Every collision vertex of the held tool relative to the elbow, forearm level, as held (n, 3), m."""


def layout(model: ToolModel, params: SceneParams = SceneParams()) -> Layout:
    """The scooping world's :class:`Layout` of a positioned tool."""
    p = params
    shapes = shells.tool_shapes(model, p.n_eta, p.n_omega, p.wall_m,
                                model.joined if p.join_split_action else None)
    pieces = shapes.pieces
    hold = hold_rotation(shapes.mouth)
    grip = grip_m(model, p.arm)
    every = np.vstack([v for vs in pieces.values() for v in vs])
    action = np.vstack(pieces[model.action_label])
    middle = 0.5 * (action.min(axis=0) + action.max(axis=0))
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
    return Layout(shapes=shapes, hold=hold, grip_m=grip, action_middle_m=middle, level_speed_rad_s=speed,
                  elbow_m=elbow, box_counts=counts, box_size_m=size, box_centre_m=centre, wall_height_m=wall_height,
                  fill_m=fill_m, action_vertices_m=action, tool_vertices_m=_held(every, grip, hold, p.arm))


def grain_volume_m3(radius_m: float = GRAIN_RADIUS_M) -> float:
    return 4.0 / 3.0 * math.pi * radius_m ** 3


def passing_holes(sq: Superquadric, covered: np.ndarray, radius_m: float = GRAIN_RADIUS_M) -> np.ndarray:
    """(n_eta, n_omega) bool: the bare cells of holes (bare cells joined side by side, round the part's
    longitude) whose area is at least a grain's cross-section, pi r^2."""
    bare = ~np.asarray(covered, bool)
    labels, count = ndimage.label(bare)
    if count == 0:
        return bare
    # A hole across the longitude's seam is one hole: its two sides' labels are joined.
    parent = np.arange(count + 1)

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in zip(labels[:, 0], labels[:, -1]):
        if a and b:
            parent[root(int(a))] = root(int(b))
    roots = np.array([root(i) for i in range(count + 1)])
    merged = roots[labels]
    area = np.linalg.norm(shells.cell_areas(sq, *bare.shape), axis=-1)
    hole_area = np.bincount(merged.ravel(), weights=area.ravel(), minlength=count + 1)
    return bare & (hole_area[merged] >= math.pi * radius_m ** 2)


def held_volume_m3(sq: Superquadric, covered: np.ndarray, radius_m: float = GRAIN_RADIUS_M,
                   samples: int = SAMPLES) -> float:
    """The volume (m^3) inside ``sq`` below its rim with its mouth (``shells.mouth_direction``) up: the rim is
    the lowest corner of a hole a grain passes (:func:`passing_holes`); 0 when there is none."""
    return _below_rim_m3(sq, covered, passing_holes(sq, covered, radius_m), samples)


def _below_rim_m3(sq: Superquadric, covered: np.ndarray, holes: np.ndarray, samples: int) -> float:
    mouth = shells.mouth_direction(sq, covered)
    if not holes.any() or mouth is None:
        return 0.0
    rim = float(np.min(shells.cell_corners(sq, *covered.shape)[holes] @ mouth))
    inside, cell_m3 = _inside_grid(sq, samples)
    return float(np.count_nonzero(inside @ mouth <= rim)) * cell_m3


def capacity_grains(model: ToolModel, params: SceneParams = SceneParams()) -> float:
    """What the positioned tool's action part holds below its rim with its mouth up, in grain volumes
    (:func:`held_volume_m3` over one grain's): 0 when it is closed (``shells.is_open``). The action part is judged
    as the world builds it (``SceneParams.join_split_action``: joined to the parts of the same surface)."""
    judged = _action_opening(model, params)
    if judged is None:
        return 0.0
    return held_volume_m3(*judged, params.grain_radius_m) / grain_volume_m3(params.grain_radius_m)


def ideal_scoop_grains(model: ToolModel, params: SceneParams = SceneParams(), where: Layout | None = None,
                       samples: int = FILL_SAMPLES) -> float:
    """The ideal scoop (the module's docstring), in grain volumes: the most of the action part's inside below the
    grains' top at a pose of the way down whose rim is below it too, at most what it holds below its rim mouth up
    (:func:`held_volume_m3`); 0 when it is closed or dips no hole into the grains. ``where``: the tool's
    :func:`layout`, if already worked out."""
    judged = _action_opening(model, params)
    if judged is None:
        return 0.0
    sq, covered = judged
    holes = passing_holes(sq, covered, params.grain_radius_m)
    held_m3 = _below_rim_m3(sq, covered, holes, SAMPLES)
    if held_m3 <= 0.0:
        return 0.0
    where = where or layout(model, params)
    rim = shells.cell_corners(sq, *covered.shape)[holes].reshape(-1, 3)
    inside, cell_m3 = _inside_grid(sq, samples)
    arm, hold, grip, middle = params.arm, where.hold, where.grip_m, where.action_middle_m
    filled_m3 = 0.0
    for pose in _poses(params, where.level_speed_rad_s)[:19]:  # the way down, to the bottom of the swing
        if _held(rim, grip, hold, arm, pose, middle)[:, 2].min() + where.elbow_m[2] >= where.fill_m:
            continue
        z = _held(inside, grip, hold, arm, pose, middle)[:, 2] + where.elbow_m[2]
        filled_m3 = max(filled_m3, float(np.count_nonzero(z < where.fill_m)) * cell_m3)
    return min(filled_m3, held_m3) / grain_volume_m3(params.grain_radius_m)


def _action_opening(model: ToolModel, params: SceneParams) -> tuple[Superquadric, np.ndarray] | None:
    """The action part's superquadric and covered cells as the world judges them; None when it is closed."""
    joined = model.joined if params.join_split_action else None
    label = model.action_label
    sq, covered, inner_share = shells.part_openings(model, params.n_eta, params.n_omega, joined, only=(label,))[label]
    return (sq, covered) if shells.is_open(covered, inner_share) else None


def _inside_grid(sq: Superquadric, samples: int) -> tuple[np.ndarray, float]:
    """The centres (n, 3; world m) of a ``samples``-cubed grid over ``sq``'s bounding box that lie inside it, and
    one grid cell's volume (m^3)."""
    corners = sq.mesh(shells.N_ETA, shells.N_OMEGA)[0]
    low, high = corners.min(axis=0), corners.max(axis=0)
    steps = (high - low) / samples
    axes = [low[i] + (np.arange(samples) + 0.5) * steps[i] for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid[sq.contains(grid)], float(np.prod(steps))
