"""The ``cbf`` supervisor of one scenario at one step (:class:`formation.comparators.cbf.CBF`).

:func:`cbf_step` mirrors ``CBF.step``: the nominal inputs clipped to the
actuator limits, the points ahead and their velocities
(:mod:`formation.comparators.projection`), the certificates
(``barrier_constraints``), the batched box QP (``solve_box_qp``: its
Lawson-Hanson loop ``_nnqp`` one scenario at a time, which is what the
batched loop computes for each) and the variants ``priority = "ordered"``
(``cbf_ordered``) and ``deadlock = "right-hand"`` (``break_deadlocks``).

The numpy solver's three non-elementwise operations are reproduced, not
approximated:

* ``np.einsum`` of a contiguous reduction (``A w``, ``A A'``, ``G s``):
  numpy's ``sum_of_products_contig_contig_outstride0_two`` at the x86-64
  baseline (two lanes, blocks of eight unrolled backwards, no fused
  multiply-add), :func:`sumprod`; ``A' lam`` sums in order (:func:`box_qp`);
* ``np.linalg.solve``: the same LAPACK ``dgesv`` numpy calls, on the same
  column-major copy (:mod:`formation.engine._lapack`, :func:`dgesv`);
* ``h ** 3`` (``class_k = "cubic"``): numpy itself through ``objmode``
  (its SIMD power differs from libm's ``pow`` in the last bit on this
  machine), :func:`cubes`.

``np.clip`` is the loop numpy uses for scalar bounds (:func:`npclip`),
``np.max`` and ``np.argmax``/``argmin`` propagate or pick NaN as numpy's do.
``cp`` is the scenario's :class:`~formation.comparators.cbf.CBFParams` pack
(:data:`formation.engine.layout.CBFPack`: ``cubic``, ``ordered`` and
``right_hand`` for ``class_k``, ``priority`` and ``deadlock``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import llvmlite.binding as llb  # type: ignore[import-untyped]
import numpy as np
from llvmlite import ir
from numba import cfunc, njit, objmode, types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.linalg import LinAlgError

from formation.engine._filter import maximum
from formation.engine._lapack import numpy_dgesv

_inline = njit(inline="always", cache=True, error_model="numpy")
# Explicit signatures: one compiled version each (literal arguments would give numba one per constant).
_F1, _F2, _I1, _B2 = types.float64[::1], types.float64[:, ::1], types.int64[::1], types.boolean[:, ::1]
_i8, _f8 = types.int64, types.float64

#: Rows of the vector scratch ``vec`` (:func:`scratch`).
R_B, R_C, R_LAM, R_S, R_W, R_W0, R_FREE, R_OUT, R_WALL, R_WNOM, R_PUSH, R_P, R_H, R_R = range(14)
#: The certificates' tiny distance (``qp.barrier_constraints``).
TINY = 1e-12

# -- numpy's LAPACK ------------------------------------------------------------

_DGESV = "formation_numpy_dgesv"


def _register() -> None:
    """Give the kernels' ``dgesv`` symbol numpy's function, or a stand-in that does nothing where there is none.

    The kernels must link either way; ``batch.unsupported`` refuses cbf without numpy's ``dgesv``.
    """
    addr = numpy_dgesv()
    if addr is None:  # pragma: no cover - numpy's wheels have it
        addr = cfunc(types.void(*[types.voidptr] * 8))(lambda n, nrhs, a, lda, ipiv, b, ldb, info: None).address
    llb.add_symbol(_DGESV, addr)


_register()


def _dgesv(typingctx: Any, n: Any, a: Any, ipiv: Any, b: Any) -> Any:
    """Typing and code of :func:`dgesv`: ``dgesv(&n, &1, a, &n, ipiv, b, &n, &info)``, returns ``info``."""
    sig = types.int64(types.int64, a, ipiv, b)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        n_v, a_v, ip_v, b_v = args
        i64 = ir.IntType(64)
        ip, dp = i64.as_pointer(), ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ip, ip, dp, ip, ip, dp, ip, ip])
        fn = cgutils.get_or_insert_function(builder.module, fnty, _DGESV)
        a_arr = context.make_array(signature.args[1])(context, builder, a_v)
        ip_arr = context.make_array(signature.args[2])(context, builder, ip_v)
        b_arr = context.make_array(signature.args[3])(context, builder, b_v)
        pn = cgutils.alloca_once_value(builder, n_v)
        one = cgutils.alloca_once_value(builder, ir.Constant(i64, 1))
        info = cgutils.alloca_once_value(builder, ir.Constant(i64, 0))
        builder.call(fn, [pn, one, a_arr.data, pn, ip_arr.data, b_arr.data, pn, info])
        return builder.load(info)

    return sig, codegen


#: ``dgesv(n, a, ipiv, b)``: numpy's LAPACK solve of the column-major ``n x n`` ``a`` for ``b`` (in place).
dgesv = cast(Callable[..., int], intrinsic(_dgesv))

# -- numpy's reductions ----------------------------------------------------------


@_inline
def npclip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` with scalar bounds (numpy's loop for them: NaN stays NaN, ``-0.0`` stays)."""
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@njit(types.float64(_F2, _i8, _F2, _i8, _i8), cache=True, error_model="numpy")
def sumprod(a, i: int, b, j: int, n: int) -> float:
    """``np.einsum`` of ``a[i, :n] . b[j, :n]`` (a contiguous reduction; see the module docstring)."""
    s0 = 0.0
    s1 = 0.0
    k = 0
    while n - k >= 8:
        t0 = a[i, k + 6] * b[j, k + 6] + s0
        t1 = a[i, k + 7] * b[j, k + 7] + s1
        t0 = a[i, k + 4] * b[j, k + 4] + t0
        t1 = a[i, k + 5] * b[j, k + 5] + t1
        t0 = a[i, k + 2] * b[j, k + 2] + t0
        t1 = a[i, k + 3] * b[j, k + 3] + t1
        s0 = a[i, k] * b[j, k] + t0
        s1 = a[i, k + 1] * b[j, k + 1] + t1
        k += 8
    while k < n:
        s0 = a[i, k] * b[j, k] + s0
        s1 = (a[i, k + 1] * b[j, k + 1] if k + 1 < n else 0.0) + s1
        k += 2
    return 0.0 + (s0 + s1)


