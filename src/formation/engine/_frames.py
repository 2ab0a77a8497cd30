"""The named groups of arrays the stages of the compiled loop pass each other.

A stage takes a few of these instead of a dozen arrays: :class:`Geo` is
``supervisor.geometry.Geometry`` of one scenario at one step; the others are
each stage's scratch, allocated once per scenario by
:func:`formation.engine._loop.run_scenario` (unmanaged views,
:func:`formation.engine._tuples.unmanaged_all`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

__all__ = [
    "ArcsWork", "BackupWork", "CbfWork", "Conflicts", "Events", "FilterWork", "Geo", "OrcaWork", "PairsWork",
    "SupervisorPack",
]


class Geo(NamedTuple):
    """One scenario's ``Geometry`` at a step: poses ``x`` (N, 3), headings ``e`` and normals ``en`` (N, 2),
    control-point velocities ``vel``, distances ``rho`` (N, N; ``inf`` where not stored), the VRRs ``vrr`` and
    their velocities ``vrr_vel``, VR tracking's inputs ``u_vr`` (N, 2) and the near list ``near``
    (:mod:`formation.engine._pairs`)."""

    x: Any
    e: Any
    en: Any
    vel: Any
    rho: Any
    vrr: Any
    vrr_vel: Any
    u_vr: Any
    near: Any


class Conflicts(NamedTuple):
    """``Geometry.conflicts``: with the reference, with a follower, the nearest such follower (N,)."""

    with_ref: Any
    any_f: Any
    nearest: Any


class PairsWork(NamedTuple):
    """The pairs' pass: distances ``rho`` and guards ``guard`` (N, N), the lazy tally's candidates ``lz``,
    positions and marks ``xy`` (``XY_ROWS``, N), the near list ``near``."""

    rho: Any
    guard: Any
    lz: Any
    xy: Any
    near: Any


class ArcsWork(NamedTuple):
    """The arcs' pass: ``xy`` (the pairs' positions), ``ct`` (``CT_ROWS``, N), running minima ``mc`` and
    distances ``rk`` of each pair, the arcs' law's scratch ``work``."""

    xy: Any
    ct: Any
    mc: Any
    rk: Any
    work: Any


class FilterWork(NamedTuple):
    """The safety filter's scratch: endpoints ``E``, predictions ``P`` (N, 3), velocities ``V``, the QP's rows
    ``A`` (N, 2), required distances ``R`` and ``b`` (N,), candidates ``q`` (4, N), the arcs' law's ``work``, and
    the discs a follower keeps out of, centres ``C`` (N, 3) and radii ``CR`` (N,) (``_filter.discs``); the
    followers the robots above keep clear of ``PR`` (N,; 1.0 or 0.0), those left with no passing input ``UM``
    (N,), and the nominal commands ``U0`` (N, 2) (``_filter.filter_step``'s passes); for ``_filter._promote``,
    the new order ``O`` (N,; int) and, in it, the poses ``XP`` (N, 3), distances ``RP`` (N, N), nominal
    commands ``UP`` and the commands filtered ``U0P``, last step's velocities ``VP`` (N, 2), ``PRP``, ``UMP``
    (N,) and the robots changed ``AP`` (N,; bool)."""

    E: Any
    P: Any
    V: Any
    R: Any
    A: Any
    b: Any
    q: Any
    work: Any
    C: Any
    CR: Any
    PR: Any
    UM: Any
    U0: Any
    O: Any
    XP: Any
    RP: Any
    UP: Any
    U0P: Any
    VP: Any
    PRP: Any
    UMP: Any
    AP: Any


class BackupWork(NamedTuple):
    """The backup filter's state and scratch (:mod:`formation.engine._backup`).

    The committed plans as of this step: positions ``P`` (N, K + 1, 2), commands ``U`` (N, K, 2), speed bounds
    ``VB``, family index ``BK`` (int64), matched speeds ``VM`` (N,), barriers ``S`` (N, N); the counters ``ints``
    (5, N) int64 (rows ``_backup.STAGE`` ...), ``best`` (N,); scratch: ``err`` (N,), ``flags`` (2, N) bool, the
    other robots ``oi`` (N,) int64 with their barriers ``req`` and distances ``rho`` (N,), the candidate plans'
    positions ``cp`` (C, K + 1, 2), commands ``cu`` (C, K, 2), speed bounds ``cb`` (C,) and clearances ``cl``
    (C, N), C the size of the family.
    """

    P: Any
    U: Any
    VB: Any
    BK: Any
    VM: Any
    S: Any
    ints: Any
    best: Any
    err: Any
    flags: Any
    oi: Any
    req: Any
    rho: Any
    cp: Any
    cu: Any
    cb: Any
    cl: Any


class OrcaWork(NamedTuple):
    """orca's scratch: ``of`` (9, N, 2), ``o1`` (2, N), ``oi`` (4, N) int64 (rows: engine/_orca.py)."""

    of: Any
    o1: Any
    oi: Any


class CbfWork(NamedTuple):
    """cbf's QP scratch (engine/_cbf.py ``scratch``)."""

    A: Any
    G: Any
    lu: Any
    vec: Any
    piv: Any
    flags: Any


class Events(NamedTuple):
    """One scenario's event rows: ints ``ev_i`` (cap, 8), floats ``ev_f`` (cap, 4)."""

    ev_i: Any
    ev_f: Any


class SupervisorPack(NamedTuple):
    """What the kernels know of a supervisor (:func:`formation.engine.layout.pack_supervisor` fills it).

    Its code in the loop's dispatch (:mod:`formation.engine.registry`), the safety filter's prediction code around
    it (0: none), whether the backup filter is around it (``backed``, 0 or 1), each mode's l-l flag and case, and
    the parameter packs (a pack its supervisor does not read
    holds the declaration's defaults). Defined here, not generated, so that :func:`formation.engine._loop.run_batch`
    can rebuild it inside its parallel loop: numba's parallel loop takes flat tuples only.
    """

    code: Any
    prediction: Any
    backed: Any
    mode_ll: Any
    mode_case: Any
    ll: Any
    switch: Any
    filter: Any
    cbf: Any
    orca: Any
    backup: Any
