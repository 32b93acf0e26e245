"""In the manner of mujoco_menagerie's model test: variants compile and simulate cleanly."""

import numpy as np
import pytest

from affordance_core import hammering
from affordance_core.task import get_task
from affordance_core.assembly import base_model
from affordance_core.alteration import apply_vector
from affordance_core.variants import shipped_bounds, sobol, sweep


def sample(name):
    base = base_model(name)
    swept = sweep(base, name, steps=18)
    rng = np.random.default_rng(0)
    picked = [swept[i] for i in rng.choice(len(swept), 6, replace=False)]
    picked += sobol(shipped_bounds(), 4, seed=0, base_name=name, base=base)
    return [(name, base, v) for v in picked]


HAMMERING = get_task("hammering")
CASES = sample("hammer") + sample("pencil")


@pytest.mark.parametrize("name, base, variant", CASES, ids=[f"{c[0]}-{c[2].method}-{c[2].variant_id}" for c in CASES])
def test_variant_compiles_and_simulates_without_warnings(name, base, variant):
    model = apply_vector(base, variant.vector)
    scene = hammering.build_scene(model)
    assert scene.model.ngeom > 0
    result = HAMMERING.simulate(model, 2, seed=variant.variant_id, scene=scene)
    assert "unstable" not in result.statuses, result.statuses
    assert all(np.isfinite(result.outcomes))
