"""--joint: the joint DOS of several levels and the collapse test of Fig. 4."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from invert.analysis import analyze
from invert.cli import invert as cli
from invert.modes import ModeSet


def _levels(w0, xis):
    """B = K roots (Eq. 9, Eq. 24) of one medium at several ξ, as one ModeSet."""
    omega, label = [], []
    for k, xi in enumerate(xis):
        u = xi * w0 / 2
        ud = u < 1
        r = w0[~ud] * np.sqrt(u[~ud] ** 2 - 1)
        w = np.concatenate([w0[ud] * np.sqrt(1 - u[ud] ** 2) - 0.5j * xi * w0[ud] ** 2,
                            -1j * (xi * w0[~ud] ** 2 / 2 - r), -1j * (xi * w0[~ud] ** 2 / 2 + r)])
        omega.append(w)
        label += [f"L{k}"] * w.size
    return ModeSet.from_omega(np.concatenate(omega), dataset=np.array(label))


def test_levels_of_one_medium_collapse_and_the_joint_dos_is_their_mean():
    rng = np.random.default_rng(4)
    w0 = rng.uniform(1.0, 50.0, 150)
    modes = _levels(w0, [1e-4, 0.02, 0.08, 0.3])       # all underdamped ... most overdamped
    res = analyze(modes, n_boot=0, n_band=0, joint=True)
    j = res.joint
    assert j["collapse"] and j["ks_max"] == pytest.approx(0.0, abs=1e-12)
    assert len(j["pairs"]) == 6
    dos = res.dos
    per = dos[dos.dataset != j["label"]]
    mean = per.groupby(["part", "omega0_lo"], sort=False)["count"].mean()
    got = dos[dos.dataset == j["label"]].set_index(["part", "omega0_lo"])["count"]
    pd.testing.assert_series_equal(got.sort_index(), mean.sort_index(), check_names=False)
    assert dos.loc[(dos.dataset == j["label"]) & (dos.part == "total"), "count"].sum() == \
        pytest.approx(w0.size)


def test_two_media_do_not_collapse():
    rng = np.random.default_rng(5)
    a = _levels(rng.uniform(1.0, 50.0, 300), [0.001])
    b = _levels(rng.uniform(1.0, 25.0, 300), [0.001])
    both = ModeSet.from_omega(np.concatenate([a.omega, b.omega]),
                              dataset=np.array(["A"] * len(a) + ["B"] * len(b)))
    j = analyze(both, n_boot=0, n_band=0, joint=True).joint
    assert not j["collapse"] and j["ks_max"] > 0.3
    assert "do not collapse" in j["verdict"]


def test_cli_joint_writes_the_collapse_figure_and_joint_rows(tmp_path, capsys):
    rng = np.random.default_rng(6)
    modes = _levels(rng.uniform(1.0, 50.0, 80), [1e-3, 0.1])
    path = tmp_path / "levels.csv"
    pd.DataFrame({"dataset": modes.dataset, "re": modes.omega.real,
                  "im": modes.omega.imag}).to_csv(path, index=False)
    out = tmp_path / "out"
    rc = cli.main([str(path), "--unit", "rad/s", "--quantity", "omega", "--n-boot", "0",
                   "--joint", "--out", str(out)])
    assert rc == 0
    assert (out / "collapse.png").stat().st_size > 0
    dos = pd.read_csv(out / "dos.csv")
    assert set(dos.dataset) == {"L0", "L1", "joint"}
    assert "Levels inverted together (2)" in capsys.readouterr().out
