"""Measurements of a granular bed: mixing indices, flow maps, energy and wall loads.

Everything here is plain NumPy on the arrays a :class:`~peclet.dem.Simulation` returns
(``get_positions()``, ``get_velocities()``, ...), so it works on saved frames as well as on
a live simulation, and nothing in it changes the simulation.

Mixing. A mixing index compares how the tracer fraction varies between sample bins with
two limits: the fully segregated bed (every bin pure, variance ``s0^2 = p (1 - p)``) and the
fully random one (binomial sampling, variance ``sr^2 = p (1 - p) / n``). With ``x_i`` the
tracer fraction of bin ``i`` and ``s^2`` their variance across bins (``ddof=1``):

* Lacey (1954):            ``M = (s0^2 - s^2) / (s0^2 - sr^2)``; 0 segregated, 1 random.
* Ashton and Valentin:     ``M = (ln s0^2 - ln s^2) / (ln s0^2 - ln sr^2)``; the same limits on
  a log scale, which spreads out the well-mixed end where Lacey's index crowds near 1.
* Relative standard deviation: ``RSD = s / mean(x_i)``; 0 is perfectly uniform, the
  pharmaceutical convention (a blend is usually accepted below a few per cent).

The bins must not move with the grains, or the measure changes for reasons that are not
mixing. :class:`LaceyBinning` therefore fixes them once, from a reference state, exactly as
the stirred-column page does: equal-area annuli about the column axis crossed with equal
slices along it, and only bins holding at least ``min_per_bin`` grains take part. The two
species may be two material ids (:meth:`LaceyBinning.of_materials`): the grains of other
materials are then left out of the index.

Per material. :func:`kinetic_energy` and :func:`granular_temperature` take
``material=`` to measure the grains of one material only; :func:`kinetic_energy_by_material`
gives every material's at once. Wall loads per material are the Simulation's own
(``get_wall_force(wall, material=...)``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from peclet._validate import float_array

__all__ = [
    "LaceyBinning", "MixingResult", "lacey_index", "ashton_valentin_index", "relative_standard_deviation",
    "MeridionalMap", "meridional_average", "KineticEnergy", "kinetic_energy", "kinetic_energy_by_material",
    "granular_temperature", "peak_speed", "PeakSpeedSummary", "peak_speed_summary", "WallLoadRecorder",
]

_AXES = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}


def _axis_index(axis) -> int:
    if isinstance(axis, str):
        axis = axis.lower()
    if axis not in _AXES:
        raise ValueError(f"axis must be 'x', 'y' or 'z' (or 0, 1, 2), got {axis!r}")
    return _AXES[axis]


def _points(name, a) -> np.ndarray:
    return float_array(name, a, (None, 3), dtype=np.float64)


def _cylindrical(positions, axis: int, origin) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(r, axial coordinate, unit radial (N,3), unit azimuthal (N,3)) about a line along `axis`."""
    d = _points("positions", positions) - np.asarray(origin, dtype=np.float64).reshape(1, 3)
    a, b = [k for k in range(3) if k != axis]
    r = np.hypot(d[:, a], d[:, b])
    safe = np.where(r > 0, r, 1.0)
    e_r = np.zeros_like(d)
    e_r[:, a] = np.where(r > 0, d[:, a] / safe, 1.0)  # on the axis: along the first other axis
    e_r[:, b] = np.where(r > 0, d[:, b] / safe, 0.0)
    e_axis = np.zeros(3)
    e_axis[axis] = 1.0
    e_t = np.cross(np.broadcast_to(e_axis, e_r.shape), e_r)  # rigid rotation w about +axis: u_theta = w r
    return r, d[:, axis], e_r, e_t


# -- mixing indices from bin counts ----------------------------------------------------------

