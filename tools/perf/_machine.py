"""Machine facts, load average and result files for the benchmarks and the measuring tools.

benchmarks/column.py and scaling.py (what a user runs) and the development tools beside
this file (lockstep.py, compare_builds.py) share it; everything is read from Linux's /proc.
Results are written to benchmarks/results, where tools/perf/render_performance.py reads
them for docs/performance.md.
"""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RESULTS = ROOT / "benchmarks" / "results"
CACHE = ROOT / "benchmarks" / ".cache"


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            key, _, val = line.partition(":")
            if key.strip() in ("model name", "Hardware", "Processor"):
                return val.strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load() -> list:
    return [round(x, 2) for x in os.getloadavg()]


def git_state() -> dict:
    def git(*a):
        return subprocess.run(["git", *a], cwd=HERE, capture_output=True, text=True).stdout.strip()
    try:
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ":/cpp", ":/python")  # from the top
        return {"commit": git("rev-parse", "--short", "HEAD"), "solver_sources_modified": bool(dirty)}
    except OSError:
        return {}


def machine() -> dict:
    return {
        "hostname": socket.gethostname(),
        "nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu_model(),
        "memory_gib": round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def _busy_seconds() -> float:
    """CPU seconds the whole machine has been busy (all cores), from /proc/stat."""
    with open("/proc/stat") as fh:
        f = [int(x) for x in fh.readline().split()[1:]]
    busy = f[0] + f[1] + f[2] + sum(f[5:8])        # user nice system + irq softirq steal
    return busy / os.sysconf("SC_CLK_TCK")


def _own_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class OtherLoad:
    """``with OtherLoad() as o: ...`` then ``o.cores``: the cores other processes kept busy.

    Machine-wide busy CPU time over the block minus this process's own (and its waited-for
    children's), divided by the wall time. 0 on an idle machine; 1.0 means another
    process took a whole core on average. A better measure of pollution than the load
    average, which lags by a minute and counts this benchmark itself.
    """

    def __enter__(self):
        self._b, self._o, self._t = _busy_seconds(), _own_seconds(), time.monotonic()
        return self

    def __exit__(self, *exc):
        dt = max(time.monotonic() - self._t, 1e-9)
        self.cores = max(0.0, (_busy_seconds() - self._b) - (_own_seconds() - self._o)) / dt
        return False


def other_load(sample: float = 10.0) -> float:
    with OtherLoad() as o:
        time.sleep(sample)
    return o.cores


def wait_for_load(limit: float | None, poll: float = 60.0, give_up: float = 3 * 3600.0,
                  quiet: float | None = None) -> None:
    """Block until the 1-minute load average is below ``limit`` and, if ``quiet`` is given,
    other processes use fewer than ``quiet`` cores over a 10 s sample (None: no wait)."""
    if limit is None and quiet is None:
        return
    t0 = time.time()
    while True:
        la = os.getloadavg()[0]
        if limit is None or la < limit:
            if quiet is None:
                return
            busy = other_load()
            if busy < quiet:
                return
        else:
            busy = None
        if time.time() - t0 > give_up:
            print(f"load still {load()} after {give_up:.0f} s; measuring anyway", flush=True)
            return
        extra = "" if busy is None else f", other processes {busy:.2f} cores"
        print(f"waiting: load average {load()}{extra}", flush=True)
        time.sleep(poll)


def _running_threads(pid: int, skip: int | None) -> int:
    """Threads of process `pid` the kernel has running or runnable (state R), but `skip`."""
    count = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        if skip is not None and int(tid) == skip:
            continue
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as fh:
                state = fh.read().rpartition(")")[2].split()[0]
        except OSError:  # the thread ended meanwhile
            continue
        count += state == "R"
    return count


def wait_until_idle(pid: int, skip: int | None = None, give_up: float = 0.1, poll: float = 5e-4) -> float:
    """Blocks until no thread of process `pid` (but thread `skip`) is running, at most
    `give_up` seconds; returns the seconds waited.

    A code's worker threads may spin after its call returns (upstream's libgomp waits up
    to 300 000 pauses; peclet's crew spins, then yields until it sleeps), taking a core
    from whatever runs next. Programs that take turns on the cores wait for this
    before each turn, so neither code's spin is charged to the other.
    """
    t0 = time.perf_counter()
    while _running_threads(pid, skip) and time.perf_counter() - t0 < give_up:
        time.sleep(poll)
    return time.perf_counter() - t0


def rss_kib(field: str = "VmRSS") -> int:
    """A VmRSS / VmHWM line of /proc/self/status, in KiB."""
    for line in open("/proc/self/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise RuntimeError(f"{field} not in /proc/self/status")


def reset_peak_rss() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0); False if the kernel refuses."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def write_json(path: Path, payload: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    tmp.replace(path)
    return path
