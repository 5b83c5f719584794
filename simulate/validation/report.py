"""``validation.md`` and ``validation.html``: a validation run's numbers for people.

Renders the content of ``validation.json`` (:func:`simulate.validation.pipeline.run_validation`) —
the inversion of Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015) set
against the simulator's truth — as one sequence of blocks (headings,
paragraphs, tables, lists, figures) that both outputs share, so the Markdown
file and the self-contained HTML page hold the same tables:

* ξ recovered from the circle of Eq. 11 against the simulated ξ, the
  first-order prediction (Eq. 6) and the distribution of the true per-mode
  ξ_n = ξ B̃_nn/ω_n0²; the statement of accuracy the run checks;
* the undamped frequencies of Eqs. 18 and 25 and the DOS (Figs. 2-4): KS and
  L1 distances to the truth, in total and per class;
* every ξ estimator, the median-ξ_n baseline and the best single ξ against the
  truth, with the targets (:func:`report_blocks`);
* ΔB̃_nn of Eq. 17 against the truth of Eq. 15 re-expressed at ξ̂, with the
  bounds of Fig. 6;
* with ``--paper``: the paper's claims beside ours and the choices made.

Numbers are shown as the paper does: f in kHz, 2πξ in ms (validation.json
holds SI). The HTML embeds every PNG figure as a base64 data URI (no external
resource), reusing :func:`invert.common.render.html_table` and :func:`invert.common.render.fmt`.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invert.common.render import CSS, fmt, html_head, html_table, md_table
from invert.common.units import KHZ
from simulate.validation.compare import get_path
from simulate.validation.heavy_damping import TARGETS
from simulate.validation.poles import SUMMARY_HEADER, summary_rows

MS = 2e3 * np.pi          # 2πξ in ms per ξ in s

#: What every figure of a validation run shows (file stem → caption).
FIGURE_CAPTIONS = {
    "fig1_complex_plane": "Fig. 1: complex frequencies read back from the CSVs, the circles of "
                          "Eq. 11 with the recovered ξ and trajectories ω_n(ξ) of a few modes "
                          "(dashed).",
    "fig2_dos_underdamped": "Fig. 2: undamped DOS from the underdamped modes (Eq. 18); grey: the "
                            "truth (eigenvalues of K̃).",
    "fig3_dos_overdamped": "Fig. 3: undamped DOS from the overdamped − roots (Eq. 25).",
    "fig4_dos_total": "Fig. 4: total undamped DOS at every ξ (they should coincide); grey: the "
                      "truth.",
    "fig5_delta_theta": "Fig. 5: Δθ_n of one mode between the measured root and the "
                        "intersection of the circles of Eqs. 10 and 11.",
    "fig6_deviation": "Fig. 6: ΔB̃_nn deduced with Eq. 17 against ω0; dashed: the bounds of "
                      "the method at the recovered ξ.",
    "fig_truth": "Against the truth: deduced ΔB̃_nn against the true one and against the truth "
                 "re-expressed at ξ̂, per-mode ω0 errors, ξ̂/ξ.",
    "animation": "The complex frequencies as ξ grows from zero (the paper's supplemental "
                 "movie), with the circle of Eq. 11 in every frame.",
    "fig_degradation": "How the inversion degrades as ξ grows (log axis): ξ̂/ξ with the "
                       "p16–p84 band of the true ξ_n/ξ, KS and L1 distances of the DOS, ΔB̃ "
                       "correlation, RMS error and fractions inside the Fig. 6 bounds, median "
                       "|Δω0|/ω0 per class; with the heavy-damping measurements, KS of the "
                       "total DOS for every ξ estimator, the median-ξ_n baseline and the best "
                       "single ξ (oracle), and the oracle gap with its 0.01 target.",
}

TRUE_XI_TEXT = (
    "What “true ξ” means. The simulator damps with B = ξ·B_ref (Eq. 22: every contact with the "
    "mean stiffness), so ξ only scales B. The circle of Eq. 11 does not see that ξ: to first "
    "order (Eq. 6) mode n lies on the circle of its own ξ_n = ξ·B̃_nn/ω_n0² (B̃_nn = "
    "ẽ_n0ᵀB̃ẽ_n0), and these per-mode values spread by tens of percent and drift with frequency. "
    "Only with B = K (Eq. 8) are all ξ_n equal to ξ. So the estimate ξ̂ is set beside three "
    "truths: the simulated ξ; ξ_eff, the same estimator run on the first-order roots "
    "ω_n0 − iξB̃_nn/2 of the true modes (given only where no mode is overdamped and ξω0/2 ≤ 0.5 "
    "for all); and the distribution of the true ξ_n — its median over all modes and its "
    "p16–p84 band over the modes underdamped at that ξ (the ones the circle is fitted to). "
    "That band is what an estimate can honestly be compared with.")

ACCURACY_TEXT = (
    "The accuracy this report claims for ξ̂, checked per level in the last two columns: (i) the "
    "95 % interval of ξ̂ overlaps the p16–p84 band of the true ξ_n of the modes underdamped at "
    "that ξ; (ii) where first order holds, the 95 % interval contains ξ_eff. Both are expected "
    "while first-order theory holds (small ξ, no or few overdamped modes; with B = K to "
    "rounding) and are tested there in CI. A ‘no’ marks a level where ξ̂ is not that close to "
    "the truth: typically many modes are overdamped, the remaining underdamped ones sit near "
    "critical damping, and their roots leave the first-order circles.")

DOS_TEXT = (
    "KS: largest difference of the empirical distribution functions of the recovered and the "
    "true ω0 (0 = identical). L1 = Σ |h_rec − h_true|·Δω over common bins of the normalised "
    "densities h = count/(n·Δω), i.e. the summed difference of bin probabilities: 0 = the same "
    "histogram, 2 = no bin in common. Bins: equal widths from 0 to 1.02·max(true ω0) "
    "(⌈√n_true⌉ of them, 5 to 40), extended to twice that range and one wider bin beyond. "
    "Per class, the TRUE set is the modes whose two damped roots are both under- (both "
    "over-)damped at that ξ, through the spectrum stage's root ↔ mode map (eigenvector "
    "overlap; *mixed*: a mode whose roots the map gives different classes, in neither part); "
    "the RECOVERED set is the inversion's ω0 of that class (Eq. 18, or Eq. 25 on the − roots). "
    "The map is reliable where its median overlap (table above) is near 1; at large ξ the "
    "damped eigenvectors leave the undamped ones and the per-class truth is approximate, the "
    "total is not.")

DB_TEXT = (
    "ΔB̃_nn deduced from Δθ_n (Eq. 17) for the underdamped modes with an intersection of the "
    "circles of Eqs. 10 and 11, against the true ẽᵀΔB̃ẽ (Eq. 15); errors relative to ω0². Only "
    "the product ξB is observable, so the method can at best find ΔB̃ referred to its own ξ̂: "
    "*at ξ̂* compares with the truth re-expressed there, (ξ/ξ̂)·B̃_nn − ω0² (the plain truth when "
    "ξ̂ = ξ). Bounds: the dashed limits of Fig. 6 at ξ̂ (invert.deviation.delta_b_bounds), the "
    "largest ΔB̃ of each sign that keeps a mode underdamped; *deduced inside* takes them at the "
    "recovered ω0, *truth inside* at the true ω0 of the same modes, *all true inside* over every "
    "true mode (a mode with ξ̂ω0 > 2 counts as outside). *Deduced inside* is 1 by construction "
    "(Eq. 17 maps the fourth quadrant, θ ∈ [−π/2, 0], onto exactly these bounds) and is a check "
    "of the pipeline; the truth fractions say how much of the real deviation the method can "
    "represent at all — the paper's point that Eq. 17 collapses ΔB̃ to small values for "
    "heavily damped systems. RMS errors are dominated by the few "
    "soft modes with B̃_nn ≫ ω0² and should be read with the median.")

Block = tuple


# --------------------------------------------------------------------------- numbers


def num(x: Any, digits: int = 3) -> str:
    """A number for people: ``digits`` significant digits, ``–`` when missing.

    Parameters
    ----------
    x : float, int, None
        The value (any unit).
    digits : int
        Significant digits.

    Returns
    -------
    str
        Integers as such, booleans as yes/no, floats in ``g`` format.
    """
    if x is None or isinstance(x, bool):
        return "–" if x is None else ("yes" if x else "no")
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return fmt(x, digits)


def _ms(x: Any, digits: int = 4) -> str:
    """ξ in s shown as 2πξ in ms."""
    return "–" if x is None else num(float(x) * MS, digits)


def _yn(x: bool | None) -> str:
    return "–" if x is None else ("yes" if x else "no")


# --------------------------------------------------------------------------- tables


def _xi_table(datasets: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """ξ̂ against the simulated ξ, ξ_eff and the true per-mode ξ_n (2πξ in ms)."""
    header = ["2πξ (ms)", "2πξ̂ (ms)", "95 % interval of 2πξ̂ (ms)", "ξ̂/ξ − 1",
              "2πξ_eff (ms)", "ξ̂/ξ_eff − 1", "true 2πξₙ median, all (ms)", "ξ̂/median − 1",
              "true 2πξₙ p16–p84, underdamped (ms)", "n underdamped", "estimator",
              "95 % ∩ band", "95 % ∋ ξ_eff"]
    rows = []
    for d in datasets:
        x = d["xi"]
        pm = x.get("per_mode_true") or {}
        pu = x.get("per_mode_true_underdamped") or {}
        band = ("–" if pu.get("p16") is None
                else f"{_ms(pu['p16'])} – {_ms(pu['p84'])}")
        rows.append([num(d["two_pi_xi_ms"], 4), _ms(x["recovered"]),
                     f"{_ms(x['ci95'][0])} – {_ms(x['ci95'][1])}", num(x["rel_err"], 2),
                     _ms(x.get("first_order_effective")),
                     num(x.get("rel_err_vs_first_order"), 2), _ms(pm.get("median")),
                     num(x.get("rel_err_vs_per_mode_median"), 2), band,
                     num(pu.get("n")), str(x.get("estimator")),
                     _yn(x.get("ci95_overlaps_band")), _yn(x.get("ci95_contains_first_order"))])
    return header, rows


def _counts_table(datasets: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Listed, counted and true modes per level."""
    header = ["2πξ (ms)", "under / over+ / over−", "counted / true", "mode twice",
              "true classes under / over / mixed"]
    rows = []
    for d in datasets:
        c = d["counts"]
        tc = get_path(d, "dos", "true_classes") or {}
        rows.append([num(d["two_pi_xi_ms"], 4),
                     f"{c['underdamped']} / {c['overdamped_plus']} / {c['overdamped_minus']}",
                     f"{c['counted']} / {c['true_modes']}", str(c["modes_counted_twice"]),
                     f"{tc.get('underdamped', '–')} / {tc.get('overdamped', '–')} / "
                     f"{tc.get('mixed', '–')}"])
    return header, rows