def _fractions(counts, tracer_counts, min_per_bin):
    n = np.asarray(counts, dtype=np.float64).ravel()
    k = np.asarray(tracer_counts, dtype=np.float64).ravel()
    if n.shape != k.shape:
        raise ValueError(f"counts and tracer_counts differ in shape: {n.shape} vs {k.shape}")
    if (n < 0).any() or (k < 0).any() or (k > n).any():
        raise ValueError("need 0 <= tracer_counts <= counts in every bin")
    ok = n >= max(1, min_per_bin)
    if ok.sum() < 2:
        raise ValueError(f"a mixing index needs at least 2 bins with >= {max(1, min_per_bin)} grains, "
                         f"got {int(ok.sum())}")
    return k[ok] / n[ok], n[ok]


def _limits(p: float, n_bar: float) -> tuple[float, float]:
    if not 0.0 < p < 1.0:
        raise ValueError(f"the tracer fraction p must be strictly between 0 and 1, got {p}")
    s0 = p * (1.0 - p)
    if not n_bar > 1.0:
        raise ValueError("bins must hold more than one grain on average")
    return s0, s0 / n_bar


def lacey_index(counts, tracer_counts, p: float, min_per_bin: int = 1) -> float:
    """Lacey's M from per-bin grain counts and tracer counts; ``p`` the overall tracer fraction.

    Bins with fewer than ``min_per_bin`` grains are left out; ``s^2`` uses ``ddof=1`` and
    ``sr^2 = p(1-p)/n_bar`` with ``n_bar`` the mean count of the bins used (as on the page).
    """
    x, n = _fractions(counts, tracer_counts, min_per_bin)
    s0, sr = _limits(p, float(n.mean()))
    return float((s0 - x.var(ddof=1)) / (s0 - sr))


def ashton_valentin_index(counts, tracer_counts, p: float, min_per_bin: int = 1) -> float:
    """Ashton-Valentin M = (ln s0^2 - ln s^2) / (ln s0^2 - ln sr^2); ``inf`` if s^2 == 0."""
    x, n = _fractions(counts, tracer_counts, min_per_bin)
    s0, sr = _limits(p, float(n.mean()))
    s2 = float(x.var(ddof=1))
    if s2 == 0.0:
        return math.inf
    return float((math.log(s0) - math.log(s2)) / (math.log(s0) - math.log(sr)))


def relative_standard_deviation(counts, tracer_counts, min_per_bin: int = 1) -> float:
    """RSD = s / mean(x_i): the standard deviation (ddof=1) of the bins' tracer fractions
    over their mean."""
    x, _ = _fractions(counts, tracer_counts, min_per_bin)
    mean = float(x.mean())
    if mean == 0.0:
        raise ValueError("no tracer in the bins used: the RSD is undefined")
    return float(x.std(ddof=1) / mean)


class MixingResult(NamedTuple):
    """``M, bins, mean_count = binning.index(Q)`` unpacks like the page's ``lacey(Q)``."""

    M: float
    bins: int          # bins with at least min_per_bin grains (the ones used)
    mean_count: float  # their mean grain count, n_bar


