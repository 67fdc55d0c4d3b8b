"""`ember-bake preview`: the image files read back through Pillow, and rendered frames that show the fire
where the bake is hot and the embers where the archive puts them."""
import time

import numpy as np
import pytest

from ember_bake.cli import main
from ember_bake.dcc import images, preview
from ember_bake.dcc.bakedir import open_bake
from ember_bake.errors import SceneError
from ember_bake.io.points import EmberArchiveReader


def test_palette_is_a_blackbody_ramp_from_black_to_bright():
    palette = preview.blackbody_palette().astype(int)
    ramp = palette[:preview.RAMP]
    assert tuple(ramp[0]) == (0, 0, 0)
    luma = ramp @ np.array([2126, 7152, 722])
    assert np.all(np.diff(luma) >= 0), "brightness must not decrease along the map"
    assert ramp[-1, 0] == 255 and ramp[-1, 1] >= 190 and ramp[-1, 2] > 100, "the top is yellow-white"
    mid = ramp[preview.RAMP // 3]
    assert mid[0] > 2 * mid[1] > 0 and mid[2] < mid[1], "the low end is red, then orange"
    assert tuple(palette[preview.WHITE]) == (255, 255, 255)


@pytest.mark.parametrize("shape", [(7, 5), (64, 96)])
def test_png_round_trips_indexed_and_rgb(tmp_path, shape):
    rng = np.random.default_rng(1)
    palette = rng.integers(0, 256, (256, 3), dtype=np.uint8)
    indices = rng.integers(0, 256, shape, dtype=np.uint8)
    images.write_png(tmp_path / "i.png", indices, palette)
    assert np.array_equal(images.read_png(tmp_path / "i.png"), palette[indices])
    rgb = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    images.write_png(tmp_path / "c.png", rgb)
    assert np.array_equal(images.read_png(tmp_path / "c.png"), rgb)


def test_gif_round_trips_every_frame_with_its_duration(tmp_path):
    """Noise, flat frames and runs, on a full 256-colour palette; each frame shows for 1/fps (in hundredths)."""
    rng = np.random.default_rng(2)
    palette = rng.integers(0, 256, (256, 3), dtype=np.uint8)
    frames = [rng.integers(0, 256, (120, 160), dtype=np.uint8),
              np.zeros((120, 160), np.uint8),
              np.repeat(np.arange(160, dtype=np.uint8)[None] % 7, 120, axis=0),
              np.array([[5]], np.uint8).repeat(120, 0).repeat(160, 1)]
    writer = images.GifWriter(tmp_path / "a.gif", 160, 120, palette, fps=24)
    for frame in frames:
        writer.add(frame)
    writer.close()
    decoded = images.read_gif(tmp_path / "a.gif")
    assert len(decoded) == len(frames)
    for got, want in zip(decoded, frames):
        assert np.array_equal(got, palette[want])
    assert images.gif_durations(tmp_path / "a.gif") == [40] * len(frames)  # 1/24 s, rounded to 4 hundredths
    writer = images.GifWriter(tmp_path / "d.gif", 160, 120, palette, fps=24)
    for n, frame in enumerate(frames):
        writer.add(frame, duration_ms=100 * (n + 1))
    writer.close()
    assert images.gif_durations(tmp_path / "d.gif") == [100, 200, 300, 400]


def test_overlay_text_is_drawn_in_pillows_default_font():
    mask = np.zeros((40, 200), bool)
    images.stamp(mask, "frame 1001", 4, 4, 11)
    rows, columns = np.nonzero(mask)
    assert rows.min() >= 4 and rows.max() < 4 + 14 and columns.min() >= 4 and 30 < columns.max() < 120
    other = np.zeros_like(mask)
    images.stamp(other, "frame 1002", 4, 4, 11)
    assert not np.array_equal(mask, other)


def _hot_pixels(rgb):
    return rgb.astype(int).sum(axis=2)


def test_2d_frames_show_the_plume_and_the_embers(bake2d, tmp_path):
    result = preview.render_preview(bake2d, tmp_path / "frames")
    bake = open_bake(bake2d)
    assert result.frames == bake.frames and result.kind == "frames"
    files = sorted((tmp_path / "frames").glob("*.png"))
    assert len(files) == len(bake.frames)
    renderer = preview.FrameRenderer(bake, preview.PreviewSettings())
    view = renderer.view
    last = bake.frames[-1]
    rgb = images.read_png(files[-1])
    assert rgb.shape == (view.height, view.width, 3)
    # the fire: the source box is 0.5 m wide on the ground at x = 0; its pixels are lit
    x = int((0.0 - view.h0) * view.ppm)
    y = int((view.v0 + view.height_m - 0.05) * view.ppm)
    assert _hot_pixels(rgb)[y - 3:y + 3, x - 3:x + 3].mean() > 120, "the plume's base is dark"
    # away from the plume and the overlay: black
    assert _hot_pixels(rgb)[view.height // 2:view.height - 40, :view.width // 6].max() == 0
    # each ember's pixel is at least as bright as its temperature's colour (the map's value, minus the glow)
    with EmberArchiveReader(bake.archive_path) as archive:
        embers = archive.read_frame(last, sim_axes=True)
    assert len(embers["P"]) > 0
    ex, ey = preview.ember_pixels(embers["P"].astype(float), view)
    s = np.clip((embers["temperature"] - 300.0) / 1200.0, 0.15, 1.0)
    expected = preview.blackbody_palette()[np.round(s * (preview.RAMP - 1)).astype(int)].astype(int).sum(1)
    got = _hot_pixels(rgb)[ey.astype(int).clip(0, view.height - 1), ex.astype(int).clip(0, view.width - 1)]
    assert np.all(got >= expected - 3), (got, expected)
    # the frame counter is written (white pixels in the top-left corner) and differs frame to frame
    first = images.read_png(files[0])
    assert (rgb[:30, :150] == 255).all(axis=2).sum() > 50
    assert not np.array_equal(first[:30, :150], rgb[:30, :150])


def test_gif_holds_the_same_frames_as_the_pngs(bake2d, tmp_path):
    preview.render_preview(bake2d, tmp_path / "p.gif")
    preview.render_preview(bake2d, tmp_path / "frames/")
    frames = images.read_gif(tmp_path / "p.gif")
    pngs = sorted((tmp_path / "frames").glob("*.png"))
    assert len(frames) == len(pngs) == len(open_bake(bake2d).frames)
    for gif_frame, png in zip(frames, pngs):
        assert np.array_equal(gif_frame, images.read_png(png))


@pytest.mark.parametrize("view", ["front", "side"])
def test_3d_views_integrate_the_plume_and_place_embers(bake3d_z, tmp_path, view):
    """A z-up 3D bake (Blender profile) reads back in simulation axes; side view has -z to the right."""
    bake = open_bake(bake3d_z)
    assert bake.up_axis == "z" and bake.dimension == 3
    settings = preview.PreviewSettings(view=view)
    renderer = preview.FrameRenderer(bake, settings)
    frame = bake.frames[-1]
    image, count = renderer.scalar(frame)
    assert count == len(renderer.archive.read_frame(frame)["P"]) > 0
    v = renderer.view
    x = int((0.0 - v.h0) * v.ppm)
    y = int((v.v0 + v.height_m - 0.05) * v.ppm)
    assert image[y - 2:y + 2, x - 2:x + 2].mean() > 0.15, "the fire over the source is not lit"
    assert image[:v.height // 3].max() < 0.05, "hot air far above the fire"
    embers = renderer.archive.read_frame(frame, sim_axes=True)
    ex, ey = preview.ember_pixels(embers["P"].astype(float), v)
    inside = (ex >= 0) & (ex < v.width) & (ey >= 0) & (ey < v.height)
    assert image[ey[inside].astype(int), ex[inside].astype(int)].min() >= 0.15
    if view == "side":
        assert np.allclose(ex, (-embers["P"][:, 2] - v.h0) * v.ppm)
    renderer.close()
    result = preview.render_preview(bake3d_z, tmp_path / f"{view}.png", settings=settings)
    assert result.frames == [frame]


def test_integration_is_an_emission_absorption_sum():
    """A uniform slab of temperature T and thickness L shows (Ta^4 + (1 - e^(-k w L))(T^4 - Ta^4))^¼ with
    w = (T - Ta)/(Tmax - Ta); the ambient air in front of and behind it changes nothing."""
    class FakeBake:
        dimension, voxel_size, ambient_temperature = 3, 0.1, 300.0
    values = np.full((4, 5, 6), 300.0)
    values[:, :, 1:4] = 1000.0  # 3 voxels deep along z
    import ember_bake.dcc.preview as p
    original = p.read_scalar_grid
    p.read_scalar_grid = lambda path, name, bake: values
    try:
        fake = FakeBake()
        fake.grid_names, fake.vdb_paths = ["temperature"], {1: "x"}
        view = p.View("front", 0, 0, 1, 1, 1, 1, 1)
        s = p.air_scalar(fake, 1, view, t_max=1500.0, absorption=2.0)
    finally:
        p.read_scalar_grid = original
    w = 700.0 / 1200.0
    apparent = (300.0 ** 4 + (1 - np.exp(-2.0 * w * 0.3)) * (1000.0 ** 4 - 300.0 ** 4)) ** 0.25
    assert s.shape == (4, 5)
    assert np.allclose(s, (apparent - 300.0) / 1200.0)


def test_mp4_is_an_h264_video_of_every_frame(bake2d, tmp_path, capsys):
    """ffmpeg comes with `make` (tools/ensure-system.sh); ffprobe, its own reader, checks the video."""
    import json
    import subprocess

    out = tmp_path / "p.mp4"
    with pytest.raises(SystemExit) as done:
        main(["preview", str(bake2d), "-o", str(out), "--height", "120"])
    assert done.value.code == 0, capsys.readouterr().err
    probe = json.loads(subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=codec_name,height,nb_read_frames",
         "-of", "json", str(out)], capture_output=True, text=True, check=True).stdout)["streams"][0]
    frames = len(open_bake(bake2d).frames)
    assert probe["codec_name"] == "h264" and int(probe["nb_read_frames"]) == frames
    assert abs(int(probe["height"]) - 120) <= 1  # even sizes for the encoder


def test_mp4_without_ffmpeg_is_refused_with_a_message(bake2d, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(images, "ffmpeg_path", lambda: None)
    with pytest.raises(SystemExit) as done:
        main(["preview", str(bake2d), "-o", str(tmp_path / "p.mp4")])
    err = capsys.readouterr().err
    assert done.value.code == 2 and "needs ffmpeg" in err and "Traceback" not in err


def test_cli_preview_and_bad_outputs(bake2d, tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        main(["preview", str(bake2d), "-o", str(tmp_path / "p.gif"), "--frames", "1003-1005"])
    out = capsys.readouterr().out
    assert done.value.code == 0 and "3 frames" in out
    assert len(images.read_gif(tmp_path / "p.gif")) == 3
    with pytest.raises(SystemExit) as done:
        main(["preview", str(bake2d), "-o", str(tmp_path / "p.jpg")])
    assert done.value.code == 2 and "write .gif" in capsys.readouterr().err
    with pytest.raises(SystemExit) as done:
        main(["preview", str(tmp_path), "-o", str(tmp_path / "p.gif")])
    assert done.value.code == 3 and "no manifest.json" in capsys.readouterr().err
    with pytest.raises(SceneError, match="only the front view"):
        preview.render_preview(bake2d, tmp_path / "s.png", settings=preview.PreviewSettings(view="side"))


def test_preview_speed_100_frames_in_seconds(bake2d, tmp_path):
    """Timing (not physics): a frame of a 480-px preview takes well under 50 ms, so 100 frames take seconds."""
    bake = open_bake(bake2d)
    renderer = preview.FrameRenderer(bake, preview.PreviewSettings())
    writer = images.GifWriter(tmp_path / "t.gif", renderer.view.width, renderer.view.height, renderer.palette, 24)
    renderer.indexed(bake.frames[0])
    writer.add(renderer.indexed(bake.frames[0]))
    started = time.perf_counter()
    for n in range(100):
        writer.add(renderer.indexed(bake.frames[n % len(bake.frames)]))
    elapsed = time.perf_counter() - started
    writer.close()
    renderer.close()
    assert elapsed < 10.0, f"100 preview frames took {elapsed:.1f} s"
