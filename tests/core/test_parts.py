import numpy as np
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.io import load_tool
from affordance_core.parts import candidate_pairs, pairable, split_single_part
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
