"""Materials of a Simulation: per-grain ids, the pair table, cohesion and the thermostat.

A grain has a material id (0 until ``set_material_ids`` says otherwise), a wall may have
one (``set_wall_material_id``), and every contact takes its restitution, friction,
rolling friction and cohesion from the pair of its two ids. ``set_pair_material(a, b,
...)`` names materials ``a`` and ``b`` and gives their pair (both ways: the table is
symmetric); a pair it never gave follows ``set_material_params`` and
``set_rolling_friction``, which so seed every pair. Ids run from 0 to
``MAX_MATERIALS - 1``; an id must be named by ``set_pair_material`` before a grain or a
wall takes it. The tangential restitution stays global.

Cohesion is set from physical quantities (see cpp/include/peclet/dem/materials.h for the
laws and their sources): a :class:`LiquidBridge` (surface tension, contact angle, liquid
volume per bridge, rupture distance) or a dry :class:`Adhesion` (a pull-off force, or a
work of adhesion with the JKR or DMT factor). A bond forms when two grains touch, holds
until they are apart by more than its rupture distance, and forms again only at the
next touch.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from peclet import _peclet
from peclet._validate import finite_float, int_array, whole_number

MAX_MATERIALS = _peclet.dem.Simulation.max_materials

# the core's cohesion laws (materials.h: CohesionLaw)
_NONE, _LIQUID_BRIDGE, _ADHESION = 0, 1, 2


class LiquidBridge:
    """A pendular liquid bridge at every bonded contact of a pair of materials.

    Parameters
    ----------
    surface_tension:
        gamma of the liquid (force per length, in the simulation's units).
    contact_angle:
        theta in degrees, 0 <= theta < 90 (a wetting liquid; the bridge pulls as cos theta).
    volume:
        The liquid volume V of one bridge.
    rupture_distance:
        The surface separation beyond which the bridge ruptures; default Lian, Thornton &
        Adams (1993): ``s_c = (1 + theta / 2) V^(1/3)`` (theta in radians).

    The force is Willett et al.'s (2000) closed form at the harmonic-mean radius
    ``R = 2 R1 R2 / (R1 + R2)`` (a wall: ``R = 2 R1``)::

        F(s) = 2 pi R gamma cos(theta) / (1 + 2.1 S + 10 S^2),   S = (s / 2) sqrt(R / V)

    at surface separation ``s`` (``F(0)`` while the grains touch).
    """

    law = _LIQUID_BRIDGE

    def __init__(self, surface_tension: float, contact_angle: float, volume: float,
                 rupture_distance: float | None = None):
        self.surface_tension = finite_float("surface_tension", surface_tension, minimum=0.0, strict_minimum=True)
        self.contact_angle = finite_float("contact_angle", contact_angle, minimum=0.0)
        if not self.contact_angle < 90.0:
            raise ValueError(f"contact_angle must be below 90 degrees (a wetting liquid pulls as cos theta), "
                             f"got {self.contact_angle}")
        self.volume = finite_float("volume", volume, minimum=0.0, strict_minimum=True)
        theta = math.radians(self.contact_angle)
        default = (1.0 + 0.5 * theta) * self.volume ** (1.0 / 3.0)
        self.rupture_distance = (default if rupture_distance is None else
                                 finite_float("rupture_distance", rupture_distance, minimum=0.0, strict_minimum=True))

    def force(self, gap, r1, r2=None) -> np.ndarray:
        """The bridge's attraction F(gap) between spheres of radii r1 and r2 (None: a wall),
        zero beyond the rupture distance (a bonded bridge; numpy, double precision)."""
        s = np.asarray(gap, dtype=np.float64)
        r1 = np.asarray(r1, dtype=np.float64)
        r = 2.0 * r1 if r2 is None else 2.0 * r1 * np.asarray(r2, np.float64) / (r1 + np.asarray(r2, np.float64))
        big_s = 0.5 * np.maximum(s, 0.0) * np.sqrt(r / self.volume)
        f = 2.0 * math.pi * r * self.surface_tension * math.cos(math.radians(self.contact_angle)) / (
            1.0 + 2.1 * big_s + 10.0 * big_s ** 2)
        return np.where(s <= self.rupture_distance, f, 0.0)

    def _core(self) -> tuple:
        return (self.law, self.surface_tension, math.radians(self.contact_angle), self.volume, 0.0, 0.0,
                self.rupture_distance)

    def __eq__(self, other) -> bool:
        return isinstance(other, LiquidBridge) and self._core() == other._core()

    __hash__ = None

    def __repr__(self) -> str:
        return (f"LiquidBridge(surface_tension={self.surface_tension!r}, contact_angle={self.contact_angle!r}, "
                f"volume={self.volume!r}, rupture_distance={self.rupture_distance!r})")


class Adhesion:
    """A dry adhesion: a constant pull-off force at every bonded contact.

    Give either ``pull_off_force`` (the force outright) or ``surface_energy`` (the work of
    adhesion W per unit area of the two surfaces) with ``model``: JKR's pull-off force
    ``1.5 pi W R*`` or DMT's ``2 pi W R*``, ``R* = R1 R2 / (R1 + R2)`` (a wall: ``R1``).
    ``rupture_distance`` (default 0) is how far apart the surfaces may go before the bond
    breaks; at 0 it breaks once the grains no longer touch (the solver's resting slop,
    a thousandth of the summed radii), the rigid-grain limit of both models.
    """

    law = _ADHESION
    _FACTOR = {"JKR": 1.5 * math.pi, "DMT": 2.0 * math.pi}

    def __init__(self, pull_off_force: float | None = None, *, surface_energy: float | None = None,
                 model: str = "JKR", rupture_distance: float = 0.0):
        if (pull_off_force is None) == (surface_energy is None):
            raise ValueError("Adhesion takes either pull_off_force or surface_energy (with model 'JKR' or 'DMT')")
        if model not in self._FACTOR:
            raise ValueError(f"model must be 'JKR' or 'DMT', got {model!r}")
        self.model = model
        self.pull_off_force = (None if pull_off_force is None else
                               finite_float("pull_off_force", pull_off_force, minimum=0.0, strict_minimum=True))
        self.surface_energy = (None if surface_energy is None else
                               finite_float("surface_energy", surface_energy, minimum=0.0, strict_minimum=True))
        self.rupture_distance = finite_float("rupture_distance", rupture_distance, minimum=0.0)

    def force(self, r1, r2=None) -> np.ndarray:
        """The pull-off force between spheres of radii r1 and r2 (None: a wall)."""
        r1 = np.asarray(r1, dtype=np.float64)
        r_star = r1 if r2 is None else r1 * np.asarray(r2, np.float64) / (r1 + np.asarray(r2, np.float64))
        if self.pull_off_force is not None:
            return np.broadcast_to(np.float64(self.pull_off_force), r_star.shape).copy()
        return self._FACTOR[self.model] * self.surface_energy * r_star

    def _core(self) -> tuple:
        if self.pull_off_force is not None:
            return (self.law, 0.0, 0.0, 0.0, self.pull_off_force, 0.0, self.rupture_distance)
        return (self.law, 0.0, 0.0, 0.0, 0.0, self._FACTOR[self.model] * self.surface_energy, self.rupture_distance)

    def __eq__(self, other) -> bool:
        # the same law acting with the same force: a DMT energy equals the JKR one of its pull-off force
        return isinstance(other, Adhesion) and self._core() == other._core()

    __hash__ = None

    def __repr__(self) -> str:
        what = (f"pull_off_force={self.pull_off_force!r}" if self.pull_off_force is not None else
                f"surface_energy={self.surface_energy!r}, model={self.model!r}")
        return f"Adhesion({what}, rupture_distance={self.rupture_distance!r})"


def _cohesion(value):
    """A cohesion argument as the core's seven numbers: 0 or None for none, a number for a
    pull-off force (an Adhesion), or a LiquidBridge or Adhesion."""
    if value is None or (isinstance(value, (int, float, np.number)) and not isinstance(value, (bool, np.bool_))
                         and float(value) == 0.0):
        return (_NONE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), None
    if isinstance(value, (LiquidBridge, Adhesion)):
        return value._core(), value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"cohesion must be 0, a pull-off force, a LiquidBridge or an Adhesion, got {value!r}")
    law = Adhesion(pull_off_force=finite_float("cohesion", value, minimum=0.0, strict_minimum=True))
    return law._core(), law


class PairMaterial(NamedTuple):
    """A pair of the table: its coefficients, its cohesion (None, a LiquidBridge or an
    Adhesion) and whether set_pair_material gave it (else it follows the global material)."""
    restitution: float
    friction: float
    rolling_friction: float
    cohesion: object
    given: bool


def _material_id(name: str, value) -> int:
    return whole_number(name, value, minimum=0, maximum=MAX_MATERIALS - 1)


class MaterialsMixin:
    """The Simulation's material methods (see the module notes)."""

    def _require_material(self, name: str, value) -> int:
        m = _material_id(name, value)
        if not self._sim.material_defined(m):
            raise ValueError(f"{name} = {m} is not a defined material: set_pair_material({m}, ...) names it")
        return m

    def set_pair_material(self, a: int, b: int, restitution: float, friction: float, rolling_friction: float = 0.0,
                          cohesion=0.0) -> None:
        """The coefficients of contacts between materials ``a`` and ``b`` (both ways).

        ``restitution`` e in [0, 1], ``friction`` mu >= 0, ``rolling_friction`` mu_r >= 0,
        ``cohesion`` 0 (none), a pull-off force (a number: an :class:`Adhesion` of that
        force), a :class:`LiquidBridge` or an :class:`Adhesion`. Names both materials.
        """
        ma, mb = _material_id("a", a), _material_id("b", b)
        e = finite_float("restitution", restitution, minimum=0.0, maximum=1.0)
        mu = finite_float("friction", friction, minimum=0.0)
        mu_r = finite_float("rolling_friction", rolling_friction, minimum=0.0)
        core, _ = _cohesion(cohesion)
        self._sim.set_pair_material(ma, mb, e, mu, mu_r, *core)

    def get_pair_material(self, a: int, b: int) -> PairMaterial:
        given, (e, mu, mu_r, law, gamma, theta, volume, force, per_radius, rupture) = self._sim.get_pair_material(
            self._require_material("a", a), self._require_material("b", b))
        cohesion = None
        if law == _LIQUID_BRIDGE:
            cohesion = LiquidBridge(gamma, math.degrees(theta), volume, rupture)
        elif law == _ADHESION:
            cohesion = (Adhesion(pull_off_force=force, rupture_distance=rupture) if per_radius == 0.0 else
                        Adhesion(surface_energy=per_radius / Adhesion._FACTOR["JKR"], model="JKR",
                                 rupture_distance=rupture))
        return PairMaterial(float(e), float(mu), float(mu_r), cohesion, bool(given))

    def material_defined(self, material: int) -> bool:
        return bool(self._sim.material_defined(_material_id("material", material)))

    def set_material_ids(self, ids) -> None:
        """Each grain's material id (N,): defined ids only (``set_pair_material`` names them)."""
        arr = int_array("ids", ids, (self._sim.num_particles,))
        self._check_ids("ids", arr)
        self._sim.set_material_ids(arr.astype(np.uint8))

    def _check_ids(self, name: str, arr: np.ndarray) -> None:
        for m in np.unique(arr):
            if not 0 <= m < MAX_MATERIALS or not self._sim.material_defined(int(m)):
                i = int(np.flatnonzero(arr == m)[0])
                raise ValueError(f"{name}[{i}] = {int(m)} is not a defined material (defined: "
                                 f"{[k for k in range(self._sim.num_materials) if self._sim.material_defined(k)]}); "
                                 f"set_pair_material({int(m)}, ...) names it")

    def get_material_ids(self) -> np.ndarray:
        return self._sim.get_material_ids()

    def set_wall_material_id(self, wall: int, material: int | None) -> None:
        """From now on the wall's contacts take the pair table's values for (grain's
        material, ``material``) instead of the wall's own restitution and friction;
        ``None`` gives it back its own."""
        w = self._wall(wall)
        self._sim.set_wall_material_id(w, -1 if material is None else self._require_material("material", material))

    def get_wall_material_id(self, wall: int) -> int | None:
        m = self._sim.get_wall_material_id(self._wall(wall))
        return None if m < 0 else int(m)

    def set_thermostat(self, temperature: float | None, coupling_time: float | None = None) -> None:
        """A Berendsen-like thermostat: every step rescales the grains' velocity fluctuations
        so that the granular temperature T = (1/3) sum m |v - u|^2 / sum m relaxes to
        ``temperature`` as dT/dt = (temperature - T) / ``coupling_time``. ``None`` turns it
        off. Kinematic grains and spins are left alone; a bed at T = 0 stays at 0."""
        if temperature is None:
            self._sim.set_thermostat(False, 0.0, 0.0)
            return
        t = finite_float("temperature", temperature, minimum=0.0)
        if coupling_time is None:
            raise TypeError("set_thermostat needs a coupling_time with a temperature")
        tau = finite_float("coupling_time", coupling_time, minimum=0.0, strict_minimum=True)
        self._sim.set_thermostat(True, t, tau)

    def get_thermostat(self):
        """(temperature, coupling_time), or None while off."""
        on, t, tau = self._sim.get_thermostat()
        return (float(t), float(tau)) if on else None
