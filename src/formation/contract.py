"""The codes and constants the numpy engine and its compiled mirror share.

One place for every number both engines must agree on: mode, leader and
event codes, the formation tolerance, the tolerances of the safety filter's
geometry, ORCA's and the arcs' law. The numpy modules take their codes from
here (``supervisor.base.VR`` is :data:`VR`), and so do the kernels of
:mod:`formation.engine`: this module and the kernel modules are the files the
compiled engine is built from (``engine.cache.KERNEL_SOURCES``), so an edit
of a supervisor, a metric or a parameter declaration leaves numba's cache
untouched.

The layouts the kernels read (parameters, supervisor state, outputs) are not
written here: :mod:`formation.engine.layout` generates them from the numpy
declarations. Like :mod:`formation.schema`, this module imports nothing of
:mod:`formation`.
"""

from __future__ import annotations

__all__ = [
    "BACKUP_BACKUP", "BACKUP_FALLBACK", "BACKUP_NOMINAL", "BACKUP_SHY", "BACKUP_SLIDE", "BACKUP_SMOOTH",
    "BASELINE", "CASE1", "CASE2", "CASE3", "CASE4", "COLLISION", "DISCS_TINY", "FORMATION_TOL", "INTERVENTION",
    "NO_LEADER", "OBSTACLE_CASE", "OBSTACLE_LEADER", "PX_LEADER", "REF", "RVO_EPSILON", "SWITCH_TO_LL",
    "SWITCH_TO_VR", "VR", "VRR_LEADER",
]

# Modes: the first two of every supervisor, then each supervisor's own.
#: The reference's given input, and VR tracking (codes 0 and 1 of every supervisor's ``modes``).
REF, VR = 0, 1
#: Mode codes of the paper's four cases (``Proposed.modes[CASE1]`` is ``LL-case1``).
CASE1, CASE2, CASE3, CASE4 = 2, 3, 4, 5
#: Mode code of ``proposed``'s obstacle case (``Proposed.modes[OBSTACLE_CASE]`` is ``LL-obstacle``).
OBSTACLE_CASE = 6
#: Mode code of the baseline's l-l control (``Baseline.modes[BASELINE]`` is ``LL-baseline``).
BASELINE = 2

# Leader codes of an l-l law: a robot index (>= 0) or one of these virtual leaders.
#: No leader.
NO_LEADER = -1
#: The follower's own VRR (its desired place).
VRR_LEADER = -2
#: The virtual point P_x of case 3.
PX_LEADER = -3
#: The closest point of the follower's nearest obstacle (``proposed``'s obstacle case).
OBSTACLE_LEADER = -4

# Events (``events.EVENT_KINDS`` in this order).
#: A collision detected (eq. 9), a switch into an l-l mode, a switch out of one, a safety filter starting to
#: change a robot's commands, a body starting to touch an obstacle.
COLLISION, SWITCH_TO_LL, SWITCH_TO_VR, INTERVENTION, OBSTACLE_CONTACT = 0, 1, 2, 3, 4

#: A follower is "in formation" when it is within this distance of its place [m].
FORMATION_TOL = 0.5
#: Distances below this are taken as zero by the safety filter's disc geometry [m].
DISCS_TINY = 1e-12
#: RVO2's tolerance for parallel lines.
RVO_EPSILON = 1e-5

# The backup filter (formation.safety.backup_chain, formation.safety.backup).
#: Codes of ``BackupState.stage``: nominal, smooth, fallback (as the one-step filter's), the committed backup, slide.
BACKUP_NOMINAL, BACKUP_SMOOTH, BACKUP_FALLBACK, BACKUP_BACKUP, BACKUP_SLIDE = 0, 1, 2, 3, 4
#: Backup profiles are designed with rates this much below the limits, so rounding never exceeds them.
BACKUP_SHY = 1.0 - 1e-9

# The arcs' law (formation.arcs): the closest distance of two robots along one step.
#: Default absolute tolerance of the certified minimum [m].
TOL = 1e-9
#: The tolerance is at least this fraction of the pair's coordinate scale (the rounding of its positions is
#: about 2**-52 of it): 5.7e-14, so 1e-9 m holds up to 17 km.
REL_TOL = 2.0**-44
#: Rounding margin of a position difference, relative to the scale (a few ulp of each coordinate).
ROUND = 2.0**-49
#: Relative rounding margin of the Taylor polynomial (on the sum of its terms' magnitudes).
MARGIN = 8.0 * 2.0**-52
#: ``1 / 4!`` of the remainder, enlarged to cover the rounding of its bound.
REM = (1.0 + 64.0 * 2.0**-52) / 24.0
#: Absolute rounding margin of a distance [m]: the squares of smaller distances are subnormal.
TINY = 1e-150
#: Largest number of halvings of ``[0, dt]`` and of open intervals of one pair.
MAX_DEPTH, MAX_LIVE = 60, 1024
#: Rounding margin of the cheap bounds (``arcs.skip_margin``), relative to the coordinate scale: far above the
#: rounding of the positions and distances they compare (about ``2**-48`` of the scale), below a nanometre up to
#: 17 km.
SKIP_PAD = 2.0**-44
#: A step's closest distance counts as a dip below its ends (``formation.arc_tally``) when it is more than this
#: [m] (plus the step's ``arcs.skip_margin``) below both. A micrometre: robots in formation wobble by up to about
#: that between the steps, and resolving it would send a few percent of their pair-steps to the law.
DIP = 1e-6
# Columns of the pairs' constants (``arcs._constants``).
XI, YI, THI, VI, WI, XJ, YJ, THJ, VJ, WJ = range(10)
K1I, K2I, K3I, K4I, K5I, K1J, K2J, K3J, K4J, K5J = range(10, 20)
S1, S2, S3, S4, S5, S6, S7, DR = range(20, 28)
NCOL = 28
