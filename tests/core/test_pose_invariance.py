"""A turned scan is the same tool: segments, fits, the model vector and every prediction do not move."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from affordance_core.assembly import tool_pairs
from affordance_core.io import load_tool
from affordance_core.mass import tool_mass
from affordance_core.scoring import predict_pairs
from affordance_core.segmentation import segment
from storage.registry import load_predictor, shipped_names

# labelled clouds (their own parts) and unlabelled ones (segmented first)
TOOLS = ("hammer_1", "fyingpan_2", "mug_2", "tablespoon_1")
POSES = 2


def turned(cloud, seed: int):
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = np.random.default_rng(seed).uniform(-1.0, 1.0, 3)
    return cloud.replace(points=cloud.points @ rotation.T + shift,
                         normals=None if cloud.normals is None else cloud.normals @ rotation.T)


@pytest.fixture(scope="module")
def predictors():
    return [load_predictor(name) for name in shipped_names()]


@pytest.mark.parametrize("name", TOOLS)
def test_a_turned_tool_gets_the_same_model_and_predictions(toolweb, predictors, name):
    cloud = load_tool(toolweb / f"{name}_3dwh.ply")
    answers = []
    for seed in range(-1, POSES):
        pose = cloud if seed < 0 else turned(cloud, seed)
        pairs = tool_pairs(pose, tool_mass(pose, mass_kg=0.3))
        (pair, model), = pairs.models.items()
        predictions = predict_pairs(pairs, predictors)[pair]
        answers.append((pair, pairs.cloud.labels, model.vector, model.principal_inertia_kg_m2,
                        {p: predictions[p].category for p in predictions},
                        {p: predictions[p].outcome for p in predictions}))
    pair, labels, vector, inertia, categories, depths = answers[0]
    for other in answers[1:]:
        assert other[0] == pair
        assert np.array_equal(other[1], labels)
        assert other[2] == pytest.approx(vector, abs=1e-6)
        assert other[3] == pytest.approx(inertia, rel=1e-6)
        assert other[4] == categories
        assert other[5] == pytest.approx(depths, abs=1e-5)


def test_segments_do_not_depend_on_the_pose(toolweb):
    cloud = load_tool(toolweb / "hammer_3_3dwh.ply").replace(labels=None)
    labels = segment(cloud, auto=True)
    assert np.array_equal(segment(turned(cloud, 7), auto=True), labels)
