"""node.py: the threads a bake takes on a shared node, and the OpenMP wait policy (issue 17 part 5)."""
import subprocess
import sys
import textwrap

import pytest

from ember_bake import node


def _loadavg(tmp_path, running):
    path = tmp_path / "loadavg"
    path.write_text(f"1.50 1.20 1.00 {running}/321 4242\n")
    return str(path)


def test_busy_cores_are_the_other_runnable_processes(tmp_path):
    # /proc/loadavg's running count includes the reader itself
    assert node.busy_cores(_loadavg(tmp_path, 3), looks=3, interval_s=0.0) == 2.0
    assert node.busy_cores(_loadavg(tmp_path, 1), looks=1, interval_s=0.0) == 0.0


def test_free_threads_take_what_is_free_and_at_least_one():
    assert node.free_threads(2, 0.0) == 2
    assert node.free_threads(2, 1.0) == 1
    assert node.free_threads(2, 2.0) == 1  # a fully busy node still gets one thread
    assert node.free_threads(16, 5.0) == 11
    assert node.free_threads(4, -1.0) == 4  # never more than the cores


def test_the_users_settings_win(monkeypatch):
    monkeypatch.setattr(node, "busy_cores", lambda *a, **k: 2.0)
    environ = {"NUMBA_NUM_THREADS": "2", "OMP_WAIT_POLICY": "ACTIVE"}
    decided = node.choose_threads(environ)
    assert decided["threads"] == 2 and decided["chosen_by"] == "NUMBA_NUM_THREADS"
    assert environ["OMP_WAIT_POLICY"] == "ACTIVE"


def test_a_busy_node_gets_fewer_threads_that_wait_passively(monkeypatch):
    monkeypatch.setattr(node, "usable_cores", lambda: 2)
    monkeypatch.setattr(node, "busy_cores", lambda *a, **k: 2.0)
    environ = {}
    decided = node.choose_threads(environ)
    assert decided["threads"] == 1 and environ["OMP_WAIT_POLICY"] == "PASSIVE"
    monkeypatch.setattr(node, "busy_cores", lambda *a, **k: 0.0)
    environ = {}
    decided = node.choose_threads(environ)
    assert decided["threads"] == 2 and "OMP_WAIT_POLICY" not in environ  # an idle node: the default policy


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc/loadavg")
def test_a_bake_beside_busy_processes_takes_one_thread(tmp_path):
    """Two busy processes on the cores: the CLI bake (no --threads) records one thread in its manifest."""
    import json
    import os

    cores = node.usable_cores()
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(cores)]
    try:
        scene = tmp_path / "s.yaml"
        scene.write_text(textwrap.dedent("""\
            scene: {name: shared, dimension: 2, frame_start: 1, frame_end: 1, preroll: 0}
            domain: {size: [0.5, 0.5], resolution: 8}
            air: {model: grid}
            flame: {model: none, sources: [{shape: box, center: [0, 0.05], size: [0.1, 0.05]}]}
            embers: {model: none}
            """))
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_NUM_THREADS", "OMP_WAIT_POLICY")}
        done = subprocess.run([sys.executable, "-m", "ember_bake", "bake", str(scene), "--out", str(tmp_path / "b"),
                               "--progress", "none"], capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stderr
    finally:
        for process in busy:
            process.kill()
            process.wait()
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert manifest["threads"] == 1
