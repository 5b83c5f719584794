"""``granular-dos validate --method arnoldi --band LO HI``: a band validation (issue 16).

Truth: the dense route of the same packing (``numpy.linalg.eigh`` of K̃ for the undamped
modes, the dense validation's files for the roots, the root ↔ mode map and ξ̂ of the
band's roots), and with B = K the analytic facts of Eq. 9 (every underdamped root has
|ω| = ω0, ξ is recovered to rounding).
"""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from invert.analysis import analyze
from invert.common.errors import ParameterError
from invert.common.figure_files import save_figure
from invert.figures import clipped_texts
from invert.io import read_modes, write_modes_csv
from invert.modes import OVERDAMPED, UNDERDAMPED
from simulate.cli import validate
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing
from simulate.packing.settle import settle
from simulate.plots import validation as validation_plots
from simulate.spectrum.band_truth import (
    BandModes,
    band_counts,
    band_modes,
    band_warning,
    inertia_below,
    match_band_roots,
)
from simulate.spectrum.damped_windows import BandSpectrum
from simulate.spectrum.first_order import pair_error
from simulate.spectrum.large import AUTO_DENSE_MAX_SPHERES
from simulate.spectrum.matrices import damping_matrix, mass_normalise, stiffness_matrix
from simulate.spectrum.ordering import have_metis
from simulate.spectrum.solvers import DampedSolver
from simulate.spectrum.trajectories import trajectories

KHZ = 2e3 * np.pi
XI = ("0.0008", "0.008")            # 2πξ in ms: every mode underdamped


@pytest.fixture(scope="module")
def packing_dir(tmp_path_factory) -> Path:
    """60 glass spheres in a 3.5 × 3.5 diameter box (179 nonzero modes)."""
    folder = tmp_path_factory.mktemp("packing")
    pk = settle(PackingParams(n_spheres=60, radius=1e-3, container=Container(0.007, 0.007),
                              seed=3), progress=False)
    pk.write_files(folder)
    return folder


@pytest.fixture(scope="module")
def dense(packing_dir):
    """K, B, M and the eigen-decomposition of K̃ by numpy (the independent truth)."""
    pk = Packing.load(packing_dir)
    K, B = stiffness_matrix(pk.contacts, pk.n), damping_matrix(pk.contacts, pk.n)
    Kt = mass_normalise(K, pk.masses).toarray()
    w, v = np.linalg.eigh(Kt)
    return {"pk": pk, "K": K, "B": B, "w": w, "v": v,
            "Bt": mass_normalise(B, pk.masses).toarray()}


@pytest.fixture(scope="module")
def band(dense):
    """A band from between the 20 % and the 50 % mode to between their neighbours, rad/s."""
    w0 = np.sqrt(np.maximum(dense["w"], 0.0))
    nz = np.flatnonzero(dense["w"] > 1e-6 * dense["w"].max())
    i, j = nz[int(0.2 * nz.size)], nz[int(0.5 * nz.size)]
    return float(0.5 * (w0[i - 1] + w0[i])), float(0.5 * (w0[j - 1] + w0[j]))


@pytest.fixture(scope="module")
def runs(packing_dir, band, tmp_path_factory):
    """The dense validation and the band validation of the same packing, Eq. 22 damping."""
    root = tmp_path_factory.mktemp("runs")
    lo, hi = (repr(b / KHZ) for b in band)
    assert validate.main([str(packing_dir), "--xi", *XI, "--n-boot", "0", "--no-figures",
                          "--quiet", "--out", str(root / "dense")]) == 0
    seen = {}

    def record(fig, path, *args, **kw):
        """Save as the run does, and keep what the figure tests read back."""
        seen[Path(path).name] = {"xlim": [ax.get_xlim() for ax in fig.axes],
                                 "xlabel": [ax.get_xlabel() for ax in fig.axes],
                                 "clipped": clipped_texts(fig),
                                 "legend": [legend_texts(ax) for ax in fig.axes],
                                 "vlines": [dotted_vlines(ax) for ax in fig.axes]}
        return save_figure(fig, path, *args, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(validation_plots, "save_figure", record)
        assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", lo, hi,
                              "--xi", *XI, "--n-boot", "0", "--trajectories", "1", "--quiet",
                              "--out", str(root / "band")]) == 0
    BAND_FIGURES.update(seen)
    return root / "dense", root / "band"


BAND_FIGURES: dict[str, dict] = {}     # the band run's figures, as the runs fixture saw them


def legend_texts(ax) -> list[str]:
    """The texts of an axes' legend and of its figure's legends ([] without one)."""
    legs = [ax.get_legend(), *ax.figure.legends]
    return [t.get_text() for leg in legs if leg is not None for t in leg.get_texts()]


def dotted_vlines(ax) -> list[float]:
    """x of every dotted vertical line drawn on an axes (axvline: two equal x)."""
    return [float(ln.get_xdata()[0]) for ln in ax.get_lines()
            if ln.get_linestyle() == ":" and len(ln.get_xdata()) == 2
            and ln.get_xdata()[0] == ln.get_xdata()[1]]


