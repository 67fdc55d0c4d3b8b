"""How much memory a bake of a scene needs, estimated from the scene alone (nothing is allocated).

``ember-bake validate`` prints the estimate; the baker compares it with the memory available before it builds
a solver, so a scene that cannot fit (a 3D ``domain.resolution: 4096``) is refused with exit 2 and what to lower,
not killed by the allocator or the OOM killer halfway.

The per-item sizes are upper bounds measured on bakes (``docs/reliability.md``): the air grid holds about
175-200 bytes per cell (MAC velocities, temperature, pressure, five scratch arrays, the multigrid hierarchy,
the output fields and the volume being written), taken as :data:`GRID_BYTES_PER_CELL`; an ember holds 138 bytes
in the solver, with room for the arrays doubling as they grow and the frame's output copies; an SPH particle
its state and a row of the neighbour table. The ember and particle counts are upper bounds too: every ember
born over the bake still alive (capped by ``embers.max_count``); every particle emitted over ``flame.max_age``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from ember_bake.scene.curves import peak
from ember_bake.scene.sections.flame_sph import emitted_fuel_fraction

GRID_BYTES_PER_CELL = 256
EMBER_BYTES = 400
FLAME_PARTICLE_BYTES = 1024
# Python, numpy, numba, h5py, OpenVDB and the compiled kernels (a 32^3 bake peaks at about 280 MB).
BASE_BYTES = 320 * 1024 ** 2


@dataclass(frozen=True)
class MemoryEstimate:
    grid_cells: int
    embers: int
    flame_particles: int

    @property
    def grid_bytes(self) -> int:
        return self.grid_cells * GRID_BYTES_PER_CELL

    @property
    def ember_bytes(self) -> int:
        return self.embers * EMBER_BYTES

    @property
    def flame_bytes(self) -> int:
        return self.flame_particles * FLAME_PARTICLE_BYTES

    @property
    def total_bytes(self) -> int:
        return BASE_BYTES + self.grid_bytes + self.ember_bytes + self.flame_bytes

    def lines(self) -> list:
        return [f"memory estimate: {format_bytes(self.total_bytes)} at most",
                f"  air grid: {self.grid_cells:,} cells x {GRID_BYTES_PER_CELL} B = {format_bytes(self.grid_bytes)}",
                f"  embers: up to {self.embers:,} x {EMBER_BYTES} B = {format_bytes(self.ember_bytes)}",
                f"  flame particles: up to {self.flame_particles:,} x {FLAME_PARTICLE_BYTES} B = "
                f"{format_bytes(self.flame_bytes)}",
                f"  libraries and kernels: {format_bytes(BASE_BYTES)}"]


def format_bytes(count: float) -> str:
    for unit, size in (("TiB", 1024 ** 4), ("GiB", 1024 ** 3), ("MiB", 1024 ** 2), ("KiB", 1024)):
        if count >= size:
            return f"{count / size:.3g} {unit}"
    return f"{int(count)} B"


def _cap(value: float, limit: int) -> int:
    return int(min(float(limit), math.ceil(value))) if math.isfinite(value) else int(limit)


def estimate(scene, last_frame: int | None = None) -> MemoryEstimate:
    """The estimate for baking ``scene`` up to ``last_frame`` (default ``scene.frame_end``)."""
    last = scene.scene.frame_end if last_frame is None else last_frame
    preroll = scene.preroll_time  # simulated before frame_start: scene time -preroll..0
    written = max(0.0, (last - scene.scene.frame_start + 1) / scene.fps)  # s of scene time after the pre-roll
    duration = written + preroll  # s simulated
    cells = scene.grid.cell_count if scene.air.model == "grid" else 0

    embers = 0
    if scene.embers.model != "none":
        birth = scene.embers.birth
        start = -preroll if birth.start is None else birth.start
        end = written if birth.end is None else min(written, birth.end)
        rate = peak(birth.rate)  # a keyed rate: its largest (a bound)
        born = rate * max(0.0, end - start) * 1.1 + 10.0 * math.sqrt(rate * duration + 1.0)
        embers = _cap(born + len(scene.embers.explicit), scene.embers.max_count)

    particles = 0
    flame = scene.flame
    if flame.model == "sph":
        heat = sum(max(peak(source.heat_release_rate), 0.0) for source in flame.sources)  # W (keyed: the peak)
        emission_t = flame.emission_temperature or flame.ignition_temperature
        density = flame.gas_density * (scene.domain.ambient_temperature / max(emission_t, 1.0)
                                       if flame.thermal_expansion else 1.0)
        particle_mass = density * flame.particle_spacing ** scene.dimension  # kg (per m of depth in 2D)
        fuel_fraction = emitted_fuel_fraction(flame.reaction, flame.stoichiometric_ratio)
        per_second = heat / flame.heat_of_combustion / fuel_fraction / particle_mass
        particles = _cap(per_second * min(duration, flame.max_age) * 1.1 + 100.0, 2 ** 62)
    return MemoryEstimate(grid_cells=int(cells), embers=int(embers), flame_particles=int(particles))


def available_bytes() -> tuple[int | None, str]:
    """Memory this process may still use and where that number comes from: the smaller of the system's
    ``MemAvailable`` (``/proc/meminfo``, else ``sysconf(SC_AVPHYS_PAGES)``) and a cgroup v2 limit's headroom
    (a container or a farm slot). ``(None, reason)`` when nothing says."""
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append((int(line.split()[1]) * 1024, "MemAvailable in /proc/meminfo"))
                break
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            found.append((os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "sysconf(SC_AVPHYS_PAGES)"))
        except (ValueError, OSError, AttributeError):
            pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            found.append((max(0, int(limit) - used), "the cgroup's memory.max"))
    except (OSError, ValueError):
        pass
    if not found:
        return None, "no /proc/meminfo, sysconf or cgroup limit"
    return min(found)


def peak_resident_bytes() -> int:
    """Peak resident memory of this process so far (bytes): ``VmHWM`` of ``/proc/self/status``, the high-water
    mark of this program's own memory, where Linux has it; else ``getrusage``'s ``ru_maxrss``. The latter is
    not this program's alone on Linux: exec keeps the high-water mark of the forked parent's copy, so a bake
    started by a 1 GB process (pytest, a farm worker) reports 1 GB whatever it used (measured: 1.15 GB for a
    14 000-cell bake under the test suite)."""
    import resource

    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def check_fits(scene, last_frame: int | None = None, *, available: int | None = None, source: str = "") -> None:
    """SceneError (exit 2) with the estimate and what to lower when the bake cannot fit in memory."""
    from ember_bake.errors import SceneError

    if available is None:
        available, source = available_bytes()
        if available is None:
            return
    needed = estimate(scene, last_frame)
    if needed.total_bytes - min(BASE_BYTES, peak_resident_bytes()) <= available:  # what this process holds already
        return
    hints = []
    room = available - BASE_BYTES - needed.ember_bytes - needed.flame_bytes
    if needed.grid_bytes > 0.25 * needed.total_bytes:
        resolution = scene.domain.resolution
        fits = int(resolution * (max(room, 0) / needed.grid_bytes) ** (1.0 / scene.dimension)) if room > 0 else 0
        hints.append(f"lower domain.resolution (now {resolution}; memory grows as its {scene.dimension}"
                     f"{'nd' if scene.dimension == 2 else 'rd'} power" + (f", at most about {fits} fits)" if fits
                                                                         else ")"))
    if needed.ember_bytes > 0.25 * needed.total_bytes:
        hints.append(f"lower embers.max_count (now {scene.embers.max_count}) or embers.birth.rate")
    if needed.flame_bytes > 0.25 * needed.total_bytes:
        hints.append("raise flame.particle_spacing or lower flame.max_age")
    raise SceneError("the bake needs more memory than is available: " + "; ".join(needed.lines()[:1]) + ", but "
                     f"{format_bytes(available)} is available ({source})\n" + "\n".join(needed.lines()[1:])
                     + "\n" + ("; ".join(hints) or "free memory or bake on a larger machine"))
