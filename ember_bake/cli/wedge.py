"""``ember-bake wedge``: many variations of one scene, each a complete bake, on a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import click

from ember_bake.cli.options import frames_option, parse_frames, quality_option, set_option


@click.command("wedge")
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@click.option(
    "--vary",
    "varies",
    multiple=True,
    required=True,
    metavar="KEY=V1,V2|A..B",
    help="A key and its values (repeatable): embers.density=300,500,700 or scene.seed=1..4.",
)
@click.option(
    "--zip",
    "zipped",
    is_flag=True,
    help="Take the i-th value of every --vary together instead of their product.",
)
@click.option(
    "--same-seed",
    is_flag=True,
    help="Every wedge uses the scene's seed (default: each derives its own unless scene.seed is varied).",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    help="Wedge directory: one bake per wedge, wedge.json, summary, contact sheet "
    "(default: wedges/SCENE_NAME).",
)
@frames_option("Frame range of every bake, FIRST-LAST (default: the scene's).")
@set_option("Override a key in every wedge.")
@quality_option(help="Quality preset.")
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="An existing Dask scheduler (tcp://host:port, or its scheduler JSON file); "
    "default: a LocalCluster on this machine.",
)
@click.option(
    "--workers", type=int, help="LocalCluster worker processes, one bake each (default: fit the cores)."
)
@click.option(
    "--threads", type=int, help="Numba threads per bake (default: the cores split between the bakes)."
)
@click.option(
    "--retries",
    type=int,
    default=3,
    show_default=True,
    help="Re-runs of a wedge whose bake was pre-empted or killed (each resumes).",
)
@click.option(
    "--connect-timeout",
    type=float,
    default=30.0,
    show_default=True,
    help="Seconds to wait for --scheduler before giving up (exit 3).",
)
@click.option("--preview-frame", type=int, help="Frame shown on the contact sheet (default: the last).")
@click.option(
    "--progress",
    type=click.Choice(["auto", "json", "none"]),
    default="auto",
    show_default=True,
    help="One line per finished wedge on stderr, JSON lines on stdout, or nothing.",
)
@click.option("-v", "--verbose", count=True, help="Log details to stderr.")
def wedge(
    scene_path,
    varies,
    zipped,
    same_seed,
    out_dir,
    frames,
    overrides,
    quality,
    scheduler,
    workers,
    threads,
    retries,
    connect_timeout,
    preview_frame,
    progress,
    verbose,
):
    """Bake every variation of SCENE (the product of the --vary lists, or their --zip), each in its own
    directory, on a Dask cluster; write wedge.json, summary.txt/.csv and contact_sheet.png.

    Running the same command again continues it: finished wedges are kept, the others resume.
    """
    import logging

    from ember_bake.errors import SceneError
    from ember_bake.farm.plan import parse_vary
    from ember_bake.farm.run import WedgeOptions, WedgesFailed, run_wedges
    from ember_bake.farm.stats import format_table

    logging.basicConfig(
        level=logging.WARNING if not verbose else logging.INFO, format="ember-bake: %(name)s: %(message)s"
    )
    # Dask logs every worker start and stop at INFO; keep its errors only unless asked (-v, -vv)
    for name in ("distributed", "dask"):
        logging.getLogger(name).setLevel((logging.ERROR, logging.WARNING, logging.INFO)[min(verbose, 2)])
    for name, value, least in (
        ("--workers", workers, 1),
        ("--threads", threads, 1),
        ("--retries", retries, 0),
    ):
        if value is not None and value < least:
            raise SceneError(f"{name} {value}: must be at least {least}")
    if frames is not None:
        first, last = parse_frames(frames)
        frames = f"{first}-{last}"
    variations = [parse_vary(text) for text in varies]
    if out_dir is None:
        from ember_bake.scene import load_scene

        out_dir = Path("wedges") / load_scene(scene_path, overrides=overrides, quality=quality).scene.name
    options = WedgeOptions(
        out_dir=Path(out_dir),
        frames=frames,
        scheduler=scheduler,
        workers=workers,
        threads=threads,
        retries=retries,
        preview_frame=preview_frame,
        progress=progress,
        connect_timeout_s=connect_timeout,
    )
    report = run_wedges(
        scene_path,
        variations,
        options,
        zipped=zipped,
        same_seed=same_seed,
        overrides=overrides,
        quality=quality,
    )
    if progress != "json":
        click.echo(format_table(report.results), nl=False)
    if report.failed:
        names = ", ".join(f"{r['name']} (exit {r.get('exit_code')})" for r in report.failed)
        raise WedgesFailed(
            f"{len(report.failed)} of {len(report.results)} wedges failed: {names}; see "
            f"{Path(out_dir) / 'wedge.json'} and each wedge's bake.err"
        )