class LaceyBinning:
    """A fixed cylindrical binning for mixing indices.

    Parameters
    ----------
    r_edges, y_edges:
        Bin edges in the distance from the axis and along it (increasing). Grains beyond
        the outer edges are counted in the outermost bins, so every grain is in a bin
        (the page's convention).
    tracer:
        (N,) booleans, True for the tracer species; fixed for the run (peclet never
        reorders grains). The overall fraction ``p = tracer.mean()`` is fixed with it.
    min_per_bin:
        Bins holding fewer grains are left out of the index.
    axis, origin:
        The column axis (``'y'`` by default) and a point on it.
    members:
        (N,) booleans, the grains that take part (default: all); ``tracer`` then marks
        the tracer among them, and positions are still given for all N grains.

    Use :meth:`equal_area` to build the page's binning from a reference state, and
    :meth:`of_materials` for two species given by material ids.
    """

    def __init__(self, r_edges, y_edges, tracer, min_per_bin: int = 50, axis="y", origin=(0.0, 0.0, 0.0),
                 members=None):
        self.r_edges = np.asarray(r_edges, dtype=np.float64).ravel()
        self.y_edges = np.asarray(y_edges, dtype=np.float64).ravel()
        for name, e in (("r_edges", self.r_edges), ("y_edges", self.y_edges)):
            if e.size < 2 or not np.isfinite(e).all() or (np.diff(e) <= 0).any():
                raise ValueError(f"{name} must be at least 2 finite, strictly increasing values")
        t = np.asarray(tracer)
        if t.ndim != 1 or t.dtype != np.bool_:
            raise TypeError(f"tracer must be a 1-D boolean array, got dtype {t.dtype} and shape {t.shape}")
        self.members = None
        if members is not None:
            mm = np.asarray(members)
            if mm.shape != t.shape or mm.dtype != np.bool_:
                raise TypeError(f"members must be a boolean array of the tracer's shape {t.shape}, got "
                                f"dtype {mm.dtype} and shape {mm.shape}")
            self.members = mm.copy()
            t = t[mm]
        self.tracer = t.copy()
        self.p = float(self.tracer.mean()) if t.size else 0.0
        if not 0.0 < self.p < 1.0:
            raise ValueError(f"tracer must mark some but not all grains (fraction {self.p})")
        if int(min_per_bin) < 1:
            raise ValueError("min_per_bin must be >= 1")
        self.min_per_bin = int(min_per_bin)
        self.axis = _axis_index(axis)
        self.origin = np.asarray(origin, dtype=np.float64).reshape(3)

    @classmethod
    def equal_area(cls, reference_positions, tracer, radius: float, n_r: int, n_y: int, min_per_bin: int = 50,
                   axis="y", origin=(0.0, 0.0, 0.0)) -> "LaceyBinning":
        """The page's binning: ``n_r`` equal-area annuli out to ``radius`` (edges
        ``sqrt(linspace(0, radius^2, n_r + 1))``) and ``n_y`` equal slices spanning the
        reference bed along the axis, widened by 1e-6 at both ends."""
        if n_r < 1 or n_y < 1:
            raise ValueError("n_r and n_y must be >= 1")
        _, h, _, _ = _cylindrical(reference_positions, _axis_index(axis), origin)
        r_edges = np.sqrt(np.linspace(0.0, float(radius) ** 2, int(n_r) + 1))
        y_edges = np.linspace(h.min() - 1e-6, h.max() + 1e-6, int(n_y) + 1)
        return cls(r_edges, y_edges, tracer, min_per_bin, axis, origin)

    @classmethod
    def of_materials(cls, r_edges, y_edges, material_ids, species, min_per_bin: int = 50, axis="y",
                     origin=(0.0, 0.0, 0.0)) -> "LaceyBinning":
        """Two species given by material ids (``Simulation.get_material_ids()``):
        ``species = (tracer_id, other_id)``; grains of any other material are left out."""
        ids = np.asarray(material_ids)
        if ids.ndim != 1 or ids.dtype.kind not in "iu":
            raise TypeError(f"material_ids must be a 1-D integer array, got dtype {ids.dtype} and shape {ids.shape}")
        a, b = (int(x) for x in species)
        if a == b:
            raise ValueError(f"species must be two different material ids, got {species}")
        for m in (a, b):
            if not (ids == m).any():
                raise ValueError(f"no grain of material {m} (species {species})")
        return cls(r_edges, y_edges, ids == a, min_per_bin, axis, origin, members=(ids == a) | (ids == b))

    @property
    def shape(self) -> tuple[int, int]:
        return self.r_edges.size - 1, self.y_edges.size - 1

    def assign(self, positions) -> np.ndarray:
        """Bin index ``i_r * n_y + i_y`` of every grain that takes part (all N, or the members)."""
        p = _points("positions", positions)
        n = self.tracer.shape[0] if self.members is None else self.members.shape[0]
        if p.shape[0] != n:
            raise ValueError(f"{p.shape[0]} positions for a tracer of {n} grains")
        if self.members is not None:
            p = p[self.members]
        r, h, _, _ = _cylindrical(p, self.axis, self.origin)
        nr, ny = self.shape
        ir = np.clip(np.digitize(r, self.r_edges) - 1, 0, nr - 1)
        iy = np.clip(np.digitize(h, self.y_edges) - 1, 0, ny - 1)
        return ir * ny + iy

    def counts(self, positions) -> tuple[np.ndarray, np.ndarray]:
        """(grains per bin, tracer grains per bin), each of shape (n_r, n_y)."""
        b = self.assign(positions)
        size = self.shape[0] * self.shape[1]
        n = np.bincount(b, minlength=size)
        k = np.bincount(b, weights=self.tracer.astype(np.float64), minlength=size)
        return n.reshape(self.shape), np.rint(k).astype(np.int64).reshape(self.shape)

    def _used(self, positions):
        n, k = self.counts(positions)
        ok = n.ravel() >= self.min_per_bin
        return n, k, int(ok.sum()), float(n.ravel()[ok].mean()) if ok.any() else 0.0

    def index(self, positions) -> MixingResult:
        """Lacey's M for these positions, with the bins used and their mean count."""
        n, k, used, n_bar = self._used(positions)
        return MixingResult(lacey_index(n, k, self.p, self.min_per_bin), used, n_bar)

    lacey = index

    def ashton_valentin(self, positions) -> MixingResult:
        n, k, used, n_bar = self._used(positions)
        return MixingResult(ashton_valentin_index(n, k, self.p, self.min_per_bin), used, n_bar)

    def rsd(self, positions) -> float:
        n, k = self.counts(positions)
        return relative_standard_deviation(n, k, self.min_per_bin)


