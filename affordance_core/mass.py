"""A tool's mass: measured, a built-in's own, or guessed from the volume its scan encloses.

Mass sets the simulated blow's energy and is a predictor input, so every
command takes it the same way, from :func:`tool_mass`, and says which it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from affordance_core.cloud import ToolCloud
from affordance_core.errors import ToolInputError
from affordance_core.materials import DEFAULT_MATERIAL, density_kg_m3
from affordance_core.volume import enclosed_volume_m3



@dataclass(frozen=True)
class ToolMass:
    """mass_kg; source: how it was found, in words; guessed: True unless measured or a built-in's."""

    mass_kg: float
    source: str
    guessed: bool

    def to_dict(self) -> dict:
        """As every command's JSON says it: mass_kg, mass_source, mass_guessed."""
        return {"mass_kg": self.mass_kg, "mass_source": self.source, "mass_guessed": self.guessed}


def tool_mass(cloud: ToolCloud, *, mass_kg: float | None = None, material: str | None = None,
              builtin_mass_kg: float | None = None) -> ToolMass:
    """The mass to give the tool model of ``cloud``.

    ``mass_kg`` (measured) when given; else ``builtin_mass_kg`` when the tool
    is a built-in and no ``material`` is asked for; else a guess: the volume
    the cloud's surface encloses (``volume.enclosed_volume_m3``) times
    ``material``'s density (``DEFAULT_MATERIAL`` when none is given).
    """
    where = cloud.source or cloud.name
    if mass_kg is not None and material is not None:
        raise ToolInputError(where, "give a measured mass or a material, not both")
    if mass_kg is not None:
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ToolInputError(where, f"mass must be a positive, finite number of kg, got {mass_kg}")
        return ToolMass(float(mass_kg), "measured", guessed=False)
    if material is None and builtin_mass_kg is not None:
        return ToolMass(float(builtin_mass_kg), "the built-in's mass", guessed=False)
    material = material or DEFAULT_MATERIAL
    density = density_kg_m3(material)
    volume_m3 = enclosed_volume_m3(cloud.points)
    if not volume_m3 > 0:
        raise ToolInputError(where, "its points enclose no volume to weigh; give a measured mass")
    return ToolMass(density * volume_m3, f"guessed: {volume_m3 * 1e6:.1f} cm^3 enclosed by the scan x {material} "
                                         f"{density:.0f} kg/m^3", guessed=True)
