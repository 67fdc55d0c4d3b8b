"""``ember-bake bake SCENE`` (also ``ember-bake SCENE``): one .vdb per frame, one ember archive, a manifest."""
from __future__ import annotations

import click

from ember_bake.cli.options import (
    configure_logging,
    frames_option,
    limit_threads,
    parse_frames,
    quality_option,
    restore_threads,
    set_option,
)
from ember_bake.errors import SceneError


@click.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@frames_option("Frame range to write, FIRST-LAST (default: the scene's).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), help="Bake directory (default output.directory).")
@set_option()
@quality_option()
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
    before = limit_threads(threads)
    try:
        _bake(scene_path, frames, out_dir, overrides, quality, profile, resume, overwrite, break_lock, progress,
              verbose)
    finally:
        restore_threads(before)  # (an in-process caller keeps its own thread count)


def _bake(scene_path, frames, out_dir, overrides, quality, profile, resume, overwrite, break_lock, progress,
          verbose):
    configure_logging(verbose)
    from ember_bake.bake import Baker
    from ember_bake.progress import make_reporter
    from ember_bake.scene import load_scene

    if resume and overwrite:
        raise SceneError("--resume and --overwrite contradict each other; choose one")
    if profile is not None:
        overrides = list(overrides) + [f"output.profile={profile}"]
    scene = load_scene(scene_path, overrides=overrides, quality=quality)
    baker = Baker(scene, out_dir=out_dir, frames=parse_frames(frames), resume=resume, overwrite=overwrite,
                  break_lock=break_lock, reporter=make_reporter(progress))
    baker.run()
