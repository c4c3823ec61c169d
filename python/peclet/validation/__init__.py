"""The published validation cases, as a user can rerun them.

This package ships in the wheel on purpose: it is how anyone checks peclet against the
published laws of granular flow on their own machine, at the sizes they choose, with the
same code the project's evidence comes from. Each case module states its law, its source
(``SOURCE``) and its tolerances (module constants) next to the code that builds the scene
and measures the number, so the tests (tests/validation, reduced sizes), the docs page
(docs/validation/index.qmd, larger sizes) and a user's rerun cannot drift apart::

    from peclet.validation import repose
    heap = repose.lifted_cylinder(friction=0.5, rolling=0.1)
    print(heap.angle_deg, "+-", heap.angle_std, "deg;", repose.SOURCE)

The cases:

===========  ==========================================================================
module       case
===========  ==========================================================================
impacts      single-sphere impacts: normal restitution (wall, grain pair, moving wall),
             oblique impacts against the rigid-body impulse solution, slide-to-roll 5/7
hopper       flat-bottomed silo discharge against Beverloo; fill-height independence;
             container constructions (exact solids, void unions, peclet.builders.hopper,
             conical hoppers: peclet.builders.conical_hopper and a difference of cones)
repose       angle of repose of a lifted-cylinder heap against friction and rolling
             resistance
janssen      base load of a narrow column against Janssen's saturation length
drum         rotating-drum regimes against the Froude number (Mellmann)
mixer        Lacey index in the stirred-column page's reduced column, pitched vs flat
cohesion     liquid bridges against the granular Bond number: a vertical face against
             Mohr-Coulomb with Rumpf's cohesion; heap and drum angles rising with Bo
segregation  radial segregation of a bidisperse bed in a rotating drum (a small core)
bulk         bulk tests as run functions for peclet.ensemble / peclet.calibrate: angle of
             repose, discharge rate, drum dynamic angle, bulk density after pouring
===========  ==========================================================================

All cases but the mixer are in grain units (d = 1, g = 1, dt = 0.01; see _common).
Nothing here is tuned per case: the material is the stirred-column page's unless a
case varies it on purpose, and every tolerance is a module constant.
"""

from peclet.validation.bulk import bulk_density, discharge_rate, drum_angle, repose_angle  # noqa: E402

__all__ = ["repose_angle", "discharge_rate", "drum_angle", "bulk_density"]
