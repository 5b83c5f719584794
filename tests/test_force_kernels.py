"""The settler's force kernels (simulate/packing/forces.py, kernel_numba.py) against references.

* The numpy kernel against the formulation it replaced (a sparse incidence
  matrix A, separations Aᵀx, squared distances by einsum, pair forces scattered
  by A d; kept below as ``SparseReference``): the same forces bit for bit, with
  and without the dashpot, before and after list rebuilds, with fixed and with
  per-step periodic images, and the same FIRE trajectory bit for bit — so a seed
  gives the packing it gave before.
* The numba kernel against the numpy one (bit for bit, and to 1e-12 relative)
  and against the independent 40-digit force loop of tests/test_settle.py.
* :func:`row_sq_norms` against exact sums, and against einsum bit for bit where this
  platform's einsum sums in its order (else the bitwise checks become 1e-12 checks).
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp
from test_settle import GLASS, independent_net_forces

import simulate.packing.forces as forces_mod
from simulate.model.container import Container
from simulate.packing.fire import fire2
from simulate.packing.forces import (
    DynamicsKernel,
    Grains,
    NeighbourList,
    fast_contacts,
    kernel_backend,
    row_sq_norms,
)
from simulate.packing.params import PackingParams
from simulate.packing.placement import insert_spheres, sphere_radii
from simulate.packing.settle import StageLog, _Monitor, auto_softening, deposit, make_grains

_PROBE = np.random.default_rng(0).normal(size=(4096, 3))
#: Whether this platform's einsum sums three squares in the order row_sq_norms uses
#: ((a0² + a2²) + a1²): only then can the kernel match the einsum formulation bit for bit.
EINSUM_ORDER = bool(np.array_equal(row_sq_norms(_PROBE), np.einsum("ij,ij->i", _PROBE, _PROBE)))
_NOT_EINSUM_ORDER = "this platform's einsum sums three squares in another order"


def _same(got: np.ndarray, want: np.ndarray) -> bool:
    """Bit for bit where einsum's order is row_sq_norms' (EINSUM_ORDER), else to rounding."""
    if EINSUM_ORDER:
        return bool(np.array_equal(got, want))
    return bool(np.abs(got - want).max() <= 1e-12 * max(np.abs(want).max(), 1e-300))


class SparseReference:
    """The DynamicsKernel of earlier versions (sparse incidence matrix, einsum), verbatim."""

    def __init__(self, grains, skin, e_scale=1.0, zeta=0.0):
        self.grains = grains
        self.nl = NeighbourList(grains, skin)
        self.e_scale = float(e_scale)
        self.zeta = float(zeta)
        r = grains.radii
        self._cw_all = (4.0 / 3.0) * e_scale * grains.e_wall * np.sqrt(r)
        self._fixed_image = grains.length >= 4.0 * float(r.max()) + 3.0 * self.nl.skin
        self._anchor = None

    def _update(self, x):
        # the list's displacement check of earlier versions (einsum)
        if self._anchor is not None:
            moved = x - self._anchor
            if np.einsum("ij,ij->i", moved, moved).max() <= (0.5 * self.nl.skin) ** 2:
                return False
        self.nl.build(x)
        self._anchor = np.array(x, dtype=float)
        return True

    def _rebuild(self, x):
        g, nl = self.grains, self.nl
        p = nl.i.size
        cols = np.concatenate([np.arange(p), np.arange(p)])
        rows = np.concatenate([nl.i, nl.j])
        vals = np.concatenate([-np.ones(p), np.ones(p)])
        self.a = sp.csr_matrix((vals, (rows, cols)), shape=(g.n, p))
        self.at = self.a.T.tocsr()
        r = g.radii
        self._s = r[nl.i] + r[nl.j]
        rs = r[nl.i] * r[nl.j] / self._s
        self._cp = (4.0 / 3.0) * self.e_scale * g.e_pair * np.sqrt(rs)
        mi, mj = g.masses[nl.i], g.masses[nl.j]
        self._ms = mi * mj / (mi + mj)
        self._shift = g.length * np.rint((x[nl.j, 1] - x[nl.i, 1]) / g.length)
        reach = r + self.nl.skin
        self._walls = []
        for axis, lo_side in ((2, True), (0, True), (0, False)):
            gap = x[:, axis] if lo_side else g.width - x[:, axis]
            idx = np.flatnonzero(gap < reach)
            sign = 1.0 if lo_side else -1.0
            self._walls.append((idx, axis, sign, lo_side, r[idx], self._cw_all[idx],
                                2.0 * self.zeta * np.sqrt(g.masses[idx] * 1.5
                                                          * self._cw_all[idx])))

    def forces(self, x, v=None):
        g = self.grains
        rebuilt = self._update(x)
        if rebuilt:
            self._rebuild(x)
        d = self.at @ x
        if self._fixed_image:
            d[:, 1] -= self._shift
        else:
            d[:, 1] -= g.length * np.rint(d[:, 1] / g.length)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        dl = self._s - r
        np.maximum(dl, 0.0, out=dl)
        sq = np.sqrt(dl)
        damped = v is not None and self.zeta > 0
        if damped:
            w = np.einsum("ij,ij->i", self.at @ v, d)
            w /= r
            f = self._cp * dl * sq
            f -= (2.0 * self.zeta) * np.sqrt(self._ms * 1.5 * self._cp * sq) * w
            np.maximum(f, 0.0, out=f)
            f /= r
        else:
            f = self._cp * sq
            f *= dl
            f /= r
        d *= f[:, None]
        net = self.a @ d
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

    def stiffness_bound(self, x):
        st = fast_contacts(x, self.grains, self.nl, self.e_scale)
        ksum = np.bincount(np.concatenate([st.pi, st.pj, st.wi]),
                           weights=np.concatenate([st.pk, st.pk, st.wk]),
                           minlength=self.grains.n)
        return float(np.sqrt(max(2.0 * float(np.max(ksum / self.grains.masses)), 1e-300)))


@pytest.fixture(scope="module")
def deposited():
    """A 1000-sphere bed after the settler's MD deposition (softened moduli), and its grains."""
    side = 0.02 * (1000 / 314) ** (1 / 3)
    p = PackingParams(n_spheres=1000, radius=1e-3, container=Container(side, side),
                      material=GLASS, seed=1, polydispersity=0.05)
    rng = np.random.default_rng(1)
    r = sphere_radii(p.n_spheres, p.radius, p.polydispersity, p.size_distribution, rng)
    grains = make_grains(p, r)
    pos = insert_spheres(r, p.container, rng, p.insertion_fraction)
    es = auto_softening(grains, float(pos[:, 2].max()))
    x = deposit(pos, grains, p, es, _Monitor(False, None, 0.0), StageLog("deposition"))
    return grains, x


