"""The settled packing: result object, files, rattlers, coordination and depth profiles.

A :class:`Packing` is the static equilibrium the paper's Sec. III starts from
(frictionless Hertz spheres, Eq. 19, under gravity in the container). Its
contact list (a :class:`~simulate.model.contacts.Contacts`) is what the stiffness and
damping matrices of Eqs. 21-22 are built from.

Files (docs/outputs.md): ``packing.npz`` — ``positions`` (N, 3) m, ``radii`` (N,) m,
``masses`` (N,) kg, ``positions_lo`` (N, 3) m (the exact configuration is
``positions + positions_lo``: Newton carries the positions beyond float64, see
:mod:`simulate.packing.forces`), ``rattler`` (N,) bool and the contact arrays
``contact_i``, ``contact_j``, ``contact_normal``, ``contact_overlap`` (m),
``contact_force`` (N), ``contact_stiffness`` (N/m), ``contact_distance`` (m);
``packing.json`` — schema ``granular-dos/packing/1``: container, gravity,
material, Hertz constants, seed, parameters, achieved residual, contact counts,
coordination, stage log and software versions. Timings live under the json key
``timing`` (the only part that differs between two runs with the same seed).

Rattlers. Under gravity every sphere carries at least its own weight, so no
sphere is force-free at equilibrium; what matters for the linear modes is
whether a sphere is rigidly held. The rule: iteratively, a sphere with fewer
than 3 contacts — counting walls and the spheres not (yet) marked as
rattlers — is a rattler. With the weight as the fourth "contact", 3 normals are
the minimum that hold a frictionless sphere in all three directions; a sphere
on fewer is floppy (zero modes of K) and its contacts stiffen nothing else. The
rule is local: the spectrum's zero modes remain the final word.
"""

from __future__ import annotations

import json
import os
import platform
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy

from invert.common.errors import InputError
from invert.common.files import write_npz, write_text
from invert.common.output import publish
from invert.common.versions import __version__
from simulate.files import (
    SimulatorFileError,
    packing_params,
    read_packing_json,
    read_packing_npz,
)
from simulate.model.contacts import Contacts
from simulate.model.periodic import PeriodicCell, virial_pressure
from simulate.packing.compress_params import CompressionParams
from simulate.packing.params import PackingParams

SCHEMA = "granular-dos/packing/1"
_CONTACT_FIELDS = ("i", "j", "normal", "overlap", "force", "stiffness", "distance")


def find_rattlers(n: int, contacts: Contacts, min_contacts: int = 3) -> np.ndarray:
    """Spheres with fewer than ``min_contacts`` contacts to walls or non-rattlers, iteratively.

    Parameters
    ----------
    n : int
        Number of spheres.
    contacts : Contacts
        Contact list (only contacts with force > 0 count).
    min_contacts : int, optional
        Contacts needed to be held (3 under gravity).

    Returns
    -------
    ndarray of bool, shape (n,)
        True for rattlers.
    """
    live = contacts.force > 0
    ci, cj = contacts.i[live], contacts.j[live]
    pair = cj >= 0
    rattler = np.zeros(n, dtype=bool)
    while True:
        ok = np.ones(ci.size, dtype=bool)
        ok[pair] = ~rattler[ci[pair]] & ~rattler[cj[pair]]
        count = np.bincount(ci[ok], minlength=n) + np.bincount(cj[ok & pair], minlength=n)
        new = (count < min_contacts) & ~rattler
        if not new.any():
            return rattler
        rattler |= new


