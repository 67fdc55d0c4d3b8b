"""Scene input that must be refused with exit 2 and a message, never a traceback, a hang or an allocation:
alias bombs, endless or huge files, non-finite numbers in any key, --frames beyond the scene, bad --set values."""
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ember_bake.cli import main
from ember_bake.errors import SceneError
from ember_bake.scene import load as scene_load
from ember_bake.scene import load_scene
from ember_bake.scene.load import resolve_scene, sections
from ember_bake.scene.schema import Section

REPO = Path(__file__).resolve().parents[2]
BOMB = "\n".join(["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
                 + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]) + "\n"


def run_main(argv, capsys):
    with pytest.raises(SystemExit) as done:
        main([str(a) for a in argv])
    captured = capsys.readouterr()
    return done.value.code, captured.out, captured.err


def write(tmp_path, text, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_billion_laughs_is_refused_quickly(tmp_path, capsys):
    path = write(tmp_path, BOMB)
    started = time.perf_counter()
    code, _, err = run_main(["validate", path], capsys)
    assert code == 2 and "Traceback" not in err
    assert "expands to more than 100000 values" in err and "aliases" in err
    assert time.perf_counter() - started < 5.0


def test_an_alias_of_itself_is_refused(tmp_path):
    with pytest.raises(SceneError, match="line 1: an alias .* inside its own anchor"):
        load_scene(write(tmp_path, "scene: &loop {name: x, more: [*loop]}\n"))


def test_a_few_aliases_are_still_fine(tmp_path):
    path = write(tmp_path, "air: {model: grid, wind: &w [1.0, 0.0]}\nembers: {model: paper}\n"
                           "domain: {size: &s [2.0, 3.0], resolution: 16}\n")
    assert load_scene(path).air.wind[:2] == (1.0, 0.0)


def test_deep_nesting_is_refused(tmp_path):
    with pytest.raises(SceneError, match="nested too deeply"):
        load_scene(write(tmp_path, "scene: " + "[" * 50_000 + "]" * 50_000 + "\n"))


def test_a_mapping_as_a_key_is_refused(tmp_path):
    with pytest.raises(SceneError, match="a key must be a plain name"):
        load_scene(write(tmp_path, "? {a: 1}\n: 2\n"))


def test_the_size_limit_is_exact(tmp_path, monkeypatch):
    monkeypatch.setattr(scene_load, "MAX_SCENE_BYTES", 64)
    assert load_scene(write(tmp_path, "scene: {seed: 3}" + " " * 47 + "\n")).seed == 3  # 64 bytes
    with pytest.raises(SceneError, match="larger than"):
        load_scene(write(tmp_path, "scene: {seed: 3}" + " " * 48 + "\n"))


def test_dev_zero_as_the_scene_exits_2_as_a_process():
    done = subprocess.run([sys.executable, "-m", "ember_bake", "validate", "/dev/zero"], capture_output=True,
                          text=True, timeout=120, cwd=REPO)
    assert done.returncode == 2 and "larger than 16 MiB" in done.stderr and "Traceback" not in done.stderr


def test_a_fifo_that_never_ends_is_read_only_up_to_the_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(scene_load, "MAX_SCENE_BYTES", 1 << 20)
    fifo = tmp_path / "scene.fifo"
    os.mkfifo(fifo)
    written = []

    def endless_writer():
        try:
            with open(fifo, "wb") as handle:
                while True:
                    handle.write(b"# " + b"x" * 65534)
                    written.append(65536)
        except (BrokenPipeError, OSError):
            pass

    writer = threading.Thread(target=endless_writer, daemon=True)
    writer.start()
    with pytest.raises(SceneError, match="larger than 1 MiB"):
        load_scene(fifo)
    writer.join(timeout=30)
    assert not writer.is_alive()  # the reader closed the pipe: the writer got EPIPE and stopped
    assert sum(written) < 2 * (1 << 20) + 2 * 65536


def _numeric_keys(section: Section, path: str):
    """(dotted path, key) of every key below ``section`` (list items as item [0])."""
    for key in section.keys:
        yield f"{path}.{key.name}", key
    for sub in section.subsections:
        yield from _numeric_keys(sub, f"{path}.{sub.name}")
    for name, item in section.lists.items():
        yield from _numeric_keys(item, f"{path}.{name}[0]")


def _set(raw: dict, dotted: str, value) -> None:
    node = raw
    parts = dotted.replace("[0]", ".[0]").split(".")
    for part, following in zip(parts, parts[1:]):
        if part == "[0]":
            node = node[0]
            continue
        node = node.setdefault(part, [{}] if following == "[0]" else {})
    node[parts[-1]] = value


ALL_KEYS = [(path, key) for name, section in sections().items() for path, key in _numeric_keys(section, name)]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("path, key", ALL_KEYS, ids=[path for path, _ in ALL_KEYS])
def test_every_key_refuses_non_finite_numbers(path, key, value):
    if key.type in ("vec", "vec3"):
        given = [value] * (3 if key.type == "vec3" else 2)
    elif key.type == "list[float]":
        given = [value]
    else:
        given = value
    raw = {"scene": {"dimension": 2}}
    _set(raw, path, given)
    with pytest.raises(SceneError) as refused:
        resolve_scene(raw, {})
    problems = [p for p in refused.value.problems if p.startswith(path)]
    assert problems, refused.value.problems
    if key.type in (int, float, "vec", "vec3", "list[float]"):
        assert "finite" in problems[0], problems


def test_nan_in_an_integer_key_exits_2_naming_it(tmp_path, capsys):
    path = write(tmp_path, "scene: {seed: .nan}\ndomain: {resolution: .inf}\n")
    code, _, err = run_main(["bake", path, "--out", tmp_path / "bake"], capsys)
    assert code == 2 and "Traceback" not in err
    assert "line 1: scene.seed: nan is not a finite number" in err
    assert "line 2: domain.resolution: inf is not a finite number" in err
    assert not (tmp_path / "bake").exists()


def test_an_integer_too_large_for_a_float_is_refused_not_a_crash(tmp_path):
    with pytest.raises(SceneError, match=r"scene.seed: 1(0)+ must be at most 9223372036854775807"):
        load_scene(write(tmp_path, f"scene: {{seed: {10 ** 400}}}\n"))
    with pytest.raises(SceneError, match="scene.fps: .* is not a finite number"):
        load_scene(write(tmp_path, f"scene: {{fps: {10 ** 400}}}\n"))


def test_frames_beyond_the_scene_are_refused_naming_its_range(tmp_path, capsys):
    path = write(tmp_path, "scene: {frame_start: 1001, frame_end: 1048}\ndomain: {resolution: 16}\n")
    code, _, err = run_main(["bake", path, "--out", tmp_path / "bake", "--frames", "1001-99999999999999999999"],
                            capsys)
    assert code == 2 and "Traceback" not in err
    assert "--frames 1001-99999999999999999999" in err and "1001-1048" in err and "scene.frame_end" in err
    assert not (tmp_path / "bake").exists()
    code, _, err = run_main(["bake", path, "--out", tmp_path / "bake", "--frames", "1049"], capsys)
    assert code == 2 and "1001-1048" in err


def test_a_bad_set_value_is_reported_as_the_set_not_as_a_file_line(tmp_path, capsys):
    path = write(tmp_path, "scene: {seed: 1}\ndomain:\n  size: [2.0, 3.0]\n  resolution: 16\n")
    code, _, err = run_main(["validate", path, "--set", "domain.size=[2.0, -1]", "--set", "scene.seed=.nan"], capsys)
    assert code == 2
    assert "--set domain.size=[2.0, -1]: domain.size[1]: -1 m must be greater than 0 m" in err
    assert "--set scene.seed=.nan: scene.seed: nan is not a finite number" in err
    assert "line 3" not in err and "line 1" not in err
