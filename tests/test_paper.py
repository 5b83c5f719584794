"""Tests of simulate.validation.paper: the --paper preset, the claims table and paper_extras.

The claims are checked on hand-made spectrum tables whose answers are known by
construction (counts, distances worked out here by brute force), and once on a
small settled packing against counts from ``numpy.linalg`` eigenproblems
assembled in this file.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from simulate.validation import paper
from simulate.validation import pipeline as validate

KHZ = 2.0 * np.pi * 1e3


# --------------------------------------------------------------------------- preset


def test_every_preset_dest_is_an_option_of_validate():
    dests = {a.dest for a in validate.get_parser()._actions}
    assert set(paper.PAPER_PRESET) <= dests


def test_explicit_dests_sees_only_what_was_typed():
    p = validate.get_parser()
    got = validate.explicit_dests(p, ["--radius", "2e-3", "--seed", "3", "--out", "x"])
    assert got == {"radius", "seed", "out"}
    assert validate.explicit_dests(p, ["--out", "x", "pk"]) == {"out", "packing"}


def test_preset_fills_defaults_and_keeps_explicit_values():
    p = validate.get_parser()
    argv = ["--radius", "2e-3", "--xi", "0.01", "0.1", "--out", "x"]
    args = p.parse_args(argv)
    choices = paper.apply_paper_preset(args, validate.explicit_dests(p, argv))
    assert args.radius == 2e-3 and args.xi == [0.01, 0.1]          # explicit: kept
    assert args.spheres == 314 and args.material == "glass"         # preset
    assert args.polydispersity == 0.0 and args.damping == "eq22" and args.unit == "kHz"
    assert args.width == pytest.approx(20 * 2e-3)                   # follows the radius used
    assert args.length == pytest.approx(20 * 2e-3)
    assert args.paper_choices is choices
    assert any("radius = 2 mm given on the command line" in c for c in choices)
    assert any(c.startswith("xi = 0.01 0.1 given") for c in choices)


def test_preset_defaults_and_reasons():
    p = validate.get_parser()
    args = p.parse_args(["--out", "x"])
    choices = paper.apply_paper_preset(args, {"out"})
    assert args.radius == 4e-3 and args.width == pytest.approx(0.08)
    assert args.xi == list(paper.PAPER_TWO_PI_XI_MS) and args.xi_form == "2pi-ms"
    assert any("0.8 and 1.6 ms are our reading" in c for c in choices)
    assert any(c.startswith("Radius 4 mm") for c in choices)
    with pytest.raises(TypeError, match="set of dest names"):
        paper.apply_paper_preset(args, ["out"])


def test_preset_with_loaded_packing_says_so():
    args = argparse.Namespace(packing="some/packing", out="x")
    choices = paper.apply_paper_preset(args, {"packing", "out"})
    assert "loaded from some/packing" in choices[0]
    assert not any(c.startswith("Radius 4 mm") for c in choices)


# --------------------------------------------------------------------------- helpers


def brute_count_distance(rec, true, lo, hi):
    rec = [r for r in rec if lo <= r < hi]
    true = [t for t in true if lo <= t < hi]
    best = 0
    for x in rec + true:
        best = max(best, abs(sum(r <= x for r in rec) - sum(t <= x for t in true)))
    return best / len(true)


def test_count_distance_against_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(20):
        t = rng.uniform(0, 10, rng.integers(5, 40))
        r = np.concatenate([t[rng.random(t.size) < 0.8] * rng.uniform(0.97, 1.03),
                            rng.uniform(0, 10, rng.integers(0, 4))])
        lo, hi = sorted(rng.uniform(0, 10, 2))
        if not np.any((t >= lo) & (t < hi)):
            assert paper.count_distance(r, t, lo, hi) is None
            continue
        assert paper.count_distance(r, t, lo, hi) == pytest.approx(
            brute_count_distance(list(r), list(t), lo, hi))
    # identical sets: 0; one of four missing: 1/4
    assert paper.count_distance([1, 2, 3, 4], [1, 2, 3, 4], 0, np.inf) == 0
    assert paper.count_distance([1, 2, 4], [1, 2, 3, 4], 0, np.inf) == pytest.approx(0.25)


def test_ks_critical_value():
    # the classical table value 1.36 sqrt((n+m)/(n m)) at 5 %
    assert paper.ks_critical(100, 100) == pytest.approx(1.36 * math.sqrt(0.02), rel=2e-3)
    with pytest.raises(ValueError):
        paper.ks_critical(0, 4)


# ------------------------------------------------------------------ claims on hand-made data


def make_inputs(n_modes=200, overdamped=(0, 0, 0, 20, 100, 150), n_near=22, ks=0.05):
    """Tables of a run whose answers are known: ω0 = 0.1..20 kHz evenly, 1884 roots."""
    w0 = np.linspace(0.1, 20.0, n_modes) * KHZ
    truth = pd.DataFrame({"mode": np.arange(1, n_modes + 1), "omega0": w0})
    two_pi_ms = paper.PAPER_TWO_PI_XI_MS
    levels, roots = [], {}
    for k, (v, od) in enumerate(zip(two_pi_ms, overdamped, strict=True)):
        name = f"xi{k}"
        f = np.full(paper.PAPER_FREQUENCIES, 5.0, dtype=complex)   # well away from zero (kHz)
        f[:n_near - 2] = 0.0
        f[n_near - 2:n_near] = -2.9e-7j                             # just inside the threshold
        f[n_near] = 3.1e-7                                          # just outside
        w = f * KHZ
        cls = np.where(np.arange(f.size) < n_near, "zero", "underdamped").astype(object)
        roots[name] = pd.DataFrame({"re": w.real, "im": w.imag, "class": cls})
        levels.append({"dataset": name, "xi": v / (2e3 * np.pi), "roots_file": f"roots_{name}.csv",
                       "counts": {"underdamped": 1884 - 2 * od - n_near, "overdamped": 2 * od,
                                  "zero": n_near}})
    doc = {"xi": levels[::-1],        # order in the file must not matter
           "zero_modes": {"count": n_near // 2, "isolated_dofs": 6, "rattlers": [3, 9],
                          "translations": [{"axis": "y", "n_spheres": 300}], "other": 4,
                          "explanation": "test"},
           "packing": {"n_spheres": 314}}
    result = {"datasets": [{"name": f"xi{k}", "counts": {"counted": 900, "overdamped_minus": od},
                            "dos": {"ks_total_vs_truth": 0.01 * (k + 1)}}
                           for k, od in enumerate(overdamped)],
              "collapse": {"ks": ks, "pair": ["xi0", "xi5"]}}
    return truth, doc, roots, result


def by_claim(claims, word):
    hits = [c for c in claims if word in c["claim"]]
    assert len(hits) == 1, [c["claim"] for c in claims]
    return hits[0]


def test_claims_counts_and_collapse():
    truth, doc, roots, result = make_inputs()
    claims = paper.paper_claims(truth, doc, roots, result,
                                onset={"two_pi_xi_ms": [0.12, 0.14]})
    for c in claims:
        assert set(c) >= {"claim", "paper", "ours", "agrees", "note"}
    c = by_claim(claims, "complex frequencies")
    assert c["agrees"] is True and c["data"]["n_roots"] == 1884
    c = by_claim(claims, "near-zero")
    # 20 exact zeros + 2 at 2.9e-7 kHz; the one at 3.1e-7 kHz is outside
    assert c["data"]["n_near_zero_roots"] == 22 and c["agrees"] is True
    assert "2 rattlers x 3 DOFs" in c["ours"]
    c = by_claim(claims, "three smallest")
    assert c["agrees"] is True and "between 2*pi*xi = 0.12 and 0.14 ms" in c["ours"]
    assert c["data"]["overdamped_modes"] == {"xi0": 0, "xi1": 0, "xi2": 0}
    c = by_claim(claims, "some modes overdamped")
    assert c["agrees"] is True
    assert c["data"]["fraction"] == {"xi3": 0.1, "xi4": 0.5, "xi5": 0.75}
    c = by_claim(claims, "total DOS")
    crit = 1.3581 * math.sqrt(2 / 900)
    assert c["data"]["ks_critical_5pc"] == pytest.approx(crit, rel=1e-4)
    assert c["agrees"] is True                                   # 0.05 < 0.064
    c = by_claim(claims, "factor of 2000")
    assert c["agrees"] is True
    assert not [c for c in claims if "simulated xi" in c["claim"]]   # not given: no row
    w0 = truth["omega0"].to_numpy()
    same = {f"xi{k}": w0 for k in range(6)}
    c = by_claim(paper.paper_claims(truth, doc, roots, result, known_xi=same), "simulated xi")
    assert c["data"]["ks_max_pairwise"] == 0 and c["agrees"] is True
    # one level 20 % high above 10 kHz (half its modes): far apart from the others
    shifted = dict(same, xi5=np.where(w0 > 10 * KHZ, 1.2 * w0, w0))
    c = by_claim(paper.paper_claims(truth, doc, roots, result, known_xi=shifted),
                 "simulated xi")
    assert c["agrees"] is False and "xi5" in c["data"]["pair"]
    want = np.max(np.abs(np.searchsorted(np.sort(shifted["xi5"]), w0, side="right")
                         - np.arange(1, w0.size + 1))) / w0.size
    assert c["data"]["ks_vs_truth"]["xi5"] == pytest.approx(want)
    c = by_claim(claims, "kHz range")
    assert c["agrees"] is None and c["data"]["f0_khz_max"] == pytest.approx(20.0)


def test_claims_that_fail():
    truth, doc, roots, result = make_inputs(overdamped=(0, 1, 0, 20, 200, 150), n_near=6,
                                            ks=0.07)
    claims = paper.paper_claims(truth, doc, roots, result)
    assert by_claim(claims, "near-zero")["agrees"] is False
    assert by_claim(claims, "near-zero")["data"]["n_near_zero_roots"] == 6
    assert by_claim(claims, "three smallest")["agrees"] is False             # one at xi1
    assert by_claim(claims, "some modes overdamped")["agrees"] is False      # all 200 at xi4
    assert by_claim(claims, "total DOS")["agrees"] is False                  # 0.07 > 0.064
    # no modes table: the partial-DOS claims are not measured
    for part in ("underdamped partial", "overdamped partial"):
        assert by_claim(claims, part)["agrees"] is None


def test_partial_dos_claims_against_brute_force():
    truth, doc, roots, result = make_inputs()
    w0 = truth["omega0"].to_numpy()
    rows = []
    for e in doc["xi"]:
        cut = 2.0 / e["xi"]
        if e["counts"]["overdamped"] == 0:
            continue
        under = w0[w0 < cut]
        over = w0[w0 >= cut]
        if e["dataset"] == "xi3":       # exact: D = 0 for both parts
            u, o = under, over
        elif e["dataset"] == "xi4":     # half the underdamped missing; overdamped 10 % high
            u, o = np.delete(under, np.s_[::2]), over * 1.1
        else:                           # the top 30 % of the overdamped ones missing
            u, o = under, over[: int(0.7 * over.size)]
        rows += [{"dataset": e["dataset"], "class": "underdamped", "omega0": x} for x in u]
        rows += [{"dataset": e["dataset"], "class": "overdamped", "omega0": x} for x in o]
        rows += [{"dataset": e["dataset"], "class": "overdamped", "omega0": np.nan}] * 3
    modes = pd.DataFrame(rows)
    claims = paper.paper_claims(truth, doc, roots, result, modes=modes)
    cu = by_claim(claims, "underdamped partial")
    co = by_claim(claims, "overdamped partial")
    for e in doc["xi"]:
        name = e["dataset"]
        if name not in cu["data"]:
            continue
        cut = 2.0 / e["xi"]
        sel = modes[modes["dataset"] == name]
        u = sel.loc[sel["class"] == "underdamped", "omega0"].dropna().tolist()
        o = sel.loc[sel["class"] == "overdamped", "omega0"].dropna().tolist()
        assert cu["data"][name]["distance"] == pytest.approx(
            brute_count_distance(u, list(w0), 0.0, cut))
        assert co["data"][name]["distance"] == pytest.approx(
            brute_count_distance(o, list(w0), cut, np.inf))
        n_t = int(np.sum(w0 < cut))
        assert cu["data"][name]["critical_5pc"] == pytest.approx(1.3581 * math.sqrt(2 / n_t),
                                                                 rel=1e-4)
    assert cu["data"]["xi3"]["distance"] == 0 and co["data"]["xi3"]["distance"] == 0
    # half the underdamped part missing at xi4, 30 % of the overdamped at xi5: beyond 5 %
    assert cu["data"]["xi4"]["distance"] > cu["data"]["xi4"]["critical_5pc"]
    assert co["data"]["xi5"]["distance"] > co["data"]["xi5"]["critical_5pc"]
    assert co["data"]["xi4"]["distance"] < co["data"]["xi4"]["critical_5pc"]  # 10 % shift
    assert cu["agrees"] is False and co["agrees"] is False


# ------------------------------------------------------------- paper_extras on a real packing


def test_paper_extras_on_a_small_packing(tmp_path):
    from simulate.cli import spectrum as cli_spectrum
    from simulate.model.container import Container
    from simulate.model.material import get_material
    from simulate.packing.params import PackingParams
    from simulate.packing.settle import settle

    r = 4e-3
    params = PackingParams(n_spheres=12, radius=r, container=Container(8 * r, 8 * r),
                           material=get_material("glass"), seed=2, tol=1e-10)
    pk_dir = tmp_path / "packing"
    pk_dir.mkdir()
    settle(params, progress=False).write_files(pk_dir)
    spec = tmp_path / "spectrum"
    levels = (0.0008, 0.08, 0.4, 1.6)
    ns = cli_spectrum.get_parser().parse_args(
        [str(pk_dir), "--xi", *map(str, levels), "--xi-unit", "2pi-ms", "--no-figures",
         "--no-progress", "--out", str(spec)])
    cli_spectrum.run(ns)
    args = argparse.Namespace(animation_frames=9, paper_choices=["a choice"])
    out = paper.paper_extras(tmp_path, args, spec, pk_dir, {"datasets": [], "collapse": None},
                             progress=False)
    assert out["files"] == ["animation.gif"] and out["choices"] == ["a choice"]
    with Image.open(tmp_path / "animation.gif") as im:
        assert im.n_frames == 9 == out["animation"]["frames"]
    assert out["animation"]["two_pi_xi_ms"] == pytest.approx([0.0, 1.6])

    # independent: K (Eq. 21) and B (Eq. 22) as the spectrum stage saved them, solved here
    from scipy import sparse

    K = sparse.load_npz(spec / "K.npz").toarray()
    B = sparse.load_npz(spec / "B.npz").toarray()
    m = np.repeat(np.load(pk_dir / "packing.npz")["masses"], 3)
    s = 1.0 / np.sqrt(m)
    w2 = np.linalg.eigvalsh(s[:, None] * K * s[None, :])
    claims = {c["claim"]: c for c in out["claims"]}
    c = next(v for k, v in claims.items() if k.startswith("complex frequencies"))
    assert c["data"]["n_roots"] == 6 * 12 and c["agrees"] is False          # not 1884
    thr = paper.PAPER_NEAR_ZERO_KHZ * KHZ
    c = next(v for k, v in claims.items() if k.startswith("near-zero"))
    assert c["data"]["n_near_zero_roots"] == 2 * int(np.sum(np.sqrt(np.abs(w2)) < thr))
    n3 = K.shape[0]
    # the conventions of docs/conventions.md: zero if |w| <= 1e-5 ||Kt||_inf^(1/2), overdamped if
    # |Re w| <= 1e-6 |w|
    omega_ref = math.sqrt(np.abs(s[:, None] * K * s[None, :]).sum(axis=1).max())
    od = {}
    for k, v in enumerate(levels):
        xi = v / (2e3 * np.pi)
        A = np.block([[np.zeros((n3, n3)), np.eye(n3)],
                      [-(K / m[:, None]), -xi * (B / m[:, None])]])
        w = 1j * np.linalg.eigvals(A)
        real_lam = (np.abs(w.real) <= 1e-6 * np.abs(w)) & (np.abs(w) > 1e-5 * omega_ref)
        od[f"xi{k}"] = int(real_lam.sum()) // 2
    c = next(v for k, v in claims.items() if k.startswith("all modes underdamped"))
    assert c["data"]["overdamped_modes"] == {n: od[n] for n in ("xi0", "xi1", "xi2")}
    c = next(v for k, v in claims.items() if k.startswith("some modes"))
    assert c["data"]["overdamped_modes"] == {"xi3": od["xi3"]}
    # with the simulated xi, the lightest level (all underdamped, |w| = w0 to O(xi^2)) is
    # the truth within one mode's step of the distribution function
    c = next(v for k, v in claims.items() if "simulated xi" in k)
    n_nonzero = int(np.sum(np.sqrt(np.abs(w2)) > 1e-5 * omega_ref))
    assert c["data"]["counted"]["xi0"] == n_nonzero
    assert c["data"]["ks_vs_truth"]["xi0"] <= 1.0 / n_nonzero + 1e-12


def test_agreement_edge_against_brute_force():
    true = np.arange(1.0, 101.0)
    rec_low = true[true <= 60]                   # everything above 60 lost
    got = paper.agreement_edge(rec_low, true, 100.5, below=True)
    ok = [x for x in true if brute_count_distance(list(rec_low), list(true), 0.0, x + 0.5)
          <= 1.3581 * math.sqrt(2 / x) < 1]
    assert got == max(ok)
    assert 60 < got < 100
    rec_high = true[true >= 40] * 1.0            # everything below 40 lost
    got = paper.agreement_edge(rec_high, true, 0.5, below=False)
    ok = [x for x in true if brute_count_distance(list(rec_high), list(true), x, np.inf)
          <= 1.3581 * math.sqrt(2 / (101 - x)) < 1]
    assert got == min(ok)
    assert 1 < got < 40
    assert paper.agreement_edge([], true, 100.5, below=True) is None
