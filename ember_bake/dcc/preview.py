"""``ember-bake preview``: look at a bake without a DCC.

Each frame is drawn as one scalar image ``s`` in [0, 1] and coloured through one blackbody colour map, so a
frame is an indexed image (a GIF needs nothing more; PNG frames are written indexed too):

- the air: in 2D the temperature of the plane directly, ``s = (T - T_ambient) / (T_max - T_ambient)``;
  in 3D the temperature field integrated along the view axis as a grey emitting and absorbing gas: from the far
  side to the viewer, ``I <- I a + (1 - a) (T^4 - T_a^4)`` per voxel with ``a = exp(-k w dx)``, where the
  absorption ``k`` (``--absorption``, 1/m) is weighted by how hot the voxel is, ``w = (T - T_a)/(T_max - T_a)``
  in [0, 1] (the ambient air is clear), then the apparent
  temperature ``T_app = (T_a^4 + I)^(1/4)`` takes T's place (an opaque slab at T shows T; a thin one less).
  A bake without a temperature grid uses ``heat`` or ``flame`` (0..1) the same way;
- embers: discs of their diameter (at least 1.5 px across) with a soft glow, at their own temperature on the
  same map, drawn over the air (the larger ``s`` wins, so the image stays on the map);
- a frame counter (frame, time, ember count) and a scale bar, in Pillow's default font.

The colour map: entry ``s`` has the chromaticity of a blackbody at ``1000 K + 2500 K · s`` (ember_bake's own
Planck × CIE table, ``kernels/ember_color.py``) and the linear brightness ``s^1.5``, sRGB-encoded: black, deep
red, orange, yellow-white.
"""
from __future__ import annotations

import math
import os
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ember_bake.dcc import images
from ember_bake.dcc.bakedir import Bake, open_bake, read_scalar_grid
from ember_bake.errors import CacheError, SceneError

#: Palette entries 0..RAMP-1 are the colour map; the rest are overlay colours.
RAMP = 248
WHITE, GREY, BLACK_OVERLAY = 255, 254, 253
VIEWS = ("front", "side")
TEXT_SIZE = 11  # px, the overlay's text at scale 1


def _srgb_encode(linear: np.ndarray) -> np.ndarray:
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1 / 2.4) - 0.055)


def blackbody_palette() -> np.ndarray:
    """The (256, 3) uint8 palette: the colour map in 0..RAMP-1, then black, grey and white for overlays."""
    from ember_bake.kernels.ember_color import emission

    s = np.linspace(0.0, 1.0, RAMP)
    hue, _ = emission(1000.0 + 2500.0 * s)
    rgb = _srgb_encode(hue * (s ** 1.5)[:, None])
    palette = np.zeros((256, 3), np.uint8)
    palette[:RAMP] = np.round(rgb * 255.0).astype(np.uint8)
    palette[GREY] = (150, 150, 150)
    palette[WHITE] = (255, 255, 255)
    palette[BLACK_OVERLAY] = (0, 0, 0)
    return palette


@dataclass
class View:
    """Which way the camera looks and the image geometry (pixels per metre, size)."""

    name: str
    h0: float            # world coordinate of the image's left edge along the horizontal axis (m)
    v0: float            # world coordinate of the bottom edge along the vertical axis (sim y, m)
    width_m: float
    height_m: float
    ppm: float           # pixels per metre
    width: int
    height: int


def make_view(bake: Bake, view: str = "front", height: int = 480, width: int | None = None) -> View:
    """Front: looking along -z, x to the right. Side: looking along -x from +x, so -z is to the right."""
    if view not in VIEWS:
        raise SceneError(f"--view {view!r}: choose one of {', '.join(VIEWS)}")
    if view == "side" and bake.dimension == 2:
        raise SceneError("--view side: a 2D bake has only the front view")
    x0, y0, z0 = bake.sim_origin
    lx, ly, lz = bake.sim_size
    h0, width_m = (x0, lx) if view == "front" else (-(z0 + lz), lz)
    if width is not None:
        ppm = int(width) / width_m
        height = int(round(ly * ppm))
    else:
        ppm = int(height) / ly
        width = int(round(width_m * ppm))
    width += width % 2   # even sizes for video encoders
    height += height % 2
    if width < 16 or height < 16 or width * height > 4096 * 4096:
        raise SceneError(f"preview size {width}x{height}: choose --height between 16 and 4096")
    return View(view, h0, y0, width / ppm, height / ppm, ppm, width, height)


