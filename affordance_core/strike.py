"""A hammer blow worked out by hand: the hammering world's constants, where a person aims, and the ideal blow.

numpy and scipy's hull only: the simulator (``hammering``, MuJoCo) builds its
world from these, and scoring reads :func:`ideal_blow` without importing
MuJoCo. The ideal blow is the simulated one without its contacts: the arm's
swing integrated about the elbow (``arm``: the forearm, hand and tool's
moment, Hill's torque and gravity) over the mean arc, then the tool let go
where it first meets the nail head (:func:`first_contact_m`), whose effective
mass drives the nail against the wood's friction and damping. No aim error,
no glancing, no stop at the box: what the shape costs a blow beyond its mass
and reach is left to the trials (docs/strike.md).
SI units: kg, m, rad, s, N, J.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from affordance_core.arm import Arm, axis_rotation, elbow_m, hill_torque_n_m
from affordance_core.materials import density_kg_m3
from affordance_core.model import NAIL_DISTANCE_M, NAIL_HEIGHT_M, ToolModel
from affordance_core.task import DEFAULT_TASK, task_spec
from affordance_core.trials import binned_mode

GRAVITY_M_S2 = 9.81
SWING_STEPS = 100
"""Steps of the swing's integration (midpoint rule in the elbow angle): the ideal depth to well under 0.1%."""
IMPACT_STEPS = 200
"""Steps of normal impulse in which the blow's impact is followed (:func:`strike_impulse_n_s`), per
frictionless impulse: the effective mass to well under 0.1%."""
MOST_IMPACTS = 100
"""Frictionless impulses an impact may take (while the head's friction stops the point's slide, its fall may
speed up)."""


@dataclass(frozen=True)
class SceneParams:
    """Everything physical about the hammering world but the tool. SI units.

    From the world (DESIGN.md, the Gazebo world): the nail's damping, the
    2 s contact window and the 0.5 s read-out. From the literature: the arm
    (``arm``), the nail's size and mass, steel's friction, the aim error. Two
    constants are calibrated by leave-one-family-out cross-validation on
    ToolWeb's ratings (docs/benchmarks.md): the nail's friction and the
    swing's top speed (``Arm.max_speed_rad_s``). Numerical: the timestep, the
    contact stiffness, the chunking and the rest tests.
    """

    timestep_s: float = 2e-4
    """Largest timestep; each chunk of steps takes a shorter one where the tool moves fast."""
    min_timestep_s: float = 2e-6
    step_travel_m: float = 5e-4
    """Most any tool point may move relative to the nail in one step near it: no tunnelling through a 2 mm
    nail head. Farther away a chunk of steps may cover half the gap to the nail."""
    target_distance_m: float = NAIL_DISTANCE_M
    box_height_m: float = NAIL_HEIGHT_M
    box_half_size_m: tuple[float, float] = (0.06, 0.06)
    nail_friction_n: float = 450.0
    """Calibrated (docs/benchmarks.md; chosen by the calibration of 2026-12-17): the wood's Coulomb resistance
    to the nail sliding in; the Gazebo world's nominal total is 1200 N."""
    nail_damping_n_s_m: float = 40.0
    nail_protrusion_m: float = 0.03
    """Nail standing out of the box, head included, before the blow (a nail started by a tap)."""
    nail_head_radius_m: float = 0.00357
    """8d common nail (ASTM F1667): head 0.281 in (7.14 mm) across."""
    nail_head_height_m: float = 0.002
    nail_shank_radius_m: float = 0.00166
    """8d common nail: shank 0.131 in (3.33 mm) across."""
    nail_length_m: float = 0.0635
    """8d common nail: 2.5 in."""
    arm: Arm = Arm()
    effort_jitter: float = 0.05
    """Relative half-range of the uniform trial-to-trial jitter of the peak torque (a person's effort)."""
    swing_arc_rad: tuple[float, float] = (1.05, 1.40)
    """Uniform range of the arc swung from the raised tool to the nominal blow (60-80 degrees): chosen."""
    aim_sd_m: tuple[float, float] = (0.004, 0.004)
    """Standard deviations of the aim error at the nail head, along the swing and sideways. Rapid aimed
    movements of 20-30 cm in 150-200 ms end with a spread of 4-10 mm (Schmidt et al. 1979, Psychol Rev
    86:415); a practised hammer blow sits at the low end."""
    tool_nail_friction: float = 0.57
    """Sliding friction of dry steel on steel (kinetic, clean and dry; Serway's and Marks' tables)."""
    contact_timeconst_steps: float = 2.0
    """Time constant of contacts, the nail's friction and limit, in timesteps: 2 is the stiffest MuJoCo
    allows. Set for the shortest step; MuJoCo's ``refsafe`` raises it to 2 steps of the step in use."""
    contact_dampratio: float = 1.0
    contact_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    friction_solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001)
    """Impedance of the nail's friction: near 1, or the soft constraint lets the nail creep under a resting tool."""
    grip_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    contact_window_s: float = 2.0
    readout_s: float = 0.5
    mesh_n_eta: int = 16
    mesh_n_omega: int = 32
    chunk_steps: int = 10
    """Steps between Python checks (contact, rest, NaN, the muscle's torque); one step at a time once the tool
    is within ``near_nail_m`` of the nail, so the grip holds the tool for at most one step of the blow."""
    near_nail_m: float = 0.006
    """More than a chunk's travel near the nail (10 steps of step_travel_m)."""
    rest_speed_m_s: float = 1e-3
    rest_energy_j: float = 0.05
    """The nail has stopped when it moves slower than rest_speed and the tool has left it or its kinetic
    energy is below this (0.05 J could push the nail 0.1 mm against 450 N)."""
    rest_duration_s: float = 0.02
    follow_through_rad: float = 0.6
    """A blow that has swung this far past the nominal contact without touching the nail has missed it."""
    stall_speed_rad_s: float = 0.05
    stall_duration_s: float = 0.2
    """Before contact, an arm turning slower than stall_speed for this long has missed."""