# -- the meridional flow map ----------------------------------------------------------------

class MeridionalMap(NamedTuple):
    """Azimuthal averages on an (r, y) grid; every array is (n_r, n_y) except the centres.

    Cells with fewer than ``min_count`` grains hold NaN velocities.
    """

    r_centres: np.ndarray
    y_centres: np.ndarray
    u_r: np.ndarray      # mean radial velocity (positive outward)
    u_y: np.ndarray      # mean axial velocity
    u_theta: np.ndarray  # mean azimuthal velocity (positive counter-clockwise about +axis)
    counts: np.ndarray


def _closed_bins(v: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Bin of each value for half-open bins [e_i, e_i+1), the last one closed; -1 outside."""
    i = np.searchsorted(edges, v, side="right") - 1
    i[v == edges[-1]] = edges.size - 2
    i[(v < edges[0]) | (v > edges[-1])] = -1
    return i


def meridional_average(positions, velocities, r_edges, y_edges, axis="y", origin=(0.0, 0.0, 0.0),
                       min_count: int = 1) -> MeridionalMap:
    """The page's meridional map: grain velocities averaged over azimuth onto (r, y) cells.

    ``r_edges`` and ``y_edges`` are cell edges (an int makes that many equal cells spanning
    the grains). Bins are half-open ``[lo, hi)`` with the last one closed; grains outside
    the grid are left out. A grain exactly on the axis takes its radial direction along
    the first other axis (x for a y or z axis, y for an x axis).
    """
    ax = _axis_index(axis)
    v = _points("velocities", velocities)
    r, h, e_r, e_t = _cylindrical(positions, ax, origin)
    if v.shape[0] != r.shape[0]:
        raise ValueError(f"{r.shape[0]} positions but {v.shape[0]} velocities")
    if np.isscalar(r_edges):
        r_edges = np.linspace(0.0, float(r.max()) if r.size else 1.0, int(r_edges) + 1)
    if np.isscalar(y_edges):
        y_edges = np.linspace(float(h.min()), float(h.max()), int(y_edges) + 1) if h.size else np.linspace(0, 1, int(y_edges) + 1)
    re = np.asarray(r_edges, dtype=np.float64)
    ye = np.asarray(y_edges, dtype=np.float64)
    for name, e in (("r_edges", re), ("y_edges", ye)):
        if e.ndim != 1 or e.size < 2 or (np.diff(e) <= 0).any():
            raise ValueError(f"{name} must be at least 2 strictly increasing values")
    nr, ny = re.size - 1, ye.size - 1
    ir, iy = _closed_bins(r, re), _closed_bins(h, ye)
    ok = (ir >= 0) & (iy >= 0)
    b = ir[ok] * ny + iy[ok]
    size = nr * ny
    cnt = np.bincount(b, minlength=size).astype(np.float64)
    ur = np.einsum("ij,ij->i", v[ok], e_r[ok])
    ut = np.einsum("ij,ij->i", v[ok], e_t[ok])
    uy = v[ok, ax]
    with np.errstate(invalid="ignore", divide="ignore"):
        keep = cnt >= max(1, int(min_count))
        mean = lambda w: np.where(keep, np.bincount(b, weights=w, minlength=size) / np.where(cnt > 0, cnt, 1), np.nan)
        UR, UY, UT = mean(ur), mean(uy), mean(ut)
    shape = (nr, ny)
    return MeridionalMap(0.5 * (re[:-1] + re[1:]), 0.5 * (ye[:-1] + ye[1:]), UR.reshape(shape), UY.reshape(shape),
                         UT.reshape(shape), cnt.astype(np.int64).reshape(shape))


# -- energy and speeds -----------------------------------------------------------------------

class KineticEnergy(NamedTuple):
    translational: float
    rotational: float

    @property
    def total(self) -> float:
        return self.translational + self.rotational


def _moving_masses(what: str, sim, velocities, inv_mass, material, materials):
    """(velocities (N, 3), masses (N,), the grains of `material` or None) in double
    precision: a kinematic grain's mass (and with `material`, that of a grain of another
    material) is 0."""
    if sim is not None:
        velocities = sim.get_velocities() if velocities is None else velocities
        inv_mass = sim.get_inv_mass() if inv_mass is None else inv_mass
    if velocities is None or inv_mass is None:
        raise TypeError(f"{what} needs a Simulation or velocities= and inv_mass=")
    v = _points("velocities", velocities)
    im = np.asarray(inv_mass, dtype=np.float64).ravel()
    if im.shape[0] != v.shape[0]:
        raise ValueError(f"{v.shape[0]} velocities but {im.shape[0]} inverse masses")
    m = np.divide(1.0, im, out=np.zeros_like(im), where=im > 0)
    chosen = _of_material(sim, materials, material, v.shape[0])
    return v, (m if chosen is None else np.where(chosen, m, 0.0)), chosen


def _of_material(sim, materials, material, n: int) -> np.ndarray | None:
    """The grains of `material` (None: all) as a mask, from `materials` or the Simulation's ids."""
    if material is None:
        return None
    if materials is None:
        if sim is None:
            raise TypeError("material= needs a Simulation or materials= (the grains' material ids)")
        materials = sim.get_material_ids()
    ids = np.asarray(materials).ravel()
    if ids.shape[0] != n or ids.dtype.kind not in "iu":
        raise ValueError(f"materials must be {n} integer material ids, got dtype {ids.dtype} and shape {ids.shape}")
    return ids == int(material)


