"""Dataset rows (``affordance_core.rows``): a stored row carried over to a new base version keeps its trials only
where the base changed in no more than its feature formulas."""

import pytest

from affordance_core import rows
from affordance_core.variants import design_variants
from tests.conftest import builtin_model

DESIGN = ("variant_id", "requested_vector", "trial_outcomes", "trial_statuses", "outcome", "category", "mjcf_sha256")


@pytest.fixture(scope="module")
def stored():
    """The built-in hammer, and a row of one of its variants as a dataset of the first feature formulas holds it."""
    hammer = builtin_model("hammer")
    variant = design_variants(hammer, "hammer", "sweep", steps=1)[1]
    return hammer, variant, rows.variant_row(hammer, rows.base_key(hammer, features_version=1), variant,
                                             rows.method_params("sweep", steps=1))


def test_a_row_of_an_earlier_feature_formula_keeps_its_trials_and_gets_the_new_features(stored):
    hammer, variant, row = stored
    key = rows.base_key(hammer)
    assert row["base_key"] in rows.earlier_base_keys(hammer) and key not in rows.earlier_base_keys(hammer)
    carried = rows.carried_row(hammer, key, {**row, "blow_depth_m": -1.0}, rows.earlier_base_keys(hammer))
    fresh = rows.variant_row(hammer, key, variant, rows.method_params("sweep", steps=1))
    assert carried["base_key"] == key and carried["blow_depth_m"] == fresh["blow_depth_m"] > 0.0
    assert {k: carried[k] for k in DESIGN} == {k: fresh[k] for k in DESIGN}  # what simulating it again gives


@pytest.mark.parametrize("change", ["another_version", "trials", "error"])
def test_a_row_whose_trials_would_not_stand_is_not_carried_over(stored, change):
    hammer, _, row = stored
    other = {"another_version": {"base_key": "0123456789abcdef"},  # another geometry, density or simulator
             "trials": {"trial_outcomes": row["trial_outcomes"][:5]}, "error": {"error": "RuntimeError: stuck"}}
    assert rows.carried_row(hammer, rows.base_key(hammer), {**row, **other[change]},
                            rows.earlier_base_keys(hammer)) is None


def test_a_heavier_base_is_another_version_whose_rows_are_simulated_again(stored):
    from affordance_core.model import build_tool_model
    from affordance_core.tools import BUILTIN_TOOLS

    _, _, row = stored
    tool = BUILTIN_TOOLS["hammer"]
    heavier = build_tool_model(tool.cloud(n_points=20_000), {p.label: p.superquadric for p in tool.parts},
                               tool.grasp_label, tool.action_label, mass_kg=1.5 * tool.mass_kg)
    assert rows.carried_row(heavier, rows.base_key(heavier), row, rows.earlier_base_keys(heavier)) is None
    assert rows.earlier_base_keys(heavier, "lifting_pancake") == set()  # its keys name no feature formula


def test_rows_that_cannot_be_rebuilt_are_left_to_be_simulated(stored):
    hammer, _, row = stored
    broken = {**row, "requested_vector": [0.1, 0.2]}  # not a model vector: apply_vector raises
    carried = rows.carried_rows(hammer, rows.base_key(hammer), [broken, row, {**row, "error": "stuck"}])
    assert [r["variant_id"] for r in carried] == [row["variant_id"]]