def nail_mass_kg(params: SceneParams = SceneParams()) -> float:
    """The steel nail's mass from its head and shank, kg (an 8d common nail: about 4.5 g, 100 to the pound)."""
    p = params
    head = math.pi * p.nail_head_radius_m**2 * p.nail_head_height_m
    shank = math.pi * p.nail_shank_radius_m**2 * (p.nail_length_m - p.nail_head_height_m)
    return density_kg_m3("carbon_steel") * (head + shank)


def nail_travel_m(params: SceneParams = SceneParams()) -> float:
    """How far the nail can be driven before its head meets the box, m: the deepest a blow can score."""
    return params.nail_protrusion_m - params.nail_head_height_m


@dataclass(frozen=True)
class Blow:
    """The nominal blow of a tool in the arm: the elbow in the tool's frame ((3,), m; ``elbow_m``), the elbow
    angle (rad) at which the action part's centre is level with the elbow, and the striking point (3,): the
    action part's lowest collision-mesh vertex in that pose within a nail head's half-width of the swing
    plane, relative to the elbow in world axes, m."""

    elbow_m: np.ndarray
    contact_angle_rad: float
    strike_from_elbow_m: np.ndarray


def nominal_blow(model: ToolModel, params: SceneParams = SceneParams()) -> Blow:
    """Where a person aims: the action part's centre level with the elbow at the blow, the nail under its
    lowest point (``Blow``)."""
    elbow = elbow_m(model, params.arm)
    action = model.parts[model.action_label]
    to_centre = action.centroid - elbow
    angle = 0.5 * math.pi - math.atan2(to_centre[0], to_centre[2])
    vertices = action.mesh(params.mesh_n_eta, params.mesh_n_omega)[0]
    band = vertices[np.abs(vertices[:, 1]) <= params.nail_head_radius_m]
    posed = ((band if len(band) else vertices) - elbow) @ axis_rotation(1, angle).T
    return Blow(elbow_m=elbow, contact_angle_rad=angle, strike_from_elbow_m=posed[np.argmin(posed[:, 2])])


HEAD_RIM_POINTS = 64
"""Points of the nail head's rim on which the tool's first contact is sought (:func:`first_contact_m`): 0.35 mm
apart."""


