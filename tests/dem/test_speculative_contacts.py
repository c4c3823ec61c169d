"""Speculative contacts: grains that will meet during a step are contacts before it.

Contacts are found once per step, so a pair that closes its gap inside the step must
already be a contact, or the position pass finds the grains interpenetrated afterwards.
The case that decides how wide the band must be is a neighbour stopped by something
else: two grains falling together, the lower one just above the floor. The floor stops
the lower grain inside the step; the upper one keeps its speed and would close its gap to
the lower one at that speed, although the pair's relative velocity before the step is
zero. A band taken from the relative velocity alone misses the pair, and the upper grain
ends the step (v dt - gap) inside the lower one, here 0.2 radii.
"""

from __future__ import annotations

import numpy as np

from dem_scenes import add_wall, floor_tree, largest_pair_overlap, new_sim

R = 0.5
DT = 2e-3


def test_a_neighbour_stopped_by_the_floor_stops_its_follower():
    v = 0.3 * R / DT                        # each grain falls 0.3 radii a step
    sim = new_sim(4, (-5.0, -2.0, -5.0), (5.0, 20.0, 5.0), R, gravity=(0.0, 0.0, 0.0))
    b, root = floor_tree("half_space")
    add_wall(sim, b, root, False, 0.0, 0.0)
    lower = R + 0.01 * R                    # just above the floor
    upper = lower + 2.0 * R + 0.1 * R       # 0.1 radii above the lower grain
    sim.set_positions(np.array([[0.0, lower, 0.0], [0.0, upper, 0.0]], np.float32))
    sim.set_velocities(np.array([[0.0, -v, 0.0], [0.0, -v, 0.0]], np.float32))
    sim.step(DT)
    x = sim.get_positions()
    assert x[0, 1] >= R - 1e-4 * R          # the floor held the lower grain
    # without the pair as a contact the upper grain would end 0.2 R inside the lower one
    # (and the position pass, which only sees contacts, would leave it there)
    assert largest_pair_overlap(x, sim.get_radii()) < 0.01 * R