def _moves(grains, x, rng):
    """The bed, a sub-skin move of it (no rebuild) and a move past the skin (rebuild)."""
    skin = 0.1 * float(grains.radii.min())
    small = rng.normal(size=x.shape)
    small *= 0.2 * skin / np.abs(small).max()
    big = rng.normal(size=x.shape)
    big *= 0.8 * skin / np.abs(big).max()
    return skin, [x, x + small, x + small + big]


def test_numpy_kernel_gives_the_sparse_formulations_forces_bit_for_bit(deposited):
    grains, x = deposited
    rng = np.random.default_rng(3)
    skin, states = _moves(grains, x, rng)
    v = rng.normal(scale=0.05, size=x.shape)  # m/s, a deposition's speeds
    for e_scale, zeta in ((1.0, 0.0), (1e-3, 0.3)):
        new = DynamicsKernel(grains, skin, e_scale, zeta, backend="numpy")
        ref = SparseReference(grains, skin, e_scale, zeta)
        flags = []
        for y in states:
            got, rebuilt = new.forces(y)
            want, want_rebuilt = ref.forces(y)
            assert rebuilt == want_rebuilt
            flags.append(rebuilt)
            assert _same(got, want)
            if zeta:
                got, _ = new.forces(y, v)
                want, _ = ref.forces(y, v)
                assert _same(got, want)
        assert flags == [True, False, True]
        assert new.nl.i.size > 2000 and np.count_nonzero(np.abs(got[:, 0]) > 0) > 900


def test_numpy_kernel_with_per_step_periodic_images():
    """A periodic length below 4 R_max + 3 skin: images are found at every call."""
    from test_settle import _jammed_random

    _, grains, pos = _jammed_random(n=30, seed=6)
    narrow = Grains(grains.radii, grains.masses, grains.e_pair, grains.e_wall, grains.width,
                    3.5 * float(grains.radii.max()), grains.gravity)
    pos[:, 1] = np.mod(pos[:, 1], narrow.length)
    skin = 1e-4
    new = DynamicsKernel(narrow, skin)
    ref = SparseReference(narrow, skin)
    assert not new._fixed_image
    y = pos + np.random.default_rng(1).normal(scale=0.2 * skin, size=pos.shape)
    for z in (pos, y):
        got, _ = new.forces(z)
        want, _ = ref.forces(z)
        assert _same(got, want) and np.abs(got).max() > 0