def first_contact_m(model: ToolModel, blow: Blow, params: SceneParams = SceneParams()) -> np.ndarray:
    """Where the tool, posed at its nominal blow (:func:`nominal_blow`), first meets the nail head as it moves
    straight down: the lowest point of any part's collision hull (the convex hull of its mesh, as MuJoCo
    collides it) over the head's top; relative to the elbow in world axes, (3,) m. The nominal striking point
    where no part reaches lower: the aim is the action part's, but a part hanging below it over the nail (a
    claw under a hammer's face) strikes first.

    A hull's underside is convex, so over the head its lowest point is the hull's own lowest vertex where that
    lies over the head, else on the head's rim or at a corner of the hull's outline over the head: every
    vertex over the head and the rim (:data:`HEAD_RIM_POINTS`) are tried."""
    rotation = axis_rotation(1, blow.contact_angle_rad)
    strike = blow.strike_from_elbow_m
    radius = params.nail_head_radius_m
    rim = np.linspace(0.0, 2.0 * math.pi, HEAD_RIM_POINTS, endpoint=False)
    lines = strike[:2] + np.vstack([np.zeros((1, 2)), radius * np.column_stack([np.cos(rim), np.sin(rim)])])
    lowest = strike
    for sq in model.parts.values():
        posed = (sq.mesh(params.mesh_n_eta, params.mesh_n_omega)[0] - blow.elbow_m) @ rotation.T
        # a hull reaches below the point only where a vertex does, and over the head only where it spans it
        if posed[:, 2].min() >= lowest[2] or np.any(posed[:, :2].min(axis=0) > strike[:2] + radius) \
                or np.any(posed[:, :2].max(axis=0) < strike[:2] - radius):
            continue
        floors = hull_floor_m(posed, lines)
        over = posed[np.hypot(*(posed[:, :2] - strike[:2]).T) <= radius]  # inside the hull or on it: never lower
        candidates = np.vstack([np.column_stack([lines, floors]), over])
        best = candidates[np.argmin(candidates[:, 2])]
        if best[2] < lowest[2]:
            lowest = best
    return lowest


def hull_floor_m(vertices: np.ndarray, lines_xy: np.ndarray) -> np.ndarray:
    """The lowest Z of the convex hull of ``vertices`` (n, 3) on each vertical line through ``lines_xy`` (k, 2),
    (k,) m; infinite where a line misses the hull (or the vertices span no volume)."""
    try:
        facets = ConvexHull(vertices).equations  # normal . p + offset <= 0 inside, normals outward
    except QhullError:
        return np.full(len(lines_xy), np.inf)
    normal_z = facets[:, 2]
    bound = -(facets[:, 3] + lines_xy @ facets[:, :2].T)  # normal_z * z <= bound, per line and facet
    tilted = np.abs(normal_z) > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        z = bound / np.where(tilted, normal_z, 1.0)
    lowest = np.where(normal_z < -1e-12, z, -np.inf).max(axis=1)  # facets facing down bound Z from below
    highest = np.where(normal_z > 1e-12, z, np.inf).min(axis=1)
    inside = (lowest <= highest + 1e-12) & np.all(tilted | (bound >= -1e-12), axis=1)
    return np.where(inside, lowest, np.inf)


def box_clearance_m(model: ToolModel, params: SceneParams = SceneParams()) -> float:
    """How far the positioned tool, posed at its nominal blow (:func:`nominal_blow`) with the nail under its
    striking point, can move straight down from where it first meets the nail head (:func:`first_contact_m`;
    the box lies about the nail's axis) before the nail's head meets the box or a part of the tool meets the
    box's top or the table, m: at most :func:`nail_travel_m`, 0 or less where a part already reaches into the
    box or below the table (the tool meets them before the nail). Approximate: the trials swing rather than
    drop and the tool, let go at contact, may pivot on past the box and still drive the nail
    (``benchmarks/ideal_blow.py``); and only the collision meshes' vertices are tested, not their hulls'
    faces, so a face spanning the box between vertices outside it is missed."""
    blow = nominal_blow(model, params)
    return _box_clearance_m(model, params, blow, first_contact_m(model, blow, params))