def check_marks(legend: list[str], vlines: list[float], critical_khz: list[float],
                lo: float, hi: float) -> None:
    """Each 2/ξ̂ (kHz) inside the band's frame (± 5 %) is a dotted line at it; each one
    outside is named in the legend with its value and its side; no line outside the frame."""
    m = 0.05 * (hi - lo)
    assert all(lo - m <= x <= hi + m for x in vlines)
    for f in critical_khz:
        if lo - m <= f <= hi + m:
            assert any(abs(x - f) <= 1e-9 * f for x in vlines), (f, vlines)
        else:
            side = "above" if f > hi else "below"
            assert any(f"2/ξ̂ = {f:.4g} kHz, {side} the band" in t for t in legend), (f, legend)


def test_band_modes_against_eigh(dense, band):
    lo, hi = band
    pk = dense["pk"]
    bm = band_modes(dense["K"], pk.masses, band, B=dense["B"], max_per_slice=15)
    sel = np.flatnonzero((dense["w"] >= lo ** 2) & (dense["w"] < hi ** 2))
    assert len(bm.slices) >= 3                      # several shifts were needed
    assert bm.inertia_count == sel.size == bm.omega0.size > 20
    np.testing.assert_array_equal(bm.mode, sel)     # the dense route's mode indices
    np.testing.assert_allclose(bm.omega0_sq, dense["w"][sel], rtol=1e-11)
    dots = np.abs(np.einsum("ij,ij->j", bm.vectors, dense["v"][:, sel]))
    assert dots.min() > 1 - 1e-8
    bnn = np.einsum("ij,ij->j", bm.vectors, dense["Bt"] @ bm.vectors)
    ref = np.einsum("ij,ij->j", dense["v"][:, sel], dense["Bt"] @ dense["v"][:, sel])
    np.testing.assert_allclose(bnn, ref, rtol=1e-9)
    # the guard modes are the eigenvalues just outside, none inside
    g = bm.guard_omega0
    assert g.size and not np.any((g >= lo) & (g < hi))


def test_inertia_count_is_the_eigenvalue_count(dense):
    pk = dense["pk"]
    A = mass_normalise(dense["K"], pk.masses)
    act = np.flatnonzero(np.abs(A).sum(axis=1) > 0)
    A = A[act][:, act]
    w = np.linalg.eigvalsh(A.toarray())
    for q in (0.05, 0.37, 0.81):
        s = float(np.quantile(w, q))
        s = 0.5 * (w[np.searchsorted(w, s) - 1] + w[np.searchsorted(w, s)])
        assert inertia_below(A, s) == int(np.sum(w < s))


def test_band_without_modes_is_refused(dense):
    w0 = np.sqrt(np.maximum(dense["w"], 0.0))
    k = int(np.argmax(np.diff(w0[w0 > 0]))) + int(np.sum(w0 <= 0))
    gap = (w0[k] + 0.25 * (w0[k + 1] - w0[k]), w0[k] + 0.75 * (w0[k + 1] - w0[k]))
    with pytest.raises(ParameterError, match="--band: no undamped mode"):
        band_modes(dense["K"], dense["pk"].masses, gap)


def test_band_truth_equals_the_dense_truth_in_the_band(runs, band):
    d, b = runs
    lo, hi = band
    td = pd.read_csv(d / "spectrum" / "truth.csv")
    tb = pd.read_csv(b / "spectrum" / "truth.csv")
    sel = td[(td["omega0"] >= lo) & (td["omega0"] < hi)]
    np.testing.assert_array_equal(tb["mode"], sel["mode"])
    np.testing.assert_allclose(tb["omega0"], sel["omega0"], rtol=1e-11)
    np.testing.assert_allclose(tb["dB_nn"] / tb["omega0"] ** 2,
                               sel["dB_nn"].to_numpy() / sel["omega0"].to_numpy() ** 2,
                               atol=1e-10)
    v = json.loads((b / "validation.json").read_text())
    assert v["setup"]["method"] == "arnoldi"
    assert v["band"]["n_modes"] == len(sel) == v["band"]["count_check"]["inertia_count"]
    assert v["band"]["range_rad_s"] == pytest.approx([lo, hi], rel=1e-12)
    vd = json.loads((d / "validation.json").read_text())
    assert vd["setup"]["method"] == "dense" and "band" not in vd


def _dense_band_rows(d: Path, k: int, lo: float, hi: float) -> pd.DataFrame:
    r = pd.read_csv(d / "spectrum" / f"roots_xi{k}.csv")
    r = r[r["row"] > 0].copy()
    r["w"] = r["re"] + 1j * r["im"]
    r = r[(np.abs(r["w"]) >= lo) & (np.abs(r["w"]) <= hi)]
    return r.iloc[np.argsort(np.abs(r["w"].to_numpy()))]


