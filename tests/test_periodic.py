"""The periodic, isotropically compressed packing (``simulate packing --container periodic``).

Truths checked, each computed here independently of the code under test: the
minimum-image contacts against a brute-force search over all 27 images, force
balance and the virial pressure recomputed by brute force, the full Hessian
against a central finite difference of independently computed forces, and the
zero modes of K (Eq. 21) of the non-rattler network: exactly the 3 translations
of the periodic cell plus 3 per rattler.
"""

import itertools
import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from invert.figures import clipped_texts
from simulate.cli.main import main as simulate_main
from simulate.cli.validate import main as validate_main
from simulate.model.periodic import (
    PeriodicCell,
    normalised_aspect,
    pair_contacts,
    virial_pressure,
)
from simulate.packing.compress import compress
from simulate.packing.compress_params import CompressionParams
from simulate.packing.result import Packing
from simulate.packing.settle import NotConvergedError
from simulate.packing.structure import (
    contact_number_distribution,
    contact_numbers,
    radial_distribution,
)
from simulate.plots.periodic import cell_view_figure, periodic_figures, structure_figure
from simulate.spectrum.matrices import mass_normalise, stiffness_matrix

IMAGES = np.array(list(itertools.product((-1, 0, 1), repeat=3)), dtype=float)


def _brute(x, radii, side):
    """Every touching pair through any of the 27 images: i, j and branch vectors j - i (m).

    ``side``: the cube's side, or the three lengths (L_x, L_y, L_z) of a box.
    """
    i, j = np.triu_indices(len(radii), 1)
    d = (x[j] - x[i])[:, None, :] + IMAGES[None] * np.asarray(side)  # (pairs, 27, 3)
    r = np.linalg.norm(d, axis=2)
    hit = r < (radii[i] + radii[j])[:, None]
    p, k = np.nonzero(hit)
    return i[p], j[p], d[p, k]


def _pair_forces(x, radii, side, e_star):
    """i, j, branch vectors, distances and Hertz forces F = (4/3) E* sqrt(R*) delta^1.5 (N)."""
    i, j, d = _brute(x, radii, side)
    r = np.linalg.norm(d, axis=1)
    rs = radii[i] * radii[j] / (radii[i] + radii[j])
    return i, j, d, r, 4.0 / 3.0 * e_star * np.sqrt(rs) * (radii[i] + radii[j] - r) ** 1.5


def _forces(x, radii, side, e_star):
    """Net Hertz force on every sphere (N), repulsive along the branch vectors."""
    i, j, d, r, mag = _pair_forces(x, radii, side, e_star)
    f = np.zeros_like(x)
    np.add.at(f, j, mag[:, None] * d / r[:, None])
    np.add.at(f, i, -mag[:, None] * d / r[:, None])
    return f


@pytest.fixture(scope="module")
def packing():
    params = CompressionParams(n_spheres=64, pressure=1e6, seed=3)
    return compress(params, progress=False)


def test_minimum_image_contacts_match_a_search_over_all_images():
    rng = np.random.default_rng(0)
    side = 0.008
    radii = rng.uniform(0.8e-3, 1.2e-3, 40)
    x0 = rng.uniform(0, side, (40, 3))
    x = x0 + rng.integers(-2, 3, (40, 3)) * side  # the centres given in any image
    c = pair_contacts(x, radii, PeriodicCell(side), 3e10)
    bi, bj, bd = _brute(x0, radii, side)
    assert len(bi) > 20
    assert sorted(zip(c.i.tolist(), c.j.tolist(), strict=True)) == sorted(
        zip(bi.tolist(), bj.tolist(), strict=True))
    d = {(i, j): v for i, j, v in zip(bi, bj, bd, strict=True)}
    for i, j, n, r in zip(c.i, c.j, c.normal, c.distance, strict=True):
        np.testing.assert_allclose(n * r, d[(i, j)], rtol=0, atol=1e-15)


