"""What a new user is told when a run is probably not what they meant.

Two settings have defaults that give numbers without complaint but rarely the numbers
wanted, and one failure is easily misread:

* **Masses.** Every grain has mass 1 until ``set_inv_mass``, ``set_density`` or
  ``add_grains(inv_mass=...)`` says otherwise, whatever its radius. Kinematics do not
  care (a bed settles, an impeller mixes), but every force, torque and power read from a
  wall is then "per unit grain mass". Reading one from a simulation whose masses were
  never set warns once (:class:`UnitMassWarning`); a study that means unit masses says so
  by setting them (``set_inv_mass(np.ones(n))``) or filters the warning.
* **The step size.** A grain's contact search reaches ``min(1.5 |v| dt + 0.025 r, r)``
  ahead (docs/solver.md). At the cap, a grain moves more than about 0.65 of its radius
  per step and may cross a neighbour or a thin wall between two searches. ``peclet.dem.run``
  and ``Simulation.run`` look at ``stats()["margin"]`` (the largest reach of the last
  step) after each chunk of steps and warn once when a grain is at the cap
  (:class:`StepSizeWarning`). ``Simulation.step`` does not look: it is the call made
  thousands of times per second, and a look is a read of every velocity.
* **A grain that leaves the domain** is refused with a StepError that names it and where
  it would have gone. When that is further from where it was than its radius, the step
  moved it too far to have been resolved at all, and the cause is the step size, not the
  domain; the error then says so, with the distance and a step that would have been
  small enough. The refused step leaves the state as it was, so the grain's start
  position and radius are at hand; its destination is read from the core's message.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np

__all__ = ["UnitMassWarning", "StepSizeWarning"]


class UnitMassWarning(UserWarning):
    """A wall force, torque or power was read while every grain still has the default mass 1."""


class StepSizeWarning(UserWarning):
    """Grains move so far per step that their contact search is capped at their radius."""


def warn_unit_masses(sim, stacklevel: int = 3) -> None:
    """Once per simulation: its wall loads are per unit grain mass."""
    if sim._unit_mass_warned:
        return
    sim._unit_mass_warned = True
    warnings.warn(
        "every grain of this simulation has the default mass 1 (set_inv_mass, set_density and "
        "add_grains(inv_mass=...) were never called), so wall forces, torques and powers are per unit "
        "grain mass; call sim.set_density(rho) for a material's masses, or set_inv_mass(np.ones(n)) to "
        "say unit masses are meant (peclet.dem.UnitMassWarning)", UnitMassWarning, stacklevel=stacklevel)


# A grain at the reach cap: 1.5 |v| dt + 0.025 r >= r (broad_phase.cpp)
_TRAVEL, _SKIN = 1.5, 0.025


def check_step_size(sim, dt: float, stacklevel: int = 3) -> None:
    """After a chunk of steps: warn once if the last step's largest reach hit a grain's radius."""
    if sim._step_size_warned or sim.num_particles == 0:
        return
    margin = float(sim._sim.stats()["margin"])
    radii = np.asarray(sim._sim.get_radii(), np.float64)
    if margin < radii.min() * (1.0 - 1e-6):
        return  # no grain's reach can be at its cap
    speed = np.linalg.norm(np.asarray(sim._sim.get_velocities(), np.float64), axis=1)
    travel = speed * dt
    capped = _TRAVEL * travel + _SKIN * radii >= radii * (1.0 - 1e-6)
    # the margin is the largest reach at the start of the last step: at the largest radius
    # a grain of that radius was capped, whatever the velocities at its end say
    if not capped.any() and margin < radii.max() * (1.0 - 1e-6):
        return
    sim._step_size_warned = True
    i = int(np.argmax(travel / radii))
    warnings.warn(
        f"{max(int(capped.sum()), 1)} grain(s) move so far per step that their contact search is capped at their "
        f"radius: grain {i} moves {travel[i]:.3g} per step of dt = {dt:.3g}, {travel[i] / radii[i]:.2f} of its "
        f"radius {radii[i]:.3g}. Contacts and walls can be missed; a dt below "
        f"{_safe_dt(radii[i], speed[i]):.3g} keeps it within half a radius (docs/solver.md, "
        "'Choosing the time step'; peclet.dem.StepSizeWarning)", StepSizeWarning, stacklevel=stacklevel)


def _safe_dt(radius: float, speed: float) -> float:
    return 0.5 * radius / speed if speed > 0 else math.inf


# the attributes bind_dem.cpp gives a StepError (documented at _simulation.STEP_ERROR_FIELDS)
_STEP_ERROR_FIELDS = ("reason", "grain", "count", "wall", "position_before", "position_after")
_OUTSIDE = re.compile(r"outside the domain, first grain (\d+) at \(([^)]*)\)")


def explain_step_error(sim, error, dt: float):
    """The StepError to raise for a refused step of ``dt``: the core's own, or, when the
    grain that left the domain moved further than its radius, one that names the step."""
    m = _OUTSIDE.search(str(error))
    if m is None or not dt > 0:
        return error
    i = int(m.group(1))
    try:
        to = np.array([float(c) for c in m.group(2).split(",")])
    except ValueError:
        return error
    if not (0 <= i < sim.num_particles) or to.shape != (3,) or not np.isfinite(to).all():
        return error
    start = np.asarray(sim._sim.get_positions()[i], np.float64)
    radius = float(sim._sim.get_radii()[i])
    move = to - start
    lo, hi = (np.asarray(v, np.float64) for v in sim._sim.get_domain())
    for axis in range(3):  # a periodic axis wraps: its shortest image
        if sim._sim.get_periodic()[axis]:
            period = hi[axis] - lo[axis]
            move[axis] -= period * np.round(move[axis] / period)
    distance = float(np.linalg.norm(move))
    if not distance > radius:
        return error
    speed = distance / dt
    explained = type(error)(
        f"the step dt = {dt:.3g} is probably too large: grain {i} would move {distance:.3g} in one step, "
        f"{distance / radius:.1f} times its radius {radius:.3g}, and leave the domain at "
        f"({', '.join(f'{c:.4g}' for c in to)}); a grain moving more than its radius per step is not "
        f"resolved (its contact search reaches one radius at most). A dt below {_safe_dt(radius, speed):.3g} "
        "keeps this grain within half a radius per step (docs/solver.md, 'Choosing the time step'). "
        f"The state is unchanged. [{error}]")
    for name in _STEP_ERROR_FIELDS:  # the core's fields, as the core's error has them
        setattr(explained, name, getattr(error, name, None))
    return explained