def test_band_roots_map_and_xi_equal_the_dense_route_in_the_band(runs, band, tmp_path):
    """Same roots (to solver precision), the same root ↔ mode map, and ξ̂ / ω0 of the band's
    roots equal to an inversion of the dense route's roots of the band."""
    d, b = runs
    lo, hi = band
    vb = json.loads((b / "validation.json").read_text())
    cmp_b = pd.read_csv(b / "comparison.csv")
    for k, _ in enumerate(XI):
        rd = _dense_band_rows(d, k, lo, hi)
        rb = pd.read_csv(b / "spectrum" / f"roots_xi{k}.csv")
        wb = (rb["re"] + 1j * rb["im"]).to_numpy()
        assert len(rb) == len(rd) == vb["band"]["n_modes"]      # all underdamped, B ~ K
        np.testing.assert_allclose(wb, rd["w"].to_numpy(), rtol=1e-10)
        np.testing.assert_array_equal(rb["mode"], rd["mode"])
        lev = vb["band"]["levels"][k]
        assert lev["modes_without_root"] == lev["roots_from_outside"] == 0 and lev["covered"]
        # invert the dense route's roots of the band, independently of the band route
        path = write_modes_csv(tmp_path / f"dense_band_{k}.csv", rd["w"].to_numpy(),
                               unit="kHz", quantity="f", dataset=f"xi{k}")
        an = analyze(read_modes(path), estimator="auto", n_boot=0, seed=1, progress=False)
        xi_dense = float(an.datasets[f"xi{k}"].xi.value)
        assert vb["datasets"][k]["xi"]["recovered"] == pytest.approx(xi_dense, rel=1e-8)
        w0_dense = np.sort(an.table["omega0"].to_numpy(float))
        w0_band = np.sort(cmp_b.loc[cmp_b["dataset"] == f"xi{k}", "omega0"].to_numpy(float))
        np.testing.assert_allclose(w0_band, w0_dense, rtol=1e-8)


def test_band_report_figures_and_truth_json(runs):
    _, b = runs
    md = (b / "validation.md").read_text()
    assert "BAND validation" in md and "## Band validation" in md
    assert "inertia count" in md and "Not compared" in md
    assert "BAND validation" in (b / "validation.html").read_text()
    assert (b / "fig4_dos_total.png").stat().st_size > 0
    assert (b / "fig1_complex_plane.png").stat().st_size > 0
    doc = json.loads((b / "spectrum" / "truth.json").read_text())
    assert doc["method"] == "arnoldi" and doc["band"]["n_modes"] == doc["n_modes"]
    assert {"K.npz", "B.npz", "truth.csv", "roots_xi0.csv", "frequencies_xi0.csv"} <= {
        p.name for p in (b / "spectrum").iterdir()}


def test_band_figures_zoom_every_frequency_axis_to_the_band(runs, band):
    """Every axis whose x is a frequency (f0 or Re f, kHz) spans the band given on the
    command line, ± 5 % of its width (Re f of the complex planes: ±HI); nothing clipped."""
    lo, hi = (b / KHZ for b in band)
    m = 0.05 * (hi - lo)
    names = {"fig1_complex_plane.png", "fig2_dos_underdamped.png", "fig3_dos_overdamped.png",
             "fig4_dos_total.png", "fig5_delta_theta.png", "fig6_deviation.png",
             "fig_truth.png"}
    assert names <= set(BAND_FIGURES)
    zoomed = 0
    for name, fig in BAND_FIGURES.items():
        assert fig["clipped"] == [], name
        for (x0, x1), label in zip(fig["xlim"], fig["xlabel"], strict=True):
            if label.startswith("Re f") and name != "fig5_delta_theta.png":
                assert (x0, x1) == pytest.approx((-(hi + m), hi + m), rel=1e-9), name
            elif label.startswith("Re f") or "f0" in label.split():
                assert lo - m - 1e-9 <= x0 < lo and hi < x1 <= hi + m + 1e-9, (name, label)
            else:
                continue
            zoomed += 1
    # Fig. 1: 2 planes, Figs. 2-5: 1 each, Fig. 6: one panel per level, truth: panel (c)
    assert zoomed == 2 + 4 + len(XI) + 1


def test_band_xi_nc_by_continuation_is_a_coalescence_and_the_dense_value(runs, dense):
    """The band run follows its Fig. 1 mode from the band's own eigenvector: its ξ_nc is
    where the dense spectrum gains two overdamped roots, and the dense route's continuation
    of the same mode (from numpy's eigenvector) gives the same ξ_nc; the report says so."""
    _, b = runs
    doc = json.loads((b / "validation.json").read_text())
    (mode,), (xi_nc,) = doc["trajectories"]["modes"], doc["trajectories"]["xi_nc"]
    assert doc["band"]["xi_nc"]["continuation"].startswith("the modes followed")
    solver = DampedSolver.from_matrices(dense["K"], dense["B"], dense["pk"].masses)
    below = solver.solve(xi_nc * (1 - 1e-4)).counts()["overdamped"]
    assert solver.solve(xi_nc * (1 + 1e-4)).counts()["overdamped"] == below + 2
    (ref,) = trajectories(dense["K"], dense["B"], dense["pk"].masses, modes=[mode])
    assert ref.omega0 == pytest.approx(np.sqrt(dense["w"][mode]), rel=1e-10)
    assert xi_nc == pytest.approx(ref.xi_nc, rel=1e-6)
    md = (b / "validation.md").read_text()
    assert "ξ_nc (critical damping, Eq. 7)" in md and f"mode {mode};" in md