def kinetic_energy(sim=None, *, velocities=None, angular_velocities=None, inv_mass=None,
                   inv_inertia=None, material: int | None = None, materials=None) -> KineticEnergy:
    """Translational ``sum m v^2 / 2`` and rotational ``sum I w^2 / 2`` kinetic energy.

    Pass a Simulation (its masses and moments of inertia are used: ``1 / inv_mass`` and
    ``1 / inv_inertia``), or the arrays by keyword. Kinematic grains (inverse mass 0: the
    user drives them) have no finite mass and are left out; so is the spin of a grain with
    inverse inertia 0. With ``material``, only the grains of that material id count (their
    ids from the Simulation, or ``materials=``). Sums are in double precision.
    """
    if sim is not None:
        angular_velocities = sim.get_angular_velocities() if angular_velocities is None else angular_velocities
        inv_inertia = sim.get_inv_inertia() if inv_inertia is None else inv_inertia
    v, m, chosen = _moving_masses("kinetic_energy", sim, velocities, inv_mass, material, materials)
    et = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
    er = 0.0
    if angular_velocities is not None:
        if inv_inertia is None:
            raise TypeError("angular velocities need inv_inertia")
        w = _points("angular_velocities", angular_velocities)
        ii = np.asarray(inv_inertia, dtype=np.float64).ravel()
        if w.shape[0] != v.shape[0] or ii.shape[0] != v.shape[0]:
            raise ValueError("angular velocities and inv_inertia must have one row per grain")
        inertia = np.divide(1.0, ii, out=np.zeros_like(ii), where=ii > 0)
        if chosen is not None:
            inertia = np.where(chosen, inertia, 0.0)
        er = 0.5 * float(np.sum(inertia * np.einsum("ij,ij->i", w, w)))
    return KineticEnergy(et, er)


