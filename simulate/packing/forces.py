"""Contact forces, energy and the sparse Hessian of frictionless Hertz spheres in the container.

Implements the paper's Eqs. 19-21 for a packing: the Hertz normal force of
every sphere pair and sphere-wall contact, the constant weight −m g ẑ, the
total energy U = Σ_c (8/15) E* √R* δ_c^{5/2} + Σ_i m_i g z_i and its Hessian

    H = Σ_c [ k_c n̂n̂ − (F_c/r_c)(I − n̂n̂) ]   (pairs; the second term is the pre-stress)
      + Σ_walls k_c n̂n̂                         (a flat wall has no pre-stress term),

whose first part alone is the paper's K of Eq. 21.

Two evaluation paths share the neighbour list:

* :func:`fast_contacts` — plain float64, for deposition and FIRE.
* :func:`precise_contacts` — positions held as ``ref + disp`` (a fixed float64
  reference plus a small float64 displacement) and overlaps evaluated with
  error-free transformations (Dekker/Knuth two-sum and two-product). A glass
  sphere under its own weight overlaps by δ/R ~ 1e-6, so plain float64 (relative
  resolution 1e-16 of the coordinates) leaves the force with a relative error
  ~1e-10 — no better than the target tolerance. The precise path resolves δ to
  ~1e-16 relative, so Newton can reach 1e-10 m g and beyond.

The per-step net forces of MD and FIRE come from :class:`DynamicsKernel` over
the same list: numpy, or the compiled loops of :mod:`simulate.packing.kernel_numba`
(optional numba), the same bits either way; by default numba from
:data:`NUMBA_MIN_SPHERES` spheres on when it is installed and a bitwise probe of both
kernels agrees (:func:`auto_kernel`), ``GRANULAR_DOS_KERNEL=numpy|numba`` forces one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from invert.common.errors import ParameterError
from simulate.model.contacts import FLOOR, WALL_HI, WALL_LO, Contacts
from simulate.model.hertz import hertz_energy, hertz_force, hertz_stiffness
from simulate.packing import kernel_numba


@dataclass(frozen=True)
class Grains:
    """Static data of the spheres in the container (SI units).

    Attributes
    ----------
    radii, masses : ndarray, shape (N,)
        Radii in m, masses in kg.
    e_pair : float
        Sphere-sphere contact modulus E* in Pa.
    e_wall : float
        Sphere-wall contact modulus E* in Pa.
    width, length : float
        L_x and the periodic L_y in m.
    gravity : float
        g in m/s².
    """

    radii: np.ndarray
    masses: np.ndarray
    e_pair: float
    e_wall: float
    width: float
    length: float
    gravity: float

    @property
    def n(self) -> int:
        """Number of spheres."""
        return int(self.radii.size)

    @property
    def weights(self) -> np.ndarray:
        """m_i g in N."""
        return self.masses * self.gravity


class NeighbourList:
    """Verlet list of sphere pairs closer than R_i + R_j + skin (periodic in y).

    Rebuilt with :class:`scipy.spatial.cKDTree` when any sphere has moved more
    than skin/2 since the last build.

    Parameters
    ----------
    grains : Grains
        The spheres.
    skin : float
        Verlet skin in m.
    """

    def __init__(self, grains: Grains, skin: float) -> None:
        self.grains = grains
        self.skin = float(skin)
        self.builds = 0
        self.i = np.zeros(0, dtype=np.intp)
        self.j = np.zeros(0, dtype=np.intp)
        self._anchor: np.ndarray | None = None
        self._moved = self._moved2 = np.zeros(0)
        #: optional compiled max_i |x_i − anchor_i|² (DynamicsKernel's numba backend sets it)
        self.max_sq_moved = None

    def build(self, positions: np.ndarray) -> None:
        """Rebuild the list around ``positions`` (N, 3) in m."""
        g = self.grains
        pts = np.array(positions, dtype=float)
        if not np.all(np.isfinite(pts)):
            raise FloatingPointError("non-finite sphere positions: the integration is unstable")
        pts[:, 1] = np.mod(pts[:, 1], g.length)
        pts[:, 1][pts[:, 1] >= g.length] = 0.0
        pts[:, 0] -= pts[:, 0].min()  # cKDTree wants coordinates >= 0 even where not periodic
        pts[:, 2] -= pts[:, 2].min()
        tree = cKDTree(pts, boxsize=[np.inf, g.length, np.inf])
        cut = 2.0 * float(g.radii.max()) + self.skin
        pairs = tree.query_pairs(cut, output_type="ndarray")
        if pairs.size:
            lo = np.minimum(pairs[:, 0], pairs[:, 1])
            hi = np.maximum(pairs[:, 0], pairs[:, 1])
            order = np.lexsort((hi, lo))  # sorted by (i, j): DynamicsKernel's sums rely on it
            lo, hi = lo[order], hi[order]
            if g.radii.min() != g.radii.max():  # drop pairs that cannot come within the skin
                d = _pair_separation(positions, lo, hi, g.length)
                keep = np.einsum("ij,ij->i", d, d) < (g.radii[lo] + g.radii[hi] + self.skin) ** 2
                lo, hi = lo[keep], hi[keep]
        else:
            lo = hi = np.zeros(0, dtype=np.intp)
        self.i, self.j = lo.astype(np.intp), hi.astype(np.intp)
        self._anchor = np.array(positions, dtype=float)
        self._moved = np.empty_like(self._anchor)
        self._moved2 = np.empty(len(self._anchor))
        self.builds += 1

    def update(self, positions: np.ndarray) -> bool:
        """Rebuild if needed; return True if the list was rebuilt."""
        if self._anchor is None:
            self.build(positions)
            return True
        if self.max_sq_moved is not None:
            moved2 = self.max_sq_moved(np.ascontiguousarray(positions, dtype=float),
                                       self._anchor)
        else:
            np.subtract(positions, self._anchor, out=self._moved)
            moved2 = row_sq_norms(self._moved, out=self._moved2).max()
        if moved2 > (0.5 * self.skin) ** 2:
            self.build(positions)
            return True
        return False


def row_sq_norms(a: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """|a_i|² of every row of an (M, 3) array, bit for bit as ``np.einsum("ij,ij->i", a, a)``.

    numpy's einsum sums a row of three squares as (a₀² + a₂²) + a₁² (its SIMD
    loop pairs the columns 0 and 2); the same order here, without einsum's per-row
    overhead (≈ 4 × faster for 3 × 10⁴ rows), keeps every force, residual and
    neighbour-list decision identical to the einsum versions, hence the packing a
    seed gives (tests/test_force_kernels.py checks the bits against einsum).

    Parameters
    ----------
    a : ndarray, shape (M, 3)
        Vectors (any unit u).
    out : ndarray, shape (M,), optional
        Where to write the result.

    Returns
    -------
    ndarray, shape (M,)
        Squared norms in u².
    """
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    out = np.multiply(a0, a0, out=out)
    t = a2 * a2
    out += t
    np.multiply(a1, a1, out=t)
    out += t
    return out


def _pair_separation(pos: np.ndarray, i: np.ndarray, j: np.ndarray, length: float) -> np.ndarray:
    d = pos[j] - pos[i]
    d[:, 1] -= length * np.rint(d[:, 1] / length)
    return d


@dataclass
class ContactState:
    """Contacts of one configuration and the net force on every sphere.

    Attributes
    ----------
    pi, pj : ndarray of int
        Sphere pairs in contact (pj > pi).
    pn : ndarray, shape (cp, 3)
        Unit normals from pi to pj.
    pr, pdelta : ndarray
        Centre distance and overlap in m.
    wi, wcode : ndarray of int
        Sphere and wall code (FLOOR, WALL_LO, WALL_HI) of wall contacts.
    wn : ndarray, shape (cw, 3)
        Unit normals from the centre towards the wall.
    wdelta : ndarray
        Overlap with the wall in m.
    net : ndarray, shape (N, 3)
        Net force (contacts + weight) on every sphere in N.
    pf, pk, wf, wk : ndarray
        Contact force (N) and stiffness dF/dδ (N/m) of pairs and wall contacts.
    """

    pi: np.ndarray
    pj: np.ndarray
    pn: np.ndarray
    pr: np.ndarray
    pdelta: np.ndarray
    pf: np.ndarray
    pk: np.ndarray
    wi: np.ndarray
    wcode: np.ndarray
    wn: np.ndarray
    wdelta: np.ndarray
    wf: np.ndarray
    wk: np.ndarray
    net: np.ndarray

    def elastic_energy(self, grains: Grains, e_scale: float = 1.0) -> float:
        """Σ_c U(δ_c) in J."""
        ep = hertz_energy(self.pdelta, e_scale * grains.e_pair,
                          _rstar(grains.radii, self.pi, self.pj))
        ew = hertz_energy(self.wdelta, e_scale * grains.e_wall, grains.radii[self.wi])
        return float(ep.sum() + ew.sum())

    def to_contacts(self, grains: Grains) -> Contacts:
        """The :class:`~simulate.model.contacts.Contacts` list: pairs first, then wall contacts."""
        wdist = grains.radii[self.wi] - self.wdelta
        return Contacts(
            i=np.concatenate([self.pi, self.wi]).astype(np.int64),
            j=np.concatenate([self.pj, self.wcode]).astype(np.int64),
            normal=np.concatenate([self.pn, self.wn]),
            overlap=np.concatenate([self.pdelta, self.wdelta]),
            force=np.concatenate([self.pf, self.wf]),
            stiffness=np.concatenate([self.pk, self.wk]),
            distance=np.concatenate([self.pr, wdist]))


def _rstar(radii: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return radii[i] * radii[j] / (radii[i] + radii[j])


_WALL_NORMALS = {FLOOR: (0.0, 0.0, -1.0), WALL_LO: (-1.0, 0.0, 0.0), WALL_HI: (1.0, 0.0, 0.0)}


def _assemble(grains: Grains, pi, pj, pn, pr, pdelta, wi, wcode, wdelta,
              e_scale: float) -> ContactState:
    radii = grains.radii
    rs = _rstar(radii, pi, pj)
    pf = hertz_force(pdelta, e_scale * grains.e_pair, rs)
    pk = hertz_stiffness(pdelta, e_scale * grains.e_pair, rs)
    wf = hertz_force(wdelta, e_scale * grains.e_wall, radii[wi])
    wk = hertz_stiffness(wdelta, e_scale * grains.e_wall, radii[wi])
    wn = np.array([_WALL_NORMALS[c] for c in (FLOOR, WALL_LO, WALL_HI)])[-1 - wcode] \
        if wcode.size else np.zeros((0, 3))
    net = net_force(grains, pi, pj, pn, pf, wi, wn, wf)
    return ContactState(pi, pj, pn, pr, pdelta, pf, pk, wi, wcode, wn, wdelta, wf, wk, net)


def net_force(grains: Grains, pi: np.ndarray, pj: np.ndarray, pn: np.ndarray, pf: np.ndarray,
              wi: np.ndarray, wn: np.ndarray, wf: np.ndarray) -> np.ndarray:
    """Net force on every sphere, (N, 3) in N: −F n̂ on i and +F n̂ on j per pair, −F n̂ from walls.

    Parameters
    ----------
    grains : Grains
        The spheres (weights m g along −z).
    pi, pj, pn, pf : ndarray
        Pair contacts: spheres, unit normals i→j, force magnitudes (N).
    wi, wn, wf : ndarray
        Wall contacts: sphere, unit normal towards the wall, force magnitude (N).

    Returns
    -------
    ndarray, shape (N, 3)
        Net force in N.
    """
    n = grains.n
    first = np.concatenate([pi, wi])
    f = np.concatenate([pf[:, None] * pn, wf[:, None] * wn])
    out = np.empty((n, 3))
    # the summation order of Packing.net_forces (simulate.packing.result), so that the residual
    # reported by the settle and the one recomputed from the contact list agree to the bit
    for c in range(3):
        out[:, c] = (np.bincount(first, weights=-f[:, c], minlength=n)
                     + np.bincount(pj, weights=f[:len(pj), c], minlength=n))
    out[:, 2] -= grains.weights
    return out


def fast_contacts(pos: np.ndarray, grains: Grains, nl: NeighbourList,
                  e_scale: float = 1.0) -> ContactState:
    """Contacts and net forces at ``pos`` (N, 3) in m, plain float64.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Sphere centres in m.
    grains : Grains
        The spheres.
    nl : NeighbourList
        Current Verlet list (``nl.update(pos)`` must have been called).
    e_scale : float, optional
        Factor on both contact moduli (deposition with softened grains).

    Returns
    -------
    ContactState
        Contacts with δ > 0 and the net force.
    """
    radii = grains.radii
    d = _pair_separation(pos, nl.i, nl.j, grains.length)
    r2 = np.einsum("ij,ij->i", d, d)
    s = radii[nl.i] + radii[nl.j]
    hit = r2 < s * s
    pi, pj, d, s = nl.i[hit], nl.j[hit], d[hit], s[hit]
    pr = np.sqrt(r2[hit])
    pn = d / pr[:, None]
    pdelta = s - pr
    wi, wcode, wdelta = _wall_overlaps(pos[:, 0], pos[:, 2], radii, grains.width)
    return _assemble(grains, pi, pj, pn, pr, pdelta, wi, wcode, wdelta, e_scale)


def _wall_overlaps(x: np.ndarray, z: np.ndarray, radii: np.ndarray, width: float,
                   dx: np.ndarray | None = None, dz: np.ndarray | None = None):
    """Overlaps with floor, wall x=0 and wall x=Lx; exact when (x + dx), (z + dz) are given."""
    if dz is None:
        floor = radii - z
        lo = radii - x
        hi = radii - (width - x)
    else:
        a, e = _two_sum(radii, -z)
        floor = a + (e - dz)
        a, e = _two_sum(radii, -x)
        lo = a + (e - dx)
        a, e = _two_sum(radii, -width)
        b, e2 = _two_sum(a, x)
        hi = b + (e + e2 + dx)
    parts = [(floor, FLOOR), (lo, WALL_LO), (hi, WALL_HI)]
    wi = np.concatenate([np.flatnonzero(v > 0) for v, _ in parts])
    wcode = np.concatenate([np.full(np.count_nonzero(v > 0), c) for v, c in parts])
    wdelta = np.concatenate([v[v > 0] for v, _ in parts])
    return wi.astype(np.intp), wcode.astype(np.int64), wdelta


# --- error-free transformations (Knuth two-sum, Dekker two-product) --------------------------

def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = 134217729.0 * a  # 2**27 + 1
    hi = c - (c - a)
    return hi, a - hi


def _two_prod(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = a * b
    ah, al = _split(a)
    bh, bl = _split(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def precise_contacts(ref: np.ndarray, disp: np.ndarray, grains: Grains, nl: NeighbourList,
                     e_scale: float = 1.0) -> ContactState:
    """Contacts and net forces at ``ref + disp`` with overlaps resolved to ~1e-16 relative.

    Parameters
    ----------
    ref : ndarray, shape (N, 3)
        Reference positions in m (float64, fixed during a Newton run).
    disp : ndarray, shape (N, 3)
        Displacement from ``ref`` in m (small: the sum ``ref + disp`` is not rounded).
    grains : Grains
        The spheres.
    nl : NeighbourList
        Verlet list built around (approximately) these positions.
    e_scale : float, optional
        Factor on the contact moduli.

    Returns
    -------
    ContactState
        As :func:`fast_contacts`; ``pr`` and ``pn`` are float64-accurate, ``pdelta``
        and ``wdelta`` carry the exact overlap of the configuration ``ref + disp``.
    """
    radii = grains.radii
    i, j = nl.i, nl.j
    length = grains.length
    hs, ls = [], []
    for c in range(3):
        h, e = _two_sum(ref[j, c], -ref[i, c])
        low = e + (disp[j, c] - disp[i, c])
        if c == 1:
            shift = np.rint((h + low) / length)
            p, pe = _two_prod(shift, np.full_like(shift, length))
            h, e2 = _two_sum(h, -p)
            low = low + (e2 - pe)
        hs.append(h)
        ls.append(low)
    big_s, se = _two_sum(radii[i], radii[j])
    total, comp = _two_prod(big_s, big_s)  # s² = total + comp (+ terms below)
    comp = comp + 2.0 * big_s * se + se * se
    acc = total
    for h, low in zip(hs, ls, strict=True):
        p, pe = _two_prod(h, h)
        acc, err = _two_sum(acc, -p)
        comp = comp + err - pe - (2.0 * h * low + low * low)
    q = acc + comp  # s² − r², exact to ~1e-16 relative
    hit = q > 0
    d = np.stack([h[hit] + low[hit] for h, low in zip(hs, ls, strict=True)], axis=1)
    pi, pj = i[hit], j[hit]
    s_full = big_s[hit] + se[hit]
    pr = np.sqrt(np.maximum(s_full * s_full - q[hit], 0.0))
    pdelta = q[hit] / (s_full + pr)
    pn = d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    wi, wcode, wdelta = _wall_overlaps(ref[:, 0], ref[:, 2], radii, grains.width,
                                       dx=disp[:, 0], dz=disp[:, 2])
    return _assemble(grains, pi, pj, pn, pr, pdelta, wi, wcode, wdelta, e_scale)


def hessian(state: ContactState, n: int, prestress: bool = True) -> sp.csr_matrix:
    """Sparse Hessian of the energy, 3N × 3N in N/m (order x0, y0, z0, x1, ...).

    Parameters
    ----------
    state : ContactState
        Contacts of the configuration.
    n : int
        Number of spheres.
    prestress : bool, optional
        Include the pair pre-stress term −(F/r)(I − n̂n̂) (the full Hessian);
        False gives the paper's stiffness matrix K of Eq. 21.

    Returns
    -------
    scipy.sparse.csr_matrix
        The symmetric matrix.
    """
    nn = state.pn[:, :, None] * state.pn[:, None, :]
    blocks = state.pk[:, None, None] * nn
    if prestress:
        t = (state.pf / state.pr)[:, None, None]
        blocks = blocks - t * (np.eye(3)[None] - nn)
    wblocks = state.wk[:, None, None] * (state.wn[:, :, None] * state.wn[:, None, :])
    a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    a, b = a.ravel(), b.ravel()

    def coo(ri, ci, vals):
        return ((3 * ri[:, None] + a[None]).ravel(), (3 * ci[:, None] + b[None]).ravel(),
                vals.reshape(len(ri), 9).ravel())

    parts = [coo(state.pi, state.pi, blocks), coo(state.pj, state.pj, blocks),
             coo(state.pi, state.pj, -blocks), coo(state.pj, state.pi, -blocks),
             coo(state.wi, state.wi, wblocks)]
    rows = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[1] for p in parts])
    vals = np.concatenate([p[2] for p in parts])
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))


#: environment variable that picks the force kernel of :class:`DynamicsKernel` by default
KERNEL_ENV = "GRANULAR_DOS_KERNEL"
#: the kernels: numpy (always there) and numba (``pip install "granular-dos[fast]"``)
KERNELS = ("numpy", "numba")
#: what a caller or $GRANULAR_DOS_KERNEL may ask for (``auto``, the default: :func:`auto_kernel`)
KERNEL_CHOICES = ("auto", *KERNELS)
#: ``auto`` runs the numba kernel from this many spheres on (benchmarks/README.md, "When the
#: numba kernel pays"): from 200 spheres on each measured settle saved 3-24 × a first compile
#: (2 s CPU; 0.5 s to load the cached loops later); below, the gain scattered around one
#: compile (1.0-4.9 s at 20-100 spheres, a loss at 10), not worth numba's ~100 MB.
NUMBA_MIN_SPHERES = 200

#: the outcome of the bitwise probe of this process (None: not run yet), see :func:`numba_probe`
_PROBE: dict[str, str | None] = {}


def kernel_choice(backend: str | None = None) -> str:
    """The kernel asked for: ``backend`` if given, else $GRANULAR_DOS_KERNEL, else ``auto``.

    Parameters
    ----------
    backend : {"auto", "numpy", "numba"}, optional
        An explicit choice.

    Returns
    -------
    str
        One of :data:`KERNEL_CHOICES`.

    Raises
    ------
    ParameterError
        On a name that is not a choice (naming the environment variable if it came from it).
    """
    if backend is None:
        value = os.environ.get(KERNEL_ENV, "").strip().lower()
        if value and value not in KERNEL_CHOICES:
            raise ParameterError(f"{KERNEL_ENV}={value!r}: expected one of "
                                 f"{', '.join(KERNEL_CHOICES)}")
        return value or "auto"
    if backend not in KERNEL_CHOICES:
        raise ParameterError(f"kernel {backend!r}: expected one of {', '.join(KERNEL_CHOICES)}")
    return backend


def _probe_case() -> tuple[Grains, float, np.ndarray, np.ndarray, np.ndarray]:
    """A fixed small bed for :func:`numba_probe`: 27 glass-like spheres of radii 0.8-1.2 mm
    on a jittered 3 × 3 × 3 lattice, pressed together, onto the floor and both side walls,
    with velocities; its centres after a move of more than half the skin (a list rebuild)."""
    rng = np.random.default_rng(20261217)
    radii = 1e-3 * rng.uniform(0.8, 1.2, 27)
    masses = 2500.0 * (4.0 / 3.0) * np.pi * radii ** 3
    grid = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = 1.9e-3 * grid + 1.05e-3 + 1e-5 * rng.standard_normal((27, 3))
    x[:, 0] -= 7e-5                                     # into the wall at x = 0 ...
    x[:, 2] -= 6e-5                                     # ... and the floor
    grains = Grains(radii, masses, 3.1e10, 6.2e10, 5.85e-3, 5.8e-3, 9.81)
    v = 0.02 * rng.standard_normal((27, 3))
    moved = x + 2e-4 * rng.standard_normal((27, 3))
    return grains, 1e-4, x, v, moved


def numba_probe() -> str | None:
    """Whether the numba kernel gives the numpy kernel's forces bit for bit here.

    Compiles (or loads from numba's cache) the loops of :mod:`simulate.packing.kernel_numba`
    and compares both kernels' forces on :func:`_probe_case` bit for bit: plain and with
    the dashpot, with the pairs' periodic images fixed at the rebuild and per step (a short
    period), before and after a list rebuild. Run once per process.

    Returns
    -------
    str or None
        None when numba is importable and every force is the same bits; else why not.
    """
    if "outcome" not in _PROBE:
        try:
            kernel_numba.compiled()
        except ParameterError:
            _PROBE["outcome"] = "numba is not installed"
            return _PROBE["outcome"]
        grains, skin, x, v, moved = _probe_case()
        narrow = Grains(grains.radii, grains.masses, grains.e_pair, grains.e_wall,
                        grains.width, 4.5e-3, grains.gravity)      # per-step images
        same = True
        for g in (grains, narrow):
            for zeta in (0.0, 0.3):
                a = DynamicsKernel(g, skin, 1.0, zeta, backend="numba")
                b = DynamicsKernel(g, skin, 1.0, zeta, backend="numpy")
                for y in (x, x + 1e-6, moved):
                    y = y.copy()
                    y[:, 1] = np.mod(y[:, 1], g.length)
                    for vel in ((None, v) if zeta else (None,)):
                        fa, ra = a.forces(y, vel)
                        fb, rb = b.forces(y, vel)
                        same &= ra == rb and bool(np.array_equal(fa, fb))
        _PROBE["outcome"] = None if same else ("the numba kernel's forces differ from the "
                                               "numpy kernel's on the bitwise probe")
    return _PROBE["outcome"]


def auto_kernel(n_spheres: int | None) -> tuple[str, str]:
    """The kernel ``auto`` picks for a bed of ``n_spheres``, and why.

    numba when the bed has at least :data:`NUMBA_MIN_SPHERES` spheres, numba is importable
    and its forces are the numpy kernel's bit for bit on :func:`numba_probe` (so a seed
    gives the same packing whichever runs); numpy otherwise. Nothing is imported or
    compiled below the threshold.

    Parameters
    ----------
    n_spheres : int or None
        Spheres of the bed (None: unknown, numpy).

    Returns
    -------
    (kernel, reason) : tuple of str
        ``"numpy"`` or ``"numba"``, and one sentence saying why.
    """
    if n_spheres is None or n_spheres < NUMBA_MIN_SPHERES:
        return "numpy", f"auto: N = {n_spheres} < {NUMBA_MIN_SPHERES} spheres"
    why_not = numba_probe()
    if why_not is not None:
        return "numpy", f"auto: {why_not}"
    where = ("cached on disk" if kernel_numba.CACHED else
             "compiled in memory: numba can write no cache here")
    return "numba", (f"auto: N = {n_spheres} >= {NUMBA_MIN_SPHERES} spheres, numba importable, "
                     f"its forces the numpy kernel's bit for bit on the probe (loops {where})")


def kernel_backend(backend: str | None = None, n_spheres: int | None = None) -> str:
    """The force kernel to run: ``backend``, else $GRANULAR_DOS_KERNEL, else ``auto``.

    Parameters
    ----------
    backend : {"auto", "numpy", "numba"}, optional
        An explicit choice.
    n_spheres : int, optional
        Spheres of the bed, for ``auto`` (:func:`auto_kernel`; None: numpy).

    Returns
    -------
    str
        ``"numpy"`` or ``"numba"``.

    Raises
    ------
    ParameterError
        On a name that is not a choice (naming the environment variable if it came from it).
    """
    choice = kernel_choice(backend)
    return auto_kernel(n_spheres)[0] if choice == "auto" else choice


class DynamicsKernel:
    """Net forces for MD and FIRE, vectorised over the whole Verlet list (plain float64).

    The separations x_j − x_i of the list pairs are gathered column by column
    into a (3, P) array (struct of arrays: every later operation runs on
    contiguous rows), the pair forces are scattered back with one
    :func:`numpy.bincount` over the flattened (N, 3) force, and every temporary
    of the per-step work is allocated once per rebuild. Non-touching list pairs
    give zero force. Optionally adds a normal dashpot 2ζ√(m* k) (approach
    speed) to every contact, sphere-wall contacts included (deposition).

    The forces are bit for bit those of the earlier formulation with a sparse
    incidence matrix (tests/test_force_kernels.py keeps it as the reference): the
    separations are the same subtractions, the squared distances are summed in
    einsum's order (:func:`row_sq_norms`), and the scatter adds every sphere's
    pair forces in the order the sparse product did (the pairs where the sphere
    is the second, then those where it is the first, each in list order), so a
    seed gives the same packing as before.

    Per-step work is kept to the minimum between two rebuilds of the Verlet list
    (no sphere moves more than skin/2 in between): the periodic image of every
    list pair is fixed at the rebuild (when L_y ≥ 4 R_max + 3 skin, so no touching
    pair can change image), and wall forces are evaluated only for the spheres
    that were within R + skin of a wall at the rebuild.

    Parameters
    ----------
    grains : Grains
        The spheres.
    skin : float
        Verlet skin in m.
    e_scale : float, optional
        Factor on the contact moduli.
    zeta : float, optional
        Damping ratio of the contact dashpot (0: none).
    backend : {"auto", "numpy", "numba"}, optional
        The pair loop: numpy or the compiled loop of :mod:`simulate.packing.kernel_numba`
        (optional dependency numba; the same forces bit for bit, several times faster);
        None: $GRANULAR_DOS_KERNEL, else ``auto`` (:func:`auto_kernel`: numba from
        :data:`NUMBA_MIN_SPHERES` spheres on when it is importable and passes the
        bitwise probe).

    Attributes
    ----------
    backend : str
        The kernel that runs, ``"numpy"`` or ``"numba"``.
    backend_rule : str
        Why: ``"GRANULAR_DOS_KERNEL=numba"``, ``"backend='numpy'"`` or ``auto``'s reason.
    """

    def __init__(self, grains: Grains, skin: float, e_scale: float = 1.0,
                 zeta: float = 0.0, backend: str | None = None) -> None:
        self.grains = grains
        self.nl = NeighbourList(grains, skin)
        self.e_scale = float(e_scale)
        self.zeta = float(zeta)
        choice = kernel_choice(backend)
        if choice == "auto":
            self.backend, self.backend_rule = auto_kernel(grains.n)
        else:
            self.backend = choice
            self.backend_rule = (f"{KERNEL_ENV}={choice}" if backend is None
                                 else f"backend={choice!r}")
        self._jit = kernel_numba.compiled() if self.backend == "numba" else None
        if self._jit is not None:
            self.nl.max_sq_moved = self._jit["max_sq_moved"]
            self._no_weights = np.zeros(0)
        r = grains.radii
        self._cw_all = (4.0 / 3.0) * e_scale * grains.e_wall * np.sqrt(r)
        self._fixed_image = grains.length >= 4.0 * float(r.max()) + 3.0 * self.nl.skin

    def _rebuild(self, x: np.ndarray) -> None:
        g, nl = self.grains, self.nl
        i, j = nl.i, nl.j
        p = i.size
        r = g.radii
        self._s = r[i] + r[j]
        rs = r[i] * r[j] / self._s
        self._cp = (4.0 / 3.0) * self.e_scale * g.e_pair * np.sqrt(rs)
        mi, mj = g.masses[i], g.masses[j]
        self._ms = mi * mj / (mi + mj)
        # periodic image of each pair, fixed until the next rebuild
        self._shift = g.length * np.rint((x[j, 1] - x[i, 1]) / g.length)
        self._d = np.empty((3, p))
        self._t = np.empty(p)
        if self._jit is None:
            # scatter: force component c of sphere n is element 3n + c of the flattened net
            # force; the pairs where n is second (+F n̂) come first, then those where it is
            # first (−F n̂), each in list order: the sparse product's order of summation
            self._scatter = np.concatenate([3 * j, 3 * j + 1, 3 * j + 2,
                                            3 * i, 3 * i + 1, 3 * i + 2])
            self._dv = np.empty((3, p)) if self.zeta > 0 else None
            self._w = np.empty(6 * p)
        # wall candidates: a sphere farther than R + skin/2 cannot reach a wall before the
        # next rebuild; R + skin leaves a margin
        reach = r + self.nl.skin
        self._walls = []
        for axis, lo_side in ((2, True), (0, True), (0, False)):
            gap = x[:, axis] if lo_side else g.width - x[:, axis]
            idx = np.flatnonzero(gap < reach)
            sign = 1.0 if lo_side else -1.0
            self._walls.append((idx, axis, sign, lo_side, r[idx], self._cw_all[idx],
                                2.0 * self.zeta * np.sqrt(g.masses[idx] * 1.5
                                                          * self._cw_all[idx])))

    def forces(self, x: np.ndarray, v: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Net force (N, 3) in N at positions x (m), with the dashpot if ``v`` (m/s) is given.

        Returns
        -------
        net : ndarray, shape (N, 3)
            Net force in N.
        rebuilt : bool
            Whether the Verlet list was rebuilt.
        """
        g = self.grains
        rebuilt = self.nl.update(x)
        if rebuilt:
            self._rebuild(x)
        damped = v is not None and self.zeta > 0
        if self._jit is not None:
            net = self._jit_pairs(x, v if damped else None)
            xc = np.ascontiguousarray(x)
            vc = np.ascontiguousarray(v) if damped else xc
            weights = g.weights
            for idx, axis, sign, lo_side, rad, cw, cd in self._walls:
                self._jit["weights_and_walls"](xc, vc, weights, g.width, idx, axis, sign,
                                               lo_side, rad, cw, cd, damped, net)
                weights = self._no_weights
            return net, rebuilt
        net = self._numpy_pairs(x, v if damped else None)
        net[:, 2] -= g.weights
        for idx, axis, sign, lo_side, rad, cw, cd in self._walls:
            if idx.size == 0:
                continue
            xa = x[idx, axis]
            dw = rad - xa if lo_side else rad - (g.width - xa)
            np.maximum(dw, 0.0, out=dw)
            sw = np.sqrt(dw)
            fw = cw * dw * sw
            if damped:
                fw -= sign * cd * np.sqrt(sw) * v[idx, axis]
                fw = np.where(dw > 0, np.maximum(fw, 0.0), 0.0)
            net[idx, axis] += sign * fw
        return net, rebuilt

    def _numpy_pairs(self, x: np.ndarray, v: np.ndarray | None) -> np.ndarray:
        """Σ of the pair forces on every sphere, (N, 3) in N (numpy, see the class notes)."""
        g, i, j = self.grains, self.nl.i, self.nl.j
        d, t, p = self._d, self._t, i.size
        if p == 0:
            return np.zeros((g.n, 3))
        for c in range(3):
            xc = x[:, c]
            np.take(xc, j, out=d[c])
            np.take(xc, i, out=t)
            d[c] -= t
        if self._fixed_image:
            d[1] -= self._shift
        else:
            d[1] -= g.length * np.rint(d[1] / g.length)
        # r² = (d₀² + d₂²) + d₁², einsum's order (row_sq_norms)
        r = np.multiply(d[0], d[0])
        np.multiply(d[2], d[2], out=t)
        r += t
        np.multiply(d[1], d[1], out=t)
        r += t
        np.sqrt(r, out=r)
        dl = np.subtract(self._s, r)
        np.maximum(dl, 0.0, out=dl)
        sq = np.sqrt(dl)
        if v is not None:
            # dashpot 2ζ√(m* k), k = 1.5 c √δ, on the approach speed −(Δv·d)/r
            dv = self._dv
            for c in range(3):
                vc = v[:, c]
                np.take(vc, j, out=dv[c])
                np.take(vc, i, out=t)
                dv[c] -= t
            w = np.multiply(dv[0], d[0])
            np.multiply(dv[2], d[2], out=t)
            w += t
            np.multiply(dv[1], d[1], out=t)
            w += t
            w /= r
            f = self._cp * dl * sq
            f -= (2.0 * self.zeta) * np.sqrt(self._ms * 1.5 * self._cp * sq) * w
            np.maximum(f, 0.0, out=f)
            f /= r
        else:
            f = np.multiply(self._cp, sq, out=sq)
            f *= dl
            f /= r
        w = self._w
        np.multiply(d, f, out=w[:3 * p].reshape(3, p))
        np.negative(w[:3 * p], out=w[3 * p:])
        return np.bincount(self._scatter, weights=w, minlength=3 * g.n).reshape(g.n, 3)

    def _jit_pairs(self, x: np.ndarray, v: np.ndarray | None) -> np.ndarray:
        """Σ of the pair forces on every sphere, (N, 3) in N (the compiled loops)."""
        g, nl, jit = self.grains, self.nl, self._jit
        net = np.zeros((g.n, 3))
        d, f = self._d, self._t
        length = 0.0 if self._fixed_image else g.length
        jit["separations"](np.ascontiguousarray(x), nl.i, nl.j, self._shift, length, d)
        if v is None:
            jit["hertz"](d, self._s, self._cp, f)
        else:
            jit["hertz_damped"](d, np.ascontiguousarray(v), nl.i, nl.j, self._s, self._cp,
                                self._ms, 2.0 * self.zeta, f)
        jit["scatter"](nl.i, nl.j, d, f, net)
        return net

    def stiffness_bound(self, x: np.ndarray) -> float:
        """Gershgorin bound (rad/s) on the largest frequency of M⁻¹K at x (m)."""
        st = fast_contacts(x, self.grains, self.nl, self.e_scale)
        ksum = np.bincount(np.concatenate([st.pi, st.pj, st.wi]),
                           weights=np.concatenate([st.pk, st.pk, st.wk]),
                           minlength=self.grains.n)
        return float(np.sqrt(max(2.0 * float(np.max(ksum / self.grains.masses)), 1e-300)))