def test_compressed_packing_is_in_force_balance_at_the_target_pressure(packing):
    p = packing.params
    assert packing.converged and packing.periodic
    side = packing.cell.side
    e_star = p.material.plane_strain_modulus / 2.0
    f = _forces(packing.positions, packing.radii, side, e_star)
    _, _, _, r, mag = _pair_forces(packing.positions, packing.radii, side, e_star)
    fbar, virial = mag.mean(), float(np.sum(mag * r))
    keep = ~packing.rattlers
    assert np.linalg.norm(f[keep], axis=1).max() <= p.tol * fbar * 1.01
    pressure = virial / (3.0 * side ** 3)
    assert abs(pressure / p.pressure - 1.0) <= p.pressure_rtol
    # jammed bidisperse Hertz spheres at p/E* ~ 3e-5: phi just above random close packing
    phi = np.sum(4 / 3 * np.pi * packing.radii ** 3) / side ** 3
    assert 0.62 < phi < 0.68
    assert np.isclose(virial_pressure(packing.contacts, packing.cell), pressure, rtol=1e-12)


def test_full_hessian_equals_a_finite_difference_of_the_forces(packing):
    p = packing.params
    e_star = p.material.plane_strain_modulus / 2.0
    x0, radii, side = packing.positions, packing.radii, packing.cell.side
    h = stiffness_matrix(packing.contacts, packing.n, full_hessian=True).toarray()
    step = 1e-3 * float(packing.contacts.overlap.min())
    fd = np.zeros_like(h)
    for col in range(3 * packing.n):
        e = np.zeros(3 * packing.n)
        e[col] = step
        fp = _forces(x0 + e.reshape(-1, 3), radii, side, e_star).ravel()
        fm = _forces(x0 - e.reshape(-1, 3), radii, side, e_star).ravel()
        fd[:, col] = -(fp - fm) / (2 * step)
    scale = np.abs(h).max()
    assert np.abs(h - fd).max() <= 1e-5 * scale


@pytest.fixture(scope="module")
def with_rattlers():
    """128 spheres at 1e6 Pa, seed 1: 4 rattlers (with 1, 0, 0 and 2 contacts)."""
    return compress(CompressionParams(n_spheres=128, pressure=1e6, seed=1), progress=False)


def test_stiffness_matrix_has_three_translations_plus_three_per_rattler(with_rattlers):
    packing = with_rattlers
    rat = packing.rattlers
    assert rat.sum() >= 2
    c = packing.contacts
    counts = packing.contact_counts()
    assert counts["rattlers"] == int(rat.sum())
    # the rule: every non-rattler has >= 4 contacts with non-rattlers
    keep = ~rat[c.i] & ~rat[c.j]
    nz = np.bincount(np.concatenate([c.i[keep], c.j[keep]]), minlength=packing.n)
    assert np.all(nz[~rat] >= 4) and np.all(nz[rat] < 4)
    K = stiffness_matrix(c.take(keep), packing.n).toarray()
    np.testing.assert_array_equal(K, K.T)
    w = np.linalg.eigvalsh(mass_normalise(stiffness_matrix(c.take(keep), packing.n),
                                          packing.masses).toarray())
    assert w.min() > -1e-9 * w.max()
    zero = int(np.sum(w < 1e-9 * w.max()))
    assert zero == 3 + 3 * int(rat.sum())
    # the next eigenvalue is well separated from the zero modes
    assert w[zero] > 1e-6 * w.max()
    # isostatic count = the non-rattlers' degrees of freedom less the cell's 3 free
    # translations = the number of nonzero modes measured; a jammed packing exceeds it
    assert counts["isostatic_count"] == 3 * packing.n - zero
    assert counts["contacts_nonrattler"] >= counts["isostatic_count"]
    # with the rattlers' own contacts kept, each rattler keeps 3 - rank(its normals) zero modes
    w = np.linalg.eigvalsh(mass_normalise(stiffness_matrix(c, packing.n),
                                          packing.masses).toarray())
    free = 0
    for r in np.flatnonzero(rat):
        normals = c.normal[(c.i == r) | (c.j == r)]
        free += 3 - (np.linalg.matrix_rank(normals) if len(normals) else 0)
    assert int(np.sum(w < 1e-9 * w.max())) == 3 + free


def test_a_compression_that_hits_its_limit_raises_with_the_packing():
    with pytest.raises(NotConvergedError, match="did not converge: pressure") as exc:
        compress(CompressionParams(n_spheres=32, pressure=1e6, max_compressions=1),
                 progress=False)
    assert exc.value.packing is not None and not exc.value.packing.converged


