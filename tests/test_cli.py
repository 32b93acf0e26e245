"""The ``affordance`` command line, run as a user runs it: a subprocess of the installed script."""

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from affordance.cli.options import TOOL_HELP
from affordance_core.tools import BUILTIN_TOOLS


def affordance(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "affordance", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def distinct_part_colours(png, shade: float = 1.0) -> int:
    import matplotlib.image

    from affordance_core.render import part_colour
    from matplotlib.colors import to_rgb

    pixels = matplotlib.image.imread(str(png))[..., :3].reshape(-1, 3)
    found = 0
    for i in range(5):
        target = shade * np.array(to_rgb(part_colour(i)))
        # depth shading lightens points, so match hue loosely, by distance
        if np.count_nonzero(np.linalg.norm(pixels - target, axis=1) < 0.12) > 200:
            found += 1
    return found


def test_show_built_in_hammer(tmp_path):
    out = tmp_path / "pics" / "hammer.png"
    result = affordance("show", "hammer", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert distinct_part_colours(out) == 3  # handle, head, claw


def test_show_toolweb_hammer(tmp_path, toolweb):
    out = tmp_path / "hammer_1.png"
    result = affordance("show", str(toolweb / "hammer_1_3dwh.ply"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert distinct_part_colours(out) == 4


def test_info_json(toolweb):
    result = affordance("info", "hammer", "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["tool"] == "hammer" and info["points"] == 30000
    assert [p["name"] for p in info["parts"]] == ["handle", "head", "claw"]
    assert info["action_label"] == 2 and 0.5 < info["mass_kg"] < 0.9
    result = affordance("info", str(toolweb / "hammer_1_3dwh.ply"), "--json")
    assert [p["label"] for p in json.loads(result.stdout)["parts"]] == [1, 2, 3, 4]


def test_info_text_lists_parts():
    result = affordance("info", "pencil")
    assert result.returncode == 0
    assert "part  1 body" in result.stdout and "part  2 tip" in result.stdout


def test_export_then_show_the_export(tmp_path):
    ply = tmp_path / "pan.ply"
    assert affordance("export", "fryingpan", "--out", str(ply), "--points", "5000").returncode == 0
    result = affordance("info", str(ply), "--json")
    assert json.loads(result.stdout)["points"] == 5000


def test_tools_lists_built_ins():
    result = affordance("tools")
    assert result.returncode == 0
    assert all(name in result.stdout for name in BUILTIN_TOOLS)
    assert all(name in TOOL_HELP for name in BUILTIN_TOOLS)  # every command's help names them all


def test_warnings_print_on_one_line(toolweb, tmp_path):
    result = affordance("info", str(toolweb / "tablespoon_1_3dwh.ply"))
    assert result.returncode == 0
    warning_lines = [line for line in result.stderr.splitlines() if line]
    assert len(warning_lines) == 1 and warning_lines[0].startswith("warning: ")


@pytest.mark.parametrize("args, message", [
    (["show", "missing.ply", "--out", "x.png"], "error: missing.ply: no such file"),
    (["show", "hammer", "--out", "x.jpg"], "error: x.jpg: the picture must be a .png file"),
    (["info", "spanner.xyz"], "error: spanner.xyz: no such file"),
    (["info", "notes.txt"], "error: notes.txt: unknown format '.txt'"),
    (["info", "hammer", "--points", "0"], "error: hammer: n_points must be positive"),
    (["export", "hammer", "--out", "x.obj"], "error: x.obj: the export must be a .ply file"),
    (["show", "hammer"], "Missing option '--out'"),
    (["nonsense"], "No such command 'nonsense'"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    (tmp_path / "notes.txt").write_text("not a tool\n")
    result = affordance(*args, cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


def test_bad_file_content_is_one_line(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                    b"property float z\nend_header\n0 0 nan\n1 1 1\n")
    result = affordance("info", str(bad))
    assert result.returncode == 2
    assert result.stderr.strip() == f"error: {bad}: 1 of 2 points have NaN or infinite coordinates"


def test_unwritable_output_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = affordance("show", "pencil", "--out", str(blocker / "sub" / "x.png"))
    assert result.returncode == 2
    assert result.stderr.startswith("error: ") and len(result.stderr.strip().splitlines()) == 1


def test_simulate_json_tries_every_pair_and_reports_the_best():
    result = affordance("simulate", "hammer", "--trials", "3", "--pairs", "0", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert {"mode_m", "category", "trials_m", "trial_status", "grasp_part", "action_part", "pairs"} <= set(out)
    assert len(out["pairs"]) == 6  # ordered pairs of three parts
    assert out["mode_m"] == max(p["mode_m"] for p in out["pairs"])
    by_pair = {(p["grasp_part"], p["action_part"]): p for p in out["pairs"]}
    assert by_pair[(out["grasp_part"], out["action_part"])]["mode_m"] == out["mode_m"]
    assert by_pair[(1, 2)]["category"] >= 3  # held by the handle, striking with the head
    assert by_pair[(3, 2)]["mode_m"] < by_pair[(1, 2)]["mode_m"]  # held by the claw: hardly any blow
    assert len(out["trials_m"]) == len(out["trial_status"]) == 3


def test_simulate_holds_a_tool_the_natural_way_by_default():
    out = json.loads(affordance("simulate", "hammer", "--trials", "2", "--json").stdout)
    assert out["pair_choice"] == "natural grip (the most plausible pair)"
    assert [(p["grasp_part"], p["action_part"]) for p in out["pairs"]] == [(1, 2)]
    assert (out["grasp_part"], out["action_part"]) == (1, 2)
    deepest = json.loads(affordance("simulate", "hammer", "--trials", "2", "--pairs", "3", "--json").stdout)
    assert deepest["pair_choice"] == "deepest of the 3 most plausible pairs" and len(deepest["pairs"]) == 3


def test_simulate_with_labels_frames_and_mjcf(tmp_path, toolweb):
    frames, mjcf = tmp_path / "frames", tmp_path / "world.xml"
    result = affordance("simulate", str(toolweb / "hammer_8_3dwh.ply"), "--grasp-label", "1", "--action-label", "2",
                        "--mass", "0.8735", "--trials", "2", "--frames", str(frames), "--mjcf", str(mjcf), "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert [p["grasp_part"] for p in out["pairs"]] == [1] and out["pair_choice"] == "labels given"
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) > 5 and pngs[0].read_bytes()[:4] == b"\x89PNG"
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(mjcf)).nbody > 3


def test_tasks_lists_every_task_with_its_outcome_and_edges():
    result = affordance("tasks", "--json")
    assert result.returncode == 0, result.stderr
    tasks = {t["name"]: t for t in json.loads(result.stdout)["tasks"]}
    assert set(tasks) == {"hammering", "lifting_pancake", "scooping_grains"}
    assert tasks["hammering"]["unit"] == "m" and tasks["scooping_grains"]["unit"] == "grains"
    assert tasks["lifting_pancake"]["unit"] == "share"
    assert "grains held >" in tasks["scooping_grains"]["categories"]
    assert "share lifted >" in tasks["lifting_pancake"]["categories"]
    names = ("hammering", "lifting_pancake", "scooping_grains")
    assert [tasks[n]["aggregate"] for n in names] == ["mode", "mean", "mode"]
    assert tasks["hammering"]["outcome_bounds"] == [0.0, None]  # no upper bound: JSON has no infinity
    assert tasks["lifting_pancake"]["outcome_bounds"] == [0.0, 1.0]
    assert [tasks[n]["holds_blades"] for n in names] == [True, False, False]
    text = affordance("tasks").stdout
    assert "categories of the trials' mean: share lifted >" in text


def test_simulate_a_toolweb_mug_scooping_grains_with_frames(tmp_path, toolweb):
    frames, mjcf = tmp_path / "frames", tmp_path / "world.xml"
    result = affordance("simulate", str(toolweb / "mug_1_3dwh.ply"), "--task", "scooping_grains", "--mass", "0.36",
                        "--trials", "1", "--frames", str(frames), "--mjcf", str(mjcf), "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["task"] == "scooping_grains" and out["mode_grains"] >= 1  # 4
    from affordance_core.categories import grains_category

    assert out["category"] == grains_category(out["mode_grains"])
    assert {"trials_grains", "trial_status", "pairs", "sim_version"} <= set(out) and "mode_m" not in out
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) > 10 and pngs[0].read_bytes()[:4] == b"\x89PNG"
    import mujoco

    assert mujoco.MjModel.from_xml_path(str(mjcf)).nbody > 50  # the tool and the grains
    text = affordance("simulate", "pencil", "--task", "scooping_grains", "--trials", "1")
    assert text.returncode == 0, text.stderr
    assert "grains held (mode of 1 trials) 0 grains, category 1" in text.stdout


def test_simulate_lifting_a_pancake_with_a_built_in_tool():
    result = affordance("simulate", "pencil", "--task", "lifting_pancake", "--trials", "1", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["task"] == "lifting_pancake" and out["trial_status"] == ["ok"]
    assert 0.0 <= out["mean_share"] <= 1.0 and "mode_m" not in out
    from affordance_core.categories import share_category

    assert out["category"] == share_category(out["mean_share"])


@pytest.mark.parametrize("args, message", [
    (["simulate", "hammer", "--grasp-label", "1"], "give both --grasp-label and --action-label"),
    (["simulate", "hammer", "--grasp-label", "1", "--action-label", "9"], "has no part 9"),
    (["simulate", "hammer", "--mass", "1", "--material", "wood"], "give --mass or --material, not both"),
    (["simulate", "hammer", "--material", "cheese"], "unknown material 'cheese'"),
    (["fit", "hammer", "--mass", "-1"], "mass must be a positive, finite number of kg"),
    (["simulate", "hammer", "--mass", "inf"], "mass must be a positive, finite number of kg"),
    (["score", "hammer", "--mass", "nan"], "mass must be a positive, finite number of kg"),
    (["fit", "hammer", "--grasp-point", "1,2"], "expected x,y,z in metres"),
    (["simulate", "hammer", "--task", "cutting_lasagna"], "'cutting_lasagna' is not one of"),
])
def test_simulate_and_fit_bad_input(args, message):
    result = affordance(*args)
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_fit_json_keys(toolweb):
    result = affordance("fit", str(toolweb / "hammer_8_3dwh.ply"), "--grasp-label", "1", "--action-label", "2",
                        "--mass", "0.8735", "--json")
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert {"parts", "grasp_part", "action_part", "model_vector", "inertia", "mass_kg", "center_of_mass"} <= set(out)
    assert list(out["model_vector"]) == ["a1", "a2", "a3", "e1", "e2", "kx", "ky", "angle_z", "angle_centers",
                                         "dist_centers"]
    assert out["mass_kg"] == pytest.approx(0.8735) and len(out["inertia"]) == 3


def test_show_fit_draws_superquadrics(tmp_path):
    out = tmp_path / "fit.png"
    result = affordance("show", "hammer", "--fit", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert distinct_part_colours(out, shade=0.6) == 3  # one darker wireframe per part


def test_variants_sweep_and_sobol(tmp_path):
    sweep_path, sobol_path = tmp_path / "sweep.parquet", tmp_path / "sobol.parquet"
    result = affordance("variants", "hammer", "--out", str(sweep_path))
    assert result.returncode == 0, result.stderr
    from storage.variants import read_variants

    variants = read_variants(sweep_path)
    assert 300 <= len(variants) <= 400  # about the thesis' 360 per base tool
    assert len({v.variant_id for v in variants}) == len(variants)
    result = affordance("variants", "pencil", "--method", "sobol", "--n", "100", "--task", "lifting_pancake",
                        "--out", str(sobol_path))
    assert result.returncode == 0, result.stderr
    sobol = read_variants(sobol_path)  # the pencil itself, then 128 Sobol vectors: as generate designs them
    assert len(sobol) == 129 and {v.task for v in sobol} == {"lifting_pancake"}
    assert sobol[0].variant_id != replace(sobol[0], task="hammering").variant_id
    result = affordance("variants", "hammer", "--out", str(tmp_path / "v.csv"))
    assert result.returncode == 2 and "must be a .parquet file" in result.stderr


def test_without_a_measured_mass_the_guess_is_said_and_warned_about(toolweb):
    result = affordance("fit", str(toolweb / "spoon_3_3dwh.ply"), "--json")
    assert result.returncode == 0, result.stderr
    fitted = json.loads(result.stdout)
    assert fitted["mass_guessed"] and fitted["mass_source"].startswith("guessed: ")
    assert "stainless_steel" in fitted["mass_source"]
    assert 0.5 <= fitted["mass_kg"] / 0.055 <= 2.0  # measured 55 g
    warning = [line for line in result.stderr.splitlines() if line.startswith("warning: ")]
    assert any("spoon_3_3dwh.ply: no measured mass given" in line and "give --mass" in line for line in warning)
    measured = json.loads(affordance("fit", str(toolweb / "spoon_3_3dwh.ply"), "--mass", "0.055", "--json").stdout)
    assert not measured["mass_guessed"] and measured["mass_source"] == "measured"


# ---------------------------------------------------------------- scans as they come
def write_cloud(path, points, labels=None):
    from affordance_core.cloud import ToolCloud
    from affordance_core.io import save_ply

    save_ply(ToolCloud(points=points, labels=labels, name=path.stem), path)
    return path


def test_segment_with_far_outliers_runs_in_4_gib(tmp_path, toolweb):
    import resource

    from affordance_core.io import load_tool
    from affordance_core.evaluation import rand_index
    from affordance_core.segmentation import segment

    # A ToolWeb scan as a scanner gives it (no labels, no normals) with 50 stray points 2 m off in all
    # directions: a dense grid over their 4 m box needed 4.6-20.9 GiB.
    chopstick = load_tool(toolweb / "chopstick_1_3dwh.ply").replace(normals=None)
    direction = np.random.default_rng(0).normal(size=(50, 3))
    stray = chopstick.points.mean(axis=0) + 2.0 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    scan = write_cloud(tmp_path / "scan.ply", np.vstack([chopstick.points, stray]))
    limit = 4 << 30

    def within_4_gib():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    out = tmp_path / "parts.ply"
    result = subprocess.run([sys.executable, "-m", "affordance", "segment", str(scan), "--auto", "--out", str(out)],
                            capture_output=True, text=True, timeout=300, preexec_fn=within_4_gib)
    assert result.returncode == 0, result.stderr
    assert f"warning: {scan}: cut 50 far outlier points" in result.stderr
    parts = load_tool(out)
    np.testing.assert_allclose(parts.points, chopstick.points)  # the strays are gone, the rest in order
    assert rand_index(parts.labels, segment(chopstick, auto=True)) >= 0.95


def test_a_millimetre_scan_is_refused_then_scored_with_units_mm(tmp_path, toolweb):
    from affordance_core.io import load_tool

    hammer = load_tool(toolweb / "hammer_1_3dwh.ply")
    scan = write_cloud(tmp_path / "scan_mm.ply", hammer.points * 1000.0, hammer.labels)
    refused = affordance("score", str(scan))
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr.strip() == (f"error: {scan}: longest side 425.3 m is implausible for a hand tool "
                                      "(1 cm - 3 m); it looks like millimetres: rerun with --units mm")
    scored = json.loads(affordance("score", str(scan), "--units", "mm", "--json").stdout)
    original = json.loads(affordance("score", str(toolweb / "hammer_1_3dwh.ply"), "--json").stdout)
    assert scored["mass_kg"] == pytest.approx(original["mass_kg"], rel=1e-9)
    for name, prediction in original["predictions"].items():
        assert scored["predictions"][name]["depth_m"] == pytest.approx(prediction["depth_m"], rel=1e-6)
        assert scored["predictions"][name]["category"] == prediction["category"]
    # The variant commands read metres only: they say how to convert.
    variants = affordance("variants", str(scan), "--out", str(tmp_path / "v.parquet"))
    assert variants.returncode == 2
    assert f"convert it to metres first (affordance export {scan} --units mm --out COPY.ply)" in variants.stderr


def test_a_table_left_in_the_scan_is_removed_with_a_warning(tmp_path, toolweb):
    from scipy.spatial import cKDTree

    from affordance_core.io import load_tool

    hammer = load_tool(toolweb / "hammer_1_3dwh.ply")
    centred = hammer.points - hammer.points.mean(axis=0)
    tool = centred @ np.linalg.eigh(centred.T @ centred)[1][:, ::-1]  # lying flat: thinnest axis up
    tool[:, 2] -= tool[:, 2].min()
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.3, 0.3, (20_000, 2)), rng.normal(0.0, 0.001, 20_000)])
    table = table[cKDTree(tool[:, :2]).query(table[:, :2])[0] > 0.003]  # hidden under the tool
    scan = write_cloud(tmp_path / "on_table.ply", np.vstack([tool, table]))
    result = affordance("info", str(scan), "--json")
    assert result.returncode == 0, result.stderr
    assert result.stderr.startswith(f"warning: {scan}: removed ") and "plane under the tool" in result.stderr
    info = json.loads(result.stdout)
    assert len(tool) <= info["points"] <= len(tool) + 0.01 * len(table)
    np.testing.assert_allclose(info["extent_m"], np.ptp(tool, axis=0), atol=0.005)


@pytest.mark.parametrize("kind, message", [
    ("one point", "the cloud is a single point; it has no size"),
    ("identical points", "all 300 points coincide; the cloud has no size"),
    ("two points", "its points enclose no volume to weigh"),
    ("collinear points", "points are degenerate: all points lie on one line"),
    ("too few to segment", "part 1 can't be fitted: need at least 20 points"),
])
def test_degenerate_clouds_are_one_line_and_exit_2(tmp_path, kind, message):
    rng = np.random.default_rng(0)
    points = {"one point": [[0.0, 0.0, 0.0]], "identical points": np.full((300, 3), 0.1),
              "two points": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]],
              "collinear points": np.linspace(0.0, 0.3, 400)[:, None] * [[0.6, 0.0, 0.8]],
              "too few to segment": rng.random((30, 3)) * 0.1}[kind]
    cloud = write_cloud(tmp_path / "cloud.ply", np.asarray(points, dtype=float))
    result = affordance("fit", str(cloud))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if not line.startswith("warning: ")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {cloud}: ") and message in errors[0]


def test_a_generate_run_that_only_carried_rows_over_did_its_job():
    from affordance.cli.app import Failed
    from affordance.cli.data import _check_generated
    from flows.generate import GenerateSummary

    summary = GenerateSummary(dataset="default", task="hammering", path="d", designed=601, stored=0, carried=601,
                              done=0, cached=0, failed=0, seconds=50.0, trials_per_s=0.0, failed_path="f")
    _check_generated(summary)  # every variant's row is in the dataset: exit 0
    with pytest.raises(Failed, match="nothing was produced"):
        _check_generated(replace(summary, carried=0))
