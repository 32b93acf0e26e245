"""A person's striking arm: forearm and hand of adult anthropometry, driven at the elbow by a muscle.

The hammering scene (``hammering``) swings the tool with this arm instead of a motor:
the forearm and hand carry their own inertia, the elbow's extensors give a
torque that falls with joint speed (Hill 1938), so a light tool moves at
about the arm's speed and carries little energy while a heavy head slows the
arm and carries much more. SI units: kg, m, rad, s, N*m.

Sources of the numbers (docs/strike.md has the reasoning):

- Segments: de Leva P. (1996) "Adjustments to Zatsiorsky-Seluyanov's segment
  inertia parameters", J Biomech 29(9):1223-1230, Table 4, adult males
  (73.0 kg, 1.741 m): forearm from the elbow to the wrist joint centre,
  hand from the wrist to the third knuckle (MET3).
- Torque-speed: Hill A.V. (1938) "The heat of shortening and the dynamic
  constants of muscle", Proc R Soc B 126:136-195; the curvature a/F0 = 0.25
  is the usual value for human muscle (Wilkie D.R. (1950) J Physiol
  110:249-280 measured elbow flexors near it).
- Peak torque: concentric elbow extension of young men, 0.67 N*m per kg of
  body mass (Lategan & Krueger 2003, Afr J Phys Health Educ Recreat Dance,
  199 subjects): 49 N*m at 73 kg.
- Top speed: calibrated by leave-one-family-out cross-validation on ToolWeb
  (docs/benchmarks.md, the calibration of 2026-12-17), 27 rad/s; single-joint unloaded elbow
  extension reaches 10-17 rad/s (600-1000 deg/s), and the swing here has no
  wrist of its own, so its top speed stands for elbow and wrist together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from affordance_core.model import ToolModel


@dataclass(frozen=True)
class Segment:
    """A body segment of de Leva's table: length (m), mass and centre of mass as shares of body mass and
    of length from the proximal joint, radii of gyration as shares of length (about the swing axis,
    the other transverse axis, the long axis)."""

    length_m: float
    mass_share: float
    com_share: float
    gyration_shares: tuple[float, float, float]

    def mass_kg(self, body_mass_kg: float) -> float:
        return self.mass_share * body_mass_kg

    def inertia_kg_m2(self, body_mass_kg: float, along: np.ndarray, swing_axis: np.ndarray) -> np.ndarray:
        """Inertia tensor (3, 3) about the segment's centre of mass, for a long axis ``along`` and a
        transverse ``swing_axis`` (unit vectors, world axes)."""
        other = np.cross(swing_axis, along)
        r_swing, r_other, r_long = (share * self.length_m for share in self.gyration_shares)
        return self.mass_kg(body_mass_kg) * (r_swing**2 * np.outer(swing_axis, swing_axis)
                                             + r_other**2 * np.outer(other, other)
                                             + r_long**2 * np.outer(along, along))


FOREARM = Segment(length_m=0.2689, mass_share=0.0162, com_share=0.4574, gyration_shares=(0.265, 0.276, 0.121))
"""de Leva (1996) male forearm, elbow to wrist joint centre; the swing (flexion-extension) axis is his
transverse axis."""
HAND = Segment(length_m=0.0862, mass_share=0.0061, com_share=0.7900, gyration_shares=(0.513, 0.628, 0.401))
"""de Leva (1996) male hand, wrist joint centre to the third knuckle (MET3)."""


@dataclass(frozen=True)
class Arm:
    """The striking arm: anthropometry, how it holds the tool and its elbow muscle.

    The forearm and hand are one rigid lever hinged at the elbow (the wrist is
    held, not swung: the calibrated top speed stands for what a wrist adds). The
    tool's grasp axis runs through the hand's centre of mass in line with the
    forearm, its end ``grip_from_end_m`` beyond the hand's centre: at impact a
    hammer's handle lies along the forearm (the wrist deviated towards the
    ulna, Schoenmarklin & Marras 1989, Human Factors 31:397), which is what
    makes a face set square to the handle meet the nail square.
    """

    body_mass_kg: float = 73.0
    """de Leva's (1996) adult male reference subject."""
    forearm: Segment = FOREARM
    hand: Segment = HAND
    grip_from_end_m: float = 0.045
    """Half a male hand's breadth (about 9 cm): a hammer is held at the end of its handle."""
    peak_torque_n_m: float = 49.0
    """Peak of the elbow extensors: 0.67 N*m per kg of body mass (Lategan & Krueger 2003) at 73 kg."""
    max_speed_rad_s: float = 27.0
    """Top speed of the unloaded swing, calibrated (docs/benchmarks.md; chosen by the calibration of
    2026-12-17): the elbow alone extends at 10-17 rad/s, and the held wrist stands for the speed a flick of the
    wrist adds."""
    hill_curvature: float = 0.25
    """Hill's a/F0."""

    @property
    def elbow_to_grip_m(self) -> float:
        """Distance from the elbow to the grip (the hand's centre of mass), m."""
        return self.forearm.length_m + self.hand.com_share * self.hand.length_m

    @property
    def mass_kg(self) -> float:
        return self.forearm.mass_kg(self.body_mass_kg) + self.hand.mass_kg(self.body_mass_kg)


def hill_torque_n_m(speed_rad_s: float, peak_torque_n_m: float, max_speed_rad_s: float,
                    curvature: float) -> tuple[float, float]:
    """Hill's concentric torque at a joint speed and its slope d torque / d speed (N*m, N*m*s/rad).

    ``(T + a)(w + b) = (T0 + a) b`` with ``a = k T0`` and ``b = k w_max``: T0 at
    rest, 0 at ``max_speed_rad_s``. A muscle held or stretched (speed <= 0)
    gives T0 (the eccentric rise is not needed for a swing from rest); past the
    top speed it gives nothing.
    """
    if speed_rad_s >= max_speed_rad_s:
        return 0.0, 0.0
    b = curvature * max_speed_rad_s
    if speed_rad_s <= 0.0:
        return peak_torque_n_m, 0.0
    torque = peak_torque_n_m * curvature * (max_speed_rad_s - speed_rad_s) / (speed_rad_s + b)
    slope = -peak_torque_n_m * curvature * (max_speed_rad_s + b) / (speed_rad_s + b) ** 2
    return torque, slope


def axis_rotation(axis: int, angle_rad: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle_rad`` about world axis ``axis`` (0 X, 1 Y, 2 Z), right-handed: the elbow
    swings about Y."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def elbow_m(model: "ToolModel", arm: Arm) -> np.ndarray:
    """The elbow in the positioned tool's frame (3,), m: on the grasp axis, the forearm's length below the
    grip, which is ``grip_from_end_m`` above the grasp part's end (or halfway up a short grasp part)."""
    grasp = model.parts[model.grasp_label].mesh(8, 16)[0][:, 2]
    grip_z = grasp.min() + min(arm.grip_from_end_m, 0.5 * float(np.ptp(grasp)))
    return np.array([0.0, 0.0, grip_z - arm.elbow_to_grip_m])


def grip_m(model: "ToolModel", arm: Arm) -> np.ndarray:
    """The grip (the hand's centre of mass) in the positioned tool's frame (3,), m: on the grasp axis,
    ``grip_from_end_m`` above the grasp part's end (or halfway up a short grasp part)."""
    return elbow_m(model, arm) + np.array([0.0, 0.0, arm.elbow_to_grip_m])