def sphere_stress_zz_and_pressure(positions: np.ndarray, radii: np.ndarray,
                                  contacts: Contacts) -> tuple[np.ndarray, np.ndarray]:
    """Per-sphere vertical stress σ_zz and pressure p = tr σ/3, in Pa.

    σ_i = (1/V_i) Σ_c ℓ_c F_c n̂n̂ (compression positive), ℓ_c the distance from the
    centre to the contact point (pairs: (r² + R_i² − R_j²)/(2r); walls: R − δ).

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        Centres in m (unused beyond the shape; the contacts carry the geometry).
    radii : ndarray, shape (N,)
        Radii in m.
    contacts : Contacts
        Contact list.

    Returns
    -------
    sigma_zz, pressure : ndarray, shape (N,)
        In Pa.
    """
    n = positions.shape[0]
    c = contacts
    pair = c.j >= 0
    ell = c.distance.copy()
    ri, rj, r = radii[c.i[pair]], radii[c.j[pair]], c.distance[pair]
    ell_i = (r * r + ri * ri - rj * rj) / (2 * r)
    ell[pair] = ell_i
    w_i = ell * c.force
    w_j = (r - ell_i) * c.force[pair]
    vol = 4.0 / 3.0 * np.pi * radii ** 3
    trace = np.bincount(c.i, weights=w_i, minlength=n) \
        + np.bincount(c.j[pair], weights=w_j, minlength=n)
    nz2 = c.normal[:, 2] ** 2
    zz = np.bincount(c.i, weights=w_i * nz2, minlength=n) \
        + np.bincount(c.j[pair], weights=w_j * nz2[pair], minlength=n)
    return zz / vol, trace / (3.0 * vol)


