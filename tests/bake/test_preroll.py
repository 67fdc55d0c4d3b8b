"""scene.preroll: the fire burns for the pre-roll before frame_start, nothing is written for it, and the frames
after it are those of a bake without a pre-roll started that much earlier, bit for bit.

Why bitwise and not to round-off: the pre-roll is whole frames (``scene.preroll`` rounded up), and the solvers'
clock counts frames from the simulation's start (``bake.simulation_time``), so a bake with an ``n``-frame pre-roll
lands its substeps on the very floating-point times of a bake started ``n`` frames earlier: the same steps, the
same ember birth blocks, the same bits. Only the scene time the caches record differs (by the pre-roll).
"""
import json
import signal
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
import test_resume as resume_tests  # (tests/bake is on sys.path: pytest prepends it)

from ember_bake.bake import Baker, frame_time, simulation_time
from ember_bake.io.points import EmberArchiveReader
from ember_bake.io.vdb import read_vdb
from ember_bake.scene import load_scene

FPS = 24
PREROLL_FRAMES = 6
SCENE = textwrap.dedent(f"""\
    scene: {{name: preroll-test, dimension: 2, frame_start: 1, frame_end: 4, seed: 5, fps: {FPS}, preroll: 0.25}}
    domain: {{size: [1.0, 1.5], resolution: 24}}
    air: {{model: grid}}
    flame:
      sources: [{{shape: box, center: [0.0, 0.05], size: [0.3, 0.1], heat_release_rate: 85.7 kW}}]  # 60 kW convective
    embers: {{model: paper, birth: {{rate: 80}}}}
    output: {{vdb: vdb/f.$F4.vdb, embers: e.embers.h5, grids: [temperature, vel, heat, flame]}}
    """)
def write_scene(directory: Path, text: str = SCENE) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "scene.yaml"
    path.write_text(text)
    return path


def bake(tmp_path, name, *overrides, frames=None, text=SCENE):
    scene = load_scene(write_scene(tmp_path / f"{name}-scene", text), overrides=list(overrides))
    out = tmp_path / name
    summary = Baker(scene, out_dir=out, frames=frames).run()
    return out, scene, summary


def volume(out, frame):
    return read_vdb(out / f"vdb/f.{frame:04d}.vdb")


def assert_same_frames(a: Path, b: Path, frames):
    with EmberArchiveReader(a / "e.embers.h5") as archive_a, EmberArchiveReader(b / "e.embers.h5") as archive_b:
        for frame in frames:
            points_a, points_b = archive_a.read_frame(frame), archive_b.read_frame(frame)
            assert set(points_a) == set(points_b)
            for name in points_a:
                np.testing.assert_array_equal(points_a[name], points_b[name], err_msg=f"frame {frame} {name}")
    for frame in frames:
        grids_a, grids_b = volume(a, frame)["grids"], volume(b, frame)["grids"]
        assert set(grids_a) == set(grids_b)
        for name in grids_a:
            np.testing.assert_array_equal(grids_a[name]["array"], grids_b[name]["array"], err_msg=f"{frame} {name}")


@pytest.fixture(scope="module")
def prerolled(tmp_path_factory):
    """The test scene with its 0.25 s (6-frame) pre-roll, frames 1-4."""
    out, scene, summary = bake(tmp_path_factory.mktemp("prerolled"), "bake")
    return out, scene, summary


def test_the_pre_roll_is_whole_frames_before_frame_start(tmp_path):
    scene = load_scene(write_scene(tmp_path))
    assert scene.preroll_frames == PREROLL_FRAMES and scene.preroll_time == 0.25
    assert scene.with_overrides(["scene.preroll=0.23"]).preroll_frames == 6  # rounded up
    assert scene.with_overrides(["scene.preroll=0.26"]).preroll_frames == 7
    assert scene.with_overrides(["scene.preroll=2.0"]).preroll_frames == 48  # no extra frame from round-off
    # the solvers' clock starts at the pre-roll's start; scene time (what the caches record) at frame_start's
    assert simulation_time(scene, 0) == 0.25 and frame_time(scene, 0) == 0.0
    assert simulation_time(scene, 1) == 7 / FPS and frame_time(scene, 1) == 1 / FPS
    cold = scene.with_overrides(["scene.preroll=0"])
    assert all(simulation_time(cold, f) == frame_time(cold, f) for f in range(-5, 50))


