"""``ember-bake preview BAKE_DIR`` (GIF, MP4, PNG frames without a DCC) and ``ember-bake export usd BAKE_DIR``."""
from __future__ import annotations

import click

from ember_bake.cli.options import frames_option, parse_frames


@click.command()
@click.argument("bake_dir", metavar="BAKE_DIR", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True,
              help="preview.gif, preview.mp4 (needs ffmpeg), frame.png (one frame) or a directory frames/.")
@frames_option("Frame range FIRST-LAST (default: every baked frame).")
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
    result = render_preview(bake_dir, output, frames=parse_frames(frames), settings=settings)
    click.echo(f"{result.path}: {len(result.frames)} frames, {result.width}x{result.height} "
               f"({result.kind}) in {result.seconds:.2f} s")


@click.group()
def export():
    """Export a bake for other tools (usd)."""


@export.command("usd")
@click.argument("bake_dir", metavar="BAKE_DIR", type=click.Path(file_okay=False))
@click.option("-o", "--output", required=True, help="The stage to write: fire.usd, .usda or .usdc.")
@frames_option("Frame range FIRST-LAST (default: every baked frame).")
def export_usd(bake_dir, output, frames):
    """Write a USD stage: embers as UsdGeomPoints, the volumes as UsdVolVolume over the VDB sequence."""
    from ember_bake.dcc.usd import export_usd as write_stage

    summary = write_stage(bake_dir, output, frames=parse_frames(frames))
    click.echo(f"{summary['path']}: frames {summary['frames'][0]}..{summary['frames'][-1]}, "
               f"{summary['points_samples']} ember samples, {summary['volume_samples']} volume samples "
               f"({', '.join(summary['grids']) or 'no grids'})")
