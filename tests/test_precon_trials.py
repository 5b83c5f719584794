"""The preconditioned relaxation of the issue 16 trials (benchmarks/precon_relax.py)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from test_settle import GLASS, independent_net_forces, small_params

from simulate.packing.forces import NeighbourList, fast_contacts
from simulate.packing.settle import make_grains, settle

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from precon_relax import (  # noqa: E402
    Preconditioner,
    exp_laplacians,
    laplacian_bruteforce,
    precon_lbfgs,
)


@pytest.fixture(scope="module")
def settled():
    pk = settle(small_params(), progress=False)
    return pk, make_grains(pk.params, pk.radii)


def test_exp_laplacians_match_the_double_loop_with_walls_and_the_periodic_image():
    rng = np.random.default_rng(5)
    p = small_params(n_spheres=30)
    radii = 1e-3 * (1.0 + 0.2 * rng.random(30))
    grains = make_grains(p, radii)
    c = p.container
    # near the floor, both side walls and across the periodic y boundary
    pos = np.column_stack([rng.uniform(0.8e-3, c.width - 0.8e-3, 30),
                           rng.uniform(0.0, c.length, 30), rng.uniform(0.8e-3, 6e-3, 30)])
    pos[0, 1], pos[1, 1] = 0.1e-3, c.length - 0.1e-3
    ref = laplacian_bruteforce(pos, grains)
    got = exp_laplacians(pos, grains)
    for comp in range(3):
        assert np.allclose(got[comp].toarray(), ref[comp], rtol=1e-13, atol=1e-15)
    assert np.count_nonzero(ref[0, 0] != 0) > 1  # the pair across the boundary is in it
    # the Laplacian part has zero row sums; walls only on x, floor only on z
    y = ref[1]
    assert np.allclose(y.sum(axis=1), 0.0, atol=1e-12)
    assert np.all(ref[2].sum(axis=1) >= -1e-12) and np.any(ref[2].sum(axis=1) > 1e-3)


def test_stiffness_preconditioner_inverts_k_plus_shift_assembled_by_a_loop(settled):
    pk, grains = settled
    x = pk.positions
    nl = NeighbourList(grains, 1e-4)
    nl.build(x)
    st = fast_contacts(x, grains, nl)
    n = grains.n
    k = np.zeros((3 * n, 3 * n))
    for i, j, nrm, kc in zip(st.pi, st.pj, st.pn, st.pk, strict=True):
        b = kc * np.outer(nrm, nrm)
        for a, c, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            k[3 * a:3 * a + 3, 3 * c:3 * c + 3] += s * b
    for i, nrm, kc in zip(st.wi, st.wn, st.wk, strict=True):
        k[3 * i:3 * i + 3, 3 * i:3 * i + 3] += kc * np.outer(nrm, nrm)
    kbar = float(np.mean(np.diag(k)[np.diag(k) > 0]))
    pc = Preconditioner(grains, kind="stiffness", c_stab=0.1)
    pc.build(x, st)
    r = np.random.default_rng(1).standard_normal((n, 3))
    sol = pc.solve(r)
    assert np.allclose((k + 0.1 * kbar * np.eye(3 * n)) @ sol.ravel(), r.ravel(),
                       rtol=0, atol=1e-10 * np.abs(r).max())


def _perturbed(pk, scale):
    rng = np.random.default_rng(11)
    noise = rng.standard_normal(pk.positions.shape) * scale
    noise[:, 1] -= noise[:, 1].mean()
    return pk.positions + noise


@pytest.mark.parametrize("kind", ["stiffness", pytest.param("exp", marks=pytest.mark.slow)])
def test_lbfgs_relaxes_a_disturbed_bed_to_balance_by_the_independent_loop(settled, kind):
    pk, grains = settled
    start = _perturbed(pk, 2e-4 * 1e-3)  # 0.2 µm: ~ the overlaps, contacts open and close
    c = pk.params.container
    weight = GLASS.density * 4 / 3 * math.pi * pk.radii ** 3 * pk.params.gravity
    res0 = np.linalg.norm(independent_net_forces(start, np.zeros_like(start), pk.radii, c.width,
                                                 c.length, pk.params.gravity, GLASS),
                          axis=1) / weight
    assert res0.max() > 1.0
    run = precon_lbfgs(start, grains, 1e-6, 20_000,
                       precon=Preconditioner(grains, kind=kind, c_stab=0.1))
    assert run.stopped_by == "tolerance"
    net = independent_net_forces(run.positions, np.zeros_like(start), pk.radii, c.width,
                                 c.length, pk.params.gravity, GLASS)
    assert (np.linalg.norm(net, axis=1) / weight).max() <= 1e-6 * (1 + 1e-6)
    again = precon_lbfgs(start, grains, 1e-6, 20_000,
                         precon=Preconditioner(grains, kind=kind, c_stab=0.1))
    assert np.array_equal(again.positions, run.positions)  # reproducible to the bit


def test_lbfgs_stops_at_its_iteration_limit(settled):
    pk, grains = settled
    run = precon_lbfgs(_perturbed(pk, 2e-7), grains, 1e-12, 3)
    assert run.stopped_by == "iteration limit" and run.iterations == 3 and run.residual > 1e-12
