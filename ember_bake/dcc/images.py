"""Image files: indexed or RGB PNG and animated GIF through Pillow, MP4 through an ``ffmpeg`` on PATH when
there is one, and text through Pillow's ``ImageDraw`` with its default font.

Images are ``(height, width)`` uint8 palette indices with a ``(256, 3)`` uint8 palette, or ``(height, width,
3)`` uint8 RGB; row 0 is the top.
"""
from __future__ import annotations

import io
import os
import shutil
import subprocess
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont, ImageSequence

from ember_bake.errors import SceneError

# ---------------------------------------------------------------------------------------------------- PNG


def _pil_image(image: np.ndarray, palette: np.ndarray | None = None) -> Image.Image:
    """A Pillow image of (H, W) indices with ``palette`` (mode P) or of (H, W, 3) RGB (mode RGB)."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim == 2:
        if palette is None:
            raise ValueError("an indexed image needs a palette")
        pil = Image.frombytes("P", (image.shape[1], image.shape[0]), image.tobytes())
        colours = np.zeros((256, 3), np.uint8)
        given = np.asarray(palette, np.uint8).reshape(-1, 3)[:256]
        colours[:len(given)] = given
        pil.putpalette(colours.tobytes(), rawmode="RGB")
        return pil
    if image.ndim == 3 and image.shape[2] == 3:
        return Image.frombytes("RGB", (image.shape[1], image.shape[0]), image.tobytes())
    raise ValueError(f"expected (H, W) indices or (H, W, 3) RGB, got {image.shape}")


def png_bytes(image: np.ndarray, palette: np.ndarray | None = None, *, level: int = 6) -> bytes:
    """A PNG file's bytes: ``image`` (H, W) indices with ``palette`` (indexed colour) or (H, W, 3) RGB."""
    buffer = io.BytesIO()
    _pil_image(image, palette).save(buffer, format="PNG", compress_level=int(level))
    return buffer.getvalue()


def write_png(path, image: np.ndarray, palette: np.ndarray | None = None) -> str:
    path = os.fspath(path)
    with open(path, "wb") as handle:
        handle.write(png_bytes(image, palette))
    return path


def read_png(path) -> np.ndarray:
    """A PNG file (any kind Pillow reads) as (H, W, 3) uint8 RGB."""
    with Image.open(os.fspath(path)) as pil:
        if pil.format != "PNG":
            raise ValueError(f"{path}: not a PNG file")
        return np.asarray(pil.convert("RGB"), dtype=np.uint8).copy()

# ---------------------------------------------------------------------------------------------------- GIF


class GifWriter:
    """An animated GIF of indexed frames on one 256-colour palette, looping forever; each frame shows for
    ``1/fps`` seconds (GIF counts hundredths: at least 2, as browsers floor 1 to 10) unless ``add`` is given
    its own ``duration_ms``. Pillow writes the file at :meth:`close`, so the frames are kept until then
    (one byte a pixel)."""

    def __init__(self, path, width: int, height: int, palette: np.ndarray, fps: float):
        self.path = os.fspath(path)
        self.width, self.height = int(width), int(height)
        self.delay = max(2, int(round(100.0 / float(fps))))  # hundredths of a second
        self.palette = np.asarray(palette, np.uint8)
        self._frames: list[Image.Image] = []
        self._durations: list[int] = []
        open(self.path, "wb").close()  # fail now, not after the last frame, where the path cannot be written

    def add(self, indices: np.ndarray, duration_ms: float | None = None) -> None:
        if indices.shape != (self.height, self.width):
            raise ValueError(f"frame is {indices.shape}, the GIF {(self.height, self.width)}")
        self._frames.append(_pil_image(indices, self.palette))
        self._durations.append(int(round(duration_ms)) if duration_ms is not None else 10 * self.delay)

    def close(self) -> None:
        if self._frames:
            first, *rest = self._frames
            first.save(self.path, format="GIF", save_all=True, append_images=rest, duration=self._durations,
                       loop=0, disposal=1, optimize=False)
        self._frames, self._durations = [], []


def read_gif(path) -> list[np.ndarray]:
    """The frames of a GIF as (H, W, 3) RGB, each composed as a viewer shows it."""
    with Image.open(os.fspath(path)) as pil:
        if pil.format != "GIF":
            raise ValueError(f"{path}: not a GIF")
        return [np.asarray(frame.convert("RGB"), dtype=np.uint8).copy() for frame in ImageSequence.Iterator(pil)]


def gif_durations(path) -> list[int]:
    """Each frame's display time in milliseconds, as stored in the GIF."""
    with Image.open(os.fspath(path)) as pil:
        return [int(frame.info.get("duration", 0)) for frame in ImageSequence.Iterator(pil)]

# ---------------------------------------------------------------------------------------------------- text


@lru_cache(maxsize=None)
def font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's default font at ``size`` pixels (its built-in bitmap font where Pillow lacks FreeType)."""
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError, OSError):  # Pillow < 10.1 or no FreeType: one fixed size
        return ImageFont.load_default()


def stamp(mask_image: np.ndarray, text: str, x: int, y: int, size: int = 11) -> None:
    """Set the boolean ``mask_image`` True where ``text`` is drawn (not anti-aliased) with its top-left corner at
    pixel (x, y), ``size`` pixels high; clipped at the edges."""
    height, width = mask_image.shape
    canvas = Image.new("1", (width, height), 0)
    draw = ImageDraw.Draw(canvas)
    draw.fontmode = "1"
    draw.text((int(x), int(y)), text, fill=1, font=font(int(size)))
    mask_image |= np.asarray(canvas, dtype=bool)

# ---------------------------------------------------------------------------------------------------- MP4


def ffmpeg_path() -> str | None:
    return shutil.which("ffmpeg")


class Mp4Writer:
    """H.264 MP4 through ``ffmpeg`` (raw RGB frames on its standard input). Refuses without ffmpeg."""

    def __init__(self, path, width: int, height: int, fps: float):
        ffmpeg = ffmpeg_path()
        if ffmpeg is None:
            raise SceneError(
                f"{path}: writing .mp4 needs ffmpeg on PATH, and there is none (apt-get install ffmpeg); "
                "write a .gif or a directory of PNG frames instead (-o preview.gif, -o frames/)")
        self.path = os.fspath(path)
        self._process = subprocess.Popen(
            [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}",
             "-r", f"{float(fps):g}", "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18",
             "-movflags", "+faststart", self.path], stdin=subprocess.PIPE)

    def add(self, rgb: np.ndarray) -> None:
        self._process.stdin.write(np.ascontiguousarray(rgb, np.uint8).tobytes())

    def close(self) -> None:
        if self._process is not None:
            self._process.stdin.close()
            code = self._process.wait()
            self._process = None
            if code:
                raise SceneError(f"{self.path}: ffmpeg failed (exit {code})")
