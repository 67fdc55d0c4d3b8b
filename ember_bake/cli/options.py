"""What every ``ember-bake`` subcommand shares, defined once: the frame-range parser, the ``--quality``,
``--set`` and ``--frames`` options, the thread bound and the logging set-up."""
from __future__ import annotations

import os
import re
import sys

import click

from ember_bake.errors import SceneError
from ember_bake.scene.presets import PRESETS

QUALITIES = tuple(PRESETS)  # preview, production, reference


def parse_frames(value: str | None):
    """``--frames FIRST-LAST`` (or one frame) as ``(first, last)``; None for None."""
    if value is None:
        return None
    match = re.fullmatch(r"\s*(-?\d+)\s*(?:[-:]\s*(-?\d+)\s*)?", value)
    if not match:
        raise SceneError(f"--frames {value!r}: expected FIRST-LAST, e.g. --frames 1001-1048, or one frame")
    first = int(match.group(1))
    last = int(match.group(2)) if match.group(2) is not None else first
    if last < first:
        raise SceneError(f"--frames {value!r}: the last frame is before the first")
    return first, last


def quality_option(*names, **kwargs):
    """``--quality`` (a preset name); ``names`` and ``kwargs`` as click.option's."""
    kwargs.setdefault("help", "Quality preset (same as --set scene.quality=...).")
    return click.option(*(names or ("--quality",)), type=click.Choice(QUALITIES), **kwargs)


def set_option(help_text: str = "Override a scene key, validated like the file (repeatable)."):
    return click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help=help_text)


def frames_option(help_text: str = "Frame range FIRST-LAST (default: the scene's)."):
    return click.option("--frames", help=help_text)


def limit_threads(threads: int | None) -> int:
    """Bound numba's threads (a farm job shares its machine). Must run before numba starts its pool. Without
    ``--threads`` (or ``NUMBA_NUM_THREADS``) the bake takes the cores the node has free (``node.py``). Returns
    the threads numba had before, for :func:`restore_threads`."""
    if threads is not None and threads < 1:
        raise SceneError(f"--threads {threads}: must be at least 1")
    if threads is not None:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
    else:
        from ember_bake.node import choose_threads

        threads = choose_threads()["threads"]
        if "numba" not in sys.modules:  # a fresh process: size numba's pool to it (no idle pool threads)
            os.environ["NUMBA_NUM_THREADS"] = str(threads)
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    return before


def restore_threads(before: int) -> None:
    import numba

    numba.set_num_threads(before)


def configure_logging(verbose: int) -> None:
    import logging

    level = logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="ember-bake: %(name)s: %(message)s", stream=sys.stderr)