def _fire_run(kernel, grains, x, steps):
    inv_w2 = 1.0 / grains.weights[:, None] ** 2

    def forces(y):
        f, rebuilt = kernel.forces(y)
        res = math.sqrt(float((np.einsum("ij,ij->i", f, f) * inv_w2[:, 0]).max()))
        return f, res, rebuilt

    return fire2(x, forces, kernel.stiffness_bound, (1.0 / grains.masses)[:, None], 1e-30,
                 steps)


@pytest.mark.skipif(not EINSUM_ORDER, reason=_NOT_EINSUM_ORDER)
def test_fire_takes_the_same_path_as_with_the_sparse_formulation(deposited):
    grains, x = deposited
    skin = 1e-3 * float(grains.radii.min())  # thin, so that the list is rebuilt on the way
    new = DynamicsKernel(grains, skin)
    ref = SparseReference(grains, skin)
    a = _fire_run(new, grains, x, 400)
    b = _fire_run(ref, grains, x, 400)
    assert a.steps == b.steps == 400
    assert new.nl.builds == ref.nl.builds >= 3  # the same rebuilds on the way
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.forces, b.forces)


def test_row_sq_norms_is_einsums_sum_bit_for_bit():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50_000, 3)) * np.exp(rng.uniform(-30, 30, size=(50_000, 1)))
    got = row_sq_norms(a)
    out = np.empty(len(a))
    assert row_sq_norms(a, out=out) is out and np.array_equal(out, got)
    # it is the sum of the squares, to rounding (exact sums in long double)
    exact = (a.astype(np.longdouble) ** 2).sum(axis=1)
    np.testing.assert_allclose(got, exact.astype(float), rtol=4e-16 * 3)
    if not EINSUM_ORDER:
        pytest.skip(_NOT_EINSUM_ORDER)
    assert np.array_equal(got, np.einsum("ij,ij->i", a, a))


def test_kernel_choice_by_argument_and_environment(monkeypatch):
    monkeypatch.delenv("GRANULAR_DOS_KERNEL", raising=False)
    assert kernel_backend() == "numpy" and kernel_backend("numba") == "numba"
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", " Numba ")
    assert kernel_backend() == "numba" and kernel_backend("numpy") == "numpy"
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", "fortran")
    with pytest.raises(ValueError, match="GRANULAR_DOS_KERNEL='fortran': expected one of"):
        kernel_backend()
    with pytest.raises(ValueError, match="kernel 'c': expected one of auto, numpy, numba"):
        kernel_backend("c")


def _grains(n: int) -> Grains:
    """n glass-like spheres of R = 1 mm (no positions: what DynamicsKernel's choice needs)."""
    r = np.full(n, 1e-3)
    return Grains(r, 2500.0 * (4.0 / 3.0) * np.pi * r ** 3, 3.1e10, 6.2e10, 0.02, 0.02, 9.81)


def test_auto_picks_numba_from_the_threshold_when_it_passes_the_probe(monkeypatch):
    """auto: numba from NUMBA_MIN_SPHERES spheres on (numba importable, probe passed), numpy
    below without probing; an explicit choice or $GRANULAR_DOS_KERNEL still wins."""
    pytest.importorskip("numba")
    monkeypatch.delenv("GRANULAR_DOS_KERNEL", raising=False)
    monkeypatch.setattr(forces_mod, "_PROBE", {})
    n = forces_mod.NUMBA_MIN_SPHERES
    assert forces_mod.numba_probe() is None                  # the kernels agree bit for bit
    kernel, why = forces_mod.auto_kernel(n)
    assert kernel == "numba" and f"N = {n} >= {n}" in why and "bit for bit" in why
    assert kernel_backend(n_spheres=n) == "numba"
    big = DynamicsKernel(_grains(n), skin=1e-4)
    assert big.backend == "numba" and big.backend_rule == why
    monkeypatch.setattr(forces_mod, "numba_probe", lambda: pytest.fail("probed below"))
    kernel, why = forces_mod.auto_kernel(n - 1)
    assert kernel == "numpy" and why == f"auto: N = {n - 1} < {n} spheres"
    assert DynamicsKernel(_grains(n - 1), skin=1e-4).backend == "numpy"
    assert kernel_backend() == "numpy"                       # N unknown: numpy
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", "numpy")
    forced = DynamicsKernel(_grains(n), skin=1e-4)
    assert forced.backend == "numpy" and forced.backend_rule == "GRANULAR_DOS_KERNEL=numpy"
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", "numba")
    assert DynamicsKernel(_grains(2), skin=1e-4).backend == "numba"
    assert DynamicsKernel(_grains(n), skin=1e-4, backend="numpy").backend_rule == \
        "backend='numpy'"


