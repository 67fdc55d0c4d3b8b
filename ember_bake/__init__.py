"""ember-bake: a baker for fire with flying embers (Yoshida & Fujishiro), 2D and 3D.

Importing the package prefers numba's OpenMP threading layer: with Debian's libtbb present numba picks
tbb, whose parallel-loop launch costs ~190 µs against ~3 µs for omp (docs/facts.md), which dominates
small grids. A value already in the environment wins.
"""
import os

os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp tbb workqueue")

__version__ = "0.1.0"
