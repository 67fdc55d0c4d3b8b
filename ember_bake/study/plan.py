"""The settings of a study: the quality presets, one-at-a-time variations along ``--vary`` axes (parsed by
the wedge command's own parser, ``ember_bake.farm.plan.parse_vary``), and a reference finer than all of
them.

A ``--vary`` axis changes one key from the base setting (``--quality``, default production) and leaves
the rest alone, so the error along it isolates that key (what a convergence order needs); axes are not
crossed. Every setting keeps the scene's seed: the comparison is of like with like (docs/embers.md,
births in continuous time).

The reference is the ``reference`` preset pushed past the finest studied value of each refinable key:
``domain.resolution`` × ``REFERENCE_REFINEMENT`` (rounded to an even count), ``embers.dt`` halved,
``air.pressure_tolerance`` / 10, MacCormack advection and the second-order ember integrator. ``--reference-set``
overrides win over all of that (e.g. to keep a 3D reference affordable). Studies bake without a pre-roll
(``scene.preroll=0``: they measure from ignition) unless ``--set`` gives one.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from ember_bake.errors import SceneError
from ember_bake.farm.plan import Variation, parse_vary
from ember_bake.scene.presets import PRESETS

QUALITIES = tuple(PRESETS)  # preview, production, reference (scene/presets.py)
REFERENCE_REFINEMENT = 1.5
REFERENCE_NAME = "reference-fine"
STUDY_PREROLL = "scene.preroll=0"
#: How a varied key maps to a step size for convergence orders (None: not a refinement axis).
STEP_OF = {
    "domain.resolution": lambda value, scene: max(scene.domain.size) / float(value),  # dx (m)
    "embers.dt": lambda value, scene: float(value),
    "air.pressure_tolerance": lambda value, scene: float(value),
    "air.cfl": lambda value, scene: float(value),
}


@dataclass
class Setting:
    """One bake of the study: a name (its directory), what it varies, and the overrides that make it."""

    name: str
    axis: str  # "quality", a dotted key, or "reference"
    value: str
    quality: str
    overrides: list
    scene: object = field(default=None, repr=False)

    @property
    def label(self) -> str:
        return self.value if self.axis in ("quality", "reference") else f"{self.axis}={self.value}"


def _clean(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "", str(text).replace(" ", "")) or "x"


def frame_overrides(scene, *, seconds: float | None, frames) -> tuple[list, tuple]:
    """``--seconds`` / ``--frames FIRST-LAST`` as ``scene.frame_end`` overrides and the frame range baked."""
    start = scene.scene.frame_start
    if frames is not None and seconds is not None:
        raise SceneError("--frames and --seconds both given; choose one")
    if seconds is not None:
        if not seconds > 0:
            raise SceneError(f"--seconds {seconds}: must be positive")
        last = start + max(1, math.ceil(seconds * scene.fps - 1e-9)) - 1
        first = start
    elif frames is not None:
        first, last = frames
    else:
        first, last = start, scene.scene.frame_end
    if first < start:
        raise SceneError(f"--frames {first}-{last}: the scene starts at frame {start}")
    return [f"scene.frame_end={last}"], (first, last)


def plan_study(scene_path, *, varies=(), qualities=QUALITIES, base_quality: str = "production",
               overrides=(), reference_overrides=(), seconds=None, frames=None) -> tuple[list, Setting, tuple]:
    """Resolve every setting; returns (settings, the reference setting, (first, last) frame)."""
    from ember_bake.scene import load_scene

    for quality in list(qualities) + [base_quality]:
        if quality not in QUALITIES:
            raise SceneError(f"study: unknown quality {quality!r} (choices: {', '.join(QUALITIES)})")
    # A study measures from ignition (the ember histories and plume windows of docs/accuracy.md): no pre-roll,
    # unless the study's own --set gives one.
    overrides = [STUDY_PREROLL, *overrides]
    base_scene = load_scene(scene_path, overrides=list(overrides))
    extra, frame_range = frame_overrides(base_scene, seconds=seconds, frames=frames)
    common = list(overrides) + extra
    variations = [v if isinstance(v, Variation) else parse_vary(v) for v in varies]
    keys = [v.key for v in variations]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise SceneError(f"--vary {twice[0]} is given twice; list all its values in one --vary")

    settings = []

    def add(name, axis, value, quality, more):
        try:
            scene = load_scene(scene_path, overrides=common + more, quality=quality)
        except SceneError as error:
            raise SceneError(f"study setting {name}: {error}", error.problems) from None
        settings.append(Setting(name=name, axis=axis, value=str(value), quality=quality,
                                overrides=common + more + [f"scene.quality={quality}"], scene=scene))

    for quality in qualities:
        add(f"quality-{quality}", "quality", quality, quality, [])
    for variation in variations:
        if variation.key == "scene.seed":
            raise SceneError("--vary scene.seed: a study compares like with like at one seed; use "
                             "`ember-bake wedge` for seed variations")
        leaf = variation.key.rsplit(".", 1)[-1]
        for value in variation.values:
            add(f"{leaf}-{_clean(value)}", variation.key, value, base_quality, [f"{variation.key}={value}"])
    if not settings:
        raise SceneError("study: nothing to bake (give --quality presets or --vary axes)")

    reference = _reference_setting(scene_path, settings, common, list(reference_overrides))
    return settings, reference, frame_range


def _reference_setting(scene_path, settings, common, reference_overrides) -> Setting:
    from ember_bake.scene import load_scene

    resolution = max(s.scene.domain.resolution for s in settings)
    dt = min(s.scene.embers.dt for s in settings)
    tolerance = min(s.scene.air.pressure_tolerance for s in settings)
    finest = max(resolution, load_scene(scene_path, overrides=common, quality="reference").domain.resolution)
    fine_resolution = int(2 * round(REFERENCE_REFINEMENT * finest / 2))
    derived = [f"domain.resolution={fine_resolution}", f"embers.dt={dt / 2:.6g}",
               f"air.pressure_tolerance={max(tolerance / 10, 1e-9):.3g}", "air.advection=maccormack",
               "embers.scheme=adaptive"]
    more = derived + reference_overrides
    try:
        scene = load_scene(scene_path, overrides=common + more, quality="reference")
    except SceneError as error:
        raise SceneError(f"study reference: {error}", error.problems) from None
    return Setting(name=REFERENCE_NAME, axis="reference", value="finer than every setting",
                   quality="reference", overrides=common + more + ["scene.quality=reference"], scene=scene)


def step_size(setting: Setting) -> float | None:
    """The refinement step a setting stands for along its axis (None when the axis is not one)."""
    rule = STEP_OF.get(setting.axis)
    return None if rule is None else rule(setting.value, setting.scene)