def test_auto_without_numba_or_with_a_probe_mismatch_is_numpy(monkeypatch):
    """No numba (its import fails): auto is numpy above the threshold, and says why. A
    numba kernel one ulp off the numpy one (its Hertz pass nudged): the probe sees it."""
    import sys

    from simulate.packing import kernel_numba

    monkeypatch.delenv("GRANULAR_DOS_KERNEL", raising=False)
    n = 10 * forces_mod.NUMBA_MIN_SPHERES
    monkeypatch.setattr(kernel_numba, "_COMPILED", {})
    monkeypatch.setattr(forces_mod, "_PROBE", {})
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "numba", None)                # import numba now raises
        assert forces_mod.auto_kernel(n) == ("numpy", "auto: numba is not installed")
        assert DynamicsKernel(_grains(n), skin=1e-4).backend == "numpy"
    pytest.importorskip("numba")
    monkeypatch.setattr(forces_mod, "_PROBE", {})
    jit = dict(kernel_numba.compiled())
    hertz = jit["hertz"]

    def nudged(d, s, cp, f):
        hertz(d, s, cp, f)
        on = f != 0
        f[on] = np.nextafter(f[on], np.inf)

    monkeypatch.setattr(kernel_numba, "_COMPILED", {**jit, "hertz": nudged})
    kernel, why = forces_mod.auto_kernel(n)
    assert kernel == "numpy" and "differ from the numpy kernel's" in why


def test_numba_without_a_writable_cache_compiles_in_memory(monkeypatch):
    """Where numba can write no cache (read-only install and home: it finds no cache
    locator and refuses cache=True), the loops are compiled in memory: same forces."""
    pytest.importorskip("numba")
    import numba.core.caching as caching

    from simulate.packing import kernel_numba

    impls = [c for c in vars(caching).values() if isinstance(c, type)
             and "_locator_classes" in vars(c)]          # CacheImpl (_CacheImpl before 0.60)
    assert impls
    for impl in impls:                                   # no cache locator anywhere
        monkeypatch.setattr(impl, "_locator_classes", [])
    monkeypatch.setattr(kernel_numba, "_COMPILED", {})
    monkeypatch.setattr(kernel_numba, "CACHED", None)
    monkeypatch.setattr(forces_mod, "_PROBE", {})
    assert forces_mod.numba_probe() is None and kernel_numba.CACHED is False
    assert "compiled in memory" in forces_mod.auto_kernel(10 ** 6)[1]


def test_auto_settle_takes_the_numpy_path_bit_for_bit(monkeypatch):
    """A short settle (60 spheres, the threshold lowered to 40) under auto runs numba and
    gives the forced numpy kernel's packing bit for bit; packing.json's stages say which
    kernel ran and why."""
    pytest.importorskip("numba")
    from simulate.packing.settle import settle

    monkeypatch.setattr(forces_mod, "NUMBA_MIN_SPHERES", 40)
    monkeypatch.setattr(forces_mod, "_PROBE", {})
    if forces_mod.numba_probe() is not None:
        pytest.skip("the numba kernel differs from the numpy one on this platform")
    p = PackingParams(n_spheres=60, radius=1e-3, container=Container(0.007, 0.007), seed=3)
    monkeypatch.delenv("GRANULAR_DOS_KERNEL", raising=False)
    auto = settle(p, progress=False)
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", "numpy")
    ref = settle(p, progress=False)
    assert auto.converged and ref.converged
    assert np.array_equal(auto.positions, ref.positions)
    assert np.array_equal(auto.positions_lo, ref.positions_lo)
    used = {s["name"]: (s.get("force_kernel"), s.get("force_kernel_rule")) for s in auto.stages}
    assert used["deposition"][0] == used["FIRE"][0] == "numba"
    assert used["FIRE"][1].startswith("auto: N = 60 >= 40 spheres")
    assert [s.get("force_kernel") for s in ref.stages if s["name"] == "FIRE"] == ["numpy"]
    assert [s.get("force_kernel_rule") for s in ref.stages if s["name"] == "FIRE"] == [
        "GRANULAR_DOS_KERNEL=numpy"]
    assert [s["steps"] for s in auto.stages] == [s["steps"] for s in ref.stages]