def test_band_fig2_says_where_2_over_xi_hat_lies(runs, band):
    """Fig. 2 of the band run: 2/ξ̂ of every level (from validation.json's recovered ξ)
    lies far above the band (2πξ ≤ 0.008 ms): no dotted line drawn outside the frame, the
    legend names each value and says it is above the band."""
    _, b = runs
    lo, hi = (x / KHZ for x in band)
    doc = json.loads((b / "validation.json").read_text())
    crit = [2.0 / d["xi"]["recovered"] / KHZ for d in doc["datasets"]]
    assert len(crit) == len(XI) and min(crit) > hi
    fig2 = BAND_FIGURES["fig2_dos_underdamped.png"]
    check_marks(fig2["legend"][0], fig2["vlines"][0], crit, lo, hi)
    assert fig2["vlines"][0] == []


def test_band_fig2_marks_inside_and_outside_the_band():
    """A 2/ξ̂ inside the band is a dotted line at it, one below it a legend entry."""
    rng = np.random.default_rng(0)
    lo, hi = 8.0, 18.0                                            # kHz
    w0 = rng.uniform(lo, hi, 60) * KHZ
    table = pd.DataFrame({"dataset": np.repeat(["a", "b"], 60),
                          "class": "underdamped", "omega0": np.concatenate([w0, w0])})
    inside, below = 12.5 * KHZ, 3.0 * KHZ                         # 2/ξ̂ in rad/s
    ds = [{"name": "a", "xi": {"true": 2 / inside, "recovered": 2 / inside}},
          {"name": "b", "xi": {"true": 2 / below, "recovered": 2 / below}}]
    fig = validation_plots.validation_dos(table, ds, "underdamped", band_khz=(lo, hi))
    ax = fig.axes[0]
    check_marks(legend_texts(ax), dotted_vlines(ax), [12.5, 3.0], lo, hi)
    assert dotted_vlines(ax) == pytest.approx([12.5])
    assert any("3 kHz, below the band (the band is overdamped" in t for t in legend_texts(ax))
    # the dense figure (no band) keeps its own marks: both inside its bins, as lines
    dense = validation_plots.validation_dos(table, ds, "underdamped")
    assert sorted(dotted_vlines(dense.axes[0])) == pytest.approx([3.0, 12.5])


def _bar_boxes(ax) -> list:
    """Display-space boxes of every histogram bar inside the frame: each bin of each
    ``stairs`` (a StepPatch: values and edges in data units) from 0 to its height."""
    from matplotlib.patches import StepPatch
    from matplotlib.transforms import Bbox

    x0, x1 = ax.get_xlim()
    boxes = []
    for patch in ax.patches:
        if not isinstance(patch, StepPatch):
            continue
        d = patch.get_data()
        for v, a, b in zip(d.values, d.edges[:-1], d.edges[1:], strict=True):
            if not (np.isfinite(v) and v > 0 and b > x0 and a < x1):
                continue
            pts = ax.transData.transform([[max(a, x0), 0.0], [min(b, x1), v]])
            boxes.append(Bbox(pts))
    return boxes


def test_band_fig2_legend_of_many_levels_covers_no_bar_and_is_not_clipped():
    """Six levels, every 2/ξ̂ above the band (13 legend entries): the legend is drawn below
    the axes, so its window extent overlaps no histogram bar (each bin's rectangle, from the
    drawn figure's renderer) and lies wholly inside the canvas; the same entries in an
    in-axes legend, as before, do overlap bars (the check can fail)."""
    rng = np.random.default_rng(2)
    lo, hi = 3.69, 4.13                                          # kHz
    w0 = np.sort(rng.uniform(lo, hi, 120)) * KHZ
    names = [f"xi{k}" for k in range(6)]
    table = pd.DataFrame({"dataset": np.repeat(names, w0.size), "class": "underdamped",
                          "omega0": np.concatenate([w0 * (1 + 2e-3 * k * rng.standard_normal(
                              w0.size)) for k in range(6)])})
    xis = np.geomspace(0.0008, 0.08, 6) / KHZ                     # s: 2/ξ ≥ 24 kHz > hi
    ds = [{"name": n, "two_pi_xi_ms": KHZ * x, "xi": {"true": x, "recovered": 1.01 * x}}
          for n, x in zip(names, xis, strict=True)]

    def drawn(fig):
        validation_plots.zoom_to_band(fig, lo, hi)
        fig.suptitle(fig.get_suptitle() + "\nBAND validation (--method arnoldi)")
        assert clipped_texts(fig) == []                           # draws as a save does
        return fig.canvas.get_renderer()

    fig = validation_plots.validation_dos(table, ds, "underdamped", truth_omega0=w0,
                                          band_khz=(lo, hi), edges=np.linspace(0, 4.3, 200))
    ax = fig.axes[0]
    renderer = drawn(fig)
    assert ax.get_legend() is None and len(fig.legends) == 1
    leg = fig.legends[0]
    texts = [t.get_text() for t in leg.get_texts()]
    assert len(texts) == 13
    check_marks(texts, dotted_vlines(ax), [2 / x / KHZ for x in 1.01 * xis], lo, hi)
    box = leg.get_window_extent(renderer)
    bars = _bar_boxes(ax)
    assert len(bars) > 100
    assert not any(box.overlaps(b) for b in bars)
    assert 0 <= box.x0 and box.x1 <= fig.bbox.width and 0 <= box.y0
    assert box.y1 <= ax.get_window_extent(renderer).y0             # under the axes
    # the old placement (the same entries in the axes) covers bars: the check has teeth
    old = validation_plots.validation_dos(table, ds, "underdamped", truth_omega0=w0,
                                          band_khz=(lo, hi), edges=np.linspace(0, 4.3, 200))
    handles, labels = old.legends[0].legend_handles, [t.get_text() for t in
                                                      old.legends[0].get_texts()]
    old.legends.clear()
    oax = old.axes[0]
    oax.legend(handles, labels, fontsize=7.5, framealpha=0.9)
    obox = oax.get_legend().get_window_extent(drawn(old))
    assert any(obox.overlaps(b) for b in _bar_boxes(oax))