@njit(types.int64(_F2, _i8, _i8, _f8), cache=True, error_model="numpy")
def _arg_np(v, row: int, n: int, sign: float) -> int:
    """``np.argmax`` (``sign = 1``) or ``np.argmin`` (``-1``) of ``v[row, :n]``: the first NaN, else the first best.

    ``sign * x > sign * best`` is ``x > best`` or ``x < best`` exactly (negation is exact, infinities included).
    """
    k = 0
    best = v[row, 0]
    if best != best:
        return 0
    for i in range(1, n):
        x = v[row, i]
        if x != x:
            return i
        if sign * x > sign * best:
            best = x
            k = i
    return k


@_inline
def argmax_np(v, row: int, n: int) -> int:
    """``np.argmax`` of ``v[row, :n]``: the first NaN, else the first largest."""
    return _arg_np(v, row, n, 1.0)


@_inline
def argmin_np(v, row: int, n: int) -> int:
    """``np.argmin`` of ``v[row, :n]``: the first NaN, else the first smallest."""
    return _arg_np(v, row, n, -1.0)


@njit(types.void(_F2, _i8), cache=True, error_model="numpy")
def cubes(vec, n: int) -> None:
    """``vec[R_H, :n] ** 3`` computed by numpy (``objmode``), in place."""
    h = np.empty(n)
    for i in range(n):
        h[i] = vec[R_H, i]
    with objmode(out="float64[:]"):
        out = np.ascontiguousarray(h**3, dtype=np.float64)
    for i in range(n):
        vec[R_H, i] = out[i]


# -- the QP (formation.comparators.qp) ---------------------------------------------


