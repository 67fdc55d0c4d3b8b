"""What the machine a bake starts on has free, and how many threads the bake takes from it (issue 17 part 5).

A render-farm node is often shared: other bakes, renders or a compositor hold some of its cores. numba's
OpenMP pool then waits for cores it cannot get at every parallel loop (a two-thread loop that shares its cores
with two busy processes spins through its time slices), and one thread can be faster than two. So, unless the
user said (``--threads``, ``NUMBA_NUM_THREADS``, ``OMP_WAIT_POLICY``):

- the bake takes as many threads as the node has cores *free* when it starts: the cores it may run on
  (``os.sched_getaffinity``) less the other processes runnable at that moment (``/proc/loadavg``'s running
  count, less this process; the median of a few looks 10 ms apart, as it jitters), at least one;
- and, when some cores are taken, the OpenMP threads wait *passively* (``OMP_WAIT_POLICY=PASSIVE``: a waiting
  thread sleeps instead of spinning on a core another process needs).

Results do not depend on the thread count (every parallel reduction sums fixed chunks in a fixed order), so
this changes only time; ``make bench`` (rows ``bake.shared_node.*``) measures it.
"""
from __future__ import annotations

import os
import statistics
import time

LOOKS = 5  # looks at /proc/loadavg
LOOK_INTERVAL_S = 0.01


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _runnable_now(path: str = "/proc/loadavg") -> int | None:
    """Processes runnable at this moment, this one included (Linux), or None."""
    try:
        with open(path) as handle:
            return int(handle.read().split()[3].split("/")[0])
    except (OSError, IndexError, ValueError):
        return None


def busy_cores(path: str = "/proc/loadavg", looks: int = LOOKS, interval_s: float = LOOK_INTERVAL_S) -> float:
    """Cores other processes are using now: the median over ``looks`` of the runnable count less this process
    (Linux), else the 1-minute load average (which lags by up to a minute)."""
    counts = []
    for look in range(looks):
        count = _runnable_now(path)
        if count is None:
            break
        counts.append(max(0, count - 1))
        if look + 1 < looks:
            time.sleep(interval_s)
    if counts:
        return float(statistics.median(counts))
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return 0.0


def free_threads(cores: int, busy: float) -> int:
    """Threads for a bake on ``cores`` cores of which ``busy`` are in use: the free ones, at least one."""
    return max(1, min(cores, int(round(cores - busy))))


def choose_threads(environ=os.environ) -> dict:
    """Decide the bake's threads and OpenMP wait policy before numba starts its pool, and write them into
    ``environ`` (``NUMBA_NUM_THREADS`` stays the pool's size; the bake sets numba's active threads to
    ``threads``). A value the user put in the environment wins. Returns what was decided:
    ``{"cores", "busy", "threads", "wait_policy", "chosen_by"}``."""
    cores = usable_cores()
    if environ.get("NUMBA_NUM_THREADS"):
        threads = max(1, int(environ["NUMBA_NUM_THREADS"]))
        busy, chosen_by = None, "NUMBA_NUM_THREADS"
    else:
        busy = busy_cores()
        threads, chosen_by = free_threads(cores, busy), "free cores"
    if "OMP_WAIT_POLICY" not in environ and busy is not None and busy >= 0.5:
        environ["OMP_WAIT_POLICY"] = "PASSIVE"
    return {"cores": cores, "busy": busy, "threads": threads,
            "wait_policy": environ.get("OMP_WAIT_POLICY", "default"), "chosen_by": chosen_by}