def test_the_first_written_frame_is_a_bake_started_the_pre_roll_earlier(prerolled, tmp_path):
    out, scene, _ = prerolled
    earlier, _, _ = bake(tmp_path, "earlier", "scene.preroll=0", f"scene.frame_start={1 - PREROLL_FRAMES}")
    assert_same_frames(out, earlier, range(1, 5))
    # the same states, recorded at scene times the pre-roll apart
    for frame in range(1, 5):
        assert volume(out, frame)["metadata"]["time_s"] == frame / FPS
        assert volume(earlier, frame)["metadata"]["time_s"] == (frame + PREROLL_FRAMES) / FPS
    with EmberArchiveReader(out / "e.embers.h5") as archive:
        assert list(archive.times) == [frame / FPS for frame in range(1, 5)]


def test_nothing_is_written_for_the_pre_roll_and_frame_one_is_lit(prerolled, tmp_path):
    out, scene, summary = prerolled
    assert [record.frame for record in summary.frames] == [1, 2, 3, 4]
    assert sorted(path.name for path in (out / "vdb").iterdir()) == [f"f.{f:04d}.vdb" for f in range(1, 5)]
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(map(int, manifest["frames"])) == [1, 2, 3, 4]
    journal = (out / ".ember-bake/frames.jsonl").read_text().splitlines()
    assert [json.loads(line)["frame"] for line in journal] == [1, 2, 3, 4]
    assert manifest["preroll"] == {"requested_s": 0.25, "frames": 6, "seconds": 0.25, "start_time": -0.25,
                                   "first_frame": -5, "completed_frames": 6, "written": False}
    with EmberArchiveReader(out / "e.embers.h5") as archive:
        assert list(archive.frames) == [1, 2, 3, 4]
        first = archive.read_frame(1)
    # embers born during the pre-roll fly on: frame 1 already holds embers older than one frame
    assert np.count_nonzero(first["age"] > 1.0 / FPS) >= 3 and first["age"].max() > 0.15
    cold, _, _ = bake(tmp_path, "cold", "scene.preroll=0", frames=(1, 1))
    with EmberArchiveReader(cold / "e.embers.h5") as archive:
        assert len(archive.read_frame(1)["ids"]) < len(first["ids"])
    ambient = scene.domain.ambient_temperature
    hot = volume(out, 1)["grids"]["temperature"]["array"]
    cold_air = volume(cold, 1)["grids"]["temperature"]["array"]
    heated = float((hot - ambient).sum())
    assert heated > 4.0 * float((cold_air - ambient).sum())  # 7 frames of heat against 1
    assert np.count_nonzero(hot > ambient + 100.0) > 2 * np.count_nonzero(cold_air > ambient + 100.0)


def test_preroll_zero_starts_at_frame_start(tmp_path):
    """``scene.preroll: 0`` is a bake without a pre-roll: the solvers start at scene time 0, the first step
    is frame_start's, and nothing is recorded as pre-rolled. (When the pre-roll landed, such bakes of a
    prescribed and an SPH scene were checked once against the commit before it, 1ec9f11, on the AMD EPYC VM:
    equal voxels and datasets. That comparison is not kept as a test: it froze that commit's air physics, which
    later changes (the LES default) rightly move, and the air's bits are not guaranteed across CPUs.)"""
    out, _, summary = bake(tmp_path, "today", "scene.preroll=0")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["preroll"]["frames"] == 0 and manifest["preroll"]["seconds"] == 0.0
    assert [record.frame for record in summary.frames][0] == 1
    frames = [record.frame for record in summary.frames]
    assert [volume(out, f)["metadata"]["time_s"] for f in frames] == [f / 24 for f in frames]
    with np.load(out / ".ember-bake/state.npz") as state:
        assert float(state["meta/time"]) == pytest.approx(frames[-1] / 24, rel=1e-12)  # no pre-roll on the clock


def test_a_frame_range_after_the_pre_roll_equals_the_full_bake(prerolled, tmp_path):
    out, _, _ = prerolled
    late, _, summary = bake(tmp_path, "late", frames=(3, 4))
    assert [record.frame for record in summary.frames] == [3, 4]
    assert sorted(path.name for path in (late / "vdb").iterdir()) == ["f.0003.vdb", "f.0004.vdb"]
    assert_same_frames(out, late, (3, 4))


