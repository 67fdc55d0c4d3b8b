"""``ember-bake study SCENE``: cost and error of the quality presets and of chosen axes against a finer
reference bake; a table on stdout, ``study.csv``, ``study.json`` and ``study.png`` under ``--out``."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from ember_bake.cli.options import QUALITIES, frames_option, parse_frames, quality_option, set_option


@click.command("study")
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@click.option("--vary", "varies", multiple=True, metavar="KEY=V1,V2|A..B",
              help="An axis, varied alone from the --quality base (repeatable): domain.resolution=64,96,128, "
                   "embers.dt=1e-2,1e-3, air.advection=semi_lagrangian,maccormack, "
                   "air.pressure_tolerance=1e-2,1e-4, embers.scheme=exponential,adaptive.")
@click.option("--qualities", default=",".join(QUALITIES), show_default=True,
              help="Quality presets to bake, comma-separated ('' for none).")
@quality_option("--quality", "base_quality", default="production", show_default=True,
                help="The base the --vary axes start from.")
@click.option("--seconds", type=float, help="Bake this many seconds of every setting (short studies).")
@frames_option("Frame range of every bake, FIRST-LAST (default: the scene's).")
@set_option("Override a key in every bake.")
@click.option("--reference-set", "reference_overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a key of the reference bake only (after the derived refinements).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Study directory (default: studies/SCENE_NAME).")
@click.option("--threads", type=int, help="Numba threads per bake.")
@click.option("--rebake", is_flag=True, help="Bake every setting again even where a complete bake exists.")
def study(scene_path, varies, qualities, base_quality, seconds, frames, overrides, reference_overrides, out_dir,
          threads, rebake):
    """Bake SCENE at each quality preset and along --vary axes, plus a finer reference; measure wall time,
    peak memory, cache size and the error against the reference of ember statistics, same-id trajectories,
    centreline profiles, domain heat and divergence; convergence orders along refinement axes."""
    from ember_bake.study import plot, report
    from ember_bake.study.plan import plan_study
    from ember_bake.study.run import run_study

    chosen = [q.strip() for q in qualities.split(",") if q.strip()]
    settings, reference, frame_range = plan_study(
        scene_path, varies=varies, qualities=chosen, base_quality=base_quality, overrides=overrides,
        reference_overrides=reference_overrides, seconds=seconds, frames=parse_frames(frames))
    out = Path(out_dir) if out_dir else Path("studies") / settings[0].scene.scene.name
    measures, ref = run_study(settings, reference, scene_path, out, frame_range, threads=threads, rebake=rebake,
                              log=lambda message: click.echo(message, err=True))
    table = report.rows(measures, ref)
    order_result = report.orders(table)
    command = "ember-bake study " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else ""
    paths = report.write_outputs(out, table, order_result, command=command or f"ember-bake study {scene_path}",
                                 scene_path=scene_path, frames=frame_range, reference=reference)
    png = plot.plot_study(out / "study.png", table)
    click.echo(report.format_table(table), nl=False)
    click.echo(report.format_orders(order_result), nl=False)
    click.echo(f"wrote {paths['csv']}, {paths['json']}, {png}")
