"""Tests of simulate.spectrum.matrices: K (Eq. 21), B (Eq. 22), M, the full Hessian, files."""

from __future__ import annotations

import numpy as np
import pytest

from simulate.model.contacts import FLOOR, WALL_HI, WALL_LO, Contacts
from simulate.spectrum.matrices import (
    damping_matrix,
    load_matrix,
    mass_diagonal,
    mean_stiffness,
    random_network,
    rigid_translation,
    save_matrix,
    stiffness_matrix,
)


def make_contacts(rows):
    """Contacts from (i, j, normal, k, F, r) tuples."""
    i, j, n, k, f, r = zip(*rows, strict=True)
    n = np.array(n, dtype=float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    f = np.array(f, dtype=float)
    return Contacts(i=np.array(i), j=np.array(j), normal=n, overlap=np.full(len(i), 1e-6),
                    force=f, stiffness=np.array(k, dtype=float), distance=np.array(r, float))


def loop_assembly(contacts, n, coeff, prestress=False):
    """Dense 3N x 3N matrix from the contact list with a plain loop (independent of the code)."""
    out = np.zeros((3 * n, 3 * n))
    for c in range(len(contacts)):
        i, j = int(contacts.i[c]), int(contacts.j[c])
        nn = np.outer(contacts.normal[c], contacts.normal[c])
        blk = coeff[c] * nn
        if prestress and j >= 0:
            blk = blk - contacts.force[c] / contacts.distance[c] * (np.eye(3) - nn)
        for a in range(3):
            for b in range(3):
                out[3 * i + a, 3 * i + b] += blk[a, b]
                if j >= 0:
                    out[3 * j + a, 3 * j + b] += blk[a, b]
                    out[3 * i + a, 3 * j + b] -= blk[a, b]
                    out[3 * j + a, 3 * i + b] -= blk[a, b]
    return out


@pytest.fixture(scope="module")
def network():
    return random_network(50, seed=3, n_rattlers=2)


def test_k_equals_plain_loop_assembly(network):
    contacts, masses, _ = network
    n = masses.size
    K = stiffness_matrix(contacts, n).toarray()
    ref = loop_assembly(contacts, n, contacts.stiffness)
    assert np.count_nonzero(contacts.is_wall) > 0
    np.testing.assert_allclose(K, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    Kf = stiffness_matrix(contacts, n, full_hessian=True).toarray()
    reff = loop_assembly(contacts, n, contacts.stiffness, prestress=True)
    np.testing.assert_allclose(Kf, reff, rtol=0, atol=1e-9 * np.abs(reff).max())
    assert not np.allclose(Kf, K)


def test_b_eq22_and_per_contact(network):
    contacts, masses, _ = network
    n = masses.size
    kbar = contacts.stiffness.mean()                    # all contacts, walls included
    B = damping_matrix(contacts, n).toarray()
    np.testing.assert_allclose(B, loop_assembly(contacts, n, np.full(len(contacts), kbar)),
                               atol=1e-9 * kbar)
    pairs = contacts.j >= 0
    assert mean_stiffness(contacts, mean_over="pairs") == pytest.approx(
        contacts.stiffness[pairs].mean(), rel=1e-14)
    b = np.linspace(1.0, 2.0, len(contacts)) * 1e4
    Bc = damping_matrix(contacts, n, law=b).toarray()
    np.testing.assert_allclose(Bc, loop_assembly(contacts, n, b), atol=1e-9 * b.max())
    Bp = damping_matrix(contacts, n, law="proportional")
    assert (Bp != stiffness_matrix(contacts, n)).nnz == 0


def test_k_symmetric_psd_and_slide_along_y(network):
    contacts, masses, _ = network
    n = masses.size
    for full in (False, True):
        K = stiffness_matrix(contacts, n, full_hessian=full)
        assert abs(K - K.T).max() == 0.0
        slide = rigid_translation(n, axis=1)
        assert np.abs(K @ slide).max() <= 1e-12 * abs(K).max()
    K = stiffness_matrix(contacts, n).toarray()
    w = np.linalg.eigvalsh(K)
    assert w.min() >= -1e-10 * w.max()
    # walls resist x and the floor resists z: these translations are not free
    assert np.abs(K @ rigid_translation(n, axis=0)).max() > 1e-3 * abs(K).max()
    assert np.abs(K @ rigid_translation(n, axis=2)).max() > 1e-3 * abs(K).max()


def test_vertical_stack_on_floor_hand_derived():
    # sphere 0 on the floor (k1), sphere 1 on top of sphere 0 (k2)
    k1, k2, m0, m1 = 3.0e5, 1.0e5, 2.0e-3, 1.0e-3
    c = make_contacts([(0, FLOOR, (0, 0, -1), k1, 1.0, 1e-3), (0, 1, (0, 0, 1), k2, 0.5, 2e-3)])
    K = stiffness_matrix(c, 2).toarray()
    Kz = K[np.ix_([2, 5], [2, 5])]
    np.testing.assert_allclose(Kz, [[k1 + k2, -k2], [-k2, k2]], rtol=1e-15)
    assert np.all(K[np.ix_([0, 1, 3, 4], range(6))] == 0)
    tr = (k1 + k2) / m0 + k2 / m1
    det = k1 * k2 / (m0 * m1)
    w2 = np.sort([(tr - np.sqrt(tr ** 2 - 4 * det)) / 2, (tr + np.sqrt(tr ** 2 - 4 * det)) / 2])
    got = np.linalg.eigvals(np.diag(1 / mass_diagonal([m0, m1])) @ K)
    np.testing.assert_allclose(np.sort(got.real)[-2:], w2, rtol=1e-12)
    # Eq. 22: both contacts damped with the mean stiffness (k1 + k2)/2
    B = damping_matrix(c, 2).toarray()
    kb = (k1 + k2) / 2
    np.testing.assert_allclose(B[np.ix_([2, 5], [2, 5])], [[2 * kb, -kb], [-kb, kb]])


def test_three_in_a_row_between_walls_hand_derived():
    # wall | 0 | 1 | 2 | wall along x, equal k and m: k/m * (2 - sqrt2, 2, 2 + sqrt2)
    k, m = 2.0e5, 1.5e-3
    c = make_contacts([(0, WALL_LO, (-1, 0, 0), k, 1, 1e-3), (0, 1, (1, 0, 0), k, 1, 2e-3),
                       (1, 2, (1, 0, 0), k, 1, 2e-3), (2, WALL_HI, (1, 0, 0), k, 1, 1e-3)])
    K = stiffness_matrix(c, 3).toarray()
    w2 = np.sort(np.linalg.eigvalsh(K / m))
    np.testing.assert_allclose(w2[-3:], k / m * np.array([2 - np.sqrt(2), 2, 2 + np.sqrt(2)]),
                               rtol=1e-12)
    np.testing.assert_allclose(w2[:-3], 0.0, atol=1e-9)


def test_full_hessian_pair_and_wall_terms():
    # pair along x between walls, force F, distance r: the pre-stress term acts on the
    # relative y and z motion only, -(F/r)[[1,-1],[-1,1]]; the walls add nothing to y, z
    k, F, r, m = 1.0e5, 2.0, 2.0e-3, 1.0e-3
    c = make_contacts([(0, WALL_LO, (-1, 0, 0), k, F, 1e-3), (0, 1, (1, 0, 0), k, F, r),
                       (1, WALL_HI, (1, 0, 0), k, F, 1e-3)])
    Kf = stiffness_matrix(c, 2, full_hessian=True).toarray()
    for axis in (1, 2):
        blk = Kf[np.ix_([axis, 3 + axis], [axis, 3 + axis])]
        np.testing.assert_allclose(blk, -(F / r) * np.array([[1, -1], [-1, 1]]), rtol=1e-14)
        np.testing.assert_allclose(np.linalg.eigvalsh(blk / m), [-2 * F / (r * m), 0.0],
                                   atol=1e-9)
    K = stiffness_matrix(c, 2).toarray()
    np.testing.assert_array_equal(Kf[np.ix_([0, 3], [0, 3])], K[np.ix_([0, 3], [0, 3])])


def test_save_load_roundtrip(tmp_path, network):
    contacts, masses, _ = network
    K = stiffness_matrix(contacts, masses.size)
    path = save_matrix(tmp_path / "K.npz", K)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["K.npz"]
    back = load_matrix(path)
    assert back.shape == K.shape and (back != K).nnz == 0
    with pytest.raises(ValueError, match="npz"):
        save_matrix(tmp_path / "K.txt", K)
    (tmp_path / "bad.npz").write_text("nope")
    with pytest.raises(ValueError, match="bad.npz"):
        load_matrix(tmp_path / "bad.npz")


def test_bad_input_messages(network):
    contacts, masses, _ = network
    n = masses.size
    normal = contacts.normal.copy()
    normal[3] *= 1.1
    bad = Contacts(contacts.i, contacts.j, normal, contacts.overlap, contacts.force,
                   contacts.stiffness, contacts.distance)
    with pytest.raises(ValueError, match="contact 3: normal"):
        stiffness_matrix(bad, n)
    with pytest.raises(ValueError, match="sphere index"):
        stiffness_matrix(contacts, n - 10)
    with pytest.raises(ValueError, match=rf"expected \({len(contacts)},\)"):
        damping_matrix(contacts, n, law=np.ones(3))
    with pytest.raises(ValueError, match="masses\\[1\\]"):
        mass_diagonal([1.0, -1.0])
    with pytest.raises(ValueError, match="damping law"):
        damping_matrix(contacts, n, law="viscous")