# ------------------------------------------------------------------------------------------- the air


def _air_source(bake: Bake) -> str | None:
    for name in ("temperature", "heat", "flame"):
        if name in bake.grid_names:
            return name
    return None


def air_scalar(bake: Bake, frame: int, view: View, *, t_max: float, absorption: float) -> np.ndarray | None:
    """``s`` at the cells, as a (h, v) array in the view's axes (h to the right, v up); None without a grid."""
    name = _air_source(bake)
    path = bake.vdb_paths.get(frame)
    if name is None or path is None:
        return None
    values = read_scalar_grid(path, name, bake)
    if values is None:
        return None
    values = values.astype(np.float64)
    ta = bake.ambient_temperature
    if name == "temperature":
        emission = np.maximum(values ** 4 - ta ** 4, 0.0)
    else:
        emission = np.clip(values, 0.0, None)
    if bake.dimension == 2:
        integrated = emission[:, :, 0]  # the plane itself
    else:
        # along the view axis from the far side to the viewer: front looks along -z (viewer at +z: far is
        # k = 0); side looks along -x (viewer at +x: far is i = 0)
        # the hot air absorbs in proportion to how hot it is (w in 0..1); the ambient air is clear
        if name == "temperature":
            weight = np.clip((values - ta) / (t_max - ta), 0.0, 1.0)
        else:
            weight = np.clip(values, 0.0, 1.0)
        keep = np.exp(-max(absorption, 0.0) * bake.voxel_size * weight)
        if view.name == "front":
            emission, keep = np.moveaxis(emission, 2, 0), np.moveaxis(keep, 2, 0)  # (depth, a, b)
        integrated = np.zeros(emission.shape[1:])
        for layer, layer_keep in zip(emission, keep):
            integrated *= layer_keep
            integrated += (1.0 - layer_keep) * layer
        if view.name == "side":
            integrated = integrated[:, ::-1].T  # (y, z) -> (h = -z, v = y)
    if name == "temperature":
        apparent = (ta ** 4 + integrated) ** 0.25
        return np.clip((apparent - ta) / (t_max - ta), 0.0, 1.0)
    return np.clip(integrated, 0.0, 1.0)


def _sample_positions(coords_m: np.ndarray, origin: float, dx: float, n: int):
    """Linear interpolation indices and weights of cell-centred samples at world ``coords_m``."""
    f = (coords_m - origin) / dx - 0.5
    f = np.clip(f, 0.0, n - 1)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, n - 1)
    return i0, i1, f - i0


def resample(cells: np.ndarray, bake: Bake, view: View) -> np.ndarray:
    """The (h, v) cell array bilinearly resampled to the (height, width) image, row 0 at the top."""
    dx = bake.voxel_size
    hx = view.h0 + (np.arange(view.width) + 0.5) / view.ppm
    vy = view.v0 + view.height_m - (np.arange(view.height) + 0.5) / view.ppm
    i0, i1, wi = _sample_positions(hx, view.h0, dx, cells.shape[0])
    j0, j1, wj = _sample_positions(vy, view.v0, dx, cells.shape[1])
    rows = cells[i0] * (1 - wi)[:, None] + cells[i1] * wi[:, None]          # (width, nv)
    image = rows[:, j0] * (1 - wj)[None, :] + rows[:, j1] * wj[None, :]     # (width, height)
    return image.T


# ------------------------------------------------------------------------------------------- embers


def ember_pixels(positions: np.ndarray, view: View):
    """Image (x, y) pixel coordinates (float) of simulation-axis ``positions``."""
    h = positions[:, 0] if view.name == "front" else -positions[:, 2]
    x = (h - view.h0) * view.ppm
    y = (view.v0 + view.height_m - positions[:, 1]) * view.ppm
    return x, y


