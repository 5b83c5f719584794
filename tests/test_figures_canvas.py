"""Every figure the project makes keeps every text inside its canvas (issue 14).

Each command that draws is run once on small inputs with ``Figure.savefig`` wrapped:
before a figure is written, :func:`invert.figures.clipped_texts` measures each text
artist with the renderer (matplotlib's ``get_window_extent``) against the canvas.
The inputs cover one dataset, many datasets (the paper's six levels), a handful of
poles with σ, and the simulator's packing, spectrum, effective-mass and validation
figures. (The animation's frames are drawn by a movie writer, not by savefig.)
"""

from __future__ import annotations

from pathlib import Path

import pytest
from matplotlib.figure import Figure

from invert.figures import clipped_texts

ROOT = Path(__file__).resolve().parents[1]
FEW = """# unit: kHz
mode_id,f_n,Q,f_n_stderr,Q_stderr
A,0.52,60,0.002,4
B,0.81,45,0.003,3
C,1.13,38,0.004,3
D,1.62,30,0.005,2
E,2.05,24,0.006,2
F,2.71,19,0.008,1.5
G,3.30,16,0.01,1.2
H,4.12,12,0.012,1
I,6.9,0.35,0.05,0.02
J,8.2,0.30,0.06,0.02
"""


@pytest.fixture()
def checked(monkeypatch):
    """Wrap Figure.savefig: record the clipped texts of every figure saved."""
    found: dict[str, list[str]] = {}
    orig = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        name = "<buffer>" if hasattr(fname, "write") else Path(str(fname)).name
        title = self._suptitle.get_text()[:40] if self._suptitle is not None else ""
        found[f"{len(found)}: {name} {title!r}"] = clipped_texts(self)
        return orig(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return found


def _assert_inside(found: dict[str, list[str]], at_least: int) -> None:
    assert len(found) >= at_least, sorted(found)
    bad = {k: v for k, v in found.items() if v}
    assert not bad, bad


def test_invert_figures_keep_their_texts_inside(tmp_path, checked):
    from invert.cli import invert as cli

    few = tmp_path / "few.csv"
    few.write_text(FEW)
    runs = [[few], [ROOT / "sample_data" / "spring_network.csv"],
            sorted((ROOT / "sample_data" / "paper").glob("frequencies_xi*.csv"))]
    for k, files in enumerate(runs):
        assert cli.main([*map(str, files), "--out", str(tmp_path / f"o{k}"), "--n-boot", "0",
                         "--format", "png", "-q"]) == 0
    _assert_inside(checked, 4 * len(runs))


def test_simulator_and_validation_figures_keep_their_texts_inside(tmp_path, checked):
    from simulate.cli import effective_mass as cli_effective_mass
    from simulate.cli import packing as cli_packing
    from simulate.cli import spectrum as cli_spectrum
    from simulate.validation import pipeline as validate

    pk = tmp_path / "pk"
    assert cli_packing.main(["--spheres", "14", "--radius", "1e-3", "--width", "0.005",
                             "--length", "0.005", "--seed", "1", "--out", str(pk), "-q"]) == 0
    assert cli_spectrum.main([str(pk), "--xi", "0.0008", "0.4", "--unit", "kHz", "--out",
                              str(tmp_path / "spec"), "-q", "--trajectories", "1"]) == 0
    assert cli_effective_mass.main([str(pk), "--xi", "0.008", "--freq", "0.1:60:120",
                                    "--out", str(tmp_path / "em"), "-q"]) == 0
    assert validate.main([str(pk), "--xi", "0.0008", "0.08", "0.4", "--n-boot", "0",
                          "--trajectories", "1", "--out", str(tmp_path / "val"), "-q"]) == 0
    # packing (2), spectrum (2), effective mass (2), validation (Figs. 1-6, truth, degradation)
    # packing (2), spectrum (2), effective mass (1), validation (Figs. 1-6, truth, degradation)
    _assert_inside(checked, 2 + 2 + 1 + 8)