def test_numba_kernel_without_numba_is_one_clear_error(monkeypatch):
    import sys

    from invert.common.errors import ParameterError
    from simulate.packing import kernel_numba

    monkeypatch.setattr(kernel_numba, "_COMPILED", {})
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now raises ImportError
    grains = Grains(np.array([1e-3]), np.array([1e-5]), 1e10, 2e10, 0.01, 0.01, 9.81)
    with pytest.raises(ParameterError, match=r'needs numba: pip install "granular-dos\[fast\]"'):
        DynamicsKernel(grains, skin=1e-4, backend="numba")
    assert DynamicsKernel(grains, skin=1e-4).backend == "numpy"


def test_numba_kernel_gives_the_numpy_kernels_forces(deposited):
    pytest.importorskip("numba")
    grains, x = deposited
    rng = np.random.default_rng(4)
    skin, states = _moves(grains, x, rng)
    v = rng.normal(scale=0.05, size=x.shape)
    for e_scale, zeta in ((1.0, 0.0), (1e-3, 0.3)):
        fast = DynamicsKernel(grains, skin, e_scale, zeta, backend="numba")
        ref = DynamicsKernel(grains, skin, e_scale, zeta, backend="numpy")
        for y in states:
            for vel in ((None, v) if zeta else (None,)):
                got, rebuilt = fast.forces(y, vel)
                want, want_rebuilt = ref.forces(y, vel)
                assert rebuilt == want_rebuilt
                scale = np.abs(want).max()
                assert np.abs(got - want).max() <= 1e-12 * scale
                assert np.array_equal(got, want)  # the same operations in the same order


def test_numba_kernel_against_the_independent_loop():
    pytest.importorskip("numba")
    from test_settle import _jammed_random

    _, grains, pos = _jammed_random()
    ref = independent_net_forces(pos, np.zeros_like(pos), grains.radii, grains.width,
                                 grains.length, grains.gravity, GLASS)
    got, _ = DynamicsKernel(grains, skin=1e-4, backend="numba").forces(pos)
    assert np.abs(got - ref).max() <= 1e-9 * np.abs(ref).max()
    narrow = Grains(grains.radii, grains.masses, grains.e_pair, grains.e_wall, grains.width,
                    3.5 * float(grains.radii.max()), grains.gravity)
    pos[:, 1] = np.mod(pos[:, 1], narrow.length)
    ref = independent_net_forces(pos, np.zeros_like(pos), narrow.radii, narrow.width,
                                 narrow.length, narrow.gravity, GLASS)
    kernel = DynamicsKernel(narrow, skin=1e-4, backend="numba")
    got, _ = kernel.forces(pos)
    assert not kernel._fixed_image
    assert np.abs(got - ref).max() <= 1e-9 * np.abs(ref).max()


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_lone_sphere_pressed_into_the_floor_and_a_wall(backend):
    """No pair in the list: the Hertz wall law (4/3) E* √R δ^{3/2} and the weight, analytically."""
    if backend == "numba":
        pytest.importorskip("numba")
    radius, mass, e_wall = 1e-3, 1e-5, 3e10
    grains = Grains(np.array([radius]), np.array([mass]), e_wall / 2, e_wall, 0.01, 0.01, 9.81)
    d_floor, d_wall = 2e-7, 5e-8
    pos = np.array([[radius - d_wall, 0.005, radius - d_floor]])
    kernel = DynamicsKernel(grains, skin=1e-4, backend=backend)
    net, rebuilt = kernel.forces(pos)
    assert rebuilt and kernel.nl.i.size == 0
    hertz = (4.0 / 3.0) * e_wall * math.sqrt(radius)
    # float64 centres resolve δ to ~1e-16 R, i.e. ~3e-12 of δ = 5e-5 R
    np.testing.assert_allclose(net[0], [hertz * d_wall ** 1.5, 0.0,
                                        hertz * d_floor ** 1.5 - mass * 9.81], rtol=1e-10)
