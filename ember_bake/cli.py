"""The ``ember-bake`` command line: parses flags and calls the library, nothing else.

Exit codes: 0 done; 2 bad scene or arguments; 3 I/O problem; 4 the simulation became non-finite;
130/143 interrupted by SIGINT/SIGTERM (the bake is resumable with ``--resume``); 1 an internal error.
"""
from __future__ import annotations

import json
import os
import re
import sys

import click

from ember_bake import __version__
from ember_bake.errors import CacheError, EmberBakeError, SceneError

EXIT_OK, EXIT_SCENE, EXIT_IO = 0, 2, 3


class _DefaultToBake(click.Group):
    """``ember-bake SCENE.yaml`` is ``ember-bake bake SCENE.yaml``."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["bake"] + list(args)
        return super().parse_args(ctx, args)


def _frames(value: str | None):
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


def _limit_threads(threads: int | None) -> int:
    """Bound numba's threads (a farm job shares its machine). Must run before numba starts its pool. Without
    ``--threads`` (or ``NUMBA_NUM_THREADS``) the bake takes the cores the node has free (``node.py``). Returns
    the threads numba had before, for :func:`_restore_threads`."""
    if threads is not None and threads < 1:
        raise SceneError(f"--threads {threads}: must be at least 1")
    if threads is not None:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
    else:
        from ember_bake.node import choose_threads

        threads = choose_threads()["threads"]
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    return before


def _restore_threads(before: int) -> None:
    import numba

    numba.set_num_threads(before)


@click.group(cls=_DefaultToBake, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ember-bake")
def cli():
    """Bake fire with flying embers from a YAML scene into OpenVDB volumes and an HDF5 ember archive.

    ember-bake SCENE.yaml is the same as ember-bake bake SCENE.yaml.
    """


@cli.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@click.option("--frames", help="Frame range to write, FIRST-LAST (default: the scene's).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), help="Bake directory (default output.directory).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a scene key, validated like the file (repeatable).")
@click.option("--quality", type=click.Choice(["preview", "production", "reference"]),
              help="Quality preset (same as --set scene.quality=...).")
@click.option("--profile", type=click.Choice(["houdini", "blender"]),
              help="DCC naming of the caches (same as --set output.profile=...): blender names vel `velocity`.")
@click.option("--resume", is_flag=True, help="Continue a bake of the same scene from its last saved frame.")
@click.option("--overwrite", is_flag=True, help="Replace a previous bake in the directory.")
@click.option("--break-lock", is_flag=True,
              help="Take the bake directory's lock from a holder that no longer runs (network filesystems).")
@click.option("--progress", type=click.Choice(["auto", "bar", "json", "none"]), default="auto", show_default=True,
              help="Progress display: a bar, one JSON line per frame (farm logs), or nothing.")
@click.option("--threads", type=int, default=None, help="Bound the CPU threads (also NUMBA_NUM_THREADS).")
@click.option("-v", "--verbose", count=True, help="Log solver details to stderr (-vv for more).")
def bake(scene_path, frames, out_dir, overrides, quality, profile, resume, overwrite, break_lock, progress, threads,
         verbose):
    """Bake SCENE: one .vdb per frame, one ember archive, a manifest."""
    before = _limit_threads(threads)
    try:
        _bake(scene_path, frames, out_dir, overrides, quality, profile, resume, overwrite, break_lock, progress,
              verbose)
    finally:
        _restore_threads(before)  # (an in-process caller keeps its own thread count)


def _bake(scene_path, frames, out_dir, overrides, quality, profile, resume, overwrite, break_lock, progress,
          verbose):
    _configure_logging(verbose)
    from ember_bake.bake import Baker
    from ember_bake.progress import make_reporter
    from ember_bake.scene import load_scene

    if resume and overwrite:
        raise SceneError("--resume and --overwrite contradict each other; choose one")
    if profile is not None:
        overrides = list(overrides) + [f"output.profile={profile}"]
    scene = load_scene(scene_path, overrides=overrides, quality=quality)
    baker = Baker(scene, out_dir=out_dir, frames=_frames(frames), resume=resume, overwrite=overwrite,
                  break_lock=break_lock, reporter=make_reporter(progress))
    baker.run()


@cli.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scene key.")
@click.option("--quality", type=click.Choice(["preview", "production", "reference"]))
@click.option("--json", "as_json", is_flag=True, help="Print the resolved scene as JSON.")
def validate(scene_path, overrides, quality, as_json):
    """Print SCENE fully resolved (defaults, preset, units), or its errors."""
    from ember_bake.scene import load_scene
    from ember_bake.scene.docs import format_resolved
    from ember_bake.scene.memory import available_bytes, estimate, format_bytes

    scene = load_scene(scene_path, overrides=overrides, quality=quality)
    if as_json:
        click.echo(json.dumps(scene.to_dict(), indent=1))
    else:
        click.echo(format_resolved(scene), nl=False)
        available, source = available_bytes()
        lines = estimate(scene).lines()
        if available is not None:
            lines[0] += f" ({format_bytes(available)} available: {source})"
        click.echo("".join(f"# {line}\n" for line in lines), nl=False)


@cli.command()
@click.argument("path", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def info(path, as_json):
    """Summarise a .vdb volume or an ember archive."""
    from ember_bake.io.info import describe, format_description

    if not os.path.exists(path):
        raise CacheError(f"{path}: no such file")
    description = describe(path)
    if as_json:
        click.echo(json.dumps(description, indent=1, default=str))
    else:
        click.echo(format_description(description))


@cli.command()
@click.argument("bake_dir", metavar="BAKE_DIR", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True,
              help="preview.gif, preview.mp4 (needs ffmpeg), frame.png (one frame) or a directory frames/.")
@click.option("--frames", help="Frame range FIRST-LAST (default: every baked frame).")
@click.option("--view", type=click.Choice(["front", "side"]), default="front", show_default=True,
              help="3D: look along -z (front) or along -x (side).")
@click.option("--height", type=int, default=480, show_default=True, help="Image height in pixels.")
@click.option("--max-temperature", type=float, default=1500.0, show_default=True,
              help="Temperature (K) at the top of the colour map.")
@click.option("--absorption", type=float, default=8.0, show_default=True,
              help="3D: absorption coefficient (1/m) of the hot air when integrating along the view.")
def preview(bake_dir, output, frames, view, height, max_temperature, absorption):
    """Render a bake to a GIF, MP4 or PNG frames without a DCC: fire, embers, frame counter, scale bar."""
    from ember_bake.dcc.preview import PreviewSettings, render_preview

    settings = PreviewSettings(view=view, height=height, t_max=max_temperature, absorption=absorption)
    result = render_preview(bake_dir, output, frames=_frames(frames), settings=settings)
    click.echo(f"{result.path}: {len(result.frames)} frames, {result.width}x{result.height} "
               f"({result.kind}) in {result.seconds:.2f} s")


@cli.group()
def export():
    """Export a bake for other tools (usd)."""


@export.command("usd")
@click.argument("bake_dir", metavar="BAKE_DIR", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True, help="The stage to write: fire.usd, .usda or .usdc.")
@click.option("--frames", help="Frame range FIRST-LAST (default: every baked frame).")
def export_usd(bake_dir, output, frames):
    """Write a USD stage: embers as UsdGeomPoints, the volumes as UsdVolVolume over the VDB sequence."""
    from ember_bake.dcc.usd import export_usd as write_stage

    summary = write_stage(bake_dir, output, frames=_frames(frames))
    click.echo(f"{summary['path']}: frames {summary['frames'][0]}..{summary['frames'][-1]}, "
               f"{summary['points_samples']} ember samples, {summary['volume_samples']} volume samples "
               f"({', '.join(summary['grids']) or 'no grids'})")


def _configure_logging(verbose: int) -> None:
    import logging

    level = logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="ember-bake: %(name)s: %(message)s", stream=sys.stderr)


def main(argv=None) -> None:
    """Entry point: runs the CLI and turns user-facing errors into messages and exit codes."""
    try:
        code = _run(argv)
    except KeyboardInterrupt:  # a further Ctrl-C while the message of the first was being printed
        code = 130
    if code in (130, 143):
        # The process is ending: a late Ctrl-C (a second one a few ms after the first) must not turn the exit
        # code into a death by signal, which a farm scheduler reads as a crash rather than "resumable".
        _ignore_interrupts()
    sys.exit(code)


def _ignore_interrupts() -> None:
    import signal

    for number in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(number, signal.SIG_IGN)
        except ValueError:  # not the main thread (main() called from a worker): nothing to protect
            pass


def _run(argv) -> int:
    """Runs the CLI; returns the exit code (the messages are printed here)."""
    try:
        cli.main(args=argv, prog_name="ember-bake", standalone_mode=False)
    except click.exceptions.Abort:
        _ignore_interrupts()
        click.echo("ember-bake: aborted", err=True)
        return 130
    except click.ClickException as error:
        error.show()
        return EXIT_SCENE if error.exit_code == 2 else error.exit_code
    except click.exceptions.Exit as done:
        return done.exit_code
    except EmberBakeError as error:
        if error.exit_code in (130, 143):
            _ignore_interrupts()
        click.echo(f"ember-bake: error: {error}", err=True)
        return error.exit_code
    except KeyboardInterrupt:
        _ignore_interrupts()
        click.echo("ember-bake: interrupted", err=True)
        return 130
    except OSError as error:
        where = f"{error.filename}: " if getattr(error, "filename", None) else ""
        click.echo(f"ember-bake: error: {where}{error.strerror or error}", err=True)
        return EXIT_IO
    return EXIT_OK


# Commands that live with their subsystems (farm wedges, studies), registered here.
from ember_bake.farm.cli import wedge as _wedge  # noqa: E402
from ember_bake.study.cli import study as _study  # noqa: E402

cli.add_command(_wedge)
cli.add_command(_study)
