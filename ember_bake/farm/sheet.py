"""The wedge contact sheet: one PNG with a preview frame of every wedge, labelled with its values.

A wedge's preview is made on the worker that baked it (it reads that wedge's caches) and travels back as a
small RGB array; the sheet is put together where ``ember-bake wedge`` runs. The preview is the DCC
preview renderer's (``ember_bake.dcc.preview.render_preview``, one frame) where it is installed and works;
otherwise a simple temperature image: the volume's temperature (a 2D slice, or the maximum along z in 3D) on a
fixed fire scale from ambient to ambient + 1200 K, with the embers drawn as dots in their emission colour.
The PNG and the labels (Pillow's default font) go through Pillow, as the DCC preview's (``ember_bake.dcc.images``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ember_bake.dcc import images

TEMPERATURE_SPAN_K = 1200.0
BACKGROUND = (24, 24, 28)
TEXT = (235, 235, 235)
PREVIEW_HEIGHT = 160

# ----------------------------------------------------------------------------------------------- PNG, text
# Pillow, through the DCC preview's helpers (``ember_bake.dcc.images``): PNG files and Pillow's default font.
TEXT_SIZE = 11  # px
CHAR_H = 13     # px a label line


def png_bytes(image: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of ``image`` (H, W, 3) uint8, row 0 at the top."""
    return images.png_bytes(image)


def read_png(path) -> np.ndarray:
    """A PNG file as (H, W, 3) uint8 RGB."""
    return images.read_png(path)


def text_width(text: str) -> int:
    return int(math.ceil(images.font(TEXT_SIZE).getlength(text)))


def draw_text(image: np.ndarray, x: int, y: int, text: str, colour=TEXT) -> None:
    """Draw ``text`` in Pillow's default font (not anti-aliased) with its top-left corner at (x, y), clipped."""
    mask = np.zeros(image.shape[:2], bool)
    images.stamp(mask, text, x, y, TEXT_SIZE)
    image[mask] = colour


# ----------------------------------------------------------------------------------------------- colours
_FIRE = np.array(
    [[0.0, 0, 0, 0], [0.25, 110, 10, 0], [0.5, 220, 70, 0], [0.75, 255, 180, 30], [1.0, 255, 255, 230]]
)


def fire_colours(t: np.ndarray) -> np.ndarray:
    """0..1 -> black, dark red, orange, yellow, near white (uint8 RGB)."""
    t = np.clip(np.nan_to_num(t), 0.0, 1.0)
    out = np.stack([np.interp(t, _FIRE[:, 0], _FIRE[:, c]) for c in (1, 2, 3)], axis=-1)
    return out.astype(np.uint8)


# ----------------------------------------------------------------------------------------------- preview
def _dcc_preview(directory, frame, height):
    """The DCC issue's preview renderer (``ember_bake.dcc.preview.render_preview``), one frame to a PNG;
    None where it is not available or fails (the simple image is used then)."""
    import tempfile

    try:
        from ember_bake.dcc.preview import PreviewSettings, render_preview
    except ImportError:
        return None
    try:
        with tempfile.TemporaryDirectory(prefix="ember-bake-preview-") as temporary:
            target = Path(temporary) / "frame.png"
            frames = (int(frame), int(frame)) if frame is not None else None
            render_preview(
                directory, str(target), frames=frames, settings=PreviewSettings(height=int(height))
            )
            image = np.asarray(images.read_png(target))
    except Exception as error:  # noqa: BLE001 - another engineer's renderer must not fail a finished wedge
        import logging

        logging.getLogger("ember_bake.farm").info(
            "DCC preview failed (%s); using the temperature image", error
        )
        return None
    if image.ndim != 3 or image.shape[2] < 3:
        return None
    return np.ascontiguousarray(image[..., :3], dtype=np.uint8)