@njit(types.boolean(_F2, _F2, _i8, _i8, _f8, _F1, _I1, _B2), cache=True, error_model="numpy")
def nnqp(G, vec, m: int, max_iter: int, tol: float, lu, piv, flags) -> bool:
    """``qp._nnqp`` of one scenario: ``lam`` into ``vec[R_LAM]`` from ``G`` (m, m) and ``c = vec[R_C]``; done?"""
    P = flags[0]
    dmax = G[0, 0]
    for i in range(m):
        vec[R_LAM, i] = 0.0
        P[i] = False
        dmax = maximum(dmax, G[i, i])
    ridge = 1e-13 * maximum(dmax, 1.0)
    for _ in range(max_iter):
        for j in range(m):  # Gm, column-major, and the right-hand side
            dj = ridge if P[j] else 1.0
            for i in range(m):
                g = G[i, j] if (P[i] and P[j]) else 0.0
                lu[j * m + i] = g + (1.0 if i == j else 0.0) * dj
            vec[R_S, j] = vec[R_C, j] if P[j] else 0.0
        if dgesv(m, lu, piv, vec[R_S]) != 0:
            raise LinAlgError("Singular matrix")
        pos = True
        for j in range(m):
            if not P[j]:
                vec[R_S, j] = 0.0
            elif not vec[R_S, j] > 0.0:
                pos = False
        for i in range(m):  # w = c - G s, -inf on the passive set; the most violated constraint
            vec[R_W, i] = -math.inf if P[i] else vec[R_C, i] - sumprod(G, i, vec, R_S, m)
        k = argmax_np(vec, R_W, m)
        if pos:
            for j in range(m):
                vec[R_LAM, j] = vec[R_S, j]
            if vec[R_W, k] > tol:
                P[k] = True
                continue
            return True
        for j in range(m):  # not positive: step back towards lam until a passive entry hits 0
            la, s = vec[R_LAM, j], vec[R_S, j]
            den = la - s
            vec[R_W, j] = la / (den if den > 0 else 1.0) if (P[j] and s <= 0.0) else math.inf
        jmin = argmin_np(vec, R_W, m)
        alpha = vec[R_W, jmin]
        for j in range(m):
            la = vec[R_LAM, j]
            ls = la + alpha * (vec[R_S, j] - la)
            P[j] = P[j] and ls > 0.0 and j != jmin
            vec[R_LAM, j] = ls if P[j] else 0.0
    return False


@njit(types.boolean(_F2, _F2, _i8, _i8, _i8, _f8, _F2, _F1, _I1, _B2), cache=True, error_model="numpy")
def active_set(A, vec, m: int, V: int, max_iter: int, tol: float, G, lu, piv, flags) -> bool:
    """``qp._active_set`` of rows ``A[:m]``, ``vec[R_B, :m]`` and nominal ``vec[R_W0]``: ``vec[R_FREE]``; converged?"""
    for i in range(m):
        vec[R_C, i] = vec[R_B, i] - sumprod(A, i, vec, R_W0, V)
        for k in range(i + 1):
            g = sumprod(A, i, A, k, V)
            G[i, k] = g
            G[k, i] = g
    done = nnqp(G, vec, m, max_iter, tol, lu, piv, flags)
    for v in range(V):
        acc = 0.0
        for i in range(m):
            acc = A[i, v] * vec[R_LAM, i] + acc
        vec[R_FREE, v] = vec[R_W0, v] + acc
    return done


@njit(types.boolean(_F2, _F2, _i8, _i8, _f8, _f8), cache=True, error_model="numpy")
def _feasible(A, vec, m: int, V: int, bound: float, tol: float) -> bool:
    """``qp._feasible`` of ``w = vec[R_FREE]`` against rows ``A[:m]``, ``vec[R_B, :m]``."""
    bmax = abs(vec[R_B, 0])
    gap = vec[R_B, 0] - sumprod(A, 0, vec, R_FREE, V)
    for i in range(1, m):
        bmax = maximum(bmax, abs(vec[R_B, i]))
        gap = maximum(gap, vec[R_B, i] - sumprod(A, i, vec, R_FREE, V))
    scale = 1.0 + maximum(bmax, bound)
    wmax = abs(vec[R_FREE, 0])
    finite = True
    for v in range(V):
        wmax = maximum(wmax, abs(vec[R_FREE, v]))
        finite = finite and math.isfinite(vec[R_FREE, v])
    return finite and (gap <= tol * scale) and (wmax - bound <= tol * scale)


