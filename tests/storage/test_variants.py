import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from affordance_core.errors import ToolInputError
from affordance_core.model import VECTOR_NAMES, build_tool_model
from affordance_core.tools import BUILTIN_TOOLS
from affordance_core.variants import shipped_bounds, sobol, sweep
from storage.variants import VARIANT_SCHEMA, read_variants, write_variants


@pytest.fixture(scope="module")
def hammer_variants():
    tool = BUILTIN_TOOLS["hammer"]
    model = build_tool_model(tool.cloud(n_points=5000), {p.label: p.superquadric for p in tool.parts},
                             tool.grasp_label, tool.action_label, density_kg_m3=1.0)
    return sweep(model, "hammer", steps=3)


def test_round_trip_and_schema(tmp_path, hammer_variants):
    path = write_variants(hammer_variants, tmp_path / "v.parquet")
    assert pq.read_schema(path).equals(VARIANT_SCHEMA, check_metadata=False)
    back = read_variants(path)
    assert [v.variant_id for v in back] == [v.variant_id for v in hammer_variants]
    assert back[0].vector == hammer_variants[0].vector
    write_variants(hammer_variants, path)  # rerun: same file, nothing left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.parquet"]


def test_a_table_of_another_shape_is_refused(tmp_path):
    path = tmp_path / "other.parquet"
    pq.write_table(pa.table({"variant_id": ["x"], "a1": [0.1]}), path)
    with pytest.raises(ToolInputError, match=r"other\.parquet: not a variant table \(missing columns: "):
        read_variants(path)
    with pytest.raises(ToolInputError, match="no such variant table"):
        read_variants(tmp_path / "missing.parquet")
    with pytest.raises(ToolInputError, match="must be a .parquet file"):
        write_variants([], tmp_path / "v.csv")


def test_shipped_bounds_hold_a_sobol_design():
    bounds = shipped_bounds()
    design = sobol(bounds, 64, seed=1, base_name="pencil")
    assert len(design) == 64 and all(bounds.contains(v.vector) for v in design)
    assert list(bounds.named) == list(VECTOR_NAMES)
