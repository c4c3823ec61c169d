"""peclet: granular (discrete-element) simulation with analytic CSG walls.

``peclet.core.geom`` builds and evaluates CSG trees of signed-distance primitives;
``peclet.dem`` simulates grains against them; ``peclet.builders`` makes the common walls
and fills, ``peclet.io`` writes ParaView files, and ``peclet.validation`` holds the
published validation cases, shipped so that a user can rerun them. The compiled core is
deterministic: the same inputs give bit-identical results at every thread count
(``peclet.dem.state_digest`` checks it).
"""

from __future__ import annotations

from peclet._peclet import __version__, has_openmp, max_threads, simd

__all__ = ["__version__", "has_openmp", "max_threads", "simd"]
