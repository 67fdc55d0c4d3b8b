"""``ember-bake validate SCENE`` (the scene resolved, or its errors) and ``ember-bake info PATH`` (a cache)."""
from __future__ import annotations

import json
import os

import click

from ember_bake.cli.options import quality_option, set_option
from ember_bake.errors import CacheError


@click.command()
@click.argument("scene_path", metavar="SCENE", type=click.Path(dir_okay=False))
@set_option()
@quality_option()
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


@click.command()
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