def _box_clearance_m(model: ToolModel, params: SceneParams, blow: Blow, contact_m: np.ndarray) -> float:
    rotation = axis_rotation(1, blow.contact_angle_rad)
    vertices = np.concatenate([sq.mesh(params.mesh_n_eta, params.mesh_n_omega)[0] for sq in model.parts.values()])
    head_top = np.array([*blow.strike_from_elbow_m[:2], contact_m[2]])  # on the nail's axis
    below = (vertices - blow.elbow_m) @ rotation.T - head_top  # from the nail head's top where the tool meets it, m
    over_box = np.all(np.abs(below[:, :2]) <= np.asarray(params.box_half_size_m), axis=1)
    to_box = params.nail_protrusion_m + below[over_box, 2]  # the box's top lies nail_protrusion below the head
    to_table = params.nail_protrusion_m + params.box_height_m + below[:, 2]
    return float(min(nail_travel_m(params), to_box.min(initial=np.inf), to_table.min()))


@dataclass(frozen=True)
class IdealBlow:
    """The nominal blow worked out by hand (:func:`ideal_blow`): the elbow's speed at contact (rad/s), the
    striking point's downward speed (m/s), the tool's effective mass there along the nail (kg), its kinetic
    energy into the nail (J) and the depth it drives the nail (m) with no stop at the box."""

    elbow_speed_rad_s: float
    strike_speed_m_s: float
    effective_mass_kg: float
    energy_j: float
    depth_m: float


def arm_moments(arm: Arm) -> tuple[float, float]:
    """The forearm and hand's moment of inertia about the elbow's swing axis (kg*m^2) and their first moment
    along the forearm (kg*m: mass times the distance of their centre of mass from the elbow)."""
    m = arm.body_mass_kg
    first = second = 0.0
    start = 0.0
    for segment in (arm.forearm, arm.hand):
        com = start + segment.com_share * segment.length_m
        mass = segment.mass_kg(m)
        first += mass * com
        second += mass * (com**2 + (segment.gyration_shares[0] * segment.length_m) ** 2)
        start += segment.length_m
    return second, first


def ideal_blow(model: ToolModel, params: SceneParams = SceneParams()) -> IdealBlow:
    """The positioned tool's nominal blow (:func:`nominal_blow`) in the arm, worked out by hand.

    The swing from rest over the mean of ``swing_arc_rad`` to the nominal
    contact: ``d(I w^2 / 2) / d theta = T(w) + gravity``, with ``I`` the arm's
    and the tool's moments about the elbow and ``T`` Hill's torque at the
    peak effort. At contact the grip lets go (as in the trials), so the tool
    meets the nail as a free body: its effective mass at the striking point
    along the nail (:func:`strike_mass_kg`: the impact followed through, the
    nail head's friction holding or braking the point along it), moving at
    the point's downward speed ``v``, is slowed by the wood's friction ``F``
    and damping ``c``: depth ``(m_e / c) (v - (F / c) ln(1 + c v / F))``.

    The point's speed along the head (``w`` times its depth below the elbow:
    8% of ``v`` for the built-in hammer) drives no nail, but the head's
    friction on it changes the effective mass. Left out: the nail's own
    4.8 g: the simulated nail, held by the wood's friction, does not take a
    free body's share of a light blow's momentum (``benchmarks/ideal_blow.py``
    measures both ways).
    """
    blow = nominal_blow(model, params)
    return _ideal_blow(model, params, blow, first_contact_m(model, blow, params))


def blow_and_clearance(model: ToolModel, params: SceneParams = SceneParams()) -> tuple[IdealBlow, float]:
    """The tool's :func:`ideal_blow` and :func:`box_clearance_m`, its nominal blow and first contact with the
    nail worked out once for both."""
    blow = nominal_blow(model, params)
    contact_m = first_contact_m(model, blow, params)
    return _ideal_blow(model, params, blow, contact_m), _box_clearance_m(model, params, blow, contact_m)


