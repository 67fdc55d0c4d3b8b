"""`ember-bake study` end to end on a tiny 2D scene (16-24 cells, 6 frames): the table, the CSV, the JSON
with orders, the PNG; a second run reuses the bakes; the planning rules (one axis at a time, the reference
finer than every setting, the wedge parser's errors)."""
import csv
import json

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from ember_bake.cli import cli
from ember_bake.dcc.images import read_png
from ember_bake.errors import SceneError
from ember_bake.study.plan import plan_study

SCENE = {
    "scene": {"name": "tiny-study", "dimension": 2, "fps": 24, "frame_start": 1, "frame_end": 48, "seed": 3},
    "domain": {"size": [1.0, 1.5], "resolution": 16},
    "air": {"model": "grid", "viscosity": 0.01, "thermal_diffusivity": 0.01},
    "flame": {"sources": [{"shape": "box", "center": [0.0, 0.05], "size": [0.3, 0.1],
                           "heat_release_rate": 50e3, "temperature": 1200.0}]},
    "embers": {"model": "paper", "birth": {"rate": 60.0}},
    "output": {"vdb": "vdb/t.$F4.vdb", "embers": "t.embers.h5", "grids": ["temperature", "vel"]},
}


@pytest.fixture()
def scene_path(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(SCENE))
    return path


def test_plan_varies_one_axis_at_a_time_and_refines_the_reference(scene_path):
    settings, reference, frames = plan_study(
        scene_path, varies=["domain.resolution=16,20", "embers.dt=4e-3,1e-3"], qualities=["preview"],
        overrides=["domain.resolution=16"], seconds=0.25)
    assert frames == (1, 6)
    names = [s.name for s in settings]
    assert names == ["quality-preview", "resolution-16", "resolution-20", "dt-4e-3", "dt-1e-3"]
    by_name = {s.name: s.scene for s in settings}
    assert by_name["resolution-20"].embers.dt == by_name["resolution-16"].embers.dt  # production's dt
    assert by_name["dt-4e-3"].domain.resolution == 16
    assert len({s.scene.seed for s in settings} | {reference.scene.seed}) == 1  # like with like
    fine = reference.scene
    assert fine.domain.resolution == 30  # 1.5 x the finest studied (20; the file's 16 beats the presets')
    assert fine.embers.dt <= 1e-3 / 2 and fine.embers.scheme == "adaptive"  # the second-order default
    _, small, _ = plan_study(scene_path, qualities=["preview"], reference_overrides=["domain.resolution=24"])
    assert small.scene.domain.resolution == 24  # --reference-set wins
    with pytest.raises(SceneError, match="expected KEY=V1,V2"):
        plan_study(scene_path, varies=["domain.resolution"])
    with pytest.raises(SceneError, match="scene.seed"):
        plan_study(scene_path, varies=["scene.seed=1..3"])
    with pytest.raises(SceneError, match="study setting resolution-2"):
        plan_study(scene_path, varies=["domain.resolution=2"])


def test_study_writes_table_csv_json_and_plot_and_reuses_bakes(scene_path, tmp_path):
    out = tmp_path / "study"
    args = ["study", str(scene_path), "--qualities", "preview", "--set", "domain.resolution=16",
            "--vary", "domain.resolution=16,20", "--vary", "embers.dt=4e-3,1e-3",
            "--reference-set", "domain.resolution=24", "--seconds", "0.25", "--out", str(out), "--threads", "1"]
    result = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "orders along domain.resolution" in result.output and "reference-fine" in result.output
    with open(out / "study.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    assert [row["name"] for row in table] == ["quality-preview", "resolution-16", "resolution-20", "dt-4e-3",
                                              "dt-1e-3", "reference-fine"]
    reference = table[-1]
    for column in ("trajectory_rms", "max_height_w1", "landing_w1", "centreline_T_rel", "heat_rel"):
        assert float(reference[column]) == 0.0, column  # the reference against itself
    for row in table:
        assert float(row["wall_s"]) > 0 and float(row["peak_memory_MB"]) > 50 and float(row["cache_MB"]) > 0
        assert np.isfinite(float(row["divergence_max"]))
    # resolution-16 and quality-preview resolve to different scenes (advection, tolerance), but
    # dt-1e-3 is resolution-16 (production dt 1e-3 at 16 cells): baked once, the same numbers
    same = {row["name"]: row for row in table}
    assert same["dt-1e-3"]["scene_hash"] == same["resolution-16"]["scene_hash"]
    assert same["dt-1e-3"]["centreline_T_rel"] == same["resolution-16"]["centreline_T_rel"]
    errors = [float(same[n]["centreline_T_rel"]) for n in ("resolution-16", "resolution-20")]
    assert all(e > 0 for e in errors)
    assert sum(row["pareto"] == "True" for row in table[:-1]) >= 1
    info = json.loads((out / "study.json").read_text())
    assert "domain.resolution" in info["orders"] and "embers.dt" in info["orders"]
    assert info["orders"]["embers.dt"]["self"]["trajectory_rms"]["steps"] == [4e-3]  # the finest left out
    assert float(same["dt-4e-3"]["axis_trajectory_rms"]) > 0 and float(same["dt-1e-3"]["axis_trajectory_rms"]) == 0
    assert info["machine"] and len(info["load_average"]) == 3
    # the ember integrator against its converged reference at each setting's step (study.ember_accuracy)
    path_error = {row["name"]: float(row["ember_path_error"]) for row in table}
    assert 0.0 < path_error["dt-1e-3"] < 0.005 and 0.0 < path_error["dt-4e-3"] < 0.02
    image = read_png(out / "study.png")
    assert image.shape[0] > 400 and image.shape[1] == 1080 and (image < 128).any()

    again = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert again.exit_code == 0
    assert "reusing the complete bake" in again.output
    with open(out / "study.csv", newline="") as handle:
        assert [r["reused"] for r in csv.DictReader(handle)] == ["True"] * 6
