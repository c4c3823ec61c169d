"""Discrete-element simulation of spherical grains against analytic CSG walls.

:class:`Simulation` holds and steps the grains; :func:`run` steps it in chunks with a
callback; :mod:`~peclet.dem.analysis` measures a bed; :func:`state_digest` hashes a state
to check the determinism contract (the same bits at every thread count).
"""

from __future__ import annotations

from peclet.dem import analysis
from peclet.dem._advice import StepSizeWarning, UnitMassWarning
from peclet.dem._digest import state_digest
from peclet.dem._materials import MAX_MATERIALS, Adhesion, LiquidBridge, PairMaterial
from peclet.dem._simulation import Contacts, Simulation, StepError
from peclet.dem.outlets import Box, HalfSpace, RemovalCounts, RemovedGrains
from peclet.dem.runlog import read_log
from peclet.dem.runner import RunStats, run

__all__ = ["Simulation", "StepError", "Contacts", "run", "RunStats", "read_log", "analysis",
           "state_digest", "UnitMassWarning", "StepSizeWarning", "Box", "HalfSpace", "RemovalCounts",
           "RemovedGrains", "LiquidBridge", "Adhesion", "PairMaterial", "MAX_MATERIALS"]
