import numpy as np
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.io import load_tool
from affordance_core.parts import (blade_beside_handle, candidate_pairs, pairable, part_shapes, propose_pairs,
                                  split_single_part)
from affordance_core.tools import BUILTIN_TOOLS


def test_candidate_pairs_are_ordered_pairs_of_the_largest_parts():
    sizes = {1: 500, 2: 4000, 3: 100, 4: 2000, 5: 3000}
    pairs = candidate_pairs(sizes, max_parts=3)
    assert len(pairs) == 6
    assert {label for pair in pairs for label in pair} == {2, 4, 5}
    assert (2, 5) in pairs and (5, 2) in pairs


def test_a_one_part_chopstick_is_cut_into_two_halves(toolweb):
    chopstick = load_tool(toolweb / "chopstick_2_3dwh.ply")
    assert len(chopstick.part_labels) == 1
    halves = pairable(chopstick)
    assert halves.part_labels.tolist() == [1, 2]
    length = chopstick.extent_m.max()
    for label in (1, 2):
        assert halves.part(label).extent_m.max() == pytest.approx(length / 2, rel=0.05)


def test_labelled_tools_keep_their_parts_and_unlabelled_ones_are_refused():
    hammer = BUILTIN_TOOLS["hammer"].cloud(n_points=3000)
    np.testing.assert_array_equal(pairable(hammer).labels, hammer.labels)
    with pytest.raises(ToolInputError, match="segment it first"):
        pairable(hammer.replace(labels=None))
    assert split_single_part(hammer).part_labels.tolist() == [1, 2]


def test_propose_pairs_holds_the_builtin_hammer_by_its_handle():
    tool = BUILTIN_TOOLS["hammer"]
    pairs = propose_pairs(tool.cloud(n_points=5000))
    assert pairs[0] == (tool.grasp_label, tool.action_label)  # (handle, head)
    assert len(pairs) == 6 and len(set(pairs)) == 6
    assert propose_pairs(tool.cloud(n_points=5000), max_pairs=2) == pairs[:2]
    assert pairs.index((2, 1)) > pairs.index((1, 3))  # holding the head comes late


@pytest.mark.parametrize("name", ["pencil", "fryingpan"])
def test_propose_pairs_first_pair_of_the_other_builtins(name):
    tool = BUILTIN_TOOLS[name]
    assert propose_pairs(tool.cloud(n_points=4000))[0] == (tool.grasp_label, tool.action_label)


# (grip, head) read off the pictures, as in test_model_fit.py; hammer_5's segmentation
# merges the head body into the handle, leaving only the striking face, so it is left out.
TOOLWEB_GRIP_HEAD = {
    "hammer_1": (3, 2), "hammer_2": (4, 1), "hammer_3": (5, 2), "hammer_4": (2, 4),
    "hammer_6": (5, 4), "hammer_7": (3, 2), "hammer_8": (1, 2), "hammer_9": (2, 1), "mallet_1": (1, 2),
}


@pytest.mark.parametrize("name", list(TOOLWEB_GRIP_HEAD))
def test_propose_pairs_holds_toolweb_hammers_by_the_grip(toolweb, name):
    assert propose_pairs(load_tool(toolweb / f"{name}_3dwh.ply"))[0] == TOOLWEB_GRIP_HEAD[name]


# (handle, blade) read off the pictures: kitchenknife_3's handle is two parts, 2 and 3; tablefork_18's
# round handle is part 1, its flat tines and neck part 0.
TOOLWEB_HANDLE_BLADE = {"kitchenknife_1": (2, 1), "kitchenknife_2": (1, 0), "kitchenknife_3": (2, 1),
                        "kitchenknife_4": (2, 1), "breadknife_1": (2, 1), "tablefork_18": (1, 0)}


@pytest.mark.parametrize("name", list(TOOLWEB_HANDLE_BLADE))
def test_a_task_that_holds_no_blade_holds_a_knife_by_its_handle(toolweb, name):
    cloud = load_tool(toolweb / f"{name}_3dwh.ply")
    handle, blade = TOOLWEB_HANDLE_BLADE[name]
    assert propose_pairs(cloud, holds_blades=False)[0] == (handle, blade)
    natural = propose_pairs(cloud)[0]  # hammering's natural grip, as calibrated: the blade held
    shapes = part_shapes(cloud)
    assert blade_beside_handle(shapes[natural[0]], shapes[natural[1]])


@pytest.mark.parametrize("name", ["spoon_3", "spoon_5", "tablefork_12", "spatula_1", "meshspatula_2", "skillet_2"])
def test_flat_handles_of_spoons_forks_spatulas_and_pans_are_held_either_way(toolweb, name):
    cloud = load_tool(toolweb / f"{name}_3dwh.ply")
    assert propose_pairs(cloud, holds_blades=False)[0] == propose_pairs(cloud)[0]


def test_propose_pairs_needs_labels_and_two_parts():
    hammer = BUILTIN_TOOLS["hammer"].cloud(n_points=2000)
    with pytest.raises(ToolInputError, match="segment it first"):
        propose_pairs(hammer.replace(labels=None))
    one_part = hammer.replace(labels=np.zeros(len(hammer), dtype=int))
    assert propose_pairs(one_part) == []
    assert len(propose_pairs(pairable(one_part))) == 2


def test_part_shapes_measure_the_handle():
    hammer = BUILTIN_TOOLS["hammer"].cloud(n_points=5000)
    handle = part_shapes(hammer)[1]
    assert handle["extent_m"][0] == pytest.approx(0.27, abs=0.03)
    assert abs(handle["axis"][2]) > 0.99


def test_a_cloud_that_cannot_be_halved_is_refused_in_one_line():
    from affordance_core.cloud import ToolCloud

    # Halving a point, or points at one spot, left one part and the pair proposal an IndexError.
    for points, problem in (([[0.0, 0.0, 0.0]], "a single point"), (np.full((40, 3), 0.1), "all 40 points coincide")):
        with pytest.raises(ToolInputError, match=rf"dot\.ply: .*{problem}"):
            propose_pairs(pairable(ToolCloud(points=points, labels=np.ones(len(points), int), source="dot.ply")))


def test_a_tool_is_positioned_for_its_task_s_hold(toolweb):
    from affordance_core.assembly import tool_pairs
    from affordance_core.mass import tool_mass

    cloud = load_tool(toolweb / "kitchenknife_2_3dwh.ply")
    mass = tool_mass(cloud, mass_kg=0.2157)
    assert list(tool_pairs(cloud, mass, task="lifting_pancake").models) == [(1, 0)]
    assert list(tool_pairs(cloud, mass, task="scooping_grains").models) == [(1, 0)]
    assert list(tool_pairs(cloud, mass).models) == [(0, 1)]  # hammering