def test_proportional_band_recovers_xi_and_omega0_to_rounding(packing_dir, band, tmp_path):
    """B = K: |ω| = ω0 for every underdamped root (Eq. 9), ξ̂ = ξ and ω0 exact."""
    lo, hi = (repr(x / KHZ) for x in band)
    out = tmp_path / "prop"
    assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", lo, hi,
                          "--damping", "proportional", "--xi", "0.0008", "0.08",
                          "--n-boot", "0", "--no-figures", "--quiet", "--out", str(out)]) == 0
    v = json.loads((out / "validation.json").read_text())
    for d in v["datasets"]:
        assert abs(d["xi"]["rel_err"]) < 1e-8
        assert d["omega0"]["underdamped"]["matched"]["max_abs"] < 1e-8
        assert d["counts"]["counted"] == d["counts"]["true_modes"] == v["band"]["n_modes"]
    assert all(lev["modes_without_root"] == 0 for lev in v["band"]["levels"])


def test_map_and_counts_of_a_hand_made_band():
    """Three band modes e0, e1, e2 and a guard mode e3 of R^5: an underdamped root along e0
    (its pair), two overdamped roots along e1, one root along e3 (a guard mode) and one
    along e4 (no mode found): e2 keeps no root."""
    eye = np.eye(5)
    und = types.SimpleNamespace()
    modes = BandModes(band=(1.0, 2.0), omega0=np.array([1.1, 1.5, 1.9]),
                      omega0_sq=np.array([1.1, 1.5, 1.9]) ** 2, vectors=eye[:, :3],
                      mode=np.array([7, 8, 9]), n_below=7, inertia_count=3, slices=[],
                      max_residual=0.0, zero_threshold=0.0, undamped=und,
                      guard_vectors=eye[:, 3:4], guard_omega0=np.array([2.1]))
    omega = np.array([1.1 - 0.01j, -1.2j, -1.4j, 1.95 - 0.1j, 1.99 - 0.1j])
    cls = np.array([UNDERDAMPED, OVERDAMPED, OVERDAMPED, UNDERDAMPED, UNDERDAMPED],
                   dtype=object)
    vec = np.stack([eye[:, 0], eye[:, 1], eye[:, 1], eye[:, 3], eye[:, 4]], axis=1)
    roots = BandSpectrum(xi=1e-3, band=(1.0, 2.0), omega=omega, cls=cls, windows=[],
                         n_duplicates=0, max_duplicate_distance=0.0, covered=True,
                         vectors=vec.astype(complex))
    m = match_band_roots(modes, roots)
    np.testing.assert_array_equal(m.mode, [7, 8, 8, -1, -1])
    assert m.n_inconsistent == 0
    c = band_counts(modes, roots, m)
    assert c["modes_without_root"] == 1 and c["modes_without_root_first"] == [9]
    assert c["roots_from_outside"] == 2 and c["overdamped_modes_one_root"] == 0
    text = band_warning(1e-3, c)
    assert "1 of the band's 3 modes have no damped root" in text and "2 roots" in text
    assert band_warning(1e-3, {**c, "modes_without_root": 0, "roots_from_outside": 0}) is None


