"""Tests of :mod:`simulate.validation.heavy_damping` on synthetic modes whose answer is known
analytically.

* B = K (Eq. 8): every root is given exactly by Eq. 9 (underdamped on the
  circle of Eq. 11, overdamped pairs on the −Im axis, Eq. 24), so at the
  simulated ξ Eqs. 18 and 25 give back every ω0 to rounding: the best single ξ
  IS the simulated one, with KS 0; the oracle scan must find it from a grid
  that does not contain it.
* Roots each on the circle of its own ξ_n (Eq. 9 with ξ_n for ξ): the baseline
  must be the median of those ξ_n, and its DOS the one computed here with Eq. 25
  by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from invert import analysis as an
from invert.dos import ks_distance
from invert.modes import ModeSet
from simulate.validation import heavy_damping as hd


def eq9_roots(omega0: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The listed roots of Eq. 9 (4th-quadrant member of each underdamped pair, both
    overdamped roots) and which undamped mode each belongs to."""
    w0 = np.asarray(omega0, dtype=float)
    x = np.broadcast_to(np.asarray(xi, dtype=float), w0.shape)
    g = x * w0 / 2.0
    roots, owner = [], []
    for k, (w, gk, xk) in enumerate(zip(w0, g, x, strict=True)):
        if gk < 1.0:
            roots.append(w * np.sqrt(1.0 - gk * gk) - 0.5j * xk * w * w)
            owner.append(k)
        else:
            s = w * np.sqrt(gk * gk - 1.0)
            roots += [-1j * (xk * w * w / 2.0 - s), -1j * (xk * w * w / 2.0 + s)]
            owner += [k, k]
    return np.array(roots), np.array(owner)


@pytest.fixture(scope="module")
def proportional_level():
    rng = np.random.default_rng(7)
    xi = 2.0e-4                                     # s: 2/ξ = 1e4 rad/s
    w0 = np.sort(rng.uniform(1.0e3, 3.0e4, 300))
    w0 = w0[np.abs(xi * w0 / 2.0 - 1.0) > 0.02]     # no mode at critical damping
    roots, _ = eq9_roots(w0, xi)
    return ModeSet.from_omega(roots, dataset="L"), w0, xi


def test_proportional_oracle_is_the_simulated_xi_with_ks_zero(proportional_level):
    modes, w0, xi = proportional_level
    assert np.sum(w0 * xi > 2) > 50               # a heavy level: many modes overdamped
    ref = next(iter(an.analyze(modes, xi=xi, n_boot=0).datasets.values()))
    fast = hd.FixedXiOmega0.from_table(ref.table)
    # grid centred off the truth (1.37 ξ, a range that does not hit ξ) and no extra points
    res = hd.oracle_xi(fast, w0, 1.37 * xi, span=(0.3, 4.0), n_grid=25)
    assert res["xi"] == pytest.approx(xi, rel=1e-8)
    assert res["ks"] == 0.0 and res["xi_matters"] and not res["at_edge"]
    # and the fast path is analyze's single-ξ path
    w = np.sort(next(iter(an.analyze(modes, xi=res["xi"], n_boot=0).datasets.values()))
                .omega0())
    np.testing.assert_allclose(np.sort(fast(res["xi"])), w, rtol=1e-13)
    assert ks_distance(w, w0)[0] == 0.0


def test_proportional_level_every_method_exact(proportional_level):
    modes, w0, xi = proportional_level
    entry, omega0 = hd.measure_level(modes, w0, xi, n_boot=20, seed=1)
    names = [e for e in an.ESTIMATOR_CHOICES if e != "auto"]
    assert list(entry["estimators"]) == names
    for name in names:
        e = entry["estimators"][name]
        assert e["xi"] == pytest.approx(xi, rel=1e-8), name
        assert e["ks"] == 0.0 and e["l1"] == 0.0 and e["n_counted"] == w0.size
    assert entry["baseline"]["xi"] == pytest.approx(xi, rel=1e-12)
    assert entry["oracle"]["xi"] == pytest.approx(xi, rel=1e-8)
    assert entry["oracle"]["ks"] == 0.0 and entry["oracle_gap"] == 0.0
    assert entry["recommended"]["chosen"] in names
    assert set(omega0) == {*names, "recommended", "baseline", "oracle"}


