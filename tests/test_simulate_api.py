"""The curated public API of ``simulate`` (simulate/__init__.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

import simulate


def test_every_public_name_resolves_to_its_definition():
    for name in simulate.__all__:
        obj = getattr(simulate, name)
        assert obj is not None, name
        if callable(obj) and hasattr(obj, "__module__") and name != "__version__":
            assert obj.__module__.startswith("simulate."), (name, obj.__module__)
    assert {"settle", "PackingParams", "Packing", "load_packing", "build_spectrum",
            "SpectrumParams", "effective_mass", "stiffness_matrix", "damping_matrix",
            "undamped", "DampedSolver"} <= set(simulate.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        simulate.nothing  # noqa: B018


def test_import_simulate_is_light_and_sets_no_backend():
    code = ("import sys, simulate; "
            "heavy = [m for m in ('matplotlib', 'scipy', 'pandas', 'simulate.spectrum.build') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
