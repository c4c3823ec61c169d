"""peclet.dem.run: the same steps as Simulation.run, with callbacks at the right moments."""

from __future__ import annotations

import numpy as np
import pytest

from peclet import dem


def _pile(n=64, threads=1):
    sim = dem.Simulation(n)
    sim.set_num_threads(threads)
    sim.set_domain((-5, -5, -5), (5, 50, 5))
    sim.set_gravity(0.0, -9.81, 0.0)
    sim.set_sphere_shape(0.2)
    g = np.arange(4) * 0.45
    X, Y, Z = np.meshgrid(g, g + 1.0, g, indexing="ij")
    sim.set_positions(np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]))
    sim.set_material_params(0.3, 0.0, 0.4)
    sim.set_dt(1e-3)
    return sim


def test_same_state_as_one_call_to_simulation_run():
    a, b = _pile(), _pile()
    a.run(57, 1e-3)
    stats = dem.run(b, 57, every=10, callback=lambda s, i: None, progress=False)
    assert a.get_positions().tobytes() == b.get_positions().tobytes()
    assert a.get_velocities().tobytes() == b.get_velocities().tobytes()
    assert stats.steps == 57 and not stats.stopped_early and stats.steps_per_second > 0
    assert b.time == pytest.approx(57e-3)


def test_callback_steps_and_early_stop():
    sim = _pile()
    seen = []
    dem.run(sim, 25, 1e-3, every=10, callback=lambda s, i: seen.append((i, round(s.time / 1e-3))), progress=False)
    assert seen == [(10, 10), (20, 20)]            # after steps 10 and 20; the partial 5 calls nothing
    stats = dem.run(sim, 100, 1e-3, every=3, callback=lambda s, i: i < 9, progress=False)
    assert stats.steps == 9 and stats.stopped_early


def test_before_step_runs_before_every_step():
    sim = _pile()
    calls = []
    dem.run(sim, 7, 1e-3, every=3, before_step=lambda s, i: calls.append((i, round(s.time / 1e-3))),
            progress=False)
    assert calls == [(i, i) for i in range(7)]


def test_progress_bar_and_bad_arguments(capsys):
    sim = _pile()
    dem.run(sim, 5, 1e-3, every=2, progress=True, desc="pile")
    assert "pile" in capsys.readouterr().err
    with pytest.raises(ValueError):
        dem.run(dem.Simulation(1), 3)                      # no dt anywhere
    with pytest.raises(TypeError):
        dem.run(sim, 3, callback=5)
    with pytest.raises(ValueError):
        dem.run(sim, 3, every=0)


@pytest.mark.parametrize("hook", [None, lambda s, i: None], ids=["chunks", "before_step"])
def test_a_refused_step_is_numbered_within_the_run(hook):
    # One grain falls from rest at y = 0 toward the domain's floor at y = -1. Each step
    # adds g dt to the speed and then moves by it, so after m steps the grain is at
    # -g dt^2 m (m + 1) / 2, and the step that would take it below -1 is refused.
    g, dt = 9.81, 2e-3
    refused = next(m for m in range(10**6) if g * dt * dt * (m + 1) * (m + 2) / 2 > 1.0)
    assert 100 < refused < 1000 and refused % 100 != 0   # inside a chunk, not at its start
    sim = dem.Simulation(4)
    sim.set_domain((-1, -1, -1), (1, 1, 1))
    sim.set_sphere_shape(0.1)
    sim.set_gravity(0.0, -g, 0.0)
    sim.set_positions([[0.0, 0.0, 0.0]])
    with pytest.raises(dem.StepError) as err:
        dem.run(sim, 1000, dt, every=100, before_step=hook, progress=False)
    assert str(err.value).startswith(
        f"run(): step {refused} of 1000 refused (the {refused} before it are committed): ")
    assert "outside the domain" in str(err.value) and str(err.value).count("run():") == 1
    assert round(sim.time / dt) == refused
