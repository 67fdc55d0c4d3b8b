"""Small bakes shared by the DCC tests (baked once per session, as the CLI does it)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def bake(out: Path, scene: str, frames: str, *extra: str) -> Path:
    reuse = os.environ.get("EMBER_BAKE_DCC_BAKES")  # development: bakes made earlier (DIR/<out name>)
    if reuse:
        return Path(reuse) / out.name
    env = dict(os.environ, NUMBA_THREADING_LAYER="omp")
    # No pre-roll: these tests look at a young fire (the render's "black far above a 0.5 s old fire"), and the
    # configs' 2-2.5 s would be most of their bake time. The prescribed flame (`flame: none`) is lit from the
    # first step, where the shipped SPH flame takes ~1 s to build up: these tests check the importers, the
    # material and the render's mechanics; test_campfire_look.py renders the campfire as shipped. All of the
    # nominal Q heats the air (no radiative fraction), as in the bakes these tests' pictures were checked on.
    command = [sys.executable, "-m", "ember_bake", "bake", str(REPO / "configs" / scene), "--out", str(out),
               "--overwrite", "--quality", "preview", "--frames", frames, "--progress", "none", "--threads", "2",
               "--set", "scene.preroll=0", "--set", "flame.model=none", "--set", "flame.radiative_fraction=0",
               *extra]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="session")
def bake2d(tmp_path_factory) -> Path:
    """The paper's 2D campfire, y up (Houdini profile: grid `vel`), 8 frames."""
    return bake(tmp_path_factory.mktemp("dcc") / "campfire2d", "campfire2d.yaml", "1001-1008")


@pytest.fixture(scope="session")
def bake3d_z(tmp_path_factory) -> Path:
    """The 3D campfire for Blender: z up, grid `velocity`, 12 frames."""
    return bake(tmp_path_factory.mktemp("dcc") / "campfire3d", "campfire3d.yaml", "1001-1012",
                "--set", "scene.up_axis=z", "--set", "output.profile=blender")