@njit(types.void(_F2, _F2, _i8, _i8, _f8, types.Tuple((_i8, _f8)), _F2, _F1, _I1, _B2), cache=True,
      error_model="numpy")
def box_qp(A, vec, m: int, V: int, bound: float, limits, G, lu, piv, flags) -> None:
    """``qp.solve_box_qp`` of one scenario: rows ``A[:m]``, ``vec[R_B, :m]``, nominal ``vec[R_W0]``.

    ``limits`` is the solver's ``(max_iter, tol)``. The solution goes to
    ``vec[R_OUT]``; the box rows, when needed, to ``A[m:m + 2V]``,
    ``vec[R_B, m:m + 2V]``.
    """
    max_iter, tol = limits
    need = False
    for i in range(m):
        need = need or (vec[R_B, i] - sumprod(A, i, vec, R_W0, V)) > tol
    if not need:
        for v in range(V):
            vec[R_OUT, v] = vec[R_W0, v]
        return
    active_set(A, vec, m, V, max_iter, tol, G, lu, piv, flags)  # converged or not: QPInfo only
    fmax = abs(vec[R_FREE, 0])
    for v in range(V):
        fmax = maximum(fmax, abs(vec[R_FREE, v]))
        vec[R_OUT, v] = vec[R_FREE, v]
    if not fmax > bound * (1.0 + tol):
        return
    for k in range(V):  # qp._with_box: eye, then -eye
        for v in range(V):
            one = 1.0 if v == k else 0.0
            A[m + k, v] = one
            A[m + V + k, v] = -one
        vec[R_B, m + k] = -bound
        vec[R_B, m + V + k] = -bound
    done_b = active_set(A, vec, m + 2 * V, V, max_iter, tol, G, lu, piv, flags)  # boxed, into R_FREE
    ok = done_b and _feasible(A, vec, m, V, bound, 1e3 * tol)
    for v in range(V):  # R_OUT holds the free solution
        vec[R_OUT, v] = npclip(vec[R_FREE, v] if ok else vec[R_OUT, v], -bound, bound)


# -- the certificates and the variants ------------------------------------------------


@_inline
def _alpha(vec, n: int, cp) -> None:
    """``alpha(h)`` in place of ``h = vec[R_H, :n]``: ``gamma h`` or ``gamma h ** 3``."""
    if cp.cubic:
        cubes(vec, n)
    for i in range(n):
        vec[R_H, i] = cp.gamma * vec[R_H, i]


@njit(cache=True, error_model="numpy")  # ``cp`` is a pack: typed at its first call
def joint_rows(A, vec, N: int, s: float, cp) -> int:
    """``qp.barrier_constraints``: rows ``A[:M]``, ``vec[R_B, :M]`` of all pairs; the points ahead in ``vec[R_P]``."""
    V = 2 * (N - 1)
    rx, ry = vec[R_WALL, 0], vec[R_WALL, 1]  # the reference point's velocity
    m = 0
    for i in range(N):
        for j in range(i + 1, N):
            ex = vec[R_P, 2 * i] - vec[R_P, 2 * j]
            ey = vec[R_P, 2 * i + 1] - vec[R_P, 2 * j + 1]
            r = math.hypot(ex, ey)
            vec[R_R, m] = r  # for the rows, after alpha(h)
            vec[R_H, m] = r * r - s * s
            m += 1
    _alpha(vec, m, cp)
    m = 0
    for i in range(N):
        for j in range(i + 1, N):
            ex = vec[R_P, 2 * i] - vec[R_P, 2 * j]
            ey = vec[R_P, 2 * i + 1] - vec[R_P, 2 * j + 1]
            r = vec[R_R, m]
            nx, ny = (ex / r, ey / r) if r > TINY else (1.0, 0.0)
            for v in range(V):
                A[m, v] = 0.0
            if i > 0:
                A[m, 2 * i - 2] = nx
                A[m, 2 * i - 1] = ny
            A[m, 2 * j - 2] = -nx
            A[m, 2 * j - 1] = -ny
            f0, f1 = (nx, ny) if i == 0 else (0.0, 0.0)
            vec[R_B, m] = -vec[R_H, m] / (2.0 * maximum(r, TINY)) - ((0.0 + f0 * rx) + f1 * ry)
            m += 1
    return m


