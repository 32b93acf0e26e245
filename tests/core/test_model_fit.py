"""The tool model from fitted parts: built-in tools and the ToolWeb hammers."""

import numpy as np
import pytest

from affordance_core.assembly import tool_pairs
from affordance_core.errors import ToolInputError
from affordance_core.io import load_tool
from affordance_core.mass import tool_mass
from affordance_core.model import nearest_part
from affordance_core.tools import BUILTIN_TOOLS

# (grasp label, action label) read off the pictures of each segmented ToolWeb
# hammer: the grip segment of the handle, and the head segment.
TOOLWEB_HAMMERS = {
    "hammer_1": (3, 2), "hammer_2": (4, 1), "hammer_3": (5, 2), "hammer_4": (2, 4), "hammer_5": (2, 4),
    "hammer_6": (5, 4), "hammer_7": (3, 2), "hammer_8": (1, 2), "hammer_9": (2, 1), "mallet_1": (1, 2),
}
# hammer_5's segmentation merges the head body into the handle, leaving only the striking face
HEAD_MERGED_WITH_HANDLE = {"hammer_5"}


def csv_masses(toolweb):
    rows = (line.strip().split(",") for line in (toolweb / "groundtruth_hammering_nail.csv").read_text().splitlines())
    return {row[0].lower().removesuffix("_3dwh.ply"): float(row[1]) for row in rows if row and row[0]}


def fitted(cloud, mass_kg, **choice):
    """Every part of the cloud fitted, positioned for the chosen pair (``assembly.tool_pairs``)."""
    return tool_pairs(cloud, tool_mass(cloud, mass_kg=mass_kg), **choice)


def monte_carlo_iou(a, b, n=200_000, seed=0):
    va, _ = a.mesh(24, 48)
    vb, _ = b.mesh(24, 48)
    lo, hi = np.minimum(va.min(0), vb.min(0)), np.maximum(va.max(0), vb.max(0))
    points = lo + (hi - lo) * np.random.default_rng(seed).random((n, 3))
    ia, ib = a.contains(points), b.contains(points)
    return np.count_nonzero(ia & ib) / max(np.count_nonzero(ia | ib), 1)


@pytest.fixture(scope="module")
def toolweb_models(toolweb):
    masses = csv_masses(toolweb)
    return {name: fitted(load_tool(toolweb / f"{name}_3dwh.ply"), masses[name], grasp_label=g,
                         action_label=a).first_model
            for name, (g, a) in TOOLWEB_HAMMERS.items()}


@pytest.mark.parametrize("name", list(TOOLWEB_HAMMERS))
def test_toolweb_hammer_model_is_plausible(toolweb_models, toolweb, name):
    model = toolweb_models[name]
    grasp, action = TOOLWEB_HAMMERS[name]
    head_points = load_tool(toolweb / f"{name}_3dwh.ply").part(action)
    v = model.named_vector
    half_box = np.sort(head_points.extent_m / 2)
    assert np.all(np.sort([v["a1"], v["a2"], v["a3"]]) <= 1.15 * half_box + 0.002)
    assert np.all(np.isfinite(model.vector))
    assert 0.1 < v["dist_centers"] < 0.4
    if name not in HEAD_MERGED_WITH_HANDLE:
        assert v["angle_z"] > np.radians(65)  # head across the handle


def test_toolweb_mass_comes_from_the_csv(toolweb_models, toolweb):
    masses = csv_masses(toolweb)
    for name, model in toolweb_models.items():
        assert model.mass_kg == pytest.approx(masses[name], rel=1e-9)
        assert model.density_kg_m3 > 0


@pytest.mark.parametrize("name", ["hammer_1", "hammer_8"])
def test_toolweb_hammers_pinned(toolweb_models, name):
    model = toolweb_models[name]
    assert model.grasp_label == TOOLWEB_HAMMERS[name][0]
    # the handle dominates the long-axis inertia: two large, one small principal moment
    small, mid, large = model.principal_inertia_kg_m2
    assert small < 0.1 * mid and mid == pytest.approx(large, rel=0.2)
    assert model.center_of_mass_m[2] > 0.05  # the heavy head is above the base


def test_handle_fit_keeps_the_handle_length(toolweb_models, toolweb):
    # a fitted grasp part must not run far past the points it explains
    for name, model in toolweb_models.items():
        grasp = TOOLWEB_HAMMERS[name][0]
        sq = model.parts[grasp]
        length = load_tool(toolweb / f"{name}_3dwh.ply").part(grasp).extent_m.max()
        assert 2 * sq.scale.max() < 1.25 * length, name


@pytest.mark.parametrize("name", [
    "hammer",
    pytest.param("pencil", marks=pytest.mark.xfail(
        strict=True, reason="known: the sharpened tip is a small tapered cone whose base is buried in the body; "
                            "the fitter lands on a wrong axis (IoU ~0.6)")),
    "fryingpan",
])
def test_built_in_parts_are_recovered(name):
    tool = BUILTIN_TOOLS[name]
    cloud = tool.cloud(n_points=20_000)
    pairs = fitted(cloud, tool.mass_kg, grasp_label=tool.grasp_label, action_label=tool.action_label)
    model = pairs.first_model
    from affordance_core.model import positioning_transform

    truth = {p.label: p.superquadric for p in tool.parts}
    rotation, translation = positioning_transform(truth[tool.grasp_label], truth[tool.action_label], cloud.points)
    for part in tool.parts:
        if part.superquadric.is_bent:
            continue  # the fitter has no bending; the claw is only approximated
        placed_truth = part.superquadric.transformed(rotation, translation)
        assert monte_carlo_iou(model.parts[part.label], placed_truth) > 0.9, part.name
        assert not pairs.part_fits[part.label].poor


def test_parts_by_nearest_point(toolweb):
    cloud = load_tool(toolweb / "hammer_8_3dwh.ply")
    head_centre = cloud.part(2).points.mean(axis=0)
    assert nearest_part(cloud, head_centre) == 2
    model = fitted(cloud, 0.87, grasp_point=cloud.part(1).points.mean(axis=0), action_point=head_centre).first_model
    assert (model.grasp_label, model.action_label) == (1, 2)


def test_unlabelled_or_unknown_parts_are_refused(toolweb):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spoon = load_tool(toolweb / "tablespoon_1_3dwh.ply")
    with pytest.raises(ToolInputError, match="no part labels; segment it first"):
        nearest_part(spoon, (0, 0, 0))
    hammer = load_tool(toolweb / "hammer_8_3dwh.ply")
    with pytest.raises(ToolInputError, match="has no part 7"):
        fitted(hammer, 0.87, grasp_label=1, action_label=7)
    with pytest.raises(ToolInputError, match="choose both the grasp and the action part, or neither"):
        fitted(hammer, 0.87, grasp_label=1)
