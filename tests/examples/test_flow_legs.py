"""The stirred column's meridional loop against the LIGGGHTS referee (issue 36).

The four legs are measured as benchmarks/peers/legs.py measures them for every code: mean
velocity components in fixed regions, pooled over 48 snapshots of the second revolution,
on the page's own ``make_sim`` and ``fill`` (the page's 22 121 grains: a shallower bed
puts the surface region into the blades' band and no longer shows the loop; 16 842
grains with the bed's top at 8 read wall -0.12 and surface +0.33). Reduced in time
instead: one seed, the page's dt, 1.4 time units of settling (the page's 700 steps)
where the referee's campaign settled 2.

The referee (benchmarks/results/referee-mixer.json: LIGGGHTS 3.8, Hertz with tangential
history, the page's fill at seed 4, E 2e7 and 1e7): blades -0.230 / -0.248, floor -0.082 /
-0.036, wall +0.066 / +0.082, surface -0.061 / -0.047. The test holds the referee's signs
(down at the blades, *in* along the floor, up the wall, in at the surface) and the
blades' downward flux within the referee's range widened by the seed-to-seed scatter of a
leg (0.012, peclet's standard deviation over seeds 4-6, benchmarks/results/mixer-legs.json).
Opt-in (PECLET_LONG_TESTS=1): about 5 000 steps of the full column.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks" / "peers"))
import legs  # noqa: E402

REFEREE_BLADES = (-0.248, -0.230)   # LIGGGHTS at E 1e7 and 2e7
SEED_SCATTER = 0.012
REFEREE_SIGNS = {"blades": -1, "floor": -1, "wall": +1, "surface": -1}


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("PECLET_LONG_TESTS") != "1", reason="the full column: PECLET_LONG_TESTS=1")
def test_the_page_column_loop_has_the_referee_signs_and_blade_flux():
    ns = legs.page_namespace()
    dt, omega = ns["DT"], ns["OMEGA"]
    sim, _, w_stir = ns["make_sim"]()
    ns["fill"](sim, w_stir, fill_top=11.0, seed=4)
    for _ in range(int(round(1.4 / dt))):
        sim.step(dt)
    samples = set(int(s) for s in legs.sample_steps(dt, omega))
    acc = legs.Accumulator()
    theta = 0.0
    for i in range(1, max(samples) + 1):
        theta += omega * dt
        sim.set_wall_transform(w_stir, (0.0, 0.0, 0.0), ns["qaxis"]([0, 1, 0], theta))
        sim.set_wall_velocity(w_stir, (0.0, 0.0, 0.0), (0.0, omega, 0.0), (0.0, 0.0, 0.0))
        sim.step(dt)
        if i in samples:
            acc.add(np.asarray(sim.get_positions()), np.asarray(sim.get_velocities()))
    got = acc.legs()
    assert got["blades_vtheta"] > 0, "the impeller turned the wrong way round"
    for leg, sign in REFEREE_SIGNS.items():
        assert np.sign(got[leg]) == sign, (leg, got[leg])
    assert REFEREE_BLADES[0] - SEED_SCATTER <= got["blades"] <= REFEREE_BLADES[1] + SEED_SCATTER, got["blades"]