def slab_volumes(z: np.ndarray, radii: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Volume (m³) of each sphere inside each horizontal slab [edges[k], edges[k+1]].

    Parameters
    ----------
    z : ndarray, shape (N,)
        Heights of the centres in m.
    radii : ndarray, shape (N,)
        Radii in m.
    edges : ndarray, shape (B + 1,)
        Increasing slab boundaries (heights) in m.

    Returns
    -------
    ndarray, shape (N, B)
        Volumes in m³.
    """
    lo = np.clip(edges[None, :-1] - z[:, None], -radii[:, None], radii[:, None])
    hi = np.clip(edges[None, 1:] - z[:, None], -radii[:, None], radii[:, None])
    r2 = (radii ** 2)[:, None]

    def prim(u):
        return np.pi * (r2 * u - u ** 3 / 3.0)

    return prim(hi) - prim(lo)


@dataclass(frozen=True)
class Profiles:
    """Depth profiles (depth h below the free surface, m).

    Attributes
    ----------
    depth : ndarray
        Bin centres in m.
    edges : ndarray
        Bin edges in m (depth).
    packing_fraction : ndarray
        φ in each slab.
    sigma_zz, pressure : ndarray
        Coarse-grained vertical stress and pressure tr σ/3 in Pa.
    overburden : ndarray
        Weight per area of the grains above the bin centre, ρ g ∫φ dh, in Pa.
    hydrostatic : ndarray
        ρ_bulk g h with ρ_bulk = ρ φ_bulk, in Pa.
    surface : float
        Height of the free surface (max z + R) in m.
    phi_bulk : float
        Mean packing fraction of the bed, Σ V_i / (L_x L_y surface).
    """

    depth: np.ndarray
    edges: np.ndarray
    packing_fraction: np.ndarray
    sigma_zz: np.ndarray
    pressure: np.ndarray
    overburden: np.ndarray
    hydrostatic: np.ndarray
    surface: float
    phi_bulk: float


@dataclass
class Packing:
    """A settled packing (SI units); see the module docstring for the files.

    Attributes
    ----------
    params : PackingParams
        What was asked for.
    positions : ndarray, shape (N, 3)
        Centres in m (float64-rounded).
    positions_lo : ndarray, shape (N, 3)
        Rounding remainder: the exact configuration is ``positions + positions_lo``.
    radii, masses : ndarray, shape (N,)
        In m and kg.
    contacts : Contacts
        Pair contacts (j > i) then wall contacts, at the exact configuration.
    converged : bool
        Whether ``residual ≤ params.tol``.
    residual : float
        max over all spheres of |F_net,i| / (m_i g) at the exact configuration.
    residual_float64 : float
        The same recomputed in plain float64 from ``positions`` alone.
    stages : list of dict
        Per stage: name, steps, residual_start, residual_end and details.
    history : list of [stage, step, residual]
        Residual as it fell.
    timing : dict
        Wall-clock seconds per stage and of each history entry.
    initial : str
        How the start positions were made.
    software : dict
        Versions.
    message : str
        Status message of the final stage.
    cell : PeriodicCell or None
        The periodic cell of a ``--container periodic`` packing (no walls, no
        gravity; ``params`` is then a :class:`CompressionParams`), None for the
        box with walls under gravity.
    """

    params: PackingParams | CompressionParams
    positions: np.ndarray
    positions_lo: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    contacts: Contacts
    converged: bool
    residual: float
    residual_float64: float
    stages: list = field(default_factory=list)
    history: list = field(default_factory=list)
    timing: dict = field(default_factory=dict)
    initial: str = ""
    software: dict = field(default_factory=dict)
    message: str = ""
    cell: PeriodicCell | None = None

    # ----- derived quantities -----
    @property
    def n(self) -> int:
        """Number of spheres."""
        return int(self.radii.size)

    @property
    def periodic(self) -> bool:
        """Whether this is a periodic packing (no walls, no gravity)."""
        return self.cell is not None

    @property
    def min_contacts(self) -> int:
        """Contacts a sphere needs not to be a rattler: 3 under gravity, d + 1 = 4 without."""
        return 4 if self.periodic else 3

    @cached_property
    def rattlers(self) -> np.ndarray:
        """Boolean mask of rattlers (rule in the module docstring; 4 contacts if periodic)."""
        return find_rattlers(self.n, self.contacts, self.min_contacts)

    @property
    def force_unit(self) -> np.ndarray:
        """The residual's unit per sphere in N: m_i g, or the mean contact force if periodic."""
        if self.periodic:
            live = self.contacts.force > 0
            fbar = float(self.contacts.force[live].mean()) if live.any() else 1.0
            return np.full(self.n, fbar)
        return self.masses * self.params.gravity

    @property
    def residual_unit(self) -> str:
        """The unit of :attr:`residual`: ``"m_i g"`` or ``"mean contact force"``."""
        return "mean contact force" if self.periodic else "m_i g"

    @cached_property
    def net_forces(self) -> np.ndarray:
        """Net force (contacts + weight) on every sphere, (N, 3) in N."""
        c = self.contacts
        f = c.force[:, None] * c.normal
        out = np.zeros((self.n, 3))
        pair = c.j >= 0
        for k in range(3):
            out[:, k] = (np.bincount(c.i, weights=-f[:, k], minlength=self.n)
                         + np.bincount(c.j[pair], weights=f[pair, k], minlength=self.n))
        out[:, 2] -= self.masses * self.params.gravity
        return out

    @property
    def residual_nonrattler(self) -> float:
        """max over non-rattlers of |F_net,i| in :attr:`residual_unit`."""
        r = np.linalg.norm(self.net_forces, axis=1) / self.force_unit
        keep = ~self.rattlers
        return float(r[keep].max()) if keep.any() else 0.0

    def contact_counts(self) -> dict:
        """Contact numbers, coordination and the isostatic comparison.

        Returns
        -------
        dict
            ``pairs``, ``floor``, ``walls`` (side walls), ``total``, ``rattlers``,
            ``z_mean`` (contacts per sphere, a pair counting at both ends and a
            wall contact once), ``z_mean_nonrattler``, ``contacts_nonrattler``
            (among non-rattlers and walls), ``isostatic_count`` (3 × non-rattlers;
            3 × (non-rattlers − 1) in a periodic cell, whose 3 translations are free)
            and their ratio.
        """
        c = self.contacts
        pair = c.j >= 0
        n_pair = int(pair.sum())
        n_floor = int(np.sum(c.j == -1))
        n_wall = int(np.sum(c.j < -1))
        rat = self.rattlers
        keep = np.where(pair, ~rat[c.i] & ~rat[np.maximum(c.j, 0)], ~rat[c.i])
        nr = int((~rat).sum())
        nc = int(keep.sum())
        nc_pair = int((keep & pair).sum())
        iso = 3 * max(nr - 1, 0) if self.periodic else 3 * nr
        return {"pairs": n_pair, "floor": n_floor, "walls": n_wall,
                "total": n_pair + n_floor + n_wall, "rattlers": int(rat.sum()),
                "z_mean": (2 * n_pair + n_floor + n_wall) / self.n,
                "z_mean_nonrattler": (2 * nc_pair + (nc - nc_pair)) / nr if nr else 0.0,
                "contacts_nonrattler": nc, "isostatic_count": iso,
                "contacts_over_isostatic": nc / iso if iso else 0.0}

    def sphere_pressure(self) -> np.ndarray:
        """Per-sphere pressure p_i = (1/(3V_i)) Σ_c ℓ_c F_c in Pa."""
        return sphere_stress_zz_and_pressure(self.positions, self.radii, self.contacts)[1]

    def profiles(self, bin_width: float | None = None) -> Profiles:
        """Packing fraction and stress against depth below the free surface.

        Parameters
        ----------
        bin_width : float, optional
            Approximate slab thickness in m (default one mean radius); the bed from
            the floor to the free surface is cut into equal slabs.

        Returns
        -------
        Profiles
            The profiles.
        """
        if self.periodic:
            raise ValueError("depth profiles need a floor: this packing is periodic")
        z, r = self.positions[:, 2], self.radii
        width = bin_width or float(r.mean())
        surface = float(np.max(z + r))
        nb = max(1, round(surface / width))
        heights = np.linspace(0.0, surface, nb + 1)  # nb equal slabs from floor to surface
        vol = slab_volumes(z, r, heights)  # (N, nb) from the bottom up
        area = self.params.container.area
        slab = area * np.diff(heights)
        phi = vol.sum(axis=0) / slab
        szz, p = sphere_stress_zz_and_pressure(self.positions, r, self.contacts)
        v_sph = 4.0 / 3.0 * np.pi * r ** 3
        frac = vol / v_sph[:, None]
        sigma = (frac * (szz * v_sph)[:, None]).sum(axis=0) / slab
        press = (frac * (p * v_sph)[:, None]).sum(axis=0) / slab
        # reorder to increasing depth
        edges = (surface - heights)[::-1]
        phi, sigma, press = phi[::-1], sigma[::-1], press[::-1]
        depth = 0.5 * (edges[1:] + edges[:-1])
        rho, g = self.params.material.density, self.params.gravity
        cum = np.concatenate([[0.0], np.cumsum(phi * np.diff(edges))])
        overburden = rho * g * 0.5 * (cum[1:] + cum[:-1])
        phi_bulk = float(v_sph.sum() / (area * surface))
        return Profiles(depth=depth, edges=edges, packing_fraction=phi, sigma_zz=sigma,
                        pressure=press, overburden=overburden,
                        hydrostatic=rho * phi_bulk * g * depth, surface=surface,
                        phi_bulk=phi_bulk)

    def require_converged(self) -> None:
        """Raise ValueError unless the packing reached its force tolerance."""
        if not self.converged:
            unit = "mean contact forces" if self.periodic else "m g"
            raise InputError(f"packing is not converged (residual {self.residual:.3g} {unit} >"
                             f" tol {self.params.tol:.3g}): {self.message}")

    # ----- files -----
    def to_json_dict(self) -> dict:
        """The content of ``packing.json``."""
        mat = self.params.material
        counts = self.contact_counts()
        if self.periodic:
            container, length = self.cell.to_dict(), self.cell.side
            gravity = {"g": 0.0, "direction": None, "unit": "m/s^2"}
            measure = "max_i |F_net,i| / F_mean (F_mean: mean contact force)"
            rule = "iteratively: fewer than d + 1 = 4 contacts with non-rattlers"
        else:
            container, length = self.params.container.to_dict(), self.params.container.length
            gravity = {"g": self.params.gravity, "direction": [0.0, 0.0, -1.0], "unit": "m/s^2"}
            measure = "max_i |F_net,i| / (m_i g)"
            rule = "iteratively: fewer than 3 contacts with walls or non-rattlers"
        doc = {
            "schema": SCHEMA,
            "n_spheres": self.n,
            "container": container,
            "periodic_length": length,
            "gravity": gravity,
            "material": mat.to_dict(),
            "hertz": {"law": "F = (4/3) E* sqrt(R*) delta^(3/2), delta = full overlap",
                      "stiffness": "dF/ddelta = 2 E* sqrt(R* delta)",
                      "paper_eq19": "F = (2/3) k_n R^(1/2) x^(3/2), x = delta/2,"
                                    " k_n = 4G/(1-nu)",
                      "e_star_pair": mat.plane_strain_modulus / 2.0,
                      "e_star_wall": mat.plane_strain_modulus,
                      "r_star_pair": "R_i R_j / (R_i + R_j)", "r_star_wall": "R_i",
                      "unit": "Pa"},
            "seed": self.params.seed,
            "params": self.params.to_dict(),
            "initial": self.initial,
            "converged": self.converged,
            "tolerance": self.params.tol,
            "residual": {"max_all": self.residual, "max_nonrattler": self.residual_nonrattler,
                         "max_float64_positions": self.residual_float64,
                         "unit": self.residual_unit, "measure": measure},
            "message": self.message,
            "contacts": counts,
            "radii": {"mean": float(self.radii.mean()), "min": float(self.radii.min()),
                      "max": float(self.radii.max()), "unit": "m"},
            "rattler_rule": rule,
            "stages": self.stages,
            "history": self.history,
            "software": self.software,
            "timing": self.timing,
        }
        if self.periodic:
            vol = float(np.sum(4.0 / 3.0 * np.pi * self.radii ** 3))
            doc["periodic"] = {
                "side": self.cell.side, "lengths": [float(v) for v in self.cell.lengths],
                "volume": self.cell.volume,
                "spheres_small": self.params.n_small,
                "spheres_large": self.n - self.params.n_small,
                "packing_fraction": vol / self.cell.volume,
                "pressure_virial": virial_pressure(self.contacts, self.cell),
                "pressure_target": self.params.pressure,
                "pressure_measure": "p = sum_c F_c r_c / (3 V)", "unit": "m, m^3, Pa"}
        return doc

    def _npz_arrays(self) -> dict[str, np.ndarray]:
        out = {"positions": self.positions, "radii": self.radii, "masses": self.masses,
               "positions_lo": self.positions_lo, "rattler": self.rattlers}
        for f in _CONTACT_FIELDS:
            out[f"contact_{f}"] = getattr(self.contacts, f)
        return out

    def save(self, directory: str | os.PathLike) -> Path:
        """Write ``packing.npz`` and ``packing.json`` into ``directory``, atomically.

        The files are written into a temporary folder beside ``directory`` that then
        replaces it (an existing ``directory`` is replaced as a whole, as with
        ``--force``, by :func:`invert.common.output.publish`: never the current
        folder or a parent of it). The npz has
        fixed zip timestamps, so the same packing gives the same bytes.

        Parameters
        ----------
        directory : path
            Output folder.

        Returns
        -------
        Path
            The folder.
        """
        out = Path(directory)
        publish(out, self.write_files, command="simulate packing",
                version=__version__, force=True)
        return out

    def write_files(self, folder: str | os.PathLike) -> None:
        """Write packing.npz and packing.json into ``folder`` (made if missing; each atomically).

        Parameters
        ----------
        folder : path-like
            Where (files of the same names are replaced).
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        write_npz(folder / "packing.npz", self._npz_arrays())
        write_text(folder / "packing.json",
                   json.dumps(self.to_json_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def load(cls, directory: str | os.PathLike) -> Packing:
        """Read a packing written by :meth:`write_files`.

        Parameters
        ----------
        directory : path
            Folder with packing.npz and packing.json.

        Returns
        -------
        Packing
            Bit-identical arrays and the same json.

        Raises
        ------
        simulate.files.SimulatorFileError
            A ``ValueError`` naming the file and the key: a file missing, of
            another schema, or failing the checks of :mod:`simulate.files`
            (both files are untrusted input; nothing is unpickled).
        """
        folder = Path(directory)
        for name in ("packing.npz", "packing.json"):
            if not (folder / name).is_file():
                raise SimulatorFileError(folder / name, "missing (not a packing folder)")
        meta = read_packing_json(folder / "packing.json", SCHEMA)
        arr = read_packing_npz(folder / "packing.npz", n_spheres=meta["n_spheres"])
        params = packing_params(folder / "packing.json", meta)
        cell = None
        if isinstance(params, CompressionParams):
            box = meta.get("container") if isinstance(meta.get("container"), dict) else {}
            try:
                cell = PeriodicCell(box.get("side"))
            except ValueError as exc:
                raise SimulatorFileError(folder / "packing.json", str(exc),
                                         key="container.side") from None
            if "aspect" in box:  # written before the aspect option: a cube
                try:
                    cell = PeriodicCell(cell.side, tuple(box["aspect"]))
                except (TypeError, ValueError) as exc:
                    raise SimulatorFileError(folder / "packing.json", str(exc),
                                             key="container.aspect") from None
        contacts = Contacts(*(arr[f"contact_{f}"] for f in _CONTACT_FIELDS))
        pk = cls(params=params, positions=arr["positions"],
                 positions_lo=arr["positions_lo"], radii=arr["radii"], masses=arr["masses"],
                 contacts=contacts, converged=bool(meta["converged"]),
                 residual=meta["residual"]["max_all"],
                 residual_float64=meta["residual"]["max_float64_positions"],
                 stages=meta["stages"], history=meta["history"], timing=meta["timing"],
                 initial=meta["initial"], software=meta["software"], message=meta["message"],
                 cell=cell)
        pk.__dict__["rattlers"] = arr["rattler"]
        return pk


def load_packing(directory: str | os.PathLike) -> Packing:
    """Read a packing folder (``packing.npz`` + ``packing.json``), both checked as untrusted.

    Parameters
    ----------
    directory : path-like
        The folder ``simulate packing --out`` (or :meth:`Packing.write_files`) wrote.

    Returns
    -------
    Packing

    Raises
    ------
    simulate.files.SimulatorFileError
        A ``ValueError`` naming the file and the key (see :meth:`Packing.load`).
    """
    return Packing.load(directory)


def shallow_bed_note(packing: Packing) -> str:
    """A warning when most spheres are rattlers (a bed about one layer deep), else "".

    Parameters
    ----------
    packing : Packing
        A settled packing.

    Returns
    -------
    str
        The note (rattler count, bed depth in mean diameters, what to change), or
        "" when at most half of the spheres are rattlers.
    """
    n_rat = int(packing.rattlers.sum())
    if 2 * n_rat <= packing.n or packing.periodic:
        return ""
    r = packing.radii
    depth = float(np.max(packing.positions[:, 2] + r)) / (2.0 * float(r.mean()))
    why = ", too shallow to jam," if depth < 2.0 else ""
    return (f"{n_rat} of {packing.n} spheres are rattlers (fewer than 3 contacts): the bed is "
            f"{depth:.1f} mean diameters deep{why} and their modes are near-zero; more "
            "spheres or a narrower box (--width, --length) give a deeper bed")


def software_versions() -> dict:
    """Versions of Python, numpy, scipy and granular-dos."""
    return {"granular-dos": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__}
