"""Stiffness, damping and mass matrices of a contact network (Eqs. 4, 21, 22).

The displacement vector is ordered ``x0, y0, z0, x1, y1, z1, ...`` (3N entries,
no sphere dropped), so the mass matrix is ``M = diag(repeat(masses, 3))``.

Every contact c contributes a 3×3 block D_c:

* a pair contact (i, j) adds D_c to the diagonal blocks (i, i) and (j, j) and
  −D_c to the off-diagonal blocks (i, j) and (j, i);
* a wall contact (floor, x = 0, x = L_x) adds D_c to the diagonal block (i, i)
  only (the wall is rigid and does not move).

Stiffness K (Eq. 21, the paper's default): D_c = k_c n̂n̂, with k_c = dF/dδ the
contact stiffness in N/m and n̂ the contact normal.

Full Hessian (option ``full_hessian=True``): for a pair the Hessian of the
Hertz energy adds the pre-stress term −(F_c/r_c)(I − n̂n̂), F_c the repulsive
normal force and r_c the centre-to-centre distance. A flat wall contact has no
such term: the overlap with a plane, δ = R − h, depends on the position only
through the distance h along the fixed wall normal, so its Hessian is exactly
k_c n̂n̂ (a sphere–plane contact is the pair formula with r → ∞).

Damping B (Eq. 22, default ``law="eq22"``): the same n̂n̂ form with one constant
⟨k^N⟩ for every contact with k_c > 0, walls included. ⟨k^N⟩ is the mean of the
nonzero contact stiffnesses over ``mean_over="all"`` contacts (walls included,
the default) or over sphere–sphere contacts only (``mean_over="pairs"``, the
literal reading of Eq. 22, where x_ij is a sphere–sphere compression).
``law="proportional"`` returns B = K exactly (Eq. 8), ``law=array`` uses one
damping constant b_c (N/m) per contact.

With ξ in s, ξB is a dashpot matrix in N·s/m; K and B are in N/m.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from invert.common.files import atomic_path
from simulate.files import read_matrix_npz
from simulate.model.contacts import WALL_NAMES, Contacts

#: Largest allowed deviation of |n̂| from 1 before a contact list is refused.
NORMAL_ATOL = 1e-6


def _check_contacts(contacts: Contacts, n_spheres: int) -> None:
    """Refuse a contact list that cannot define a stiffness matrix (clear message)."""
    if n_spheres < 1:
        raise ValueError(f"n_spheres must be >= 1, got {n_spheres}")
    c = len(contacts)
    for name in ("j", "overlap", "force", "stiffness", "distance"):
        arr = np.asarray(getattr(contacts, name))
        if arr.shape != (c,):
            raise ValueError(f"contacts.{name} has shape {arr.shape}, expected ({c},)")
    if np.asarray(contacts.normal).shape != (c, 3):
        raise ValueError(f"contacts.normal has shape {np.shape(contacts.normal)}, "
                         f"expected ({c}, 3)")
    if c == 0:
        return
    i, j = np.asarray(contacts.i), np.asarray(contacts.j)
    bad = np.flatnonzero((i < 0) | (i >= n_spheres))
    if bad.size:
        raise ValueError(f"contact {bad[0]}: sphere index i={i[bad[0]]} outside 0..{n_spheres - 1}")
    bad = np.flatnonzero((j >= n_spheres) | ((j < 0) & ~np.isin(j, list(WALL_NAMES))))
    if bad.size:
        raise ValueError(f"contact {bad[0]}: j={j[bad[0]]} is neither a sphere index "
                         f"0..{n_spheres - 1} nor a wall code {sorted(WALL_NAMES)}")
    bad = np.flatnonzero(i == j)
    if bad.size:
        raise ValueError(f"contact {bad[0]}: sphere {i[bad[0]]} in contact with itself")
    for name in ("normal", "force", "stiffness", "distance"):
        arr = np.asarray(getattr(contacts, name), dtype=float)
        bad = np.flatnonzero(~np.isfinite(arr.reshape(c, -1)).all(axis=1))
        if bad.size:
            raise ValueError(f"contact {bad[0]}: contacts.{name} is not finite")
    bad = np.flatnonzero(np.abs(np.linalg.norm(contacts.normal, axis=1) - 1.0) > NORMAL_ATOL)
    if bad.size:
        raise ValueError(f"contact {bad[0]}: normal {contacts.normal[bad[0]]} is not a unit vector")
    bad = np.flatnonzero(np.asarray(contacts.stiffness) < 0)
    if bad.size:
        raise ValueError(f"contact {bad[0]}: negative stiffness {contacts.stiffness[bad[0]]} N/m")


def assemble(contacts: Contacts, n_spheres: int, blocks: np.ndarray) -> sp.csr_array:
    """Assemble a 3N × 3N symmetric matrix from one 3×3 block per contact.

    Parameters
    ----------
    contacts : Contacts
        The contact list (only ``i`` and ``j`` are used here).
    n_spheres : int
        Number of spheres N.
    blocks : ndarray, shape (c, 3, 3)
        The block D_c of each contact (any unit; the result has the same unit).

    Returns
    -------
    scipy.sparse.csr_array, shape (3N, 3N)
        Σ over pairs of D_c on (i,i), (j,j) and −D_c on (i,j), (j,i); Σ over
        wall contacts of D_c on (i,i).
    """
    blocks = np.asarray(blocks, dtype=float)
    c = len(contacts)
    if blocks.shape != (c, 3, 3):
        raise ValueError(f"blocks has shape {blocks.shape}, expected ({c}, 3, 3)")
    i = np.asarray(contacts.i, dtype=np.int64)
    j = np.asarray(contacts.j, dtype=np.int64)
    pair = j >= 0
    a = np.arange(3)
    # row/col offsets inside a 3x3 block, flattened in C order
    ra = np.repeat(a, 3)
    cb = np.tile(a, 3)
    flat = blocks.reshape(c, 9)

    rows, cols, vals = [], [], []

    def add(r_sph, c_sph, v):
        rows.append((3 * r_sph[:, None] + ra[None, :]).ravel())
        cols.append((3 * c_sph[:, None] + cb[None, :]).ravel())
        vals.append(v.ravel())

    add(i, i, flat)
    ip, jp, fp = i[pair], j[pair], flat[pair]
    add(jp, jp, fp)
    add(ip, jp, -fp)
    add(jp, ip, -fp)
    n = 3 * n_spheres
    mat = sp.coo_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n)).tocsr()
    mat.sum_duplicates()
    # summation order of duplicates differs between (a, b) and (b, a): make it exactly symmetric
    return sp.csr_array((mat + mat.T) * 0.5)


def normal_blocks(normals: np.ndarray, coefficient: np.ndarray) -> np.ndarray:
    """Blocks coefficient_c · n̂_c n̂_c (Eqs. 21, 22).

    Parameters
    ----------
    normals : ndarray, shape (c, 3)
        Unit contact normals.
    coefficient : ndarray, shape (c,)
        Stiffness or damping constant per contact, N/m.

    Returns
    -------
    ndarray, shape (c, 3, 3)
        The blocks in N/m.
    """
    n = np.asarray(normals, dtype=float)
    return np.asarray(coefficient, dtype=float)[:, None, None] * n[:, :, None] * n[:, None, :]


def prestress_blocks(contacts: Contacts) -> np.ndarray:
    """Pre-stress blocks −(F/r)(I − n̂n̂) of the full Hessian (zero for wall contacts).

    Parameters
    ----------
    contacts : Contacts
        Contact list; ``force`` in N and ``distance`` (centre-to-centre) in m are used.

    Returns
    -------
    ndarray, shape (c, 3, 3)
        The blocks in N/m; rows of wall contacts are zero (a plane has infinite
        radius of curvature, so the sphere–wall Hessian is exactly k n̂n̂).
    """
    n = np.asarray(contacts.normal, dtype=float)
    pair = np.asarray(contacts.j) >= 0
    dist = np.asarray(contacts.distance, dtype=float)
    bad = np.flatnonzero(pair & ~(dist > 0))
    if bad.size:
        raise ValueError(f"contact {bad[0]}: centre distance {dist[bad[0]]} m must be > 0 "
                         "for the full Hessian")
    ratio = np.where(pair, np.asarray(contacts.force, dtype=float) / np.where(pair, dist, 1.0),
                     0.0)
    proj = np.eye(3)[None, :, :] - n[:, :, None] * n[:, None, :]
    return -ratio[:, None, None] * proj


def stiffness_matrix(contacts: Contacts, n_spheres: int, *,
                     full_hessian: bool = False) -> sp.csr_array:
    """Stiffness matrix K of Eq. 21 (or the full Hessian).

    Parameters
    ----------
    contacts : Contacts
        Contact list (stiffness in N/m, unit normals).
    n_spheres : int
        Number of spheres N.
    full_hessian : bool
        Add the pre-stress term −(F/r)(I − n̂n̂) of every sphere–sphere contact
        (none for wall contacts, see the module docstring).

    Returns
    -------
    scipy.sparse.csr_array, shape (3N, 3N)
        K in N/m, symmetric; positive semidefinite for the paper's form.
    """
    _check_contacts(contacts, n_spheres)
    blocks = normal_blocks(contacts.normal, contacts.stiffness)
    if full_hessian:
        blocks = blocks + prestress_blocks(contacts)
    return assemble(contacts, n_spheres, blocks)


def mean_stiffness(contacts: Contacts, *, mean_over: str = "all") -> float:
    """⟨k^N⟩ of Eq. 22: the mean of the nonzero contact stiffnesses.

    Parameters
    ----------
    contacts : Contacts
        Contact list, stiffness in N/m.
    mean_over : {"all", "pairs"}
        ``"all"``: every contact, wall contacts included (default);
        ``"pairs"``: sphere–sphere contacts only.

    Returns
    -------
    float
        ⟨k^N⟩ in N/m.
    """
    k = np.asarray(contacts.stiffness, dtype=float)
    if mean_over == "all":
        sel = k > 0
    elif mean_over == "pairs":
        sel = (k > 0) & (np.asarray(contacts.j) >= 0)
    else:
        raise ValueError(f"mean_over must be 'all' or 'pairs', got {mean_over!r}")
    if not sel.any():
        raise ValueError("no contact with nonzero stiffness to average over "
                         f"(mean_over={mean_over!r})")
    return float(k[sel].mean())


def damping_constants(contacts: Contacts, law: str | np.ndarray = "eq22", *,
                      mean_over: str = "all") -> np.ndarray:
    """Damping constant b_c of every contact.

    Parameters
    ----------
    contacts : Contacts
        Contact list.
    law : {"eq22"} or array_like of shape (c,)
        ``"eq22"``: b_c = ⟨k^N⟩ for each contact with k_c > 0, 0 otherwise;
        an array: b_c given per contact, N/m (finite, >= 0).
    mean_over : {"all", "pairs"}
        Contacts entering ⟨k^N⟩ (see :func:`mean_stiffness`).

    Returns
    -------
    ndarray, shape (c,)
        b_c in N/m.
    """
    c = len(contacts)
    if isinstance(law, str):
        if law != "eq22":
            raise ValueError(f"damping law must be 'eq22', 'proportional' or an array, got {law!r}")
        kbar = mean_stiffness(contacts, mean_over=mean_over)
        return np.where(np.asarray(contacts.stiffness) > 0, kbar, 0.0)
    b = np.asarray(law, dtype=float)
    if b.shape != (c,):
        raise ValueError(f"per-contact damping array has shape {b.shape}, expected ({c},)")
    bad = np.flatnonzero(~np.isfinite(b) | (b < 0))
    if bad.size:
        raise ValueError(f"per-contact damping, contact {bad[0]}: {b[bad[0]]} is not a finite "
                         "number >= 0 (N/m)")
    return b


def damping_matrix(contacts: Contacts, n_spheres: int, law: str | np.ndarray = "eq22", *,
                   mean_over: str = "all", full_hessian: bool = False) -> sp.csr_array:
    """Damping matrix B of Eq. 22 (or B = K, or a per-contact law).

    Parameters
    ----------
    contacts : Contacts
        Contact list.
    n_spheres : int
        Number of spheres N.
    law : {"eq22", "proportional"} or array_like of shape (c,)
        ``"eq22"``: Σ ⟨k^N⟩ n̂n̂ over every contact, walls included;
        ``"proportional"``: B = K exactly (the K of :func:`stiffness_matrix`
        with the same ``full_hessian``); an array: Σ b_c n̂n̂ with b_c in N/m.
    mean_over : {"all", "pairs"}
        Contacts entering ⟨k^N⟩ for ``"eq22"``.
    full_hessian : bool
        Only for ``"proportional"``: B equals the full-Hessian K.

    Returns
    -------
    scipy.sparse.csr_array, shape (3N, 3N)
        B in N/m (ξB in N·s/m for ξ in s).
    """
    _check_contacts(contacts, n_spheres)
    if isinstance(law, str) and law == "proportional":
        return stiffness_matrix(contacts, n_spheres, full_hessian=full_hessian)
    b = damping_constants(contacts, law, mean_over=mean_over)
    return assemble(contacts, n_spheres, normal_blocks(contacts.normal, b))


def mass_diagonal(masses: np.ndarray) -> np.ndarray:
    """Diagonal of the mass matrix M: ``repeat(masses, 3)``.

    Parameters
    ----------
    masses : array_like, shape (N,)
        Sphere masses in kg (finite, > 0).

    Returns
    -------
    ndarray, shape (3N,)
        Mass of each degree of freedom in kg.
    """
    m = np.asarray(masses, dtype=float)
    if m.ndim != 1 or m.size == 0:
        raise ValueError(f"masses must be a non-empty 1-D array, got shape {m.shape}")
    bad = np.flatnonzero(~np.isfinite(m) | (m <= 0))
    if bad.size:
        raise ValueError(f"masses[{bad[0]}] = {m[bad[0]]} kg must be finite and > 0")
    return np.repeat(m, 3)


def mass_normalise(matrix: sp.sparray, masses: np.ndarray) -> sp.csr_array:
    """M^{-1/2} X M^{-1/2} for a 3N × 3N sparse X (Eq. 5: K̃, B̃).

    Parameters
    ----------
    matrix : sparse, shape (3N, 3N)
        K or B in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg.

    Returns
    -------
    scipy.sparse.csr_array
        The mass-normalised matrix in (rad/s)² (1/s²).
    """
    d = 1.0 / np.sqrt(mass_diagonal(masses))
    if matrix.shape != (d.size, d.size):
        raise ValueError(f"matrix shape {matrix.shape} does not match 3N = {d.size} "
                         "from the masses")
    s = sp.diags_array(d)
    return sp.csr_array(s @ matrix @ s)


def rigid_translation(n_spheres: int, axis: int = 1,
                      spheres: np.ndarray | None = None) -> np.ndarray:
    """Displacement vector of a rigid translation (the free slide along periodic y: axis=1).

    Parameters
    ----------
    n_spheres : int
        Number of spheres N.
    axis : int
        0 (x), 1 (y) or 2 (z).
    spheres : array_like of int, optional
        Only these spheres move (default: all).

    Returns
    -------
    ndarray, shape (3N,)
        Unit displacement (m) along ``axis`` of the chosen spheres, 0 elsewhere.
    """
    u = np.zeros((n_spheres, 3))
    sel = slice(None) if spheres is None else np.asarray(spheres)
    u[sel, axis] = 1.0
    return u.ravel()


def save_matrix(path: str | os.PathLike, matrix: sp.sparray) -> Path:
    """Write a sparse matrix with ``scipy.sparse.save_npz``, atomically.

    Parameters
    ----------
    path : path-like
        Destination, e.g. ``out/K.npz`` (``.npz`` is required).
    matrix : sparse
        K or B (N/m).

    Returns
    -------
    Path
        The written path.
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"{path}: sparse matrices are written as .npz")
    path.parent.mkdir(parents=True, exist_ok=True)

    with atomic_path(path) as tmp:
        sp.save_npz(tmp, sp.csr_array(matrix), compressed=True)
    return path


