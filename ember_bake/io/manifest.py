"""The bake manifest: what was baked, from which scene, with which versions, and which frames are complete.

One JSON file beside the caches, rewritten atomically (at most every 2 s while a bake runs, and at its end), so
a reader (or ``--resume``) can trust whatever it says. Beside it the frame journal, ``.ember-bake/frames.jsonl``,
gets each frame's line as soon as its volume and ember sample are on disk: :func:`complete_frames` merges the two,
which is what a reader following a running bake needs.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
from pathlib import Path

from ember_bake.errors import CacheError
from ember_bake.io.atomic import atomic_write

MANIFEST_NAME = "manifest.json"
MANIFEST_SCHEMA = "ember-bake/manifest"
MANIFEST_VERSION = 1
STATE_DIR = ".ember-bake"
JOURNAL_NAME = "frames.jsonl"


def write_json_atomic(path: Path, data, *, keep_free: int | None = None) -> None:
    """Write ``data`` as JSON to ``path`` atomically (see :mod:`ember_bake.io.atomic`; ``keep_free`` as there,
    its default unless given)."""
    text = json.dumps(data, indent=1) + "\n"

    def write(temporary):
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(text)

    if keep_free is None:
        atomic_write(str(path), write)
    else:
        atomic_write(str(path), write, keep_free=keep_free)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def directory_bytes(directory: Path) -> int:
    """Bytes of every file below ``directory`` (a cache's size on disk)."""
    total = 0
    for root, _, names in os.walk(directory):
        for name in names:
            try:
                total += os.path.getsize(os.path.join(root, name))
            except OSError:
                pass  # a file removed while we walk (a temporary renamed away) has no size to count
    return total


def library_versions() -> dict:
    """Versions of everything that shapes the output (recorded in the manifest and the caches)."""
    import h5py
    import numba
    import numpy

    import ember_bake

    versions = {"ember_bake": ember_bake.__version__, "python": platform.python_version(),
                "numpy": numpy.__version__, "numba": numba.__version__, "h5py": h5py.__version__,
                "hdf5": h5py.version.hdf5_version}
    try:
        import pyopenvdb

        versions["openvdb"] = ".".join(str(v) for v in getattr(pyopenvdb, "LIBRARY_VERSION", ())) or "unknown"
    except ImportError:  # pragma: no cover - the Makefile installs it
        versions["openvdb"] = None
    return versions


def read_manifest(directory: Path) -> dict | None:
    """The manifest in ``directory``, None if there is none; CacheError if it is unreadable."""
    path = Path(directory) / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise CacheError(f"{path}: unreadable manifest ({error}); nothing in the directory can be checked against "
                         "it, so nothing is overwritten (not with --overwrite either): move the directory aside")
    if not isinstance(data, dict) or data.get("schema") != MANIFEST_SCHEMA:
        schema = data.get("schema") if isinstance(data, dict) else None
        raise CacheError(f"{path}: not an ember-bake manifest (schema {schema!r}); nothing is overwritten (not "
                         "with --overwrite either): move the directory aside")
    return data


def read_journal(directory: Path) -> dict:
    """Frame records (frame string -> entry) from the journal of the bake in ``directory``; {} without one. A
    line cut short by a kill is ignored."""
    path = Path(directory) / STATE_DIR / JOURNAL_NAME
    frames = {}
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return frames
    for line in text.splitlines():
        try:
            entry = json.loads(line)
            frames[str(int(entry.pop("frame")))] = entry
        except (ValueError, KeyError, TypeError, AttributeError):
            continue
    return frames


def complete_frames(directory: Path, manifest: dict) -> dict:
    """Every complete frame of the bake in ``directory``: the manifest's ``frames`` and the journal's newer
    lines (a running bake journals each frame at once and rewrites the manifest only every 2 s)."""
    frames = dict(manifest.get("frames") or {})
    frames.update(read_journal(directory))
    return frames
