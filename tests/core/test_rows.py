"""Dataset rows (``affordance_core.rows``): a stored row carried over to a new base version keeps its trials only
when they are what simulating it again would give."""

import pytest

from affordance_core import rows
from affordance_core.variants import design_variants
from tests.conftest import builtin_model


@pytest.fixture(scope="module")
def stored():
    hammer = builtin_model("hammer")
    key = rows.base_key(hammer)
    variant = design_variants(hammer, "hammer", "sweep", steps=1)[1]
    return hammer, key, rows.variant_row(hammer, key, variant, rows.method_params("sweep", steps=1))


def test_a_row_whose_scene_is_the_same_is_carried_over_with_its_trials(stored):
    hammer, key, row = stored
    carried = rows.carried_row(hammer, "0123456789abcdef", row)
    assert carried["base_key"] == "0123456789abcdef" and carried["created_at"] >= row["created_at"]
    assert {k: v for k, v in carried.items() if k not in ("base_key", "created_at")} == \
        {k: v for k, v in row.items() if k not in ("base_key", "created_at")}  # the same features, worked out anew


@pytest.mark.parametrize("change", ["scene", "sim_version", "trials", "error"])
def test_a_row_whose_trials_would_not_stand_is_not_carried_over(stored, change):
    hammer, key, row = stored
    other = {"scene": {"mjcf_sha256": "0" * 64}, "sim_version": {"sim_version": "hammering-v0"},
             "trials": {"trial_outcomes": row["trial_outcomes"][:5]}, "error": {"error": "RuntimeError: stuck"}}
    assert rows.carried_row(hammer, key, {**row, **other[change]}) is None


def test_a_heavier_base_builds_another_scene_so_its_rows_are_simulated_again(stored):
    from affordance_core.model import build_tool_model
    from affordance_core.tools import BUILTIN_TOOLS

    hammer, key, row = stored
    tool = BUILTIN_TOOLS["hammer"]
    heavier = build_tool_model(tool.cloud(n_points=20_000), {p.label: p.superquadric for p in tool.parts},
                               tool.grasp_label, tool.action_label, mass_kg=1.5 * tool.mass_kg)
    assert rows.carried_row(heavier, rows.base_key(heavier), row) is None
