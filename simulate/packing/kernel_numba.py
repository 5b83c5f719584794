"""The pair loop of :class:`simulate.packing.forces.DynamicsKernel` compiled with numba (optional).

The Hertz normal force of every touching list pair (the paper's Eq. 19,
F = (4/3) E* √R* δ^{3/2} along the centre line), with the settler's optional
normal dashpot, summed onto both spheres in three passes over the Verlet list
(gather the separations, the Hertz arithmetic, scatter), then the weights and
the sphere-wall forces, and the list's displacement check.
Every floating-point operation is the numpy kernel's, in the same order: the
separation x_j − x_i minus the pair's periodic image, r² = (d₀² + d₂²) + d₁²,
f = ((c √δ) δ)/r, and each sphere's forces added in list order (a sphere is the
second of its earlier pairs and the first of its later ones, as in the numpy
scatter), so both kernels give the same forces bit for bit
(tests/test_force_kernels.py).

numba is an optional dependency (``pip install "granular-dos[fast]"``): it is
imported, and the loops compiled (cached on disk after the first run, see
:data:`CACHED`), only when :func:`compiled` is first called, i.e. when a kernel with
``backend="numba"`` is made (``auto`` makes one from
:data:`simulate.packing.forces.NUMBA_MIN_SPHERES` spheres on, after a bitwise probe).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from invert.common.errors import ParameterError

_COMPILED: dict[str, Any] = {}
#: whether the compiled loops are cached on disk (None: not compiled yet). numba caches
#: next to this file, else in the user's cache folder (``~/.cache/numba``, or
#: ``$NUMBA_CACHE_DIR``); where neither can be written (a read-only install and home) it
#: refuses ``cache=True`` with a RuntimeError, and the loops are compiled in memory
#: instead, in every process (≈ 2 s, benchmarks/README.md).
CACHED: bool | None = None


def _separations(x, i, j, shift, length, d):  # pragma: no cover - compiled
    """d[:, p] = x_j − x_i of pair p, minus its periodic image along y (m)."""
    for p in range(i.size):
        a = i[p]
        b = j[p]
        d[0, p] = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        if length > 0.0:
            d1 -= length * np.rint(d1 / length)
        else:
            d1 -= shift[p]
        d[1, p] = d1
        d[2, p] = x[b, 2] - x[a, 2]


def _hertz(d, s, cp, f):  # pragma: no cover - compiled
    """f[p] = F_p / r_p (N/m): the Hertz force over the distance, 0 where the pair is apart."""
    d0, d1, d2 = d[0], d[1], d[2]
    for p in range(s.size):
        r = math.sqrt((d0[p] * d0[p] + d2[p] * d2[p]) + d1[p] * d1[p])
        dl = s[p] - r
        if dl < 0.0:  # NaN goes on, as np.maximum lets it
            dl = 0.0
        fp = cp[p] * math.sqrt(dl)
        fp *= dl
        f[p] = fp / r


def _hertz_damped(d, v, i, j, s, cp, ms, two_zeta, f):  # pragma: no cover - compiled
    """As :func:`_hertz` with the dashpot 2ζ√(m* k), k = 1.5 c √δ, on the approach speed."""
    d0, d1, d2 = d[0], d[1], d[2]
    for p in range(s.size):
        a = i[p]
        b = j[p]
        r = math.sqrt((d0[p] * d0[p] + d2[p] * d2[p]) + d1[p] * d1[p])
        dl = s[p] - r
        if dl < 0.0:
            dl = 0.0
        sq = math.sqrt(dl)
        w = (((v[b, 0] - v[a, 0]) * d0[p] + (v[b, 2] - v[a, 2]) * d2[p])
             + (v[b, 1] - v[a, 1]) * d1[p])
        w /= r
        fp = cp[p] * dl * sq
        fp -= two_zeta * math.sqrt(ms[p] * 1.5 * cp[p] * sq) * w
        if fp < 0.0:
            fp = 0.0
        f[p] = fp / r


def _scatter(i, j, d, f, net):  # pragma: no cover - compiled
    """net[i] −= f d, net[j] += f d for every pair, in list order (pairs sorted by i, then j).

    A sphere's pairs as the second come before its pairs as the first, so its sum
    is continued in a register over the run of pairs that start at it.
    """
    d0, d1, d2 = d[0], d[1], d[2]
    a_prev = -1
    acc0 = acc1 = acc2 = 0.0
    for p in range(i.size):
        a = i[p]
        b = j[p]
        if a != a_prev:
            if a_prev >= 0:
                net[a_prev, 0] = acc0
                net[a_prev, 1] = acc1
                net[a_prev, 2] = acc2
            acc0 = net[a, 0]
            acc1 = net[a, 1]
            acc2 = net[a, 2]
            a_prev = a
        fp = f[p]
        f0 = d0[p] * fp
        f1 = d1[p] * fp
        f2 = d2[p] * fp
        acc0 -= f0
        acc1 -= f1
        acc2 -= f2
        net[b, 0] += f0
        net[b, 1] += f1
        net[b, 2] += f2
    if a_prev >= 0:
        net[a_prev, 0] = acc0
        net[a_prev, 1] = acc1
        net[a_prev, 2] = acc2


def _weights_and_walls(x, v, weights, width, idx, axis, sign, lo_side, rad, cw, cd,
                       damped, net):  # pragma: no cover - compiled
    """net[:, 2] −= m g (when ``weights`` is not empty), then one wall's Hertz force (and dashpot).

    The wall's candidates ``idx`` (spheres near it at the rebuild), their radii,
    Hertz factors (4/3) E* √R (N/m^{3/2}) and dashpot factors 2ζ√(1.5 m c) as in
    the numpy kernel, with its operations in its order.
    """
    for n in range(weights.size):
        net[n, 2] -= weights[n]
    for k in range(idx.size):
        n = idx[k]
        xa = x[n, axis]
        dw = rad[k] - xa if lo_side else rad[k] - (width - xa)
        if dw < 0.0:
            dw = 0.0
        sw = math.sqrt(dw)
        fw = cw[k] * dw * sw
        if damped:
            fw -= sign * cd[k] * math.sqrt(sw) * v[n, axis]
            if dw > 0.0:
                if fw < 0.0:
                    fw = 0.0
            else:
                fw = 0.0
        net[n, axis] += sign * fw


def _max_sq_moved(x, anchor):  # pragma: no cover - compiled
    """max_i |x_i − anchor_i|² (m²), each summed as (d₀² + d₂²) + d₁² (row_sq_norms' order)."""
    best = 0.0
    for n in range(x.shape[0]):
        d0 = x[n, 0] - anchor[n, 0]
        d1 = x[n, 1] - anchor[n, 1]
        d2 = x[n, 2] - anchor[n, 2]
        q = (d0 * d0 + d2 * d2) + d1 * d1
        if q > best:
            best = q
    return best


def compiled() -> dict[str, Any]:
    """The compiled loops, by name (below).

    Three passes over the list (gather, arithmetic, scatter), so that the middle
    one runs in SIMD registers: ``separations(x, i, j, shift, length, d)``
    fills d (3, P) in m from the C-ordered (N, 3) positions, the list pairs
    i < j sorted by (i, j) and the pairs' periodic shifts along y (m; used when
    ``length`` is 0, else the nearest image in a period of ``length`` m);
    ``hertz(d, s, cp, f)`` fills f = F/r (N/m) from the contact distances
    R_i + R_j (m) and the Hertz factors (4/3) E* √R* (N/m^{3/2});
    ``hertz_damped(d, v, i, j, s, cp, ms, two_zeta, f)`` adds the dashpot
    (velocities in m/s, reduced masses in kg, 2ζ); ``scatter(i, j, d, f, net)``
    adds the pair forces (N) into ``net``, a zeroed (N, 3) array;
    ``weights_and_walls`` subtracts the weights and adds one wall's forces;
    ``max_sq_moved(x, anchor)`` is the neighbour list's displacement check.

    Returns
    -------
    dict
        The six compiled functions by name (cached on disk where numba can write a
        cache, else compiled in memory: :data:`CACHED`).

    Raises
    ------
    ParameterError
        If numba is not installed (the message says how to install it).
    """
    global CACHED
    if not _COMPILED:
        try:
            import numba
        except ImportError as exc:
            raise ParameterError('the numba force kernel needs numba: pip install '
                                 '"granular-dos[fast]" (or GRANULAR_DOS_KERNEL=numpy or '
                                 'auto)') from exc
        found = {}
        for cache in (True, False):
            jit = numba.njit(cache=cache, nogil=True, error_model="numpy")
            try:
                for fn in (_separations, _hertz, _hertz_damped, _scatter, _weights_and_walls,
                           _max_sq_moved):
                    found[fn.__name__[1:]] = jit(fn)
            except RuntimeError:     # "cannot cache function ...: no locator available"
                continue
            CACHED = cache
            break
        _COMPILED.update(found)
    return _COMPILED