@pytest.mark.slow
def test_band_modes_leaving_the_band_are_counted_and_warned(packing_dir, band, tmp_path,
                                                            capsys):
    """At a ξ where modes go overdamped their roots leave the band: counted, warned."""
    lo, hi = band
    xi_ms = float(2e3 * np.pi * 3.0 / lo)          # ξ lo = 3: every band mode overdamped
    out = tmp_path / "heavy"
    assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", repr(lo / KHZ),
                          repr(hi / KHZ), "--damping", "proportional", "--xi", "0.0008",
                          repr(xi_ms), "--n-boot", "0", "--no-figures", "--trajectories", "0",
                          "--out", str(out)]) == 0
    err = capsys.readouterr().err
    v = json.loads((out / "validation.json").read_text())
    lev = v["band"]["levels"][1]
    # B = K, ξω0 > 2: the pair -i(ξω0²/2 ± ω0 sqrt((ξω0/2)² - 1)) has one root below ω0
    # and one above; count the band's modes with neither root in [lo, hi]
    w0 = pd.read_csv(out / "spectrum" / "truth.csv")["omega0"].to_numpy()
    xi = xi_ms / (2e3 * np.pi)
    a = xi * w0 ** 2 / 2
    s = w0 * np.sqrt((xi * w0 / 2) ** 2 - 1)
    inside = [((r >= lo) & (r <= hi)) for r in (a - s, a + s)]
    assert lev["modes_without_root"] == int(np.sum(~inside[0] & ~inside[1])) > 0
    assert "band validation" in err and "left it" in err


@pytest.mark.parametrize("args, words", [
    (["--method", "arnoldi"], "--band"),
    (["--method", "dense", "--band", "1", "2"], "--band"),
    (["--band", "5", "2"], "--band"),
    (["--method", "kpm"], "--method"),
    (["--method", "arnoldi", "--band", "1", "2", "--paper"], "--paper"),
    (["--method", "arnoldi", "--band", "1", "2", "--poles-noise", "0.01"], "--poles-noise"),
    (["--method", "arnoldi", "--band", "1", "2", "--window-roots", "1"], "--window-roots"),
    (["--spheres", str(AUTO_DENSE_MAX_SPHERES + 1)], "--band LO HI"),
    (["--im-floor", "-1"], "--im-floor is only used by --method arnoldi"),
    (["--method", "dense", "--im-floor", "-1"], "--im-floor is only used by --method arnoldi"),
    (["--method", "arnoldi", "--band", "1", "2", "--im-floor", "0.5"],
     "--im-floor 0.5: must be finite and < 0"),
    # an ensemble is dense only: refused before any packing is settled
    (["--packings", "2", "--method", "arnoldi", "--band", "1", "2"],
     "--band, --method arnoldi: an ensemble (--packings / --scheduler) validates every mode"),
    (["--packings", "2", "--band", "1", "2"], "--band: an ensemble"),
    (["--packings", "2", "--method", "arnoldi", "--band", "1", "2", "--im-floor", "-1"],
     "--band, --im-floor, --method arnoldi: an ensemble"),
    (["--scheduler", "tcp://127.0.0.1:1", "--method", "arnoldi", "--band", "1", "2"],
     "takes one PACKING_DIR"),
    (["--packings", "2", "--spheres", str(AUTO_DENSE_MAX_SPHERES + 1)],
     f"> {AUTO_DENSE_MAX_SPHERES} with --method auto (a band validation"),
    # --lu-ordering: the band route's windows only (the refusals of simulate spectrum)
    (["--lu-ordering", "mmd"], "--lu-ordering mmd: only used by --method arnoldi"),
    (["--method", "dense", "--lu-ordering", "nd"], "--lu-ordering nd: only used by --method"),
    (["--lu-ordering", "amd"], "--lu-ordering: invalid choice: 'amd'"),
    (["--packings", "2", "--lu-ordering", "mmd"], "--lu-ordering mmd: an ensemble"),
])
def test_bad_band_options_exit_2_one_line(tmp_path, capsys, args, words):
    rc = validate.main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("granular-dos validate: error:") and words in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_band_with_no_modes_exits_2_naming_band(packing_dir, dense, tmp_path, capsys):
    w0 = np.sqrt(np.maximum(dense["w"], 0.0))
    k = int(np.argmax(np.diff(w0[w0 > 0]))) + int(np.sum(w0 <= 0))
    lo, hi = (float(w0[k] + f * (w0[k + 1] - w0[k])) for f in (0.25, 0.75))
    rc = validate.main([str(packing_dir), "--method", "arnoldi", "--band", repr(lo / KHZ),
                        repr(hi / KHZ), "--xi", "0.0008", "--n-boot", "0", "--no-figures",
                        "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "--band" in err and "no undamped mode" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_im_floor_is_passed_to_the_windows_and_recorded(packing_dir, band, runs, tmp_path):
    """--im-floor -HI (in kHz): every level's windows use Im ω ≥ -HI rad/s, recorded as the
    user's; the floor is below the default one, so the band's roots are those of the default
    run (same count per level)."""
    lo, hi = (repr(b / KHZ) for b in band)
    out = tmp_path / "floor"
    floor = -float(hi)
    assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", lo, hi,
                          "--im-floor", repr(floor), "--xi", *XI, "--n-boot", "0",
                          "--no-figures", "--quiet", "--out", str(out)]) == 0
    v = json.loads((out / "validation.json").read_text())
    assert v["band"]["im_floor_given"] == floor
    ref = json.loads((runs[1] / "validation.json").read_text())["band"]["levels"]
    assert len(v["band"]["levels"]) == len(XI)
    for lev, r in zip(v["band"]["levels"], ref, strict=True):
        assert lev["im_floor_rad_s"] == pytest.approx(-band[1], rel=1e-12)
        assert lev["im_floor_rule"] == "user (--im-floor)"
        assert r["im_floor_rad_s"] >= -band[1] and r["im_floor_rule"] != lev["im_floor_rule"]
        assert lev["n_roots"] == r["n_roots"] and lev["covered"]


