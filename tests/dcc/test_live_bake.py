"""A bake that is still running: the readers take the frame journal's newer lines as well as the manifest's.

The baker journals each frame the moment its files are on disk (.ember-bake/frames.jsonl) but rewrites
manifest.json only every 2 s, so an importer that trusted the manifest alone would lag behind a live bake.
"""
import json
import shutil

from ember_bake.dcc.bakedir import open_bake
from ember_bake.dcc.blender import reader as blender_reader
from ember_bake.io.manifest import complete_frames, read_journal


def _as_if_running(source, directory, manifest_through):
    """A copy of a finished bake whose manifest was last written after ``manifest_through``, its journal whole
    but for a last line cut short by a kill."""
    shutil.copytree(source, directory)
    path = directory / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["frames"] = {key: value for key, value in manifest["frames"].items() if int(key) <= manifest_through}
    manifest["status"] = "running"
    path.write_text(json.dumps(manifest))
    with open(directory / ".ember-bake" / "frames.jsonl", "a", encoding="utf-8") as journal:
        journal.write('{"frame": 1009, "time": 0.4')  # cut short: ignored
    return manifest


def test_readers_follow_the_journal_of_a_running_bake(bake2d, tmp_path):
    directory = tmp_path / "live"
    manifest = _as_if_running(bake2d, directory, manifest_through=1003)
    frames = list(range(1001, 1009))
    assert sorted(map(int, read_journal(directory))) == frames
    assert sorted(map(int, complete_frames(directory, manifest))) == frames
    assert open_bake(directory).frames == frames
    blender = blender_reader.read_bake(str(directory / "manifest.json"))
    assert blender["frames"] == frames
    assert sorted(blender["vdb"]) == frames and all(path.endswith(".vdb") for path in blender["vdb"].values())

    (directory / ".ember-bake" / "frames.jsonl").unlink()  # no journal: the manifest alone
    assert open_bake(directory).frames == [1001, 1002, 1003]
    assert blender_reader.read_bake(str(directory))["frames"] == [1001, 1002, 1003]
