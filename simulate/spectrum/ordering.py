"""Fill-reducing orderings for the sparse LU of the damped windows' Q(σ) (Eqs. 5, 23).

Each shift-invert window of :mod:`simulate.spectrum.damped_windows` factorises the
3N × 3N complex symmetric Q(σ) = K̃ + σξB̃ + σ²I once. Its sparsity pattern is
that of K̃ + B̃ (Eq. 22's B has K's contact structure), whatever σ, so one ordering
serves every window of a band. Two orderings:

``"nd"``
    Nested dissection of the sphere graph (one vertex per sphere, an edge per
    contact) by METIS (``pymetis.nested_dissection``, optional dependency of the
    ``large`` extra), each sphere's DOFs kept together, applied symmetrically
    (P Q Pᵀ) before SuperLU runs with its ``NATURAL`` ordering. On a 3-D network
    its fill is O(n^{4/3}) and its work O(n²) (separators of ~N^{2/3} spheres).
``"mmd"``
    SuperLU's own multiple minimum degree on Qᵀ + Q (``MMD_AT_PLUS_A``); no
    dependency, but its fill grows faster on 3-D contact networks
    (benchmarks/README.md, section "Large packings").

Both keep SuperLU's symmetric mode with a small diagonal-pivot threshold, so the
pivots stay on the (permuted) diagonal wherever they are not too small.
``"auto"`` is ``"nd"`` when pymetis can be imported, else ``"mmd"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: orderings a caller may ask for
ORDERINGS = ("auto", "nd", "mmd")
#: SuperLU options shared by both orderings (Q is complex symmetric: pivots preferred on
#: the diagonal, threshold 0.01)
PIVOT_OPTIONS = {"diag_pivot_thresh": 0.01, "options": {"SymmetricMode": True}}
#: the ``splu`` keywords of the ``"mmd"`` ordering: SuperLU's minimum degree on Qᵀ + Q
MMD_OPTIONS = {"permc_spec": "MMD_AT_PLUS_A", **PIVOT_OPTIONS}


def _pymetis():
    """The pymetis module, or None when it is not installed (optional dependency)."""
    try:
        import pymetis
    except ImportError:
        return None
    return pymetis


def have_metis() -> bool:
    """True when pymetis (METIS nested dissection) can be imported."""
    return _pymetis() is not None


def resolve_ordering(method: str) -> str:
    """``"nd"`` or ``"mmd"`` for a requested ``method`` in :data:`ORDERINGS`.

    Parameters
    ----------
    method : {"auto", "nd", "mmd"}

    Returns
    -------
    str
        ``"auto"`` becomes ``"nd"`` when pymetis is installed, else ``"mmd"``.

    Raises
    ------
    ValueError
        Unknown method, or ``"nd"`` without pymetis.
    """
    if method not in ORDERINGS:
        raise ValueError(f"LU ordering {method!r}: choose one of {', '.join(ORDERINGS)}")
    if method == "auto":
        return "nd" if have_metis() else "mmd"
    if method == "nd" and not have_metis():
        raise ValueError("LU ordering 'nd' needs pymetis (pip install '.[large]'); "
                         "use 'mmd' or 'auto'")
    return method


@dataclass(frozen=True)
class Ordering:
    """A symmetric fill-reducing ordering of a window's Q(σ).

    Attributes
    ----------
    method : str
        ``"nd"`` (METIS nested dissection, ``perm`` set) or ``"mmd"`` (SuperLU's
        minimum degree, chosen inside SuperLU: ``perm`` None).
    perm : ndarray of int, shape (m,), or None
        Row and column i of the permuted matrix are row and column ``perm[i]`` of Q.
    """

    method: str
    perm: np.ndarray | None = None


def nested_dissection(A: sp.sparray, groups: np.ndarray | None = None) -> np.ndarray:
    """METIS nested-dissection permutation of the symmetrised pattern of A.

    Parameters
    ----------
    A : sparse, shape (m, m)
        Only its pattern is used (of A + Aᵀ, diagonal ignored).
    groups : ndarray of int, shape (m,), optional
        Group of each row (the sphere of each DOF): the graph ordered is the
        groups' graph, and the rows of one group are numbered consecutively (in
        their original order). None: each row is its own vertex (METIS compresses
        rows with identical neighbourhoods itself).

    Returns
    -------
    ndarray of int, shape (m,)
        ``perm``: row/column i of the permuted matrix is row/column ``perm[i]`` of A.

    Raises
    ------
    ImportError
        pymetis is not installed.
    ValueError
        ``groups`` of the wrong length.
    """
    pymetis = _pymetis()
    if pymetis is None:
        raise ImportError("nested dissection needs pymetis (pip install '.[large]')")
    A = sp.csr_array(A)
    m = A.shape[0]
    if groups is None:
        g, ng = np.arange(m), m
    else:
        groups = np.asarray(groups)
        if groups.shape != (m,):
            raise ValueError(f"groups has shape {groups.shape}, the matrix {A.shape}")
        _, g = np.unique(groups, return_inverse=True)
        g = g.ravel()
        ng = int(g.max()) + 1 if m else 0
    pattern = sp.csr_array((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)
    agg = sp.csr_array((np.ones(m), (np.arange(m), g)), shape=(m, ng))
    G = sp.csr_array(agg.T @ (pattern + pattern.T) @ agg)
    G.setdiag(0)
    G.eliminate_zeros()
    G.sort_indices()
    if ng <= 2 or G.nnz == 0:                   # nothing to dissect (METIS fails on 0 vertices)
        rank = np.arange(ng)
    else:
        order, _ = pymetis.nested_dissection(adjacency=pymetis.CSRAdjacency(
            adj_starts=G.indptr.astype(np.int64), adjacent=G.indices.astype(np.int64)))
        rank = np.empty(ng, dtype=np.int64)
        rank[np.asarray(order, dtype=np.int64)] = np.arange(ng)
    return np.lexsort((np.arange(m), rank[g])).astype(np.int64)


def choose_ordering(A: sp.sparray, groups: np.ndarray | None = None,
                    method: str = "auto") -> Ordering:
    """The ordering ``method`` for matrices with A's pattern (module docstring).

    Parameters
    ----------
    A : sparse, shape (m, m)
        Pattern of Q(σ) (K̃ + B̃ suffices).
    groups : ndarray of int, shape (m,), optional
        Sphere of each row (:func:`nested_dissection`).
    method : {"auto", "nd", "mmd"}

    Returns
    -------
    Ordering
    """
    name = resolve_ordering(method)
    if name == "nd":
        return Ordering("nd", nested_dissection(A, groups))
    return Ordering("mmd")


class OrderedLU:
    """Sparse LU of Q with a given :class:`Ordering`, solving Q x = b.

    Parameters
    ----------
    Q : sparse, shape (m, m)
        The matrix (complex).
    ordering : Ordering
        ``"nd"``: P Q Pᵀ is factorised with SuperLU's NATURAL column order;
        ``"mmd"``: Q with ``MMD_AT_PLUS_A``. Both with :data:`PIVOT_OPTIONS`.
    mmd_options : dict, optional
        The ``splu`` keywords of the ``"mmd"`` route (default :data:`MMD_OPTIONS`).

    Attributes
    ----------
    ordering : str
    nnz : int
        Nonzeros of L and U (the fill).
    """

    def __init__(self, Q: sp.sparray, ordering: Ordering, mmd_options: dict | None = None):
        Q = sp.csc_array(Q)
        self.ordering = ordering.method
        self.perm = ordering.perm
        if self.perm is None:
            self._lu = spla.splu(Q, **(mmd_options or MMD_OPTIONS))
        else:
            if self.perm.shape != (Q.shape[0],):
                raise ValueError(f"ordering of {self.perm.size} rows for a {Q.shape} matrix")
            p = self.perm
            self._lu = spla.splu(sp.csc_array(Q[p][:, p]), permc_spec="NATURAL",
                                 **PIVOT_OPTIONS)
        self.nnz = int(self._lu.nnz)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with Q x = b (b of shape (m,) or (m, k))."""
        if self.perm is None:
            return self._lu.solve(b)
        b = np.asarray(b)
        x = np.empty(b.shape, dtype=np.result_type(b.dtype, complex))
        x[self.perm] = self._lu.solve(np.ascontiguousarray(b[self.perm]))
        return x
