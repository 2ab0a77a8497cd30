"""The built-in parts of ``formation``, registered in one place.

Importing this module registers, in this order:

* the robot models (:mod:`formation.dynamics`: ``bicycle``, ``unicycle``,
  ``unicycle-accel``, each by ``@register_dynamics`` in its module);
* the supervisors of the paper (:mod:`formation.supervisor`: ``baseline``,
  ``proposed``, ``vr-only``, by ``@register``);
* today's methods to compare with (:mod:`formation.comparators`: ``cbf``,
  ``orca``, by ``@register``);
* the wrappers around any supervisor (:mod:`formation.safety`: ``filter``,
  ``backup``, by ``register_wrapper``).

``import formation`` imports it first, so every name is known wherever the
package is used. A part from outside the package registers itself the same
way from its own code (``docs/architecture.md``, "Seams").
"""

from __future__ import annotations

from formation import comparators, dynamics, safety, supervisor

__all__ = ["PARTS"]

#: The packages whose import registers the built-in parts, in registration order.
PARTS = (dynamics, supervisor, comparators, safety)