def _ideal_blow(model: ToolModel, params: SceneParams, blow: Blow, contact_m: np.ndarray) -> IdealBlow:
    arm = params.arm
    com = model.center_of_mass_m - blow.elbow_m  # tool frame, from the elbow
    mass, inertia = model.mass_kg, model.inertia_kg_m2
    arm_moment, arm_first = arm_moments(arm)
    moment = arm_moment + inertia[1, 1] + mass * (com[0] ** 2 + com[2] ** 2)
    first = mass * com + np.array([0.0, 0.0, arm_first])  # kg*m, tool frame: the weight's lever at each angle

    def energy_per_rad(angle: float, energy: float) -> float:  # d energy / d angle: the net torque, N*m
        speed = math.sqrt(2.0 * max(energy, 0.0) / moment)
        torque, _ = hill_torque_n_m(speed, arm.peak_torque_n_m, arm.max_speed_rad_s, arm.hill_curvature)
        lever_x = math.cos(angle) * first[0] + math.sin(angle) * first[2]  # the first moment's X at this angle
        return torque + GRAVITY_M_S2 * lever_x

    arc = 0.5 * sum(params.swing_arc_rad)
    step = arc / SWING_STEPS
    energy = 0.0
    for angle in blow.contact_angle_rad - arc + step * np.arange(SWING_STEPS):
        half = energy + 0.5 * step * energy_per_rad(angle, energy)
        energy = max(energy + step * energy_per_rad(angle + 0.5 * step, half), 0.0)
    speed = math.sqrt(2.0 * energy / moment)

    rotation = axis_rotation(1, blow.contact_angle_rad)
    lever = contact_m - rotation @ com  # striking point from the centre of mass, world axes
    velocity = np.cross([0.0, speed, 0.0], contact_m)  # about Y, a point ahead of the elbow falls
    strike_speed_m_s = max(-float(velocity[2]), 0.0)
    effective = strike_mass_kg(mass, rotation @ inertia @ rotation.T, lever, velocity, params.tool_nail_friction)
    return IdealBlow(elbow_speed_rad_s=speed, strike_speed_m_s=strike_speed_m_s, effective_mass_kg=effective,
                     energy_j=0.5 * effective * strike_speed_m_s**2,
                     depth_m=nail_depth_m(effective, strike_speed_m_s, params))


def strike_mass_kg(mass_kg: float, inertia_kg_m2: np.ndarray, lever_m: np.ndarray, velocity_m_s: np.ndarray,
                   friction: float) -> float:
    """A free body's effective mass along the nail (+Z up) where it strikes the nail head, kg: the normal
    impulse that stops the striking point's fall (:func:`strike_impulse_n_s`) per unit of its downward speed.
    Without friction ``1 / (1/m + k' I^-1 k)``, ``k = r x z``. The friction matters where the point, far from
    under the centre of mass, swings along the head as it falls (a mug's body held by its handle): the
    impulse along the head turns the tool onto the nail."""
    falling = -float(velocity_m_s[2])
    if falling <= 0.0:  # no blow: the frictionless mass, which a depth at zero speed does not read
        return float(1.0 / _per_impulse(mass_kg, inertia_kg_m2, lever_m)[2, 2])
    return float(strike_impulse_n_s(mass_kg, inertia_kg_m2, lever_m, velocity_m_s, friction)[2]) / falling


def _per_impulse(mass_kg: float, inertia_kg_m2: np.ndarray, lever_m: np.ndarray) -> np.ndarray:
    """The point's change of velocity per unit impulse there, (3, 3), s/kg: ``E / m - [r]x I^-1 [r]x``."""
    cross = np.array([[0.0, -lever_m[2], lever_m[1]], [lever_m[2], 0.0, -lever_m[0]],
                      [-lever_m[1], lever_m[0], 0.0]])
    return np.eye(3) / mass_kg - cross @ np.linalg.solve(inertia_kg_m2, cross)