def kinetic_energy_by_material(sim) -> dict:
    """{material id: KineticEnergy} for every material a grain of ``sim`` has."""
    ids = sim.get_material_ids()
    return {int(m): kinetic_energy(sim, material=int(m), materials=ids) for m in np.unique(ids)}


def granular_temperature(sim=None, *, velocities=None, inv_mass=None, material: int | None = None,
                         materials=None) -> float:
    """``T = (1/3) sum m |v - u|^2 / sum m``, ``u`` the mass-weighted mean velocity, over the
    grains with mass (of one material with ``material=``): the temperature the thermostat
    (``Simulation.set_thermostat``) holds. NaN without such grains."""
    v, m, _ = _moving_masses("granular_temperature", sim, velocities, inv_mass, material, materials)
    total = float(m.sum())
    if not total > 0:
        return math.nan
    u = (m[:, None] * v).sum(axis=0) / total
    d = v - u
    return float((m * np.einsum("ij,ij->i", d, d)).sum() / (3.0 * total))


def peak_speed(velocities) -> float:
    """The largest grain speed |v| (0 for no grains)."""
    v = _points("velocities", velocities)
    return float(np.sqrt(np.einsum("ij,ij->i", v, v).max())) if v.shape[0] else 0.0


class PeakSpeedSummary(NamedTuple):
    peak: float          # the worst single sample
    median: float        # the median of the per-sample peaks: the robust statistic
    peak_ratio: float    # both over the reference speed (NaN without one)
    median_ratio: float


def peak_speed_summary(peaks, reference: float | None = None, skip: int = 0) -> PeakSpeedSummary:
    """Summarise a series of per-sample peak speeds, as the page's guardrail does.

    ``reference`` is the fastest speed the machine can impart (a blade tip's
    ``omega * R``); ``skip`` drops leading samples (the page drops its initial 0). The
    median is the statistic to judge: the worst sample over thousands will catch a grain
    squeezed between a blade and a wall, which is physics, not an energy leak.
    """
    s = np.asarray(peaks, dtype=np.float64).ravel()[int(skip):]
    if s.size == 0:
        raise ValueError("no samples left after skip")
    peak, med = float(s.max()), float(np.median(s))
    if reference is None:
        return PeakSpeedSummary(peak, med, math.nan, math.nan)
    ref = float(reference)
    if not ref > 0:
        raise ValueError("reference speed must be > 0")
    return PeakSpeedSummary(peak, med, peak / ref, med / ref)


# -- wall loads --------------------------------------------------------------------------------

