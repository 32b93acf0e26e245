"""Tool variants: vector round trips, the shrink bug, clamping, sweep, ids, Sobol and bounds."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from affordance_core import hammering
from affordance_core import alteration as A
from affordance_core import variants as V
from affordance_core.model import VECTOR_NAMES, build_tool_model, model_vector
from affordance_core.tools import BUILTIN_TOOLS


def _base(name: str):
    tool = BUILTIN_TOOLS[name]
    cloud = tool.cloud(n_points=10_000)
    return build_tool_model(cloud, {p.label: p.superquadric for p in tool.parts},
                            tool.grasp_label, tool.action_label, mass_kg=tool.mass_kg)


@pytest.fixture(scope="module")
def hammer():
    return _base("hammer")


@pytest.fixture(scope="module")
def pencil():
    return _base("pencil")


def _action_points(model):
    return model.cloud.points[model.cloud.labels == model.action_label]


# one moderate change per entry: (name, new value from the old)
CHANGES = [
    ("a1", lambda x: 1.3 * x), ("a2", lambda x: 0.7 * x), ("a3", lambda x: 0.8 * x),
    ("e1", lambda x: x + 0.4), ("e2", lambda x: x - 0.2), ("kx", lambda x: x + 0.3), ("ky", lambda x: x - 0.4),
    ("angle_z", lambda x: x - math.radians(20)), ("angle_centers", lambda x: x + math.radians(10)),
    ("dist_centers", lambda x: 1.2 * x),
]


@pytest.mark.parametrize("name,change", CHANGES, ids=[c[0] for c in CHANGES])
def test_apply_vector_round_trip_per_parameter(hammer, name, change):
    i = VECTOR_NAMES.index(name)
    requested = hammer.vector.copy()
    requested[i] = change(requested[i])
    result = A.apply_vector(hammer, requested)
    assert np.allclose(result.vector, requested, rtol=0, atol=1e-9)
    assert np.allclose(model_vector(result.parts[result.grasp_label], result.parts[result.action_label]),
                       requested, rtol=0, atol=1e-9)
    # other parts untouched, grasp still on +Z from the base, density kept
    for label, sq in hammer.parts.items():
        if label != hammer.action_label:
            assert np.allclose(result.parts[label].centroid, sq.centroid, atol=1e-9)
            assert np.allclose(result.parts[label].rotation, sq.rotation, atol=1e-9)
    assert result.density_kg_m3 == pytest.approx(hammer.density_kg_m3)
    assert set(np.unique(result.cloud.labels)) == set(hammer.parts)


def test_apply_vector_all_at_once(hammer):
    requested = hammer.vector * np.array([1.1, 0.9, 1.2, 1, 1, 1, 1, 1, 1, 0.9])
    requested[3:8] = [0.6, 0.7, -0.2, 0.2, math.radians(70)]
    requested[8] = math.radians(12)
    result = A.apply_vector(hammer, requested)
    assert np.allclose(result.vector, requested, atol=1e-9)


def test_base_vector_reproduces_base(hammer):
    result = A.apply_vector(hammer, hammer.vector)
    assert np.allclose(result.vector, hammer.vector, atol=1e-12)
    assert result.mass_kg == pytest.approx(hammer.mass_kg)
    assert np.allclose(result.inertia_kg_m2, hammer.inertia_kg_m2, rtol=1e-9, atol=1e-15)
    assert len(result.cloud) == pytest.approx(len(hammer.cloud), rel=0.03)  # same point density


def test_shrinking_really_shrinks(hammer):
    """The thesis bug: the old action points stayed, so a smaller head hit like the old one."""
    requested = hammer.vector.copy()
    requested[:3] *= 0.5
    small = A.apply_vector(hammer, requested, seed=3)
    old_pts, new_pts = _action_points(hammer), _action_points(small)
    old_extent, new_extent = np.ptp(old_pts, axis=0), np.ptp(new_pts, axis=0)
    assert np.all(new_extent <= 0.55 * old_extent + 1e-6)
    head_old, head_new = hammer.parts[hammer.action_label], small.parts[small.action_label]
    assert head_new.volume == pytest.approx(head_old.volume / 8, rel=1e-9)
    assert small.mass_kg < hammer.mass_kg  # density kept, mass follows volume
    assert small.mass_kg == pytest.approx(hammer.mass_kg - hammer.density_kg_m3 * (head_old.volume - head_new.volume))
    # every action point lies on the new surface: none of the old ones remain
    assert np.allclose(head_new.inside_outside(new_pts), 1.0, atol=1e-6)
    # same density: about a quarter of the points for a quarter of the area
    assert 0.15 < len(new_pts) / len(old_pts) < 0.35
    # the handle top the old head hid is surface again, and no handle point is inside the new head
    others = small.cloud.points[small.cloud.labels != small.action_label]
    assert not head_new.contains(others).any()
    handle = small.cloud.points[small.cloud.labels == small.grasp_label]
    assert head_old.contains(handle).sum() > 20  # the handle's top is sampled where the old head was
    assert not head_old.contains(hammer.cloud.points[hammer.cloud.labels == hammer.grasp_label]).any()


def test_growing_grows(hammer):
    requested = hammer.vector.copy()
    requested[2] *= 1.5
    big = A.apply_vector(hammer, requested)
    assert np.ptp(_action_points(big)[:, 0]) > 1.4 * np.ptp(_action_points(hammer)[:, 0])
    assert big.mass_kg > hammer.mass_kg


def test_clamping_at_bounds(hammer):
    requested = hammer.vector.copy()
    requested[:3] = [1e-5, -0.01, 5.0]
    requested[3:7] = [0.0, 3.0, -2.0, 1.5]
    requested[7] = 2.0
    requested[9] = -1.0
    clamped = A.clamp_vector(requested, hammer)
    assert clamped[:3].tolist() == [A.A_MIN_M, A.A_MIN_M, A.A_MAX_M]
    assert clamped[3:7].tolist() == [0.1, 2.0, -1.0, 1.0]
    assert clamped[7] == pytest.approx(math.pi / 2)
    assert clamped[9] == A.DIST_MIN_M
    # angle_centers: the action centre may not go below the grasp centre
    requested = hammer.vector.copy()
    requested[8] = math.radians(80)
    g = np.linalg.norm(hammer.parts[hammer.grasp_label].centroid)
    limit = math.atan2(hammer.vector[9], g)
    assert A.clamp_vector(requested, hammer)[8] == pytest.approx(limit)
    result = A.apply_vector(hammer, requested)
    assert result.vector[8] == pytest.approx(limit, abs=1e-9)
    assert result.parts[result.action_label].centroid[2] >= result.parts[result.grasp_label].centroid[2] - 1e-9
    tiny = hammer.vector.copy()
    tiny[:5] = [1e-6, 1e-6, 1e-6, 0.01, 9.0]
    result = A.apply_vector(hammer, tiny)
    assert np.allclose(result.vector[:5], [A.A_MIN_M] * 3 + [0.1, 2.0], atol=1e-12)


def test_sweep_size_and_unique_ids(hammer):
    variants = V.sweep(hammer, "hammer")
    assert 300 <= len(variants) <= 380
    ids = [v.variant_id for v in variants]
    assert len(set(ids)) == len(ids)
    base = [v for v in variants if v.parameter is None]
    assert len(base) == 1 and np.allclose(base[0].vector, hammer.vector)
    for v in variants:
        assert v.method == "sweep"
        assert np.array_equal(A.clamp_vector(v.vector, hammer), np.array(v.vector))
        changed = np.flatnonzero(np.abs(np.array(v.vector) - base[0].vector) > 1e-12)
        assert v.parameter is None or changed.tolist() == [VECTOR_NAMES.index(v.parameter)]
    per = {name: sum(v.parameter == name for v in variants) for name in VECTOR_NAMES}
    assert per["a1"] == per["dist_centers"] == 36  # 18 down, 18 up
    assert per["angle_z"] == 18  # the head lies flat: angle_z = pi/2 can only fall
    kx = sorted(v.vector[5] for v in variants if v.parameter == "kx")
    assert kx[0] == pytest.approx(-1.0) and kx[-1] == pytest.approx(1.0)
    angles = sorted(v.vector[7] for v in variants if v.parameter == "angle_z")
    assert np.allclose(np.diff(angles), math.radians(5)) and angles[0] == pytest.approx(0.0, abs=1e-12)


def test_sweep_on_axis_base(pencil):
    variants = V.sweep(pencil, "pencil")
    assert len({v.variant_id for v in variants}) == len(variants)
    assert all(v.vector[8] >= 0 and v.vector[7] >= 0 for v in variants)
    # the tip's a1 can shrink only to the 1 mm floor
    assert min(v.vector[0] for v in variants if v.parameter == "a1") == A.A_MIN_M
    tilted = next(v for v in variants if v.parameter == "angle_centers")
    result = A.apply_vector(pencil, tilted.vector)
    assert np.allclose(result.vector, tilted.vector, atol=1e-9)


def test_variant_ids_stable_and_sensitive(monkeypatch):
    vector = (0.015, 0.012, 0.048, 0.25, 0.5, 0.1, 0.1, math.pi / 2, 0.06, 0.156)
    v = V.Variant("hammer", "sweep", None, vector)
    assert v.variant_id == V.Variant("hammer", "sobol", "a1", vector).variant_id  # method is not identity
    assert len(v.variant_id) == 16 and int(v.variant_id, 16) >= 0
    assert v.variant_id == V.variant_id("hammer", vector, hammering.SIM_VERSION)
    # stable across runs: a fixed digest of the documented payload
    payload = "hammer|" + ",".join(f"{x:.9f}" for x in vector) + f"|sim={hammering.SIM_VERSION}"
    assert v.variant_id == hashlib.sha256(payload.encode()).hexdigest()[:16]
    # rounding: sub-nanometre noise keeps the id, a real change does not
    assert V.Variant("hammer", "sweep", None, np.array(vector) + 1e-12).variant_id == v.variant_id
    assert V.Variant("hammer", "sweep", None, np.array(vector) + 1e-6).variant_id != v.variant_id
    assert V.Variant("pencil", "sweep", None, vector).variant_id != v.variant_id
    negative_zero = V.Variant("hammer", "sweep", None, vector[:5] + (-0.0,) + vector[6:])
    assert negative_zero.variant_id == V.Variant("hammer", "sweep", None, vector[:5] + (0.0,) + vector[6:]).variant_id
    # another task's variant of the same vector is another variant, its task in the payload
    lifting = V.Variant("hammer", "sweep", None, vector, "lifting_pancake")
    named = "hammer|" + ",".join(f"{x:.9f}" for x in vector) + f"|task=lifting_pancake|sim={lifting_sim_version()}"
    assert lifting.variant_id == hashlib.sha256(named.encode()).hexdigest()[:16] != v.variant_id
    old = v.variant_id
    monkeypatch.setattr(hammering, "SIM_VERSION", hammering.SIM_VERSION + "-next")
    assert v.variant_id != old


def lifting_sim_version() -> str:
    from affordance_core import lifting

    return lifting.SIM_VERSION


def test_variant_validation():
    with pytest.raises(ValueError):
        V.Variant("hammer", "sweep", None, (1.0,) * 9)
    with pytest.raises(ValueError):
        V.Variant("hammer", "grid", None, (1.0,) * 10)
    with pytest.raises(ValueError):
        V.Variant("hammer", "sweep", "a4", (1.0,) * 10)
    with pytest.raises(ValueError, match="unknown task 'juggling'"):
        V.Variant("hammer", "sweep", None, (1.0,) * 10, "juggling")
    row = V.Variant("hammer", "sweep", "a1", tuple(range(10))).to_dict()
    assert row["parameter"] == "a1" and row["dist_centers"] == 9.0 and row["task"] == "hammering" and len(row) == 15


def _fitted_like_vectors():
    rng = np.random.default_rng(1)
    n = 40
    return np.column_stack([
        rng.uniform(0.005, 0.05, (n, 3)), rng.uniform(0.2, 1.5, (n, 2)), rng.uniform(-0.5, 0.5, (n, 2)),
        rng.uniform(0, math.pi / 2, n), rng.uniform(0, 0.6, n), rng.uniform(0.05, 0.3, n),
    ])


def test_bounds_from_vectors():
    vectors = _fitted_like_vectors()
    bounds = V.bounds_from_vectors(vectors, margin=0.1)
    low, high = np.array(bounds.low), np.array(bounds.high)
    assert np.all(low <= vectors.min(axis=0)) and np.all(high >= vectors.max(axis=0))
    assert np.all(low >= A.VALID_LOW) and np.all(high <= A.VALID_HIGH)
    span = vectors.max(axis=0) - vectors.min(axis=0)
    kx = VECTOR_NAMES.index("kx")
    assert low[kx] == pytest.approx(vectors[:, kx].min() - 0.1 * span[kx])
    a1 = VECTOR_NAMES.index("a1")  # lengths pad by a factor
    ratio = vectors[:, a1].max() / vectors[:, a1].min()
    assert low[a1] == pytest.approx(vectors[:, a1].min() / ratio**0.1)
    az = VECTOR_NAMES.index("angle_z")  # padded past pi/2, clamped back
    assert high[az] == pytest.approx(math.pi / 2) or high[az] < math.pi / 2
    assert V.bounds_from_vectors(vectors, margin=0.0).contains(vectors.min(axis=0))
    assert np.allclose(V.bounds_from_vectors(vectors[:1]).low, vectors[0])
    with pytest.raises(ValueError):
        V.bounds_from_vectors(vectors[:, :9])
    with pytest.raises(ValueError):
        V.VectorBounds(tuple(high), tuple(low))


def test_sobol_in_bounds_and_reproducible(hammer):
    bounds = V.bounds_from_vectors(_fitted_like_vectors())
    a = V.sobol(bounds, 100, seed=7, base_name="hammer")
    assert len(a) == 128  # rounded up to a power of two
    assert all(v.method == "sobol" and v.parameter is None and bounds.contains(v.vector) for v in a)
    assert [v.variant_id for v in a] == [v.variant_id for v in V.sobol(bounds, 100, seed=7, base_name="hammer")]
    assert [v.variant_id for v in a] != [v.variant_id for v in V.sobol(bounds, 100, seed=8, base_name="hammer")]
    assert len({v.variant_id for v in a}) == len(a)
    vectors = np.array([v.vector for v in a])
    # space-filling: every entry's range is covered, each half holds about half the points
    low, high = np.array(bounds.low), np.array(bounds.high)
    linear = ~V.LOG_SCALED
    middle = (low + high) / 2
    share = (vectors[:, linear] < middle[linear]).mean(axis=0)
    assert np.all(np.abs(share - 0.5) < 0.1)
    assert len(V.sobol(bounds, 1, seed=0, base_name="hammer")) == 1
    # realised on the hammer's handle and claw
    clamped = V.sobol(bounds, 4, seed=7, base_name="hammer", base=hammer)
    for v in clamped:
        assert np.array_equal(A.clamp_vector(v.vector, hammer), np.array(v.vector))
    result = A.apply_vector(hammer, clamped[0].vector)
    kept = [0, 1, 2, 3, 4, 5, 6, 8, 9]  # angle_z follows whichever head axis is most distinct
    assert np.allclose(result.vector[kept], np.array(clamped[0].vector)[kept], atol=1e-9)
    assert set(result.parts) == set(hammer.parts)


def test_a_local_design_stays_near_its_base_and_is_offered_by_the_cli(hammer):
    designed = V.design_variants(hammer, "hammer", "local", n=16, seed=3)
    assert len(designed) == 17 and {v.method for v in designed} == {"local"}
    assert np.allclose(designed[0].vector, A.clamp_vector(hammer.vector, hammer))  # the base itself first
    bounds = V.local_bounds(hammer)
    own = hammer.vector
    assert np.allclose(np.array(bounds.high)[:3], own[:3] * 1.5)
    assert np.allclose(np.array(bounds.low)[3:5], np.maximum(own[3:5] - 0.3, A.VALID_LOW[3:5]))
    vectors = np.array([v.vector for v in designed])
    assert all(bounds.contains(v) for v in vectors) and len(np.unique(vectors, axis=0)) == 17
    # space-filling around the base: each length both shorter and longer than the base's
    assert np.all((vectors[1:, :3] < own[:3]).any(axis=0) & (vectors[1:, :3] > own[:3]).any(axis=0))
    from affordance.cli.data import generate
    method = next(p for p in generate.params if p.name == "method")
    assert tuple(method.type.choices) == V.METHODS


def test_sweep_keeps_the_action_part_above_the_base():
    pan = _base("fryingpan")
    variants = V.sweep(pan, "fryingpan")
    for name in ("angle_centers", "a1"):  # a tilted or wider pan would dip below the handle's end
        extreme = max((v for v in variants if v.parameter == name), key=lambda v: v.vector[VECTOR_NAMES.index(name)])
        result = A.apply_vector(pan, extreme.vector)
        assert np.allclose(result.vector, extreme.vector, atol=1e-9)
        assert _action_points(result)[:, 2].min() > 1e-3
