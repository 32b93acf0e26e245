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
length of the action part's sweep and is filled five layers deep (version 7;
until then three); where the sweep is longer than 500 grains allow, the box is cut at the shallow end. A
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

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from affordance_core.mjcf import diverged, held_tool, quaternion, world_spec
from affordance_core.model import ToolModel
from affordance_core.scoop import (BOX_WIDTHS_GRAINS, SceneParams, forearm_rotation, hold_rotation, layout,
                                   level_rad, pose_rad, trial_duration_s)
from affordance_core.trials import stable_seed

FRAME_INTERVAL_S = 0.1
"""A frame every 0.1 s: the forearm turns 6 degrees between frames, 46 frames a trial."""
SIM_VERSION = "7"
"""Bumped whenever a change here can change a trial's count."""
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


def build_scene(model: ToolModel, params: SceneParams = SceneParams()) -> Scene:
    """Build and compile the scooping world of a positioned tool."""
    p = params
    where = layout(model, params)
    pieces, counts, size, centre = where.shapes.pieces, where.box_counts, where.box_size_m, where.box_centre_m
    diameter, wall_height = 2.0 * p.grain_radius_m, where.wall_height_m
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
    return Scene(model=m, spec=spec, params=p, tool_vertices_m=where.tool_vertices_m,
                 action_vertices_m=where.action_vertices_m, mouth=where.shapes.mouth, grip_m=where.grip_m,
                 action_middle_m=where.action_middle_m, level_speed_rad_s=where.level_speed_rad_s,
                 elbow_m=where.elbow_m,
                 grain_lattice_m=lattice,
                 tool_body=body("tool"), grain_bodies=np.array([body(f"grain_{i}") for i in range(len(lattice))]),
                 open_parts=where.shapes.open_parts)


def trial_setup(seed: str | int, trial: int, params: SceneParams = SceneParams()) -> TrialSetup:
    """The random draws of trial ``trial`` of the variant ``seed``: the elbow's shift, the hold's roll error
    and a jitter of the grains' starting lattice (a tenth of a radius), all uniform."""
    rng = stable_seed(seed, trial)
    shift = rng.uniform(-1.0, 1.0, 2) * params.elbow_jitter_m
    roll = float(rng.uniform(-1.0, 1.0)) * params.roll_jitter_rad
    jitter = rng.uniform(-0.1, 0.1, (params.max_grains, 3)) * params.grain_radius_m
    return TrialSetup(elbow_shift_m=(float(shift[0]), float(shift[1])), roll_error_rad=roll, grain_jitter_m=jitter)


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