def test_baseline_is_the_median_xi_n_and_its_dos_eq25_by_hand():
    rng = np.random.default_rng(3)
    w0 = np.sort(rng.uniform(2.0e3, 4.0e4, 400))
    xi_n = 1.5e-4 * rng.lognormal(0.0, 0.35, w0.size)   # each mode its own circle (Eq. 11)
    roots, owner = eq9_roots(w0, xi_n)
    ud = roots.real > 0
    # mirrors (3rd quadrant, −ω*) of a third of the underdamped roots, the least damped ones:
    # they must be left out of the median (else it would move down)
    pos = np.flatnonzero(ud)
    pick = pos[np.argsort(xi_n[owner[pos]])[: pos.size // 3]]
    omega = np.concatenate([roots, -np.conj(roots[pick])])
    partner = np.concatenate([np.full(roots.size, -1), pick])
    modes = ModeSet.from_omega(omega, dataset="L", partner=partner)
    want = float(np.median(xi_n[owner[ud]]))
    entry, _ = hd.measure_level(modes, w0, 1.5e-4, n_boot=0)
    b = entry["baseline"]
    assert b["xi"] == pytest.approx(want, rel=1e-12)
    assert b["n_xi_n"] == int(ud.sum())
    # the baseline's DOS: |ω| of the underdamped, Eq. 25 on the fast roots; both roots of
    # every pair are listed, so the larger half of the axis roots are the − branch (a −
    # root below 2/ξ takes Eq. 25's critical-damping limit ω0 = |ω|)
    a = np.sort(np.abs(roots[~ud]))
    fast = a[a.size - a.size // 2:]
    w_fast = np.where(want * fast >= 2.0, fast / np.sqrt(np.maximum(want * fast - 1.0, 1.0)),
                      fast)
    rec = np.concatenate([np.abs(roots[ud]), w_fast])
    assert b["n_counted"] == rec.size
    assert b["ks"] == pytest.approx(ks_distance(rec, w0)[0], abs=1e-15)
    # the oracle is never worse than the baseline or any estimate (all are single ξ)
    assert entry["oracle"]["ks"] <= b["ks"]
    for e in entry["estimators"].values():
        if "ks" in e:
            assert entry["oracle"]["ks"] <= e["ks"]


def test_one_row_per_estimator_and_a_failing_estimator_is_recorded(proportional_level,
                                                                   monkeypatch):
    modes, w0, xi = proportional_level
    monkeypatch.setattr(an, "ESTIMATOR_CHOICES", (*an.ESTIMATOR_CHOICES, "nonesuch"))
    two = ModeSet.from_omega(np.concatenate([modes.omega, modes.omega]),
                             dataset=np.repeat(["a", "b"], len(modes)))
    result = an.analyze(two, xi=xi, n_boot=0)
    h = hd.heavy_damping_measures(result, {"a": xi, "b": xi}, w0, n_boot=0)
    names = [e for e in an.ESTIMATOR_CHOICES if e != "auto"]
    assert h["estimators"] == names
    rows = hd.level_rows(h)
    for lv in ("a", "b"):
        r = rows[rows["dataset"] == lv]
        assert list(r["method"]) == [*names, "baseline", "oracle"]
        assert int(r["recommended"].sum()) == 1
    err = h["levels"][0]["estimators"]
    assert "n_boot > 0" in err["bootstrap"]["error"]      # n_boot 0: bootstrap cannot run
    assert "nonesuch" in err["nonesuch"]["error"]          # the analysis says it cannot run
    assert err["wls"]["ks"] == 0.0
    # two identical levels: they collapse exactly; every target holds
    assert h["collapse"]["recommended"]["ks"] == 0.0
    assert h["targets"]["all_pass"] is True
    assert h["targets"]["collapse"]["criterion"] == "absolute"
    blocks = hd.report_blocks(h)
    tables = [b for b in blocks if b[0] == "table"]
    assert len(tables[0][2]) == len(names) + 2            # estimators, baseline, oracle


def test_ks_statistic_is_ks_distances_statistic():
    rng = np.random.default_rng(5)
    for n, m in ((1, 1), (7, 300), (250, 251), (1000, 40)):
        a = rng.lognormal(8.0, 0.5, n)
        b = np.concatenate([rng.lognormal(8.1, 0.5, m - min(m, n // 2)),
                            a[: min(m, n // 2)] * (1 + 1e-12)])   # ties within rtol
        assert hd.ks_statistic(a, b) == pytest.approx(ks_distance(a, b)[0], abs=1e-15)
        assert hd.ks_statistic(a, b, rtol=0) == pytest.approx(ks_distance(a, b, rtol=0)[0],
                                                               abs=1e-15)


def test_a_recommendation_outside_the_measured_names_gets_its_own_row(proportional_level,
                                                                      monkeypatch):
    from invert import xi as circle

    modes, w0, xi = proportional_level
    monkeypatch.setattr(an, "ESTIMATOR_CHOICES", ("auto", "wls"))
    monkeypatch.setattr(circle, "recommend", lambda ests: "robust")
    result = an.analyze(modes, xi=xi, n_boot=0)
    h = hd.heavy_damping_measures(result, {result.modes.names[0]: xi}, w0, n_boot=0)
    assert h["levels"][0]["recommended"]["chosen"] == "robust"
    rows = hd.level_rows(h)
    assert list(rows["method"]) == ["auto (robust)", "wls", "baseline", "oracle"]
    assert list(rows["recommended"]) == [True, False, False, False]
    assert rows["oracle_gap"].iloc[0] == h["levels"][0]["oracle_gap"]
    md_rows = [b for b in hd.report_blocks(h) if b[0] == "table"][0][2]
    assert md_rows[0][0] == "auto → robust"


def test_targets_hand_cases():
    def level(name, rec, base, orc):
        return {"name": name, "recommended": {"ks": rec}, "baseline": {"ks": base},
                "oracle": {"ks": orc}, "oracle_gap": rec - orc}

    lv = [level("a", 0.05, 0.05, 0.045), level("b", 0.08, 0.07, 0.05)]
    t = hd.evaluate_targets(lv, {"recommended": {"ks": 0.14}, "oracle": {"ks": 0.13}})
    assert t["per_level"]["a"] == {"not_worse_than_baseline": True, "gap_ok": True}
    assert t["per_level"]["b"] == {"not_worse_than_baseline": False, "gap_ok": False}
    # the oracle cannot collapse below 0.10: within 0.02 of its 0.13 passes
    assert t["collapse"]["pass"] is True and t["collapse"]["limit"] == pytest.approx(0.15)
    assert "oracle" in t["collapse"]["criterion"]
    t = hd.evaluate_targets(lv, {"recommended": {"ks": 0.11}, "oracle": {"ks": 0.09}})
    assert t["collapse"] == {**t["collapse"], "pass": False, "criterion": "absolute"}
    assert t["all_pass"] is False
    t = hd.evaluate_targets(lv[:1], {"recommended": {"ks": 0.1}, "oracle": {"ks": 0.09}},
                            exact=[{"name": "a", "xi_rel_err": 2e-9,
                                    "omega0_max_rel_err": 3e-8}])
    assert t["per_level"]["a"]["exact"] is False and t["overall"]["exact"] is False
    assert t["collapse"]["pass"] is True


def test_small_eq22_packing_recommended_not_worse_than_baseline(tmp_path):
    """A 30-sphere packing under Eq. 22 damping at 2πξ = 0.0008, 0.8, 1.6 ms (the circle's
    WLS ξ for Eq. 25 gave KS 0.186 / 0.279 against the baseline's 0.140 / 0.233 at the two
    heavy levels; the overdamped-root ξ must not be worse than the baseline)."""
    import json

    from simulate.model.container import Container
    from simulate.packing.params import PackingParams
    from simulate.packing.settle import settle
    from simulate.validation import pipeline as validate

    pk = tmp_path / "packing"
    pk.mkdir()
    params = PackingParams(n_spheres=30, radius=4e-3, container=Container(0.024, 0.024), seed=1)
    settle(params, progress=False).write_files(pk)
    out = tmp_path / "run"
    assert validate.main([str(pk), "--xi", "0.0008", "0.8", "1.6", "--n-boot", "0",
                          "--no-figures", "--quiet", "--out", str(out)]) == 0
    h = json.loads((out / "validation.json").read_text())["heavy_damping"]
    assert h["levels"][-1]["oracle"]["scan"]["xi_matters"] is True
    for lv in h["levels"]:
        assert lv["recommended"]["ks"] <= lv["baseline"]["ks"] + 1e-12, lv["name"]
