"""granular-dos inversion library.

From measured complex resonance frequencies of a damped granular medium to the
damping parameter ξ, the undamped frequencies ω0 of every mode, the undamped
density of states and the deviation from proportional damping, following
Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015).

Conventions (docs/conventions.md): ω in rad/s with time dependence e^{-iωt}
(decaying modes have Im ω < 0); ξ in s. The one library call is
:func:`analyze`; the names below are the public API (a notebook's imports)::

    import invert
    modes = invert.read_modes("frequencies.csv")        # the CSV of docs/csv_contract.md
    result = invert.analyze(modes, seed=1)
    for name, ds in result.datasets.items():            # one per dataset (damping level)
        print(name, ds.xi.value, ds.xi.ci68)            # ξ in s, its 68 % interval
    result.dos                                          # the table of dos.csv (SI)

The layers, one way (docs/outputs.md lists the files): :mod:`invert.common` (imports
nothing else of the project) <- :mod:`invert.io`, :mod:`invert.modes`, :mod:`invert.xi`,
:mod:`invert.undamped`, :mod:`invert.deviation`, :mod:`invert.dos` <- :mod:`invert.analysis`
<- :mod:`invert.report`, :mod:`invert.figures` <- :mod:`invert.cli` (the commands).
"""

import importlib
from typing import Any

from invert.common.versions import __version__

#: Public name -> the module that defines it. The names are loaded on first use (PEP 562),
#: so that importing a light module of the package (``invert.common.units``, which the
#: simulator uses) does not import lmfit, scipy.stats and pandas through this file.
_PUBLIC: dict[str, str] = {
    "Analysis": "invert.analysis",
    "analyze": "invert.analysis",
    "classify": "invert.modes",
    "collapse": "invert.dos",
    "DatasetAnalysis": "invert.analysis",
    "delta_b": "invert.deviation",
    "delta_b_bounds": "invert.deviation",
    "Deviation": "invert.deviation",
    "deviation": "invert.deviation",
    "dos_histogram": "invert.dos",
    "fit_free_circle": "invert.xi",
    "fit_rayleigh": "invert.xi",
    "fit_xi_bootstrap": "invert.xi",
    "fit_xi_median": "invert.xi.heavy",
    "fit_xi_overdamped": "invert.xi.heavy",
    "fit_xi_robust": "invert.xi",
    "fit_xi_whole": "invert.xi.heavy",
    "fit_xi_wls": "invert.xi",
    "fixed_xi": "invert.analysis",
    "FreeCircleFit": "invert.xi",
    "InputError": "invert.common.errors",
    "InputWarning": "invert.common.errors",
    "modes_from_array": "invert.io",
    "modes_from_frame": "invert.io",
    "ModeSet": "invert.modes",
    "omega0_overdamped": "invert.undamped",
    "omega0_underdamped": "invert.undamped",
    "overdamped_branch": "invert.undamped",
    "proportional_verdict": "invert.xi",
    "RayleighFit": "invert.xi",
    "read_modes": "invert.io",
    "recommend": "invert.xi",
    "TrendFit": "invert.xi",
    "UsageError": "invert.common.errors",
    "Verdict": "invert.xi",
    "write_modes_csv": "invert.io",
    "xi_per_mode": "invert.xi",
    "xi_trend": "invert.xi",
    "XiEstimate": "invert.xi",
}

__all__ = [
    "Analysis",
    "DatasetAnalysis",
    "Deviation",
    "FreeCircleFit",
    "InputError",
    "InputWarning",
    "ModeSet",
    "RayleighFit",
    "TrendFit",
    "UsageError",
    "Verdict",
    "XiEstimate",
    "__version__",
    "analyze",
    "classify",
    "collapse",
    "delta_b",
    "delta_b_bounds",
    "deviation",
    "dos_histogram",
    "fit_free_circle",
    "fit_rayleigh",
    "fit_xi_bootstrap",
    "fit_xi_median",
    "fit_xi_overdamped",
    "fit_xi_robust",
    "fit_xi_whole",
    "fit_xi_wls",
    "fixed_xi",
    "modes_from_array",
    "modes_from_frame",
    "omega0_overdamped",
    "omega0_underdamped",
    "overdamped_branch",
    "proportional_verdict",
    "read_modes",
    "recommend",
    "write_modes_csv",
    "xi_per_mode",
    "xi_trend",
]


def __getattr__(name: str) -> Any:
    """The public names of :data:`_PUBLIC`, imported from their module on first use."""
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'invert' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