def test_validate_shows_the_pre_roll(tmp_path, capsys):
    from ember_bake.cli import main

    path = write_scene(tmp_path)
    with pytest.raises(SystemExit):
        main(["validate", str(path)])
    out = capsys.readouterr().out
    assert ("# pre-roll: 0.25 s = 6 frames (-5..0) simulated before frame 1 and not written (scene time "
            "-0.25..0 s)") in out
    assert "  preroll: 0.25" in out
    with pytest.raises(SystemExit):
        main(["validate", str(path), "--set", "scene.preroll=0"])
    assert "# pre-roll: none (the simulation starts cold at frame 1, scene time 0)" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------------ kills
LONG = SCENE.replace("preroll: 0.25", "preroll: 0.5")  # 12 pre-roll frames: room to kill inside it


def run_bake(scene_path, out, *extra):
    done = subprocess.run(resume_tests.bake_command(scene_path, out, *extra), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return [json.loads(line) for line in done.stdout.splitlines()]


def bake_until(scene_path, out, event, count, kill_signal, *extra):
    """Start a bake; send ``kill_signal`` once ``count`` progress lines of ``event`` have been printed."""
    return resume_tests.bake_until(scene_path, out, count, kill_signal, *extra, event=event)


@pytest.fixture(scope="module")
def long_scene(tmp_path_factory):
    return write_scene(tmp_path_factory.mktemp("long"), LONG)


@pytest.fixture(scope="module")
def long_reference(long_scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("long-reference")
    events = run_bake(long_scene, out)
    assert [e["frame"] for e in events if e["event"] == "preroll"] == list(range(-11, 1))
    assert [e["time"] for e in events if e["event"] == "frame"] == [f / FPS for f in range(1, 5)]
    return out


def resumed(long_scene, out, long_reference):
    events = run_bake(long_scene, out, "--resume")
    assert_same_frames(long_reference, out, range(1, 5))
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    return events


def test_kill_9_in_the_pre_roll_resumes_from_its_saved_state(long_scene, long_reference, tmp_path):
    code, _ = bake_until(long_scene, tmp_path, "preroll", 5, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert not (tmp_path / "vdb").exists() or not list((tmp_path / "vdb").iterdir())  # nothing written
    with np.load(tmp_path / ".ember-bake/state.npz") as state:
        saved = int(state["meta/frame"])
    assert -11 + 4 <= saved <= 0  # a pre-roll frame (every one is saved with checkpoint_every 1)
    events = resumed(long_scene, tmp_path, long_reference)
    assert events[0]["preroll_frames"] == -saved  # continued from the saved state, not from the start
    assert [e["frame"] for e in events if e["event"] == "preroll"] == list(range(saved + 1, 1))


def test_kill_9_in_the_pre_roll_without_a_saved_state_runs_it_again(long_scene, long_reference, tmp_path):
    code, _ = bake_until(long_scene, tmp_path, "preroll", 5, signal.SIGKILL, "--set", "output.checkpoint_every=100")
    assert code == -signal.SIGKILL
    assert not (tmp_path / ".ember-bake/state.npz").exists()  # only the pre-roll's last frame is saved
    events = run_bake(long_scene, tmp_path, "--resume", "--set", "output.checkpoint_every=100")
    assert events[0]["preroll_frames"] == 12
    assert_same_frames(long_reference, tmp_path, range(1, 5))  # checkpoints change no voxel


def test_the_state_after_the_pre_roll_spares_later_resumes_it(long_scene, long_reference, tmp_path):
    code, _ = bake_until(long_scene, tmp_path, "frame", 2, signal.SIGKILL, "--set", "output.checkpoint_every=3")
    assert code == -signal.SIGKILL
    with np.load(tmp_path / ".ember-bake/state.npz") as state:
        assert int(state["meta/frame"]) == 0  # the pre-roll's end; the next is due at frame 3
    events = run_bake(long_scene, tmp_path, "--resume", "--set", "output.checkpoint_every=3")
    assert events[0]["preroll_frames"] == 0 and not [e for e in events if e["event"] == "preroll"]
    assert [e["frame"] for e in events if e["event"] == "frame"] == [1, 2, 3, 4]
    assert_same_frames(long_reference, tmp_path, range(1, 5))


def test_sigterm_in_the_pre_roll_stops_resumably(long_scene, long_reference, tmp_path):
    code, stderr = bake_until(long_scene, tmp_path, "preroll", 3, signal.SIGTERM)
    assert code == 143, stderr
    assert "before the first frame" in stderr and "--resume" in stderr
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["frames"] == {}
    assert -11 <= manifest["state_frame"] < 0 and manifest["preroll"]["completed_frames"] >= 3
    resumed(long_scene, tmp_path, long_reference)
