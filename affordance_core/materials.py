"""Material densities, kg/m^3 (room temperature, typical handbook values)."""

from __future__ import annotations

from affordance_core.errors import ToolInputError

DEFAULT_MATERIAL = "stainless_steel"
"""The thesis' material for tools of unknown material; said in every output that uses it."""

DENSITY_KG_M3: dict[str, float] = {
    "stainless_steel": 7900.0,
    "carbon_steel": 7850.0,
    "cast_iron": 7200.0,
    "aluminium": 2700.0,
    "copper": 8960.0,
    "hickory": 830.0,
    "wood": 700.0,
    "cedar": 530.0,
    "bamboo": 650.0,
    "plastic": 1200.0,
    "polypropylene": 905.0,
    "rubber": 1100.0,
    "ceramic": 2400.0,
    "glass": 2500.0,
}
"""Names accepted wherever a material is asked for."""


def density_kg_m3(material: str) -> float:
    """Density of a named material, kg/m^3; unknown names raise ``ToolInputError``."""
    key = material.strip().lower().replace("-", "_").replace(" ", "_")
    if key == "aluminum":
        key = "aluminium"
    if key not in DENSITY_KG_M3:
        raise ToolInputError(None, f"unknown material '{material}' (known: {', '.join(sorted(DENSITY_KG_M3))})")
    return DENSITY_KG_M3[key]
