"""Today's safety methods as supervisors, for comparison with ``proposed``.

``cbf``: VR tracking filtered by unicycle barrier certificates (Robotarium
style, :mod:`formation.comparators.cbf`); ``orca``: VR tracking's preferred
velocities through ORCA (RVO2, :mod:`formation.comparators.orca`). Both drive
the point a distance ``L`` ahead of each control point as a single integrator
(:mod:`formation.comparators.projection`). Their optional dependencies
(``qpsolvers``, ``pyrvo``: ``pip install 'formation-control[reference]'``) are imported
only when the reference solvers are selected.
"""

from formation.comparators import cbf, orca  # noqa: F401  (registration)
from formation.comparators.cbf import CBF, DEFAULT_CBF, CBFParams
from formation.comparators.orca import DEFAULT_ORCA, ORCA, ORCAParams

__all__ = ["CBF", "DEFAULT_CBF", "DEFAULT_ORCA", "ORCA", "CBFParams", "ORCAParams"]