def strike_impulse_n_s(mass_kg: float, inertia_kg_m2: np.ndarray, lever_m: np.ndarray,
                       velocity_m_s: np.ndarray, friction: float) -> np.ndarray:
    """The impulse (N*s, (3,), world axes, +Z up the nail) the nail head gives a free body striking it at a
    point until the point's fall stops (an inelastic impact, as the trials' contact is).

    ``inertia_kg_m2`` about the centre of mass and ``lever_m`` (the point from it) in world axes,
    ``velocity_m_s`` the point's (3,), ``friction`` Coulomb's coefficient on the head. The impact is
    followed in steps of normal impulse, ``IMPACT_STEPS`` to the frictionless impulse (Routh,
    Darboux-Keller): in each, the head holds the point where the impulse along the head that holds it lies
    within ``friction`` of the step's, else the point slides and the friction opposes its motion along the
    head (from rest, the direction in which the slide it drives starts). Where the fall does not stop
    within ``MOST_IMPACTS`` frictionless impulses (the friction drives the point into the head), the
    frictionless impulse."""
    per = _per_impulse(mass_kg, inertia_kg_m2, lever_m)
    velocity = np.array(velocity_m_s, float)
    falling_m_s = max(-velocity[2], 0.0)
    step_n_s = falling_m_s / per[2, 2] / IMPACT_STEPS
    impulse = np.zeros(3)
    if step_n_s == 0.0:
        return impulse
    holding = np.linalg.inv(per[:2, :2])  # kg/s: the impulse along the head per unit of its velocity there
    for _ in range(IMPACT_STEPS * MOST_IMPACTS):
        along = holding @ (-velocity[:2] - per[:2, 2] * step_n_s)  # holds the point this step
        limit = friction * step_n_s
        if math.hypot(*along) > limit:
            sliding = math.hypot(*velocity[:2])
            slide = velocity[:2] / sliding if sliding > 1e-9 * falling_m_s else _slide_from_rest(per, friction)
            along = -limit * slide
        change = np.array([along[0], along[1], step_n_s])
        gain = per @ change
        if velocity[2] + gain[2] >= 0.0:  # the fall stops within this step
            return impulse + change * (-velocity[2] / gain[2])
        impulse += change
        velocity += gain
    # the friction drives the point into the head (Painlevé's paradox): no rigid answer, so the frictionless one
    return np.array([0.0, 0.0, falling_m_s / per[2, 2]])


def _slide_from_rest(per_impulse: np.ndarray, friction: float, iterations: int = 20) -> np.ndarray:
    """The unit direction along the head in which a held point that the friction can no longer hold starts to
    slide: ``u`` along ``K_tz - friction K_tt u``, the slide the normal impulse drives against the friction."""
    drive = per_impulse[:2, 2]
    slide = drive / (np.linalg.norm(drive) or 1.0)
    for _ in range(iterations):
        towards = drive - friction * per_impulse[:2, :2] @ slide
        slide = towards / (np.linalg.norm(towards) or 1.0)
    return slide


def nail_depth_m(mass_kg: float, speed_m_s: float, params: SceneParams = SceneParams()) -> float:
    """How far a mass (kg) meeting the nail at a speed (m/s) drives it against the wood's friction ``F`` and
    damping ``c``, m, with no stop at the box: ``(m / c) (v - (F / c) ln(1 + c v / F))``, ``m v^2 / 2F``
    without damping."""
    friction, damping = params.nail_friction_n, params.nail_damping_n_s_m
    if damping > 0.0:
        return mass_kg / damping * (speed_m_s - friction / damping * math.log1p(damping * speed_m_s / friction))
    return mass_kg * speed_m_s**2 / (2.0 * friction)


def scored_depth_m(depth_m: float, params: SceneParams = SceneParams(), stop_m: float | None = None) -> float:
    """A blow's depth scored as the trials score theirs: stopped by the box (or sooner, at ``stop_m`` where a
    part of the tool meets it first: :func:`box_clearance_m`, taken as 0 at least), on whole-millimetre bins
    (``TaskSpec.bin_width``), m."""
    stop = nail_travel_m(params) if stop_m is None else min(max(stop_m, 0.0), nail_travel_m(params))
    return binned_mode([min(depth_m, stop)], task_spec(DEFAULT_TASK).bin_width)


def ideal_score_m(model: ToolModel, params: SceneParams = SceneParams()) -> float:
    """The ideal blow's depth stopped where a part of the tool meets the box (:func:`box_clearance_m`) and
    scored as the trials score theirs (:func:`scored_depth_m`), m: a judge beside the simulator that needs no
    simulator."""
    return ideal_score_and_clearance_m(model, params)[0]


def ideal_score_and_clearance_m(model: ToolModel, params: SceneParams = SceneParams()) -> tuple[float, float]:
    """:func:`ideal_score_m` and the :func:`box_clearance_m` it stops at, m, the blow worked out once."""
    ideal, clearance_m = blow_and_clearance(model, params)
    return scored_depth_m(ideal.depth_m, params, stop_m=clearance_m), clearance_m