def temperature_preview(directory, frame: int | None = None, height: int = PREVIEW_HEIGHT) -> np.ndarray:
    """A small RGB image of one baked frame (the last one by default): temperature and embers."""
    from ember_bake.io.manifest import read_manifest
    from ember_bake.scene.load import resolve_scene

    directory = Path(directory)
    manifest = read_manifest(directory) or {}
    frames = sorted(int(f) for f in manifest.get("frames", {}))
    if not frames:
        return np.full((height, height, 3), BACKGROUND, np.uint8)
    frame = frames[-1] if frame is None or frame not in frames else int(frame)
    scene = resolve_scene(manifest["scene"], {}, explicit_all=True)
    grid = scene.grid
    nx, ny, nz = grid.cells
    ambient = float(scene.domain.ambient_temperature)
    temperature = None
    vdb = manifest["frames"][str(frame)].get("files", {}).get("vdb")
    if vdb:
        from ember_bake.io.vdb import read_vdb

        grids = read_vdb(directory / vdb["path"])["grids"]
        if "temperature" in grids:
            array = np.asarray(grids["temperature"]["array"], float)
            if scene.scene.up_axis == "z":  # file (x, -z, y) -> simulation (x, y, z); z's sign is moot here
                array = array.transpose(0, 2, 1)
            temperature = array.max(axis=2) if array.shape[2] > 1 else array[:, :, 0]
    if temperature is None:
        temperature = np.full((nx, ny), ambient)
    image = fire_colours((temperature.T[::-1] - ambient) / TEMPERATURE_SPAN_K)  # rows: y from the top
    scale = max(1, int(round(height / max(1, image.shape[0]))))
    image = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
    archive = manifest.get("embers_archive")
    if archive and (directory / archive).exists():
        from ember_bake.io.points import EmberArchiveReader

        with EmberArchiveReader(directory / archive) as reader:
            if frame in set(reader.frames.tolist()):
                names = ["P"] + (["emission_color"] if "emission_color" in reader.attributes else [])
                points = reader.read_frame(frame, names=names, sim_axes=True)
                _draw_embers(image, points, grid, scale)
    return image


def _draw_embers(image, points, grid, scale) -> None:
    position = np.asarray(points["P"], float)
    if not len(position):
        return
    x0, y0 = grid.origin[0], grid.origin[1]
    px = ((position[:, 0] - x0) / grid.dx * scale).astype(int)
    py = (image.shape[0] - 1 - (position[:, 1] - y0) / grid.dx * scale).astype(int)
    colour = np.asarray(points.get("emission_color", np.ones((len(position), 3))), float)
    colour = np.clip(60 + 195 * colour, 0, 255).astype(np.uint8)
    for dy in (0, 1):
        for dx in (0, 1):
            x, y = px + dx, py - dy
            keep = (x >= 0) & (x < image.shape[1]) & (y >= 0) & (y < image.shape[0])
            image[y[keep], x[keep]] = colour[keep]


def preview(directory, frame: int | None = None, height: int = PREVIEW_HEIGHT) -> np.ndarray:
    """The DCC preview where available, else :func:`temperature_preview`."""
    image = _dcc_preview(directory, frame, height)
    return image if image is not None else temperature_preview(directory, frame, height)


# ----------------------------------------------------------------------------------------------- the sheet
def contact_sheet(tiles: list, *, columns: int | None = None, title: str = "") -> np.ndarray:
    """Tiles ``[(image or None, [label lines])]`` on a grid, each label under its image."""
    if not tiles:
        return np.full((CHAR_H * 2, 200, 3), BACKGROUND, np.uint8)
    columns = columns or max(1, math.ceil(math.sqrt(len(tiles))))
    rows = math.ceil(len(tiles) / columns)
    pad = 8
    image_w = max((t[0].shape[1] for t in tiles if t[0] is not None), default=PREVIEW_HEIGHT)
    image_h = max((t[0].shape[0] for t in tiles if t[0] is not None), default=PREVIEW_HEIGHT)
    label_lines = max(len(t[1]) for t in tiles)
    text_w = max((text_width(line) for t in tiles for line in t[1]), default=0)
    tile_w = max(image_w, text_w) + pad
    tile_h = image_h + label_lines * CHAR_H + pad + 4
    top = (CHAR_H + pad) if title else 0
    sheet = np.empty((top + rows * tile_h + pad, columns * tile_w + pad, 3), np.uint8)
    sheet[:] = BACKGROUND
    if title:
        draw_text(sheet, pad, pad // 2, title)
    for index, (picture, lines) in enumerate(tiles):
        row, column = divmod(index, columns)
        x, y = pad + column * tile_w, top + pad + row * tile_h
        if picture is not None:
            h, w = picture.shape[:2]
            ox = x + (tile_w - pad - w) // 2
            sheet[y + image_h - h : y + image_h, ox : ox + w] = picture
        else:
            draw_text(sheet, x + 4, y + image_h // 2, "no preview")
        for number, line in enumerate(lines):
            draw_text(sheet, x, y + image_h + 4 + number * CHAR_H, line)
    return sheet


def write_contact_sheet(path, tiles: list, **options) -> Path:
    from ember_bake.io.atomic import atomic_write

    data = png_bytes(contact_sheet(tiles, **options))

    def write(temporary):
        with open(temporary, "wb") as handle:
            handle.write(data)

    atomic_write(str(path), write)
    return Path(path)
