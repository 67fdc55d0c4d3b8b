"""Frame path templates for per-frame caches.

A template names one file per frame with a frame token, in the notations of Houdini and of Blender/Nuke:

- ``$F`` the frame number without padding; ``$F2`` ... ``$F9`` zero-padded to that many digits
  (``${F}`` and ``${F4}`` are accepted too);
- a run of ``#`` characters, padded to the run's length (``fire.####.vdb``).

Frames wider than the pad are written in full (``$F2`` of 123 is ``123``); negative frames keep their sign
(``$F4`` of -3 is ``-003``, as Python's ``%04d``). A template may hold several tokens; all take the
same frame.
"""
from __future__ import annotations

import glob
import os
import re
from pathlib import Path

from ember_bake.errors import CacheError, SceneError

# `$F` followed by an optional single digit 2-9 (Houdini reads `$F10` as `$F1` + "0": not supported, a 1 is no
# pad), or `${F}` / `${F4}`, or a run of `#`.
_TOKEN = re.compile(r"\$\{F([1-9]?)\}|\$F([1-9]?)|(#+)")


def _tokens(template: str):
    """``(match, pad)`` for each frame token of ``template``."""
    for match in _TOKEN.finditer(template):
        braced, plain, hashes = match.groups()
        if hashes is not None:
            pad = len(hashes)
        else:
            digits = braced if braced is not None else plain
            pad = int(digits) if digits else 1
        yield match, pad


def has_frame_token(template: str) -> bool:
    """True when ``template`` holds at least one frame token."""
    return _TOKEN.search(str(template)) is not None


def expand(template: str | os.PathLike, frame: int) -> str:
    """The path of ``frame`` (an integer) under ``template``; a template without a token is returned as is."""
    template = os.fspath(template)
    if int(frame) != frame:
        raise ValueError(f"frame must be an integer, not {frame!r}")
    frame = int(frame)
    parts, last = [], 0
    for match, pad in _tokens(template):
        parts.append(template[last:match.start()])
        parts.append(f"{frame:0{pad}d}")
        last = match.end()
    parts.append(template[last:])
    return "".join(parts)


def validate_template(template: str | os.PathLike, *, frame_count: int, key: str = "output.vdb") -> str:
    """``template`` if it can name ``frame_count`` files; SceneError naming ``key`` and the value otherwise.

    A template without a frame token is accepted for a single frame only (every frame would overwrite
    the last).
    """
    template = os.fspath(template)
    if not template:
        raise SceneError(f"{key}: the path template is empty")
    if frame_count > 1 and not has_frame_token(template):
        raise SceneError(
            f"{key}: {template!r} has no frame token but {frame_count} frames are written, "
            f"so each frame would overwrite the last; put $F4 (or ####, $F, $F2..$F9) in the file name, "
            f"e.g. 'fire.$F4.vdb'"
        )
    return template


def template_glob(template: str | os.PathLike) -> str:
    """A :mod:`glob` pattern matching every file the template can name (the rest of the path escaped)."""
    template = os.fspath(template)
    parts, last = [], 0
    for match, _pad in _tokens(template):
        parts.append(glob.escape(template[last:match.start()]))
        parts.append("*")
        last = match.end()
    parts.append(glob.escape(template[last:]))
    return "".join(parts)


def template_regex(template: str | os.PathLike) -> re.Pattern:
    """A compiled regex that fully matches the paths the template names; group ``frame`` is the frame number.

    A second token in the same template must repeat the first one's digits (a backreference).
    """
    template = os.fspath(template)
    parts, last, first = [], 0, True
    for match, pad in _tokens(template):
        parts.append(re.escape(template[last:match.start()]))
        if first:
            # exactly `pad` digits when padded (or more, for a frame wider than its pad), no
            # leading zero otherwise
            digits = rf"\d{{{pad},}}" if pad > 1 else r"\d+"
            parts.append(rf"(?P<frame>-?{digits})")
            first = False
        else:
            parts.append(r"(?P=frame)")
        last = match.end()
    parts.append(re.escape(template[last:]))
    return re.compile("".join(parts))


def find_frames(template: str | os.PathLike) -> dict[int, str]:
    """Existing files named by ``template``, as ``{frame: path}`` sorted by frame.

    Only paths that :func:`expand` would produce for their frame are kept (``fire.12.vdb`` is not frame 12 of
    ``fire.$F4.vdb``). A template without a token gives ``{}``.
    """
    template = os.fspath(template)
    if not has_frame_token(template):
        return {}
    regex = template_regex(template)
    found = {}
    for path in glob.glob(template_glob(template)):
        match = regex.fullmatch(path)
        if match is None:
            continue
        frame = int(match.group("frame"))
        if expand(template, frame) == path:
            found[frame] = path
    return dict(sorted(found.items()))


def outside_problem(relative: str | os.PathLike) -> str | None:
    """Why ``relative`` cannot name a file inside a bake directory (None: it can, as far as its text goes).

    The one rule for every path the baker writes or deletes (``output.vdb``, ``output.embers``,
    ``flame.points_file``, the files a manifest lists): relative, and no ``..`` component. The scene's checks
    report it with the key; :func:`confined` applies it again, with symbolic links resolved, to each path at
    the moment it is written or deleted.
    """
    text = os.fspath(relative)
    if not text:
        return "is empty"
    if os.path.isabs(text) or text.startswith("~"):
        return "is an absolute path; give a path relative to the bake directory"
    if ".." in re.split(r"[/\\]", text):
        return "leads out of the bake directory ('..')"
    return None


def confined(directory: str | os.PathLike, relative: str | os.PathLike) -> Path:
    """``directory / relative`` if it lies inside ``directory`` once symbolic links are resolved; a
    :class:`~ember_bake.errors.CacheError` naming the path otherwise (see :func:`outside_problem`)."""
    problem = outside_problem(relative)
    if problem is not None:
        raise CacheError(f"{os.fspath(relative)!r} {problem} ({directory})")
    root = Path(directory).resolve()
    path = root / os.fspath(relative)
    resolved = path.resolve()
    if resolved != root and root not in resolved.parents:
        raise CacheError(f"{os.fspath(relative)!r} leads out of the bake directory {root} (to {resolved}, "
                         "through a symbolic link)")
    return path