@_inline
def _stuck(wx: float, wy: float, nx: float, ny: float, rx: float, ry: float, cp) -> bool:
    """``variants.stuck`` of one follower: certified ``w``, nominal ``n``, the reference's ``r``."""
    nominal = math.hypot(nx - rx, ny - ry)
    return (math.hypot(wx - rx, wy - ry) < cp.deadlock_ratio * nominal) and (nominal > cp.deadlock_far)


@_inline
def _push(vec, row: int, f: int, rx: float, ry: float, push: float, out: int) -> None:
    """``variants.push_right`` of follower ``f`` of ``vec[row]`` into ``vec[out]``."""
    nx, ny = vec[row, 2 * f], vec[row, 2 * f + 1]
    relx, rely = nx - rx, ny - ry
    n = math.hypot(relx, rely)
    d = n if n > 0.0 else 1.0
    vec[out, 2 * f] = nx + push * (rely / d)
    vec[out, 2 * f + 1] = ny + push * (-relx / d)


@njit(cache=True, error_model="numpy")  # ``cp`` is a pack: typed at its first call
def joint(A, vec, N: int, s: float, bound: float, cp, G, lu, piv, flags) -> None:
    """``cbf_velocities`` with ``priority = "none"``: the joint QP (and the deadlock rule) into ``vec[R_WALL, 2:]``."""
    F = N - 1
    V = 2 * F
    max_iter, tol = int(cp.max_iter), cp.tol
    rx, ry = vec[R_WALL, 0], vec[R_WALL, 1]
    m = joint_rows(A, vec, N, s, cp)
    for v in range(V):
        vec[R_W0, v] = vec[R_WNOM, v]
    box_qp(A, vec, m, V, bound, (max_iter, tol), G, lu, piv, flags)
    if cp.right_hand:  # variants.break_deadlocks
        any_stuck = False
        for f in range(F):
            st = _stuck(vec[R_OUT, 2 * f], vec[R_OUT, 2 * f + 1], vec[R_WNOM, 2 * f], vec[R_WNOM, 2 * f + 1],
                        rx, ry, cp)
            vec[R_PUSH, 2 * f] = vec[R_WNOM, 2 * f]
            vec[R_PUSH, 2 * f + 1] = vec[R_WNOM, 2 * f + 1]
            if st:
                _push(vec, R_WNOM, f, rx, ry, cp.deadlock_push, R_PUSH)
            any_stuck = any_stuck or st
        if any_stuck:
            for v in range(V):
                vec[R_W0, v] = vec[R_PUSH, v]
            box_qp(A, vec, m, V, bound, (max_iter, tol), G, lu, piv, flags)
    for v in range(V):
        vec[R_WALL, 2 + v] = vec[R_OUT, v]


@njit(cache=True, error_model="numpy")  # ``cp`` is a pack: typed at its first call
def ordered(A, vec, N: int, s: float, bound: float, cp, G, lu, piv, flags) -> None:
    """``variants.cbf_ordered``: one QP per follower, F1 first, into ``vec[R_WALL, 2:]`` (``known``)."""
    max_iter, tol = int(cp.max_iter), cp.tol
    rx, ry = vec[R_WALL, 0], vec[R_WALL, 1]
    for k in range(1, N):
        px, py = vec[R_P, 2 * k], vec[R_P, 2 * k + 1]
        for j in range(k):
            r = math.hypot(vec[R_P, 2 * j] - px, vec[R_P, 2 * j + 1] - py)
            vec[R_R, j] = r  # for the rows, after alpha(h)
            vec[R_H, j] = r * r - s * s
        _alpha(vec, k, cp)
        for j in range(k):
            ex, ey = vec[R_P, 2 * j] - px, vec[R_P, 2 * j + 1] - py
            r = vec[R_R, j]
            nx, ny = (ex / r, ey / r) if r > TINY else (1.0, 0.0)
            A[j, 0] = -nx
            A[j, 1] = -ny
            known = (0.0 + nx * vec[R_WALL, 2 * j]) + ny * vec[R_WALL, 2 * j + 1]
            vec[R_B, j] = -vec[R_H, j] / (2.0 * maximum(r, TINY)) - known
        f = k - 1
        vec[R_W0, 0] = vec[R_WNOM, 2 * f]
        vec[R_W0, 1] = vec[R_WNOM, 2 * f + 1]
        box_qp(A, vec, k, 2, bound, (max_iter, tol), G, lu, piv, flags)
        if cp.right_hand and _stuck(vec[R_OUT, 0], vec[R_OUT, 1], vec[R_WNOM, 2 * f], vec[R_WNOM, 2 * f + 1],
                                          rx, ry, cp):
            _push(vec, R_WNOM, f, rx, ry, cp.deadlock_push, R_PUSH)
            vec[R_W0, 0] = vec[R_PUSH, 2 * f]
            vec[R_W0, 1] = vec[R_PUSH, 2 * f + 1]
            box_qp(A, vec, k, 2, bound, (max_iter, tol), G, lu, piv, flags)
        vec[R_WALL, 2 * k] = vec[R_OUT, 0]
        vec[R_WALL, 2 * k + 1] = vec[R_OUT, 1]