def splat_embers(image: np.ndarray, x: np.ndarray, y: np.ndarray, radius_px: np.ndarray,
                 value: np.ndarray, glow_px: float = 1.5) -> None:
    """Draw glowing discs into ``image`` (in place, the larger value wins): ``value`` inside ``radius_px``
    (at least 0.75 px), then a halo falling off as 0.6 exp(-(d - r)^2 / glow^2)."""
    if not len(x):
        return
    radius = np.maximum(radius_px, 0.75)
    reach = int(math.ceil(float(radius.max()) + 3.0 * glow_px))
    offsets = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(offsets, offsets)
    px = np.floor(x)[:, None, None].astype(np.int64) + ox[None]
    py = np.floor(y)[:, None, None].astype(np.int64) + oy[None]
    distance = np.hypot(px + 0.5 - x[:, None, None], py + 0.5 - y[:, None, None])
    r = radius[:, None, None]
    falloff = np.where(distance <= r, 1.0, 0.6 * np.exp(-((distance - r) / glow_px) ** 2))
    v = value[:, None, None] * falloff
    inside = (px >= 0) & (px < image.shape[1]) & (py >= 0) & (py < image.shape[0]) & (v > 1e-3)
    np.maximum.at(image, (py[inside], px[inside]), v[inside])


# ------------------------------------------------------------------------------------------- overlay


def _nice_length(target: float) -> float:
    exponent = math.floor(math.log10(target))
    for m in (5, 2, 1):
        if m * 10 ** exponent <= target:
            return m * 10 ** exponent
    return 10 ** exponent


def _format_length(metres: float) -> str:
    if metres >= 1:
        return f"{metres:g} m"
    if metres >= 0.01:
        return f"{metres * 100:g} cm"
    return f"{metres * 1000:g} mm"


def overlay(view: View, lines: list[str]) -> np.ndarray:
    """Boolean mask of the text ``lines`` (top left) and a scale bar (bottom left, about a quarter of the
    width)."""
    mask = np.zeros((view.height, view.width), bool)
    longest = max((len(line) for line in lines), default=1)
    scale = 2 if view.height >= 400 and 12 * longest + 16 <= view.width else 1
    pad = 4 * scale
    size = TEXT_SIZE * scale  # Pillow's default font, not anti-aliased: the mask is one palette entry
    for n, line in enumerate(lines):
        images.stamp(mask, line, pad, pad + n * (TEXT_SIZE + 1) * scale, size)
    length = _nice_length(0.25 * view.width_m)
    bar = max(1, int(round(length * view.ppm)))
    y = view.height - pad - 2 * scale
    mask[y:y + 2 * scale, pad:pad + bar] = True
    mask[y - 3 * scale:y + 2 * scale, pad:pad + scale] = True
    mask[y - 3 * scale:y + 2 * scale, pad + bar - scale:pad + bar] = True
    images.stamp(mask, _format_length(length), pad + bar + 3 * scale, y - 5 * scale, size)
    return mask


# ------------------------------------------------------------------------------------------- frames


@dataclass
class PreviewSettings:
    view: str = "front"
    height: int = 480
    width: int | None = None
    t_max: float = 1500.0          # K at the top of the colour map
    absorption: float = 8.0        # 1/m, 3D integration (times w)
    min_ember_px: float = 0.75     # smallest disc radius (px)


