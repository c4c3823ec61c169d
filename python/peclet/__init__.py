"""peclet: granular (discrete-element) simulation with analytic CSG walls.

``peclet.core.geom`` builds and evaluates CSG trees of signed-distance primitives;
``peclet.dem`` simulates grains against them. The compiled core is deterministic: the same
inputs give bit-identical results at every thread count.
"""

from __future__ import annotations

import os

# libgomp busy-waits ~300 000 spins at every barrier before sleeping. On a machine whose
# cores are also busy with other work, a spinning thread steals the time slice of the
# thread it waits for: a 2-thread step was measured 8-50x slower than 1 thread, and
# still 2x slower with 10 000 spins. 1 000 spins (a microsecond or two) is as fast as
# not spinning at all on a busy machine and costs a futex wake per barrier on a quiet
# one. It must be set before the OpenMP runtime loads; a value the user set is left alone.
# (Steps do not wait in libgomp: they run on threads a simulation keeps, which yield
# instead; see cpp/include/peclet/core/parallel.h. This covers everything else.)
os.environ.setdefault("GOMP_SPINCOUNT", "1000")

from peclet._peclet import __version__, has_openmp, max_threads, simd  # noqa: E402

__all__ = ["__version__", "has_openmp", "max_threads", "simd"]
