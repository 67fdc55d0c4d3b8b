"""Whole bakes of the default scene: the first (numba compiles, cold cache) and a later one (cached)."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _bake(scene: Path, out: Path, cache_dir: Path, extra=(), environ=None) -> float:
    env = dict(os.environ if environ is None else environ, NUMBA_CACHE_DIR=str(cache_dir))
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ember_bake", "bake", str(scene), "--out", str(out), "--overwrite",
                    "--progress", "none", *extra], check=True, env=env, cwd=REPO)
    return time.perf_counter() - started


def run(quick: bool) -> list:
    scene = REPO / "configs" / "campfire2d.yaml"
    extra = ("--frames", "1001-1012") if quick else ()
    frames = 12 if quick else None
    rows = []
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        first = _bake(scene, work / "a", work / "numba-cache", extra)
        later = _bake(scene, work / "b", work / "numba-cache", extra)
        import json

        manifest = json.loads((work / "b" / "manifest.json").read_text())
        frames = len(manifest["frames"])
        params = {"scene": "configs/campfire2d.yaml", "frames": frames}
        rows.append({"name": "bake.default.first", "value": first, "unit": "s", "params": dict(params, cache="cold")})
        rows.append({"name": "bake.default.later", "value": later, "unit": "s", "params": dict(params, cache="warm")})
        rows.append({"name": "bake.default.frames_per_second", "value": frames / later, "unit": "frames/s",
                     "params": params})
        # the flame issue's target: the default campfire at preview quality, with each flame model
        for flame in ("none", "sph"):
            extra_preview = (*extra, "--quality", "preview", "--set", f"flame.model={flame}")
            seconds = _bake(scene, work / f"preview-{flame}", work / "numba-cache", extra_preview)
            seconds = _bake(scene, work / f"preview-{flame}", work / "numba-cache", extra_preview)  # warm
            manifest = json.loads((work / f"preview-{flame}" / "manifest.json").read_text())
            count = len(manifest["frames"])
            rows.append({"name": f"bake.preview.flame_{flame}.frames_per_second", "value": count / seconds,
                         "unit": "frames/s", "params": dict(params, frames=count, quality="preview", flame=flame,
                                                             includes="process start and numba cache load")})
        rows.extend(_flame_cost(work, quick))
        rows.extend(_shared_node(work, quick))
    return rows


def _shares(bake_dir: Path, prefix: str, params: dict) -> list:
    """Issue 17 part 4: each solver's share of the written frames' wall time (the manifest's ``solver_s``),
    and the rest (writing the caches), so the slowest part of a frame is visible."""
    import json

    frames = json.loads((bake_dir / "manifest.json").read_text())["frames"].values()
    wall = sum(entry["wall_s"] for entry in frames)
    spent = {}
    for entry in frames:
        for name, value in entry.get("solver_s", {}).items():
            spent[name] = spent.get(name, 0.0) + value
    spent["writing"] = wall - sum(spent.values())
    share_params = dict(params, of="the written frames' wall time (pre-roll and process start not included)",
                        frames_wall_s=round(wall, 3))
    return [{"name": f"{prefix}.share.{name}", "value": value / wall, "unit": "fraction", "params": share_params}
            for name, value in spent.items()]


def _shared_node(work: Path, quick: bool) -> list:
    """Issue 17's shared farm node: a 60 kW SPH-flame bake (configs/campfire3d.yaml at resolution 64, 12 frames,
    no pre-roll) on the idle machine, then beside as many busy processes as the machine has cores, with the
    choices a farm job could make: two threads spinning (OpenMP's default wait), two threads waiting passively,
    one thread, and ember-bake's default (no --threads: node.py takes the free cores and, on a busy node, the
    passive wait). The default should not lose to one thread."""
    from ember_bake.node import usable_cores

    scene = REPO / "configs" / "campfire3d.yaml"
    extra = ("--frames", "1001-1006" if quick else "1001-1012", "--set", "flame.sources[0].heat_release_rate=60kW",
             "--set", "domain.resolution=64", "--set", "scene.preroll=0")
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_NUM_THREADS", "OMP_WAIT_POLICY")}
    cores = usable_cores()
    cases = {"busy.threads_all_spinning": (("--threads", str(cores)), {}),
             "busy.threads_all_passive": (("--threads", str(cores)), {"OMP_WAIT_POLICY": "PASSIVE"}),
             "busy.one_thread": (("--threads", "1"), {}),
             "busy.default": ((), {})}
    out = work / "shared"
    _bake(scene, out, work / "numba-cache", extra, base)  # compiles
    params = {"scene": "configs/campfire3d.yaml", "heat_release_rate": "60 kW", "resolution": 64,
              "frames": extra[1], "cores": cores, "includes": "process start and numba cache load"}
    rows = [{"name": "bake.shared_node.idle.default", "value": _bake(scene, out, work / "numba-cache", extra, base),
             "unit": "s", "params": dict(params, neighbours=0)}]
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(cores)]
    try:
        time.sleep(1.0)
        for name, (flags, env) in cases.items():
            seconds = _bake(scene, out, work / "numba-cache", (*extra, *flags), dict(base, **env))
            rows.append({"name": f"bake.shared_node.{name}", "value": seconds, "unit": "s",
                         "params": dict(params, neighbours=cores, flags=" ".join(flags) or "(none)", **env)})
    finally:
        for process in busy:
            process.kill()
            process.wait()
    return rows


def _flame_cost(work: Path, quick: bool) -> list:
    """Issue 16's cost target: each default campfire (production, its pre-roll included, so the fire is
    established) with ``flame: sph`` against ``flame: none``, warm numba cache, whole process each: the 2D
    default within 2x, the 3D campfire within 3x."""
    rows = []
    cases = [("2d", "campfire2d.yaml", "1001-1012")] + ([] if quick else [("3d", "campfire3d.yaml", "1001-1012")])
    for dimension, name, frames in cases:
        scene = REPO / "configs" / name
        seconds = {}
        for flame in ("none", "sph"):
            extra = ("--frames", frames, "--set", f"flame.model={flame}")
            _bake(scene, work / f"cost-{dimension}-{flame}", work / "numba-cache", extra)  # compiles
            seconds[flame] = _bake(scene, work / f"cost-{dimension}-{flame}", work / "numba-cache", extra)
            params = {"scene": f"configs/{name}", "frames": frames, "flame": flame, "quality": "production",
                      "includes": "the scene's pre-roll, process start and numba cache load"}
            rows.append({"name": f"bake.campfire{dimension}.flame_{flame}.seconds", "value": seconds[flame],
                         "unit": "s", "params": params})
            rows.extend(_shares(work / f"cost-{dimension}-{flame}", f"bake.campfire{dimension}.flame_{flame}",
                                params))
        rows.append({"name": f"bake.campfire{dimension}.sph_over_none", "value": seconds["sph"] / seconds["none"],
                     "unit": "x", "params": {"scene": f"configs/{name}", "frames": frames,
                                             "target": 2.0 if dimension == "2d" else 3.0}})
    return rows
