"""peclet: granular (discrete-element) simulation with analytic CSG walls.

``peclet.core.geom`` builds and evaluates CSG trees of signed-distance primitives;
``peclet.dem`` simulates grains against them. The compiled core is deterministic: the same
inputs give bit-identical results at every thread count.
"""

from __future__ import annotations

from peclet._peclet import __version__, has_openmp, max_threads, simd

__all__ = ["__version__", "has_openmp", "max_threads", "simd"]