@pytest.mark.parametrize("extra", [[], ["--method", "arnoldi", "--band", "1", "2"]])
def test_lu_ordering_nd_without_pymetis_exits_2(tmp_path, capsys, monkeypatch, extra):
    """nd needs pymetis: refused in one line before any work, whatever the route."""
    monkeypatch.setitem(sys.modules, "pymetis", None)               # import fails
    rc = validate.main([*extra, "--lu-ordering", "nd", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "--lu-ordering nd" in err and 'pip install ".[large]"' in err
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not have_metis(), reason="pymetis not installed")
def test_lu_ordering_nd_and_mmd_give_the_same_band_roots_and_are_recorded(
        packing_dir, band, runs, tmp_path):
    """``validate --lu-ordering nd`` and ``mmd``: the windows' LU ordered by METIS nested
    dissection or by SuperLU's minimum degree give the same band roots (to 1e-10), both equal
    to the dense route's roots of the band (numpy's eigenvalues of the companion matrix);
    truth.json and validation.json record the ordering that ran, as simulate spectrum does."""
    d, _ = runs
    lo, hi = (repr(b / KHZ) for b in band)
    roots = {}
    for order in ("nd", "mmd"):
        out = tmp_path / order
        assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", lo, hi,
                              "--lu-ordering", order, "--xi", *XI, "--n-boot", "0",
                              "--trajectories", "0", "--no-figures", "--quiet",
                              "--out", str(out)]) == 0
        v = json.loads((out / "validation.json").read_text())
        assert v["band"]["lu_ordering_given"] == order
        assert [lev["lu_ordering"] for lev in v["band"]["levels"]] == [order] * len(XI)
        doc = json.loads((out / "spectrum" / "truth.json").read_text())
        assert [e["band"]["lu_ordering"] for e in doc["xi"]] == [order] * len(XI)
        assert doc["arguments"]["lu_ordering"] == order
        roots[order] = []
        for k, _ in enumerate(XI):
            rb = pd.read_csv(out / "spectrum" / f"roots_xi{k}.csv")
            roots[order].append((rb["re"] + 1j * rb["im"]).to_numpy())
    for k, _ in enumerate(XI):
        a, b = roots["nd"][k], roots["mmd"][k]
        assert a.size == b.size > 0
        assert pair_error(a, b).max() < 1e-10
        dense_band = _dense_band_rows(d, k, *band)["w"].to_numpy()
        assert pair_error(b, dense_band).max() < 1e-10