class FrameRenderer:
    """Renders the frames of one bake to palette-index images."""

    def __init__(self, bake: Bake, settings: PreviewSettings):
        self.bake, self.settings = bake, settings
        if settings.t_max <= bake.ambient_temperature:
            raise SceneError(f"--max-temperature {settings.t_max:g} K must be above the ambient "
                             f"{bake.ambient_temperature:g} K")
        self.view = make_view(bake, settings.view, settings.height, settings.width)
        self.palette = blackbody_palette()
        self.archive = None
        if bake.archive_path is not None:
            from ember_bake.io.points import EmberArchiveReader

            self.archive = EmberArchiveReader(bake.archive_path)
        self._archive_frames = set(self.archive.frames.tolist()) if self.archive is not None else set()

    def close(self) -> None:
        if self.archive is not None:
            self.archive.close()
            self.archive = None

    def scalar(self, frame: int) -> tuple[np.ndarray, int]:
        """The frame's ``s`` image (height, width) and its ember count."""
        s = self.settings
        view = self.view
        cells = air_scalar(self.bake, frame, view, t_max=s.t_max, absorption=s.absorption)
        image = resample(cells, self.bake, view) if cells is not None else np.zeros((view.height, view.width))
        count = 0
        if frame in self._archive_frames:
            names = ["P", "widths"] + (["temperature"] if "temperature" in self.archive.attributes else [])
            embers = self.archive.read_frame(frame, names=names, sim_axes=True)
            count = len(embers["P"])
            if count:
                x, y = ember_pixels(np.asarray(embers["P"], np.float64), view)
                radius = 0.5 * np.asarray(embers["widths"], np.float64) * view.ppm
                if "temperature" in embers:
                    ta = self.bake.ambient_temperature
                    value = np.clip((np.asarray(embers["temperature"], np.float64) - ta) / (s.t_max - ta),
                                    0.15, 1.0)
                else:
                    value = np.full(count, 0.7)
                splat_embers(image, x, y, np.maximum(radius, s.min_ember_px), value)
        return image, count

    def indexed(self, frame: int) -> np.ndarray:
        image, count = self.scalar(frame)
        indices = np.round(np.clip(image, 0.0, 1.0) * (RAMP - 1)).astype(np.uint8)
        t = self.bake.times.get(frame, 0.0)
        lines = [f"frame {frame}", f"t {t:.2f} s", f"embers {count}", self.bake.name]
        mask = overlay(self.view, lines)
        indices[mask] = WHITE
        return indices


@dataclass
class PreviewResult:
    path: str
    kind: str           # "gif", "mp4", "png", "frames"
    frames: list[int]
    width: int
    height: int
    seconds: float


def _output_kind(output: str) -> str:
    lower = output.lower()
    if lower.endswith(".gif"):
        return "gif"
    if lower.endswith(".mp4"):
        return "mp4"
    if lower.endswith(".png"):
        return "png"
    if os.path.splitext(lower)[1] and not output.endswith(("/", os.sep)) and not os.path.isdir(output):
        raise SceneError(f"-o {output}: write .gif, .mp4, .png (one frame) or a directory (frames/)")
    return "frames"


def render_preview(bake_dir, output, *, frames: tuple[int, int] | None = None, settings: PreviewSettings | None
                   = None, progress=None) -> PreviewResult:
    """Render the bake in ``bake_dir`` to ``output``: an animated ``.gif``, an ``.mp4`` (ffmpeg), a ``.png``
    (the last frame of the range) or a directory of ``<name>.<frame>.png`` files."""
    started = _time.perf_counter()
    settings = settings or PreviewSettings()
    output = os.fspath(output)
    kind = _output_kind(output)
    bake = open_bake(bake_dir)
    chosen = [f for f in bake.frames if frames is None or frames[0] <= f <= frames[1]]
    if not chosen:
        raise SceneError(f"--frames: the bake holds frames {bake.frames[0]}..{bake.frames[-1]}, none in "
                         f"{frames[0]}..{frames[1]}")
    if kind == "png":
        chosen = chosen[-1:]
    renderer = FrameRenderer(bake, settings)
    view = renderer.view
    writer = None
    try:
        if kind == "frames":
            Path(output).mkdir(parents=True, exist_ok=True)
        else:
            parent = Path(output).resolve().parent
            if not parent.is_dir():
                raise CacheError(f"-o {output}: the directory {parent} does not exist")
        if kind == "gif":
            writer = images.GifWriter(output, view.width, view.height, renderer.palette, bake.fps)
        elif kind == "mp4":
            writer = images.Mp4Writer(output, view.width, view.height, bake.fps)
        for n, frame in enumerate(chosen):
            indices = renderer.indexed(frame)
            if kind == "gif":
                writer.add(indices)
            elif kind == "mp4":
                writer.add(renderer.palette[indices])
            elif kind == "png":
                images.write_png(output, indices, renderer.palette)
            else:
                images.write_png(os.path.join(output, f"{bake.name}.{frame:04d}.png"), indices, renderer.palette)
            if progress is not None:
                progress(n + 1, len(chosen), frame)
    finally:
        if writer is not None:
            writer.close()
        renderer.close()
    return PreviewResult(output, kind, chosen, view.width, view.height, _time.perf_counter() - started)