class WallLoadRecorder:
    """A time series of the loads grains put on one wall, and the power to drive it.

    Sign conventions. ``force`` and ``torque`` are what the grains exert ON the wall
    (``Simulation.get_wall_force`` / ``get_wall_torque``, about ``center``), over the last
    step. A motor turning the wall at angular velocity ``omega`` must supply the opposite
    torque, so the power it delivers to the grains is::

        power = -torque . omega

    positive while the wall does work on the bed (an impeller ploughing through grains
    feels a torque opposing its rotation). ``axial_torque = torque . axis`` is the torque
    about the axis a torque meter on the shaft would read (grains on the wall).

    Parameters
    ----------
    sim, wall:
        The simulation and wall index.
    center:
        Point the torque is taken about; default the ``center`` given to
        ``set_wall_velocity``.
    axis:
        Unit axis for ``axial_torque``; default the direction of ``omega`` (else +y).
    omega:
        Angular velocity of the wall: a 3-vector, a scalar (about ``axis``), a callable
        ``omega(t)`` returning either, or None to read the wall's ``ang_vel`` from
        ``set_wall_velocity`` at every sample (the velocity the grains actually feel).

    Call :meth:`sample` after a step (or pass the recorder as ``callback`` to
    :func:`peclet.dem.run`: it is callable as ``recorder(sim, step)``). Loads are those of
    the last step only, so sample every step for a faithful mean.
    """

    def __init__(self, sim, wall: int, center=None, axis=None, omega=None):
        self.sim = sim
        self.wall = int(wall)
        lin, ang, c = sim.get_wall_velocity(self.wall)  # also checks the wall exists
        self.center = np.asarray(c if center is None else center, dtype=np.float64).reshape(3)
        self._omega = omega
        if axis is None:
            w = self._omega_at(float(sim.time))
            n = np.linalg.norm(w)
            axis = w / n if n > 0 else (0.0, 1.0, 0.0)
        a = np.asarray(axis, dtype=np.float64).reshape(3)
        if not np.linalg.norm(a) > 0:
            raise ValueError("axis must be a non-zero vector")
        self.axis = a / np.linalg.norm(a)
        self._t, self._step, self._f, self._m, self._w = [], [], [], [], []

    def _omega_at(self, t: float) -> np.ndarray:
        om = self._omega
        if om is None:
            return np.asarray(self.sim.get_wall_velocity(self.wall)[1], dtype=np.float64)
        if callable(om):
            om = om(t)
        arr = np.asarray(om, dtype=np.float64)
        if arr.ndim == 0:
            return float(arr) * getattr(self, "axis", np.array([0.0, 1.0, 0.0]))
        return arr.reshape(3)

    def sample(self, step: int | None = None) -> None:
        """Record the current time, force, torque and angular velocity."""
        t = float(self.sim.time)
        self._t.append(t)
        self._step.append(-1 if step is None else int(step))
        self._f.append(np.asarray(self.sim.get_wall_force(self.wall), dtype=np.float64))
        self._m.append(np.asarray(self.sim.get_wall_torque(self.wall, tuple(self.center)), dtype=np.float64))
        self._w.append(self._omega_at(t))

    def __call__(self, sim, step: int) -> None:
        self.sample(step)

    def __len__(self) -> int:
        return len(self._t)

    @property
    def time(self) -> np.ndarray:
        return np.asarray(self._t)

    @property
    def steps(self) -> np.ndarray:
        return np.asarray(self._step, dtype=np.int64)

    @property
    def force(self) -> np.ndarray:
        """(S, 3) force of the grains on the wall."""
        return np.asarray(self._f).reshape(-1, 3)

    @property
    def torque(self) -> np.ndarray:
        """(S, 3) torque of the grains on the wall about ``center``."""
        return np.asarray(self._m).reshape(-1, 3)

    @property
    def omega(self) -> np.ndarray:
        return np.asarray(self._w).reshape(-1, 3)

    @property
    def axial_torque(self) -> np.ndarray:
        return self.torque @ self.axis

    @property
    def power(self) -> np.ndarray:
        """(S,) power the drive delivers to the grains, ``-torque . omega``."""
        return -np.einsum("ij,ij->i", self.torque, self.omega)

    def mean_power(self) -> float:
        return float(self.power.mean()) if len(self) else math.nan

    def as_dict(self) -> dict:
        return {"time": self.time, "step": self.steps, "force": self.force, "torque": self.torque,
                "omega": self.omega, "axial_torque": self.axial_torque, "power": self.power}
