"""Mass without a measurement: the volume a scan encloses, and the one way every command takes a mass."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affordance_core.errors import ToolInputError
from affordance_core.evaluation import read_masses, tool_class
from affordance_core.io import load_tool
from affordance_core.mass import tool_mass
from affordance_core.superquadric import Superquadric
from affordance_core.tools import BUILTIN_TOOLS
from affordance_core.volume import enclosed_volume_m3

ISSUE_CLASSES = ("tablefork", "tableknife", "tablespoon", "spoon", "fryingpan", "skillet", "ladle")


def within_2(guess: float, measured: float) -> bool:
    return 0.5 <= guess / measured <= 2.0


def test_a_solid_encloses_its_own_volume():
    box = Superquadric(a1=0.02, a2=0.01, a3=0.005, e1=0.1, e2=0.1)
    points = box.sample_surface(30_000, seed=0)
    # boundary voxels count whole: a thin shell of 1.25 mm around a 4 x 2 x 1 cm box
    assert enclosed_volume_m3(points) == pytest.approx(box.volume, rel=0.5)
    assert enclosed_volume_m3(points) > box.volume


def test_a_thin_wall_weighs_its_area_not_the_space_it_surrounds(toolweb):
    # a frying pan's body is a thin wall round a shallow dish: the solid superquadric fitted to it is a disc
    pan = load_tool(toolweb / "fyingpan_1_3dwh.ply").points
    extent = pan.max(axis=0) - pan.min(axis=0)
    assert enclosed_volume_m3(pan) < 0.1 * np.prod(extent)


def test_tablespoon_weighs_about_what_it_does(toolweb):
    spoon = load_tool(toolweb / "tablespoon_1_3dwh.ply")
    mass = tool_mass(spoon)
    assert mass.guessed and "stainless_steel" in mass.source
    assert within_2(mass.mass_kg, 0.092)  # measured; solid superquadrics made it 0.64 kg


def test_most_cutlery_pans_skillets_and_ladles_weigh_within_a_factor_of_2(toolweb):
    masses = read_masses(toolweb / "groundtruth_hammering_nail.csv")
    tools = [p for p in sorted(toolweb.glob("*.ply")) if tool_class(p.name) in ISSUE_CLASSES
             and p.stem.lower() in masses]
    assert len(tools) >= 40
    near = [within_2(tool_mass(load_tool(p)).mass_kg, masses[p.stem.lower()]) for p in tools]
    assert np.mean(near) >= 0.8


def test_the_guess_does_not_depend_on_the_pose(toolweb):
    points = load_tool(toolweb / "spoon_3_3dwh.ply").points
    volume = enclosed_volume_m3(points)
    for seed in range(3):
        turned = points @ Rotation.random(random_state=seed).as_matrix().T + [0.3, -1.0, 2.0]
        assert enclosed_volume_m3(turned) == pytest.approx(volume, rel=1e-6)


def test_memory_is_bounded_by_a_coarser_grid():
    # two points 10 m apart would need 10^12 voxels of 1.25 mm; the grid coarsens instead
    points = np.vstack([Superquadric(a1=0.02, a2=0.02, a3=0.02).sample_surface(2000, seed=0), [[10.0, 10.0, 10.0]]])
    assert enclosed_volume_m3(points) > 0


def test_measured_and_built_in_masses_are_taken_as_they_are():
    hammer = BUILTIN_TOOLS["hammer"]
    cloud = hammer.cloud(2000)
    assert not tool_mass(cloud, mass_kg=0.5).guessed and tool_mass(cloud, mass_kg=0.5).mass_kg == 0.5
    own = tool_mass(cloud, builtin_mass_kg=hammer.mass_kg)
    assert not own.guessed and own.mass_kg == hammer.mass_kg
    assert tool_mass(cloud, material="wood", builtin_mass_kg=hammer.mass_kg).guessed


@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), float("nan")])
def test_a_mass_that_is_not_a_positive_number_is_refused(bad):
    cloud = BUILTIN_TOOLS["pencil"].cloud(500)
    with pytest.raises(ToolInputError, match="mass must be a positive, finite number"):
        tool_mass(cloud, mass_kg=bad)
