"""Case 7: cohesive grains against the granular Bond number.

What is published. A pendular liquid bridge pulls two grains together with at most
F = 2 pi R gamma cos(theta) (equal spheres of radius R at contact; Willett et al.,
Langmuir 16 (2000) 9396), and the granular Bond number Bo = F / (m g) says how strong
that is against a grain's weight. Bulk behaviour is set by Bo:
- the angle of repose rises with cohesion (Samadani & Kudrolli, Phys. Rev. E 64 (2001)
  051301, wet glass beads; Nase, Vargas, Abatan & McCarthy, Powder Technol. 116 (2001)
  214, who defined Bo this way and measured the rise in heaps and drums), and so does a
  rotating drum's dynamic angle (Nase et al. 2001; in DEM with Willett's bridges: Jarray,
  Magnanimo & Luding, Powder Technol. 341 (2019) 126);
- a cohesive bed holds a vertical face up to a height set by its cohesion: with
  Mohr-Coulomb cohesion c and internal friction angle phi the critical height of an
  unsupported vertical cut is h_c = (4 c / (rho_b g)) tan(45 deg + phi / 2) (Terzaghi;
  any soil mechanics text), where c = sigma_t tan(phi) from the tensile strength of the
  bonds, which Rumpf (Chem. Ing. Tech. 30 (1958) 144) estimates for monosized spheres of
  porosity eps as sigma_t = ((1 - eps) / eps) F / d^2. For unit-mass grains of diameter d
  (rho_b = (1 - eps) 6 m / (pi d^3)) this is h_c / d = (2 pi / 3) Bo tan(phi)
  tan(45 + phi / 2) / eps. Both estimates are rough (Rumpf's coordination number k eps =
  pi, a straight failure plane), so the check is a bracket: a face of h_c / 2 stands, a
  face of 2 h_c falls.

Set-ups, in grain units (d = 1, m = 1, g = 1; _common): liquid bridges of volume V =
0.002 d^3 and contact angle 0, whose surface tension gives the Bond number asked for;
they rupture at Lian's (1 + theta / 2) V^(1/3) = 0.126 d. The heap and the drum are the
repose and drum cases with bridges between the grains (the rough floor's included; the
drum's wall is not wetted). A cohesive heap is no cone, so its angle is read by height
and base (heap_angle); the drum's is the drum case's surface fit over the middle half.
Both must rise with Bo, by at least MIN_RISE_DEG from Bo = 0 to 3: the published rises are
larger (tens of degrees over the Bond numbers of Nase et al.), the bar is set low enough
that one small heap or drum clears it above its scatter. The face is a slab, periodic across (z) and 5 d thick: a block
of width W and height H grown (packing fraction 0.55: porosity 0.45) against a back wall,
a floor and a retaining wall (all but the retaining wall wetted), settled, then the
retaining wall taken away. The block stands if fewer than 2 % of its grains move by more
than half a diameter; it falls if 3 % or more spill past the old face.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from peclet import builders, dem
from peclet.core import geom
from peclet.validation import drum, repose
from peclet.validation._common import (BULK_FRICTION, BULK_RESTITUTION, D, DT, G, RADIUS, add_wall, new_simulation,
                                       settle)

SOURCE = ("Willett et al., Langmuir 16 (2000) 9396; Nase et al., Powder Technol. 116 (2001) 214; Samadani & "
          "Kudrolli, Phys. Rev. E 64 (2001) 051301; Jarray et al., Powder Technol. 341 (2019) 126; Rumpf, Chem. "
          "Ing. Tech. 30 (1958) 144")

#: the liquid of every bridge (grain units)
BRIDGE_VOLUME = 0.002
#: the face's bracket around the Mohr-Coulomb height: a face this much below h_c stands, this much above falls
FACE_BRACKET = 2.0
#: the internal friction angle of the bulk for h_c: the dry repose angle of these grains
#: (mu = 0.5, mu_r = 0.1; test_repose: about 25 degrees)
INTERNAL_FRICTION_DEG = 25.0
#: a standing face: fewer than this fraction of its grains move by more than d / 2 (a few
#: grains of the free surface may roll off)
MOVED = 0.02
#: a fallen face: at least this fraction of its grains spill past the old face
SPILLED = 0.03
#: the heap's and the drum's angles must rise by at least this from Bo = 0 to Bo = 3 (degrees)
MIN_RISE_DEG = 5.0


def bridge_for_bond_number(bond: float, radius: float = RADIUS, mass: float = 1.0, gravity: float = G,
                           volume: float = BRIDGE_VOLUME, contact_angle: float = 0.0) -> dem.LiquidBridge:
    """The liquid bridge between equal grains whose largest pull, 2 pi R gamma cos(theta)
    at contact (Willett's closed form at s = 0), is ``bond`` times a grain's weight."""
    gamma = bond * mass * gravity / (2 * math.pi * radius * math.cos(math.radians(contact_angle)))
    return dem.LiquidBridge(gamma, contact_angle, volume)


def mohr_coulomb_height(bond: float, porosity: float, phi_deg: float = INTERNAL_FRICTION_DEG) -> float:
    """h_c / d = (2 pi / 3) Bo tan(phi) tan(45 + phi / 2) / eps (see the module notes)."""
    phi = math.radians(phi_deg)
    return (2 * math.pi / 3) * bond * math.tan(phi) * math.tan(0.25 * math.pi + 0.5 * phi) / porosity


@dataclass
class Face:
    bond: float
    height: float          # of the block, in d
    width: float
    n_grains: int
    porosity: float        # of the settled block
    moved: float           # the fraction of grains displaced by more than d / 2 after the release
    spilled: float         # the fraction of grains past the old face by more than d
    stands: bool
    falls: bool


def vertical_face(bond: float, height: float, *, width: float = 8.0, thickness: float = 5.0, dt: float = DT,
                  settle_time: float = 10.0, watch_time: float = 30.0, seed: int = 5, threads: int | None = None,
                  friction: float = BULK_FRICTION, rolling: float = 0.1) -> Face:
    """A cohesive block of ``height`` and ``width`` (in d) whose retaining wall is taken away."""
    rng_seed = seed
    top = height + 10.0
    sim = new_simulation(int(2 * width * height * thickness) + 64, (-1.0, -1.0, 0.0),
                         (width + 3 * height + 10.0, top, thickness), threads=threads, periodic=(False, False, True),
                         friction=friction, rolling_friction=rolling)
    bridge = bridge_for_bond_number(bond) if bond > 0 else 0.0
    sim.set_pair_material(0, 0, BULK_RESTITUTION, friction, rolling, cohesion=bridge)

    def half_space(normal, offset):
        b = geom.SceneBuilder()
        return add_wall(sim, b, b.add_leaf("half_space", [*normal, offset]), invert=False,
                        restitution=BULK_RESTITUTION, friction=friction)

    floor = half_space((0.0, 1.0, 0.0), 0.0)
    back = half_space((1.0, 0.0, 0.0), 0.0)
    retaining = half_space((-1.0, 0.0, 0.0), -width)     # grains live at x <= width
    for wall in (floor, back):
        sim.set_wall_material_id(wall, 0)                # wetted: bridges form with them too
    region = builders.BoxRegion((0.0, 0.0, 0.0), (width, height, thickness))
    sizes = builders.SizeDistribution.table([0.9 * D, 1.1 * D], [0.0, 1.0], basis="number")
    pk = builders.grow_packing(sim, region, 0.55, sizes, seed=rng_seed)
    r = sim.get_radii().astype(np.float64)
    sim.set_inv_mass(((RADIUS / r) ** 3).astype(np.float32))
    settle(sim, dt, max_time=3 * settle_time, min_time=settle_time, speed=0.02)
    x0 = sim.get_positions().astype(np.float64)
    sim.set_wall_transform(retaining, (1.0e3, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))   # taken away
    sim.run(int(round(watch_time / dt)), dt)
    x1 = sim.get_positions().astype(np.float64)
    d = x1 - x0
    d[:, 2] -= thickness * np.round(d[:, 2] / thickness)
    moved = float((np.linalg.norm(d, axis=1) > 0.5 * D).mean())
    spilled = float((x1[:, 0] > width + D).mean())
    return Face(bond, height, width, len(pk.indices), 1.0 - pk.packing_fraction, moved, spilled, moved < MOVED,
                spilled >= SPILLED)


def heap_angle(positions, floor_top: float, apex_radius: float = 2.0 * D, base_percentile: float = 95.0) -> float:
    """A heap's angle of repose by its height and base, tan(alpha) = H / R (the
    height-base method of powder testing, USP <1174>): H the top of the grains within
    ``apex_radius`` of the axis above the floor, R the radius holding ``base_percentile`` %
    of the grains (a clump that rolled away does not stretch it). A cohesive heap is no
    cone (a mound with a flat top and steep flanks), which a line fitted to its flank
    misreads; on a cone both give its angle."""
    p = np.asarray(positions, np.float64)
    r = np.hypot(p[:, 0], p[:, 2])
    height = float((p[r <= apex_radius, 1] + RADIUS).max()) - floor_top
    return math.degrees(math.atan2(height, float(np.percentile(r, base_percentile))))


def heap_at(bond: float, threads: int | None = None) -> float:
    """The angle (heap_angle) of case 3's lifted-cylinder heap at reduced size (tube radius
    5 d, 8 d of fill, mu = 0.5, mu_r = 0.1) with bridges of Bond number ``bond`` between
    the grains, the rough floor's included (0: dry)."""
    heap = repose.lifted_cylinder(0.5, 0.1, tube_radius=5.0, fill_height=8.0, floor_half_width=12.0,
                                  threads=threads, cohesion=bridge_for_bond_number(bond) if bond else None)
    return heap_angle(heap.positions, floor_top=1.0)   # the rough floor's top: its grains' tops


def drum_angle_at(bond: float, froude: float = 1e-2, min_time: float = 20.0, threads: int | None = None) -> float:
    """Case 5's dynamic angle at ``froude`` in a drum of radius 8 d, 4 d long, with bridges
    of Bond number ``bond`` between the grains (the drum's wall is not wetted; 0: dry)."""
    d = drum.Drum(radius=8.0, length=4.0, threads=threads, cohesion=bridge_for_bond_number(bond) if bond else None)
    return drum.sweep((froude,), drum=d, min_time=min_time)[0].angle_deg