# -- the step -------------------------------------------------------------------------


@njit(cache=True)
def scratch(N: int) -> tuple:
    """The scratch arrays of :func:`cbf_step` for ``N`` robots: ``A``, ``G``, ``lu``, ``vec``, ``piv``, ``flags``."""
    V = 2 * (N - 1)
    Mb = N * (N - 1) // 2 + 2 * V  # every pair, and the box rows
    rows = max(Mb, 2 * N)
    return (np.zeros((Mb, V)), np.zeros((Mb, Mb)), np.zeros(Mb * Mb), np.zeros((R_R + 1, rows)),
            np.zeros(Mb, dtype=np.int64), np.zeros((2, Mb), dtype=np.bool_))


@njit(cache=True, error_model="numpy")
def cbf_step(g, sc, cp, cw, u) -> None:
    """``CBF.step`` of one scenario: the followers' rows of ``u`` (N, 2) (row 0 is left alone).

    ``g`` the step's geometry (poses ``x`` (N, 3), headings ``e`` (N, 2), VR
    tracking ``u_vr``, row 0 the reference's input), ``sc`` the scenario's
    plant values (its limits), ``cp`` its :class:`~formation.comparators.cbf.CBFParams`
    pack (:data:`formation.engine.layout.CBFPack`, with ``safety_distance``);
    ``cw`` the scratch from :func:`scratch`.
    """
    x, e, u_vr = g.x, g.e, g.u_vr
    vmax, wmax = sc.v_max, sc.omega_max
    A, G, lu, vec, piv, flags = cw
    N = x.shape[0]
    L = cp.L
    bound = vmax if math.isfinite(vmax) else cp.big_speed
    for i in range(N):  # u_nom (followers clipped), uni_to_si, point_ahead; w0 clipped to the box
        v, om = u_vr[i, 0], u_vr[i, 1]
        if i > 0:
            v = npclip(v, -vmax, vmax)
            om = npclip(om, -wmax, wmax)
        c, s = e[i, 0], e[i, 1]
        Lw = L * om
        wx = v * c + Lw * -s
        wy = v * s + Lw * c
        vec[R_P, 2 * i] = x[i, 0] + L * c
        vec[R_P, 2 * i + 1] = x[i, 1] + L * s
        if i == 0:
            vec[R_WALL, 0], vec[R_WALL, 1] = wx, wy
        else:
            vec[R_WNOM, 2 * i - 2] = npclip(wx, -bound, bound)
            vec[R_WNOM, 2 * i - 1] = npclip(wy, -bound, bound)
    sd = cp.safety_distance  # CBFParams.safety_distance: 2(D + d) + margin
    if cp.ordered:
        ordered(A, vec, N, sd, bound, cp, G, lu, piv, flags)
    else:
        joint(A, vec, N, sd, bound, cp, G, lu, piv, flags)
    for i in range(1, N):  # si_to_uni
        c, s = e[i, 0], e[i, 1]
        wx, wy = vec[R_WALL, 2 * i], vec[R_WALL, 2 * i + 1]
        u[i, 0] = c * wx + s * wy
        u[i, 1] = (c * wy - s * wx) / L