def _band_case(seed: int = 4):
    """A band of 6 modes and 4 guard modes in R^16 (orthonormal), 40 roots whose vectors mix
    them with weight outside both: close competitors, some roots best sent elsewhere."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((16, 16)))
    modes = BandModes(band=(1.0, 2.0), omega0=np.linspace(1.1, 1.9, 6),
                      omega0_sq=np.linspace(1.1, 1.9, 6) ** 2, vectors=Q[:, :6],
                      mode=np.arange(20, 26), n_below=20, inertia_count=6, slices=[],
                      max_residual=0.0, zero_threshold=0.0, undamped=types.SimpleNamespace(),
                      guard_vectors=Q[:, 6:10], guard_omega0=np.linspace(2.05, 2.2, 4))
    r = 40
    mix = np.zeros((16, r), dtype=complex)
    lead = rng.integers(0, 12, r)                       # 10, 11: outside band and guard
    mix[lead, np.arange(r)] = 1.0
    mix += 0.25 * (rng.standard_normal((16, r)) + 1j * rng.standard_normal((16, r)))
    cls = np.where(rng.random(r) < 0.7, UNDERDAMPED, OVERDAMPED).astype(object)
    omega = np.where(cls == UNDERDAMPED, 1.5 - 0.1j, -1.5j) + 0.01 * np.arange(r)
    roots = BandSpectrum(xi=1e-3, band=(1.0, 2.0), omega=omega, cls=cls, windows=[],
                         n_duplicates=0, max_duplicate_distance=0.0, covered=True,
                         vectors=Q @ mix)
    return modes, roots


def _band_optimum(modes: BandModes, roots: BandSpectrum):
    """The band map's optimum by scipy's Hungarian on the dense score built here: rows the
    roots and the mirrors of the underdamped ones, columns two slots per band/guard mode and
    one "elsewhere" column per row, all open to every row (weight 1 - sum of overlaps)."""
    from scipy.optimize import linear_sum_assignment

    W = np.concatenate([modes.vectors, modes.guard_vectors], axis=1)
    X = roots.vectors
    ov = np.abs(W.T @ X) ** 2 / np.sum(np.abs(X) ** 2, axis=0)
    rest = np.clip(1 - ov.sum(axis=0), 0, 1)
    src = np.concatenate([np.arange(X.shape[1]), np.flatnonzero(roots.cls == UNDERDAMPED)])
    p, R = W.shape[1], src.size
    score = np.zeros((R, 2 * p + R))
    for i, j in enumerate(src):
        score[i, :2 * p] = np.repeat(ov[:, j], 2)
        score[i, 2 * p:] = rest[j]
    rows, cols = linear_sum_assignment(score, maximize=True)
    got = np.where(cols < 2 * p, cols // 2, -1)[np.argsort(rows)]
    return float(score[rows, cols].sum()), got, ov, rest, src


def test_band_map_above_hungarian_max_is_the_dense_optimum(monkeypatch):
    """Above HUNGARIAN_MAX rows the band map runs on the sparse graph (``sparse_assignment``
    with a private "elsewhere" slot per row): the same total score and the same map as
    linear_sum_assignment on the dense score matrix built in the test, and the method says
    so. With the thinnest graph (each row's best mode only) a full matching still exists
    (every row has its elsewhere slot): no greedy fall-back, every row placed, the total
    never above the optimum."""
    import simulate.spectrum.band_truth as band_truth
    import simulate.spectrum.truth as truth

    modes, roots = _band_case()
    best, got, ov, rest, src = _band_optimum(modes, roots)
    p_band = modes.vectors.shape[1]
    first = got[:roots.omega.size]
    inb = (first >= 0) & (first < p_band)
    expect = np.full(first.size, -1)
    expect[inb] = modes.mode[first[inb]]
    assert 0 < np.sum(expect >= 0) < expect.size            # both kinds present in the case
    assert np.any(got == -1) and np.any(got >= p_band)      # elsewhere and guard both used
    # no underdamped root split from its mirror (that would be a tie: either row may take
    # the slot, so the map would not be unique)
    ud = np.flatnonzero(roots.cls == UNDERDAMPED)
    assert np.array_equal(got[ud], got[roots.omega.size:])

    def score_of(assigned, rows):
        return np.where(assigned >= 0, ov[np.clip(assigned, 0, None), src[rows]],
                        rest[src[rows]])

    hung = match_band_roots(modes, roots)
    assert hung.method == "hungarian"
    monkeypatch.setattr(band_truth, "HUNGARIAN_MAX", 0)
    sparse = match_band_roots(modes, roots)
    assert sparse.method == "sparse"
    np.testing.assert_array_equal(sparse.mode, expect)
    np.testing.assert_array_equal(hung.mode, expect)
    np.testing.assert_allclose(sparse.overlap, hung.overlap, rtol=0, atol=1e-15)
    assert sparse.n_inconsistent == hung.n_inconsistent
    # the sparse assignment itself: every row placed, the dense optimum's total and choices
    assigned, rows = truth.sparse_assignment(ov[:, src], rest=rest[src])
    assert np.sort(rows).tolist() == list(range(src.size))
    assert score_of(assigned, rows).sum() == pytest.approx(best, rel=1e-12)
    np.testing.assert_array_equal(assigned[np.argsort(rows)], got)
    # the thinnest graph: still a full matching (no fall-back), never above the optimum
    monkeypatch.setattr(truth, "SPARSE_TOP", 1)
    monkeypatch.setattr(truth, "SPARSE_OVERLAP", 2.0)
    assert match_band_roots(modes, roots).method == "sparse"
    assigned, rows = truth.sparse_assignment(ov[:, src], rest=rest[src])
    assert np.sort(rows).tolist() == list(range(src.size))
    assert score_of(assigned, rows).sum() <= best * (1 + 1e-12)
    with pytest.raises(ValueError, match="rest has shape"):
        truth.sparse_assignment(ov, rest=rest[:3])


def test_band_run_above_hungarian_max_records_the_sparse_map(packing_dir, band, runs, tmp_path,
                                                            monkeypatch):
    """A whole band validation with the sparse map forced (HUNGARIAN_MAX 0): truth.json says
    ``sparse`` per level, and every root's mode is the Hungarian run's (runs fixture)."""
    import simulate.spectrum.band_truth as band_truth

    monkeypatch.setattr(band_truth, "HUNGARIAN_MAX", 0)
    lo, hi = (repr(b / KHZ) for b in band)
    out = tmp_path / "sparse"
    assert validate.main([str(packing_dir), "--method", "arnoldi", "--band", lo, hi,
                          "--xi", *XI, "--n-boot", "0", "--trajectories", "0", "--no-figures",
                          "--quiet", "--out", str(out)]) == 0
    doc = json.loads((out / "spectrum" / "truth.json").read_text())
    ref = json.loads((runs[1] / "spectrum" / "truth.json").read_text())
    assert [e["matching"]["method"] for e in doc["xi"]] == ["sparse"] * len(XI)
    assert [e["matching"]["method"] for e in ref["xi"]] == ["hungarian"] * len(XI)
    for k, _ in enumerate(XI):
        a = pd.read_csv(out / "spectrum" / f"roots_xi{k}.csv")
        b = pd.read_csv(runs[1] / "spectrum" / f"roots_xi{k}.csv")
        np.testing.assert_array_equal(a["mode"], b["mode"])