def load_matrix(path: str | os.PathLike, n_dof: int | None = None) -> sp.csr_array:
    """Read a matrix written by :func:`save_matrix` (K.npz, B.npz), checked as untrusted.

    Parameters
    ----------
    path : path-like
        The ``.npz`` file.
    n_dof : int, optional
        Expected order 3N.

    Returns
    -------
    scipy.sparse.csr_array
        The matrix (N/m).

    Raises
    ------
    simulate.files.SimulatorFileError
        A ``ValueError`` naming the file and the key (see
        :func:`simulate.files.read_matrix_npz`).
    """
    return read_matrix_npz(path, n_dof)


def random_network(n_spheres: int, *, seed: int = 0, radius: float = 1e-3,
                   density: float = 7800.0, k_scale: float = 1e5, n_rattlers: int = 0,
                   width: float | None = None) -> tuple[Contacts, np.ndarray, dict]:
    """A random Hertz-like contact network in the container, for tests and benchmarks.

    Spheres of equal radius sit on a jittered fcc lattice between walls at
    x = 0 and x = L_x, on the floor z = 0, periodic in y (length L_y); pairs
    closer than 1.15 × the nearest-neighbour distance are in contact (through
    the periodic image in y), spheres whose lattice site is in the first layer
    touch the floor or the wall. Contact stiffness k = k_scale (δ/δ0)^{1/2}
    with random overlaps δ (Hertz-like, Eq. 20), force F = (2/3) k δ (Eq. 19).
    Not a mechanical equilibrium: only the matrices are meaningful.

    Parameters
    ----------
    n_spheres : int
        Number of spheres N (>= 2).
    seed : int
        Seed of the numpy Generator.
    radius : float
        Sphere radius in m.
    density : float
        Material density in kg/m³.
    k_scale : float
        Typical contact stiffness in N/m.
    n_rattlers : int
        Spheres (chosen at random) whose contacts are all removed.
    width : float, optional
        Container width L_x in m (default: about the cube root of the volume).

    Returns
    -------
    contacts : Contacts
    masses : ndarray, shape (N,)
        kg.
    geometry : dict
        ``positions`` (N, 3) m, ``Lx``, ``Ly`` m.
    """
    if n_spheres < 2:
        raise ValueError(f"n_spheres must be >= 2, got {n_spheres}")
    rng = np.random.default_rng(seed)
    d = 2.0 * radius
    a = d * np.sqrt(2.0)                       # fcc cubic cell, nearest neighbour d
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    ncell = max(1, int(round((n_spheres / 4) ** (1 / 3))))
    nx = ny = ncell
    nz = int(np.ceil(n_spheres / (4 * nx * ny)))
    cells = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                     axis=-1).reshape(-1, 3)
    sites = (cells[:, None, :] * a + basis[None, :, :]).reshape(-1, 3)
    sites = sites[np.lexsort((sites[:, 1], sites[:, 0], sites[:, 2]))][:n_spheres]
    Ly = ny * a
    Lx = width if width is not None else nx * a
    pos = sites + np.array([radius, 0.0, radius]) + rng.normal(0, 0.02 * radius, sites.shape)
    ii, jj = np.triu_indices(n_spheres, 1)
    dv = pos[jj] - pos[ii]
    dv[:, 1] -= Ly * np.round(dv[:, 1] / Ly)
    dist = np.linalg.norm(dv, axis=1)
    sel = dist < 1.15 * d
    ii, jj, dv, dist = ii[sel], jj[sel], dv[sel], dist[sel]
    normals = dv / dist[:, None]
    lists = [(ii, jj, normals, dist)]
    zmin = pos[:, 2].min()
    floor = np.flatnonzero(pos[:, 2] < zmin + 0.25 * a)
    lists.append((floor, np.full(floor.size, -1), np.tile([0.0, 0.0, -1.0], (floor.size, 1)),
                  pos[floor, 2]))
    lo = np.flatnonzero(pos[:, 0] < pos[:, 0].min() + 0.25 * a)
    lists.append((lo, np.full(lo.size, -2), np.tile([-1.0, 0.0, 0.0], (lo.size, 1)),
                  pos[lo, 0]))
    xmax = pos[:, 0].max()
    hi = np.flatnonzero(pos[:, 0] > xmax - 0.25 * a)
    lists.append((hi, np.full(hi.size, -3), np.tile([1.0, 0.0, 0.0], (hi.size, 1)),
                  xmax + radius - pos[hi, 0]))
    i = np.concatenate([x[0] for x in lists]).astype(np.int64)
    j = np.concatenate([x[1] for x in lists]).astype(np.int64)
    normal = np.concatenate([x[2] for x in lists])
    distance = np.concatenate([x[3] for x in lists]).astype(float)
    delta0 = 1e-3 * radius
    overlap = delta0 * rng.lognormal(0.0, 0.8, i.size)
    stiffness = k_scale * np.sqrt(overlap / delta0)
    force = (2.0 / 3.0) * stiffness * overlap
    if n_rattlers:
        r = rng.choice(n_spheres, size=n_rattlers, replace=False)
        keep = ~(np.isin(i, r) | np.isin(j, r))
        i, j, normal, overlap, force, stiffness, distance = (
            x[keep] for x in (i, j, normal, overlap, force, stiffness, distance))
    contacts = Contacts(i=i, j=j, normal=normal, overlap=overlap, force=force,
                        stiffness=stiffness, distance=distance)
    masses = np.full(n_spheres, density * 4.0 / 3.0 * np.pi * radius ** 3)
    return contacts, masses, {"positions": pos, "Lx": float(Lx + 2 * radius), "Ly": float(Ly)}