def test_files_round_trip_with_the_cell(packing, tmp_path):
    packing.save(tmp_path / "pk")
    meta = json.loads((tmp_path / "pk" / "packing.json").read_text())
    assert meta["container"]["kind"] == "periodic" and meta["gravity"]["g"] == 0.0
    assert meta["params"]["kind"] == "periodic"
    assert meta["residual"]["unit"] == "mean contact force"
    back = Packing.load(tmp_path / "pk")
    assert back.cell == packing.cell and back.params == packing.params
    np.testing.assert_array_equal(back.rattlers, packing.rattlers)
    np.testing.assert_array_equal(back.contacts.normal, packing.contacts.normal)
    assert back.residual_nonrattler == pytest.approx(packing.residual_nonrattler)


def test_cli_writes_a_periodic_packing_that_spectrum_reads(tmp_path, capsys):
    out = tmp_path / "pk"
    args = ["packing", "--container", "periodic", "--spheres", "32", "--pressure", "1e7",
            "--seed", "2", "--out", str(out)]
    assert simulate_main(args) == 0
    said = capsys.readouterr().out
    assert "periodic cell" in said and "rattlers" in said
    assert sorted(p.name for p in out.iterdir()) == [".granular-dos", "cell_view.png",
                                                     "packing.json", "packing.npz",
                                                     "structure.png"]
    meta = json.loads((out / "packing.json").read_text())
    assert abs(meta["periodic"]["pressure_virial"] / 1e7 - 1) <= 1e-3
    assert simulate_main(["spectrum", str(out), "--xi", "1e-7", "--no-figures",
                          "--no-progress", "--out", str(tmp_path / "sp")]) == 0
    truth = json.loads((tmp_path / "sp" / "truth.json").read_text())
    pk = Packing.load(out)
    w = np.linalg.eigvalsh(mass_normalise(stiffness_matrix(pk.contacts, pk.n),
                                          pk.masses).toarray())
    assert truth["zero_modes"]["count"] == int(np.sum(w < 1e-9 * w.max())) >= 3