def _omega0_table(datasets: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Relative errors of ω0, matched and sorted, per class."""
    header = ["2πξ (ms)", "n under", "under median", "under max", "under sorted med.",
              "n over", "over median", "over max", "over sorted med.", "total sorted med.",
              "total sorted max", "median overlap"]
    rows = []
    for d in datasets:
        u, o = d["omega0"]["underdamped"], d["omega0"]["overdamped"]
        rows.append([
            num(d["two_pi_xi_ms"], 4), str(u["matched"]["n"]),
            num(u["matched"]["median_abs"], 2), num(u["matched"]["max_abs"], 2),
            num(u["sorted_within_class"]["median_abs"], 2), str(o["matched"]["n"]),
            num(o["matched"]["median_abs"], 2), num(o["matched"]["max_abs"], 2),
            num(o["sorted_within_class"]["median_abs"], 2),
            num(d["omega0"]["total_sorted"]["median_abs"], 2),
            num(d["omega0"]["total_sorted"]["max_abs"], 2),
            num(get_path(d, "matching", "median_overlap"), 2)])
    return header, rows


def _dos_table(datasets: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """KS and L1 distances of the DOS to the truth, total and per class."""
    header = ["2πξ (ms)", "KS total", "L1 total", "KS under", "L1 under",
              "n under rec. / true", "KS over", "L1 over", "n over rec. / true",
              "bins (width, kHz)"]
    rows = []
    for d in datasets:
        s = d["dos"]
        n = s.get("n") or {}
        bins = s.get("bins") or []
        width = (bins[1] - bins[0]) / KHZ if len(bins) > 1 else None
        rows.append([
            num(d["two_pi_xi_ms"], 4), num(s.get("ks_total_vs_truth")),
            num(s.get("l1_total_vs_truth")), num(s.get("ks_underdamped")),
            num(s.get("l1_underdamped")),
            f"{get_path(n, 'underdamped', 'recovered')} / {get_path(n, 'underdamped', 'true')}",
            num(s.get("ks_overdamped")), num(s.get("l1_overdamped")),
            f"{get_path(n, 'overdamped', 'recovered')} / {get_path(n, 'overdamped', 'true')}",
            f"{max(len(bins) - 1, 0)} ({num(width)})"])
    return header, rows


def _deviation_table(datasets: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """ΔB̃_nn against the truth and against the truth re-expressed at ξ̂, with bounds."""
    header = ["2πξ (ms)", "n", "r", "median abs true/ω0²", "median err/ω0²", "r at ξ̂",
              "slope at ξ̂", "median err at ξ̂", "RMS err at ξ̂", "deduced inside",
              "truth inside", "all true inside", "no intersection"]
    rows = []
    for d in datasets:
        b = d["dB_nn"]
        r = b.get("at_recovered_xi") or {}
        rows.append([
            num(d["two_pi_xi_ms"], 4), str(b["n"]), num(b["pearson"], 3),
            num(b["median_abs_true_rel"], 2), num(b["median_abs_err_rel"], 2),
            num(r.get("pearson"), 4), num(r.get("slope"), 3), num(r.get("median_abs_err_rel"), 2),
            num(r.get("rms_err_rel"), 2), num(r.get("fraction_inside_bounds"), 3),
            num(r.get("fraction_true_inside_bounds"), 3),
            num(r.get("fraction_all_true_inside_bounds"), 3), str(b.get("n_no_intersection"))])
    return header, rows


def _claims_table(claims: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The paper's claims beside ours (``result["paper"]["claims"]``)."""
    header = ["claim", "paper", "ours", "agrees", "note"]
    rows = [[str(c.get("claim", "")), str(c.get("paper", "")), str(c.get("ours", "")),
             _yn(c.get("agrees")), str(c.get("note") or "")] for c in claims]
    return header, rows


# --------------------------------------------------------------------------- blocks


def _intro(result: Mapping[str, Any]) -> str:
    s = result["setup"]
    tr = result["truth"]
    lo, hi = (v / KHZ for v in tr["omega0_range"])
    damping = ("Eq. 22 (every contact damped with the mean stiffness)"
               if s["damping"] == "eq22" else "proportional, B = K (Eq. 8)")
    cell = (", periodic cell: no walls, no gravity"
            if s["packing"].get("container") == "periodic" else "")
    pk_seed = s["packing"].get("seed", s["seed"])
    seeds = (f"seed {pk_seed}" if pk_seed == s["seed"]
             else f"its seed {pk_seed}; validate's --seed {s['seed']}")
    return (f"Packing: {s['packing']['n_spheres']} spheres ({s['packing']['source']}, {seeds}"
            f"{cell}); damping {damping}; {tr['n_modes']} nonzero undamped modes, f0 = "
            f"{lo:.3g}–{hi:.3g} kHz; {tr['zero_modes']['count']} near-zero modes left out; "
            f"median |ΔB̃_nn|/ω0² = {tr['dB_nn_over_omega0_sq_median_abs']:.3g}. "
            f"CSVs written in {s['csv_unit']} and read back with `invert.io.read_modes`; "
            f"ξ estimator `{s['estimator']}` ({s['n_boot']} bootstrap replicates).")


def _skipped_blocks(result: Mapping[str, Any]) -> list[Block]:
    """A note on the damping levels the inversion could not fit (none: no block)."""
    skipped = result.get("skipped_levels") or []
    if not skipped:
        return []
    items = [f"2πξ = {num(d['two_pi_xi_ms'], 4)} ms ({d['file']}): {d['reason']}"
             for d in skipped]
    return [("p", "Damping levels simulated but not inverted (left out of every table "
                  "below):"), ("list", items)]


def _band_blocks(result: Mapping[str, Any]) -> list[Block]:
    """What a band validation (``--method arnoldi``) compared and did not (none: no block)."""
    b = result.get("band")
    if not b:
        return []
    lo, hi = b["range_rad_s"]
    cc = b["count_check"]
    text = (f"**This is a BAND validation** (`--method arnoldi`): only the band "
            f"{lo / KHZ:.4g}–{hi / KHZ:.4g} kHz ({lo:.6g}–{hi:.6g} rad/s) of ω0 and |ω| is "
            f"simulated, inverted and compared. Truth route: {b['truth_route']}. The band "
            f"holds {b['n_modes']} undamped modes (mode indices from "
            f"{b['first_mode_index']}, {b['n_modes_below_band']} modes below it); the "
            f"eigensolver found {cc['found']}, the inertia count says {cc['inertia_count']} "
            f"({cc['how']}). Compared: {b['compared']}. Not compared: {b['not_compared']}.")
    if b.get("xi_nc"):
        tr = result.get("trajectories") or {}
        ms = list(tr.get("modes") or [])
        followed = (f"mode{'s' if len(ms) > 1 else ''} {', '.join(str(m) for m in ms)}" if ms
                    else "none followed in this run")
        text += (" ξ_nc (critical damping, Eq. 7): truth.csv gives the first-order "
                 "2ω0/B̃_nn for every band mode, as a dense validation does; the actual ξ_nc "
                 "by continuation from the band's own eigenvectors for the modes followed "
                 f"for Fig. 1 (`--trajectories`; {followed}; validation.json trajectories).")
    rows = [[num(2e3 * math.pi * lev["xi"], 4), str(lev["n_roots"]),
             str(lev["modes_without_root"]), str(lev["overdamped_modes_one_root"]),
             str(lev["roots_from_outside"]), _yn(lev["covered"]), str(lev["n_windows"])]
            for lev in b["levels"]]
    header = ["2πξ (ms)", "roots in band", "band modes without root (left)",
              "overdamped modes, one root in band", "roots of modes outside", "covered",
              "windows"]
    return [("h2", "Band validation"), ("p", text), ("table", header, rows)]


def summary_items(result: Mapping[str, Any]) -> list[str]:
    """The verdict of each damping level in one sentence (the top of the report).

    Parameters
    ----------
    result : dict
        ``validation.json`` (SI).

    Returns
    -------
    list of str
        Per level: how far ξ̂ is from the simulated ξ, whether its 95 % interval holds
        the first-order ξ_eff and overlaps the true per-mode band, the median ω0 errors
        and the KS distance of the total DOS to the truth; then the levels left out.
    """
    def pct(x: Any) -> str:
        return "–" if x is None else f"{100 * float(x):+.1f} %"

    out = []
    b = result.get("band")
    if b:
        lo, hi = b["range_rad_s"]
        out.append(f"A BAND validation (`--method arnoldi`): {b['n_modes']} modes with "
                   f"{lo / KHZ:.4g} ≤ f0 < {hi / KHZ:.4g} kHz; everything below is about "
                   "that band alone (see 'Band validation')")
    for d in sorted(result.get("datasets", []), key=lambda d: float(d["two_pi_xi_ms"])):
        x = d.get("xi") or {}
        med = [get_path(d, "omega0", p, "matched", "median_abs")
               for p in ("underdamped", "overdamped")]
        ks = get_path(d, "dos", "ks_total_vs_truth")
        holds = x.get("ci95_contains_first_order")
        band = x.get("ci95_overlaps_band")
        verdict = ("*ξ̂ matches the first-order truth*" if holds and band else
                   "*ξ̂ within the per-mode spread*" if band else "*ξ̂ off the truth*")
        eff = ("ξ_eff is undefined (overdamped modes)" if holds is None else
               f"its 95 % interval {'holds' if holds else 'misses'} ξ_eff")
        out.append(
            f"2πξ = {num(d['two_pi_xi_ms'], 4)} ms: {verdict} — ξ̂ {pct(x.get('rel_err'))} "
            f"from the simulated ξ; {eff}; the interval "
            f"{'overlaps' if band else 'misses'} the true p16–p84 band of ξₙ; "
            f"median |Δω0|/ω0 {num(med[0], 2)} (underdamped), {num(med[1], 2)} (overdamped);"
            f" KS of the total DOS to the truth {num(ks, 2)}")
    for s in result.get("skipped_levels") or []:
        out.append(f"2πξ = {num(s['two_pi_xi_ms'], 4)} ms: left out ({s['reason']})")
    return out


def blocks(result: Mapping[str, Any]) -> list[Block]:
    """The report as blocks shared by the Markdown and the HTML rendering.

    Parameters
    ----------
    result : dict
        The content of ``validation.json`` (SI).

    Returns
    -------
    list of tuple
        ``("h1"|"h2"|"p", text)``, ``("table", header, rows)``,
        ``("list", items)``, ``("figures", [file names])``.
    """
    ds = result["datasets"]
    out: list[Block] = [
        ("h1", "Validation run: simulate → CSV → invert → compare with the truth"),
        ("h2", "Summary"),
        ("list", summary_items(result)),
        ("p", _intro(result)),
        *_band_blocks(result),
        *_skipped_blocks(result),
        ("h2", "Damping parameter ξ"),
        ("p", TRUE_XI_TEXT), ("table", *_xi_table(ds)), ("p", ACCURACY_TEXT),
        ("h2", "Counts"),
        ("p", "Counted = underdamped + `−` overdamped roots (Eqs. 18, 25); it should equal the "
              "number of true modes; *mode twice*: counted rows that the root ↔ mode map gives "
              "the same mode."),
        ("table", *_counts_table(ds)),
        ("h2", "Undamped frequencies ω0"),
        ("p", "Relative errors |ω0 − ω0_true|/ω0_true: *matched* through the spectrum stage's "
              "root ↔ mode map (eigenvector overlap; the median overlap says how reliable it "
              "is), *sorted* by rank within the class (no map needed)."),
        ("table", *_omega0_table(ds)),
        ("h2", "Density of states"), ("p", DOS_TEXT), ("table", *_dos_table(ds)),
    ]
    col = result.get("collapse")
    if col:
        names = {d["name"]: num(d["two_pi_xi_ms"], 4) for d in ds}
        pair = " and ".join(f"2πξ = {names.get(p, p)} ms" for p in col["pair"])
        out.append(("p", f"Collapse of the total DOS (Fig. 4): largest pairwise KS distance "
                         f"{col['ks']:.3g} ({pair})."))
    if result.get("heavy_damping"):
        out += report_blocks(result["heavy_damping"])
    out += [("h2", "Deviation ΔB̃ₙₙ (Eq. 17)"), ("p", DB_TEXT),
            ("table", *_deviation_table(ds))]
    path = result.get("poles_path")
    if path:
        out += [("h2", "The experimental path: M̃(ω) with noise → poles → inversion"),
                ("p", f"At each level the effective mass M̃(ω) of the packing "
                      f"({path['grid_rad_s'][2]} frequencies, {num(path['grid_rad_s'][0])} to "
                      f"{num(path['grid_rad_s'][1])} rad/s) with complex Gaussian noise of the "
                      f"stated fraction of |M̃|, its poles by `granular-dos poles`, and their "
                      f"inversion. Visible: {path['visible']}; recovered: {path['recovered']}; "
                      f"coverage: the fraction of recovered poles whose error lies inside "
                      f"their 68 % / 95 % intervals; ξ̂ (true poles): the same fit on the true "
                      f"poles of the recovered ones; KS ω0 visible: the recovered poles' ω0 "
                      f"against the true ones' (details: `poles_path/summary.md`)."),
                ("table", list(SUMMARY_HEADER), summary_rows(path["rows"]))]
    paper = result.get("paper")
    if paper:
        out.append(("h2", "The paper's claims beside ours"))
        if paper.get("claims"):
            out.append(("table", *_claims_table(paper["claims"])))
        if paper.get("choices"):
            out += [("p", "Choices made for the paper's case:"),
                    ("list", [str(c) for c in paper["choices"]])]
        files = [str(f) for f in paper.get("files") or []]
        if files:
            out += [("p", "Files:"), ("list", files)]
    if result.get("inversion_warnings"):
        out += [("p", "Warnings of the inversion:"),
                ("list", list(result["inversion_warnings"]))]
    figs = list(get_path(result, "files", "figures") or [])
    figs += [f for f in (get_path(result, "paper", "files") or [])
             if str(f).lower().endswith((".png", ".gif"))]
    if figs:
        out += [("h2", "Figures"), ("figures", figs)]
    return out


# --------------------------------------------------------------------------- heavy damping


def _pf(x: bool | None) -> str:
    return "–" if x is None else ("pass" if x else "FAIL")


HEAVY_TEXT = (
    "How good is the ξ each estimator gives for the undamped DOS, measured against the best "
    "any single ξ can do? At heavy damping the total DOS depends on ξ through the split of "
    "the axis roots at 2/ξ (Eq. 24) and Eq. 25. Per level: KS and L1 of the recovered total "
    "ω0 against the true ω0 for every estimator (`analyze(estimator=name)`), the plain "
    "baseline (ξ = median of the underdamped modes' ξ_n = −2 Im ω/|ω|², the circle of Eq. 11 "
    "through each root) and the oracle (the single ξ minimising the KS against the truth, "
    "which only a validation run knows). ξ̂ as 2πξ̂ in ms and as ξ̂/ξ of the simulated ξ; "
    "oracle gap = KS − KS(oracle); *recommended*: the estimator `auto` chose.")


def report_blocks(heavy: Mapping[str, Any]) -> list[tuple]:
    """The heavy-damping section of ``validation.md``/``.html`` (:func:`blocks`).

    Parameters
    ----------
    heavy : dict
        ``validation.json`` → ``heavy_damping``.

    Returns
    -------
    list of tuple
        ``("h2", text)``, ``("p", text)``, ``("table", header, rows)``, ``("list", items)``.
    """
    def n(x: Any, d: int = 3) -> str:
        return "–" if x is None else fmt(x, d)

    ms = 2e3 * math.pi
    tg = heavy.get("targets") or {}
    per = tg.get("per_level") or {}
    out: list[tuple] = [("h2", "Heavy damping: every ξ estimator against the best single ξ"),
                        ("p", HEAVY_TEXT)]
    header = ["method", "2πξ̂ (ms)", "ξ̂/ξ", "KS", "L1", "counted", "oracle gap"]
    summary = []
    for lv in heavy["levels"]:
        chosen = get_path(lv, "recommended", "chosen")
        rows = []
        items = list(lv["estimators"].items())
        if chosen is not None and chosen not in lv["estimators"]:
            items.insert(0, (f"auto → {chosen}", lv["recommended"]))
        for name, e in items:
            label = f"{name} (recommended)" if name == chosen else name
            if e.get("error"):
                rows.append([label, "–", "–", "–", "–", "–", f"not run: {e['error']}"])
                continue
            rows.append([label, n(e["xi"] * ms, 4), n(e["xi_over_true"]), n(e["ks"]),
                         n(e["l1"]), str(e["n_counted"]), n(e.get("oracle_gap"))])
        b, o = lv["baseline"], lv["oracle"]
        rows.append(["baseline: median ξ_n",
                     "–" if b.get("xi") is None else n(b["xi"] * ms, 4),
                     n(b.get("xi_over_true")), n(b.get("ks")), n(b.get("l1")),
                     str(b.get("n_counted", "–")), n(b.get("oracle_gap"))])
        note = "" if get_path(o, "scan", "xi_matters") else " (ξ does not change the DOS here)"
        rows.append([f"oracle: best single ξ{note}", n(o["xi"] * ms, 4), n(o["xi_over_true"]),
                     n(o["ks"]), n(o["l1"]), str(o["n_counted"]), "0"])
        v = per.get(lv["name"], {})
        out += [("p", f"2πξ = {n(lv['two_pi_xi_ms'], 4)} ms (`{lv['name']}`): oracle gap of "
                      f"the recommended {n(lv.get('oracle_gap'))}; not worse than the baseline: "
                      f"{_pf(v.get('not_worse_than_baseline'))}; gap ≤ "
                      f"{TARGETS['gap_max']:g}: {_pf(v.get('gap_ok'))}"
                      + (f"; exact (B = K): {_pf(v.get('exact'))}" if "exact" in v else "")
                      + "."),
                ("table", header, rows)]
        rec = lv["recommended"]
        summary.append([n(lv["two_pi_xi_ms"], 4), f"{n(rec.get('ks'))} ({chosen})",
                        n(b.get("ks")), n(o["ks"]), n(lv.get("oracle_gap")),
                        _pf(v.get("not_worse_than_baseline")), _pf(v.get("gap_ok"))])
    out += [("p", "All levels:"),
            ("table", ["2πξ (ms)", "KS recommended", "KS baseline", "KS oracle", "gap",
                       "≤ baseline", f"gap ≤ {TARGETS['gap_max']:g}"], summary)]
    col = heavy.get("collapse") or {}
    crow = []
    for key, label in (("recommended", "recommended"), ("baseline", "baseline"),
                       ("oracle", "oracle ξ per level")):
        c = col.get(key)
        crow.append([label, n(get_path(c, "ks")), n(get_path(c, "pvalue"), 2),
                     " / ".join(get_path(c, "pair") or [])])
    for e, c in (col.get("estimators") or {}).items():
        crow.append([e, n(get_path(c, "ks")), n(get_path(c, "pvalue"), 2),
                     " / ".join(get_path(c, "pair") or [])])
    out += [("p", "Collapse of the recovered total DOS across the levels (Fig. 4): largest "
                  "pairwise KS distance and its p-value."),
            ("table", ["ξ of each level", "largest pairwise KS", "p-value", "pair"], crow)]
    c = tg.get("collapse") or {}
    ov = tg.get("overall") or {}
    items = [f"recommended never worse than the baseline: {_pf(ov.get('not_worse_than_baseline'))}",
             f"oracle gap ≤ {TARGETS['gap_max']:g} at every level: {_pf(ov.get('gap_ok'))}",
             f"collapse {n(c.get('value'))} ≤ {n(c.get('limit'))} ({c.get('criterion')}; oracle "
             f"collapse {n(c.get('oracle_value'))}): {_pf(c.get('pass'))}"]
    if "exact" in ov:
        items.append(f"B = K: ξ̂ and every ω0 exact to 1e-8 (relative): "
                     f"{_pf(ov.get('exact'))}")
    out += [("p", f"Targets (all: {_pf(tg.get('all_pass'))}):"), ("list", items)]
    return out


# --------------------------------------------------------------------------- rendering


def render_markdown(result: Mapping[str, Any]) -> str:
    """``validation.md``: the run's tables, figures referenced as files.

    Parameters
    ----------
    result : dict
        The content of ``validation.json`` (SI; shown in kHz and 2πξ in ms).

    Returns
    -------
    str
        Markdown text.
    """
    out: list[str] = []
    for b in blocks(result):
        kind = b[0]
        if kind == "h1":
            out += [f"# {b[1]}", ""]
        elif kind == "h2":
            out += [f"## {b[1]}", ""]
        elif kind == "p":
            out += [b[1], ""]
        elif kind == "table":
            out += [md_table(b[1], b[2]), ""]
        elif kind == "list":
            out += [f"- {x}" for x in b[1]] + [""]
        elif kind == "figures":
            for f in b[1]:
                stem = Path(f).stem
                out += [f"![{stem}]({f})", "", FIGURE_CAPTIONS.get(stem, ""), ""]
    return "\n".join(out).rstrip("\n") + "\n"


_CSS_EXTRA = "table{display:block;overflow-x:auto}"
#: Larger image files (e.g. a long animation) are named in the page, not embedded.
MAX_EMBED_BYTES = 8_000_000


def render_html(result: Mapping[str, Any], folder: str | Path | None = None) -> str:
    """``validation.html``: one self-contained page with the tables of validation.md.

    Parameters
    ----------
    result : dict
        The content of ``validation.json`` (SI).
    folder : path-like, optional
        Folder holding the figure files named in ``result["files"]["figures"]``
        (and the PNG/GIF files of ``result["paper"]["files"]``); each is
        embedded as a base64 data URI (up to :data:`MAX_EMBED_BYTES`). Without
        it, or for a missing file, the figure is named but not shown.

    Returns
    -------
    str
        HTML text (UTF-8, no external resources).
    """
    esc = html.escape
    sw = result.get("software") or {}
    parts = html_head("granular-dos validation", CSS + _CSS_EXTRA)
    first = True
    for b in blocks(result):
        kind = b[0]
        if kind == "h1":
            parts.append(f"<h1>{esc(b[1])}</h1>")
            if first:
                parts.append(f'<p class="meta">{esc(str(sw.get("name", "granular-dos")))} '
                             f'{esc(str(sw.get("version", "")))} · method of Johnson, Hu &amp; '
                             "Makse, Phys. Rev. E 91, 062208 (2015)</p>")
                first = False
        elif kind == "h2":
            parts.append(f"<h2>{esc(b[1])}</h2>")
        elif kind == "p":
            parts.append(f"<p>{_inline(b[1])}</p>")
        elif kind == "table":
            parts.append(html_table(b[1], b[2]))
        elif kind == "list":
            parts.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in b[1]) + "</ul>")
        elif kind == "figures":
            for f in b[1]:
                stem = Path(f).stem
                cap = esc(FIGURE_CAPTIONS.get(stem, stem))
                path = None if folder is None else Path(folder) / f
                mime = "image/gif" if str(f).lower().endswith(".gif") else "image/png"
                if path is not None and path.is_file() and \
                        path.stat().st_size <= MAX_EMBED_BYTES:
                    b64 = base64.b64encode(path.read_bytes()).decode("ascii")
                    img = f'<img alt="{esc(stem)}" src="data:{mime};base64,{b64}">'
                elif path is not None and path.is_file():
                    img = f"<p>({esc(str(f))}: too large to embed, beside this page)</p>"
                else:
                    img = f"<p>({esc(str(f))} not found)</p>"
                parts.append(f'<figure id="{esc(stem)}">{img}<figcaption>{cap}'
                             "</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _inline(text: str) -> str:
    """Escape, then turn Markdown's `code` and *emphasis* into HTML."""
    t = html.escape(str(text), quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*([^*\s][^*]*)\*", r"<em>\1</em>", t)