@pytest.mark.parametrize("extra, message", [
    (["--container", "periodic", "--width", "0.01"], "--width: only with --container walls"),
    (["--container", "periodic", "--gravity", "9.8"], "--gravity: only with --container walls"),
    (["--pressure", "1e6"], "--pressure: only with --container periodic"),
    (["--container", "periodic", "--pressure", "-5"], "--pressure: must be between"),
    (["--container", "periodic", "--size-ratio", "5"], "--size-ratio: must be between"),
    (["--container", "periodic", "--spheres", "8"], "--spheres: must be between 16"),
    (["--small-fraction", "0.3"], "--small-fraction: only with --container periodic"),
    (["--cell-aspect", "1", "1", "2"], "--cell-aspect: only with --container periodic"),
    (["--view-axis", "x"], "--view-axis: only with --container periodic"),
    (["--container", "periodic", "--view-axis", "w"], "--view-axis: invalid choice"),
    (["--container", "periodic", "--small-fraction", "1.2"],
     "--small-fraction: must be between 0 and 1"),
    (["--container", "periodic", "--small-fraction", "nan"], "--small-fraction: must be finite"),
    (["--container", "periodic", "--cell-aspect", "1", "0", "1"],
     "--cell-aspect: must be three finite numbers > 0"),
    (["--container", "periodic", "--cell-aspect", "1", "1", "inf"],
     "--cell-aspect: must be three finite numbers > 0"),
    (["--container", "periodic", "--cell-aspect", "1", "1", "30"],
     "--cell-aspect: the longest length may be at most 20 times the shortest"),
    (["--container", "periodic", "--spheres", "40", "--cell-aspect", "1", "1", "8"],
     "--cell-aspect: the start cell's shortest length"),
    (["--container", "periodic", "--spheres", "16", "--small-fraction", "0.9"],
     "--spheres: the start cell's shortest length"),
])
def test_bad_periodic_options_exit_2_with_one_line(tmp_path, capsys, extra, message):
    assert simulate_main(["packing", *extra, "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "x").exists()


def test_effective_mass_refuses_a_periodic_packing(packing, tmp_path, capsys):
    packing.save(tmp_path / "pk")
    assert simulate_main(["effective-mass", str(tmp_path / "pk"), "--xi", "1e-6", "--freq",
                          "1:10:5", "--out", str(tmp_path / "em")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no cup to shake" in err[0]
    assert not (tmp_path / "em").exists()


def test_a_periodic_packing_json_without_its_cell_side_is_named(packing, tmp_path):
    packing.save(tmp_path / "pk")
    path = tmp_path / "pk" / "packing.json"
    doc = json.loads(path.read_text())
    del doc["container"]["side"]
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"packing.json.*container.side"):
        Packing.load(tmp_path / "pk")


# --- the cell's proportions and the mixture (--cell-aspect, --small-fraction) ---------------

def test_minimum_image_contacts_in_a_box_match_a_search_over_all_images():
    rng = np.random.default_rng(1)
    lengths = np.array([0.0075, 0.009, 0.012])
    cell = PeriodicCell(float(np.prod(lengths)) ** (1 / 3), normalised_aspect(lengths))
    np.testing.assert_allclose(cell.lengths, lengths, rtol=1e-14)
    assert cell.volume == pytest.approx(float(np.prod(lengths)), rel=1e-14)
    radii = rng.uniform(0.8e-3, 1.2e-3, 50)
    x0 = rng.uniform(0, 1, (50, 3)) * lengths
    x = x0 + rng.integers(-2, 3, (50, 3)) * lengths
    c = pair_contacts(x, radii, cell, 3e10)
    bi, bj, bd = _brute(x0, radii, lengths)
    assert len(bi) > 20
    assert sorted(zip(c.i.tolist(), c.j.tolist(), strict=True)) == sorted(
        zip(bi.tolist(), bj.tolist(), strict=True))
    d = {(i, j): v for i, j, v in zip(bi, bj, bd, strict=True)}
    for i, j, n, r in zip(c.i, c.j, c.normal, c.distance, strict=True):
        np.testing.assert_allclose(n * r, d[(i, j)], rtol=0, atol=1e-15)
    w = cell.wrap(x)
    assert np.all((w >= 0) & (w < lengths)) and np.allclose(w, x0, atol=1e-15)


@pytest.fixture(scope="module")
def elongated():
    """100 spheres, 30 % small, in a 1 : 1.5 : 2 cell at 1e6 Pa."""
    params = CompressionParams.from_options(spheres=100, pressure=1e6, seed=4,
                                            small_fraction=0.3, cell_aspect=(1, 1.5, 2))
    return compress(params, progress=False)


def test_an_elongated_mixed_packing_is_in_force_balance_in_its_box(elongated, tmp_path):
    pk = elongated
    p = pk.params
    lengths = pk.cell.lengths
    np.testing.assert_allclose(lengths / lengths[0], [1.0, 1.5, 2.0], rtol=1e-12)
    # 30 of the 100 are small (radius 1 mm), 70 large (1.4 mm)
    assert np.sum(pk.radii == 1e-3) == 30 and np.sum(np.isclose(pk.radii, 1.4e-3)) == 70
    e_star = p.material.plane_strain_modulus / 2.0
    f = _forces(pk.positions, pk.radii, lengths, e_star)
    _, _, _, r, mag = _pair_forces(pk.positions, pk.radii, lengths, e_star)
    keep = ~pk.rattlers
    assert pk.converged
    assert np.linalg.norm(f[keep], axis=1).max() <= p.tol * mag.mean() * 1.01
    pressure = float(np.sum(mag * r)) / (3.0 * float(np.prod(lengths)))
    assert abs(pressure / p.pressure - 1.0) <= p.pressure_rtol
    assert np.all((pk.positions >= 0) & (pk.positions < lengths))
    # the files record both options, and read back to the same cell
    pk.save(tmp_path / "pk")
    meta = json.loads((tmp_path / "pk" / "packing.json").read_text())
    assert meta["params"]["small_fraction"] == 0.3
    assert meta["params"]["cell_aspect"] == [1.0, 1.5, 2.0]
    assert meta["periodic"]["spheres_small"] == 30 and meta["periodic"]["spheres_large"] == 70
    np.testing.assert_allclose(meta["container"]["lengths"], lengths, rtol=1e-15)
    back = Packing.load(tmp_path / "pk")
    assert back.cell == pk.cell and back.params == pk.params


@pytest.mark.parametrize("n, fraction, small", [(33, 0.5, 17), (32, 0.5, 16), (40, 0.3, 12),
                                                (20, 0.0, 0), (20, 1.0, 20), (22, 0.25, 6)])
def test_small_fraction_gives_the_nearest_count_halves_up(n, fraction, small):
    radii = CompressionParams(n_spheres=n, small_fraction=fraction).radii()
    assert radii.size == n and int(np.sum(radii == 1e-3)) == small
    assert int(np.sum(np.isclose(radii, 1.4e-3))) == n - small


def test_an_old_periodic_packing_json_reads_as_a_cube(packing, tmp_path):
    packing.save(tmp_path / "pk")
    path = tmp_path / "pk" / "packing.json"
    doc = json.loads(path.read_text())
    for key in ("lengths", "aspect", "side_meaning"):
        del doc["container"][key]
    for key in ("small_fraction", "cell_aspect"):
        del doc["params"][key]
    path.write_text(json.dumps(doc))
    back = Packing.load(tmp_path / "pk")
    assert back.cell.cubic and back.cell.side == packing.cell.side
    assert back.params.small_fraction == 0.5 and back.params.cell_aspect == (1.0, 1.0, 1.0)


# --- structure: g(r), P(z) and the figures ---------------------------------------------------

def test_partial_rdf_of_a_rock_salt_lattice_counts_its_neighbour_shells():
    """A simple cubic lattice, spacing a, species alternating (rock salt): each small sphere
    has 6 large neighbours at a, 12 small at a√2, 8 large at a√3, 6 small at 2a, 24 large
    at a√5; ρ_b ∫ g_ab 4πr² dr over a shell is that count (ρ_a = (N_a − 1)/V for a = b,
    g_aa being normalised by the N_a (N_a − 1)/2 pairs)."""
    m, a = 6, 2.0e-3
    grid = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3)
    large = grid.sum(axis=1) % 2 == 1
    radii = np.where(large, 0.6e-3, 0.4e-3)
    cell = PeriodicCell(m * a)
    rdf = radial_distribution(grid * a + 1e-4, radii, cell, r_max=3 * a, bins=300)
    n_small, n_large = int((~large).sum()), int(large.sum())
    assert rdf.counts == {"small": n_small, "large": n_large}
    rho = {"small-large": n_large / cell.volume, "small-small": (n_small - 1) / cell.volume,
           "large-large": (n_large - 1) / cell.volume}
    shell_vol = 4 / 3 * np.pi * (rdf.edges[1:] ** 3 - rdf.edges[:-1] ** 3)

    def shell(name, r):
        near = np.abs(rdf.centres - r) < 0.03 * a
        return float(rho[name] * np.sum(rdf.partials[name][near] * shell_vol[near]))

    for r, sl, ss in ((a, 6, 0), (a * 2 ** 0.5, 0, 12), (a * 3 ** 0.5, 8, 0), (2 * a, 0, 6),
                      (a * 5 ** 0.5, 24, 0)):
        assert shell("small-large", r) == pytest.approx(sl, abs=1e-9)
        assert shell("small-small", r) == pytest.approx(ss, abs=1e-9)
        assert shell("large-large", r) == pytest.approx(ss, abs=1e-9)
    # nothing between the shells: the small-large pairs below 2.9 a are those of the three
    assert rdf.pair_counts["small-large"][rdf.centres < 2.9 * a].sum() == n_small * (6 + 8 + 24)


def test_contact_number_distribution_of_a_small_network():
    z = contact_numbers(np.array([0, 0, 0, 1]), np.array([1, 2, 3, 2]), 5)
    np.testing.assert_array_equal(z, [3, 2, 2, 1, 0])
    values, nr, rat = contact_number_distribution(z, np.array([0, 0, 1, 1, 1], bool))
    np.testing.assert_array_equal(values, [0, 1, 2, 3])
    np.testing.assert_allclose(nr, [0, 0, 0.2, 0.2])
    np.testing.assert_allclose(rat, [0.2, 0.2, 0.2, 0])


@pytest.mark.parametrize("which", ["packing", "elongated"])
def test_periodic_figures_keep_their_texts_inside(which, request, tmp_path):
    pk = request.getfixturevalue(which)
    view = cell_view_figure(pk)
    # the 64-sphere cube is drawn whole, the 1:1.5:2 cell (16 mm deep) as a slab
    assert ("whole cell" in view.axes[0].get_title()) == (which == "packing")
    for fig in (view, structure_figure(pk)):
        assert clipped_texts(fig) == []
        plt.close(fig)
    written = periodic_figures(pk, tmp_path)
    assert [p.name for p in written] == ["cell_view.png", "structure.png"]
    assert all(p.stat().st_size > 10_000 for p in written)


@pytest.mark.parametrize("axis, plane", [("x", (1, 2)), ("y", (0, 2)), ("z", (0, 1))])
def test_cell_view_projects_along_the_chosen_axis(elongated, axis, plane):
    """Every drawn sphere sits at its own wrapped coordinates of the plane normal to the axis,
    the frame is the cell's side lengths there, and the axes are named; a cell thin along the
    axis (x of the 1 : 1.5 : 2 cell) is drawn whole."""
    pk = elongated
    lengths = np.asarray(pk.cell.lengths, float)
    wrapped = np.mod(pk.positions, lengths)
    fig = cell_view_figure(pk, axis)
    ax = fig.axes[0]
    h, v = plane
    assert ax.get_xlabel() == f"{'xyz'[h]} (m)" and ax.get_ylabel() == f"{'xyz'[v]} (m)"
    np.testing.assert_allclose(ax.get_xlim(), (0, lengths[h]), rtol=1e-12)
    np.testing.assert_allclose(ax.get_ylim(), (0, lengths[v]), rtol=1e-12)
    assert f"seen along {axis}" in ax.get_title()
    spheres = ax.collections[0]                 # the first collection: the spheres' discs
    centres = np.array([0.5 * (p.vertices.min(axis=0) + p.vertices.max(axis=0))
                        for p in spheres.get_paths()])
    radii = np.array([0.5 * np.ptp(p.vertices[:, 0]) for p in spheres.get_paths()])
    dist = np.linalg.norm(centres[:, None, :] - wrapped[None, :, [h, v]], axis=2)
    who = dist.argmin(axis=1)
    assert dist.min(axis=1).max() < 1e-9 * lengths.max()
    np.testing.assert_allclose(radii, pk.radii[who], rtol=1e-6)
    assert np.unique(who).size == who.size
    if axis == "x":
        assert "whole cell" in ax.get_title() and who.size == pk.n
    else:
        assert who.size < pk.n                  # a slab through the middle
    assert clipped_texts(fig) == []
    plt.close(fig)


def test_cli_view_axis_draws_the_cell_along_it(tmp_path, capsys):
    out = tmp_path / "pk"
    assert simulate_main(["packing", "--container", "periodic", "--spheres", "32",
                          "--pressure", "1e7", "--seed", "2", "--view-axis", "y",
                          "--cell-aspect", "1", "1", "2", "--out", str(out), "--quiet"]) == 0
    png = imread(out / "cell_view.png")
    # the x-z plane of a 1 : 1 : 2 cell is taller than wide (the default x-y view is not)
    assert png.shape[0] > png.shape[1]


# --- simulate spectrum on a periodic packing of a few hundred spheres ------------------------

@pytest.mark.parametrize("n, pressure, held", [
    (240, 1e6, 0),                                         # 5 rattlers, none touching
    pytest.param(250, 1e5, 6, marks=pytest.mark.slow),     # 11 rattlers, 6 touching
])
def test_spectrum_of_a_few_hundred_periodic_spheres_matches_a_dense_solve(tmp_path, n, pressure,
                                                                         held):
    """truth.csv's ω0 against eigvalsh of M^-1/2 K M^-1/2 built here from a brute-force
    contact search (k = 2E*√(R*δ), Eq. 20, along the minimum-image normals); the zero modes:
    3 translations plus the rattlers' (3 each once their contacts are removed; with them,
    the null space of K on the rattlers' coordinates). Seed 2."""
    out = tmp_path / "pk"
    compress(CompressionParams(n_spheres=n, pressure=pressure, seed=2), progress=False).save(out)
    assert simulate_main(["spectrum", str(out), "--xi", "1e-7", "--xi-unit", "s",
                          "--no-figures", "--no-match", "--no-progress", "--out",
                          str(tmp_path / "sp"), "-q"]) == 0
    pk = Packing.load(out)
    mat = pk.params.material
    e_star = mat.plane_strain_modulus / 2.0
    x, radii, n = pk.positions, pk.radii, pk.n
    i, j, d = _brute(x, radii, pk.cell.lengths)
    r = np.linalg.norm(d, axis=1)
    rs = radii[i] * radii[j] / (radii[i] + radii[j])
    k = 2.0 * e_star * np.sqrt(rs * (radii[i] + radii[j] - r))
    nn = (d / r[:, None])[:, :, None] * (d / r[:, None])[:, None, :]

    def stiffness(keep):
        K = np.zeros((3 * n, 3 * n))
        for a, b, kk, block in zip(i[keep], j[keep], k[keep], nn[keep], strict=True):
            for p, q, sign in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
                K[3 * p:3 * p + 3, 3 * q:3 * q + 3] += sign * kk * block
        return K

    m = np.repeat(mat.density * 4 / 3 * np.pi * radii ** 3, 3)
    K = stiffness(np.ones(i.size, bool))
    w = np.linalg.eigvalsh(K / np.sqrt(np.outer(m, m)))
    zero = int(np.sum(w < 1e-9 * w.max()))
    truth = json.loads((tmp_path / "sp" / "truth.json").read_text())
    assert truth["zero_modes"]["count"] == zero
    # the rattlers' zero modes: the null space of K on the rattlers' own coordinates
    rat = pk.rattlers
    dofs = np.repeat(rat, 3)
    k_rr = K[np.ix_(dofs, dofs)]
    s_rr = np.linalg.svd(k_rr, compute_uv=False) if k_rr.size else np.zeros(0)
    assert zero == 3 + int(np.sum(s_rr < 1e-9 * np.abs(K).max()))
    touching = np.bincount(np.concatenate([i, j]), minlength=n)[rat] > 0
    assert int(touching.sum()) == held
    assert (zero < 3 + 3 * int(rat.sum())) == (held > 0)  # a touching rattler is held
    # without the rattlers' contacts: 3 translations + 3 per rattler
    w_nr = np.linalg.eigvalsh(stiffness(~rat[i] & ~rat[j]) / np.sqrt(np.outer(m, m)))
    assert rat.sum() >= 1 and int(np.sum(w_nr < 1e-9 * w_nr.max())) == 3 + 3 * int(rat.sum())
    table = pd.read_csv(tmp_path / "sp" / "truth.csv", comment="#")
    omega0 = np.sort(table["omega0"].to_numpy())
    assert omega0.size == 3 * n - zero
    np.testing.assert_allclose(omega0, np.sqrt(w[zero:]), rtol=1e-7,
                               atol=1e-7 * float(np.sqrt(w.max())))


def test_validate_runs_end_to_end_on_a_periodic_packing(tmp_path, capsys):
    """``granular-dos validate PACKING_DIR`` of a periodic packing: the same pipeline, the
    report saying it is a periodic cell; truth from a dense eigvalsh of K̃ done here."""
    pk_dir = tmp_path / "pk"
    assert simulate_main(["packing", "--container", "periodic", "--spheres", "32",
                          "--pressure", "1e6", "--seed", "1", "--out", str(pk_dir)]) == 0
    out = tmp_path / "v"
    assert validate_main([str(pk_dir), "--xi", "0.0008", "--n-boot", "0", "--seed", "5",
                          "--trajectories", "0", "--no-figures", "--out", str(out)]) == 0
    capsys.readouterr()
    doc = json.loads((out / "validation.json").read_text())
    assert doc["setup"]["packing"]["container"] == "periodic"
    md = (out / "validation.md").read_text()
    assert "periodic cell: no walls, no gravity" in md
    # the loaded packing's own seed (its packing.json), not validate's --seed
    pk_seed = json.loads((pk_dir / "packing.json").read_text())["seed"]
    assert pk_seed == 1 and doc["setup"]["packing"]["seed"] == 1 and doc["setup"]["seed"] == 5
    assert "its seed 1; validate's --seed 5" in md
    pk = Packing.load(pk_dir)
    w = np.linalg.eigvalsh(mass_normalise(stiffness_matrix(pk.contacts, pk.n),
                                          pk.masses).toarray())
    zero = w < 1e-9 * w.max()
    # no walls: the 3 free translations of the cell plus 3 per rattler, no other zero mode
    assert int(zero.sum()) == 3 + 3 * int(pk.rattlers.sum())
    assert doc["truth"]["zero_modes"]["count"] == int(zero.sum())
    assert doc["truth"]["n_modes"] == int((~zero).sum())
    # at 2*pi*xi = 0.0008 ms every mode is underdamped and the inversion (Eq. 18) recovers
    # the undamped frequencies sqrt(eigenvalues of K~) to first order in xi
    modes = pd.read_csv(out / "inversion" / "modes.csv")
    rec = np.sort(modes.loc[modes["class"] == "underdamped", "omega0"].to_numpy())
    true = np.sort(np.sqrt(w[~zero]))
    assert rec.size == true.size
    assert np.max(np.abs(rec / true - 1)) < 0.01
