"""Columns: the names a measured-frequencies CSV may use (docs/csv_contract.md), and the
columns of the files ``granular-dos invert`` writes (``modes.csv``, ``dos.csv``;
docs/outputs.md), once.
"""

from __future__ import annotations

import re

# ---------------------------------------------------------------------------------------
# Columns
# ---------------------------------------------------------------------------------------

_BASE_ALIASES: dict[str, tuple[str, ...]] = {
    "re": ("re", "real"),
    "im": ("im", "imag"),
    "omega": ("omega", "ω"),
    "f_n": ("f_n", "fn", "f", "freq", "frequency"),
    "zeta": ("zeta", "ζ"),
    "q": ("q",),
    "s_re": ("s_re",),
    "s_im": ("s_im",),
}
#: Spellings of a 1σ column: ``<name><suffix>`` (lmfit writes ``_stderr``) or ``sigma_<name>``.
ERR_SUFFIXES = ("_err", "_stderr", "_sigma", "_unc", "_error", "_uncertainty", "_std")


def _err_aliases(role: str) -> tuple[str, ...]:
    names = _BASE_ALIASES[role]
    return tuple([n + sfx for sfx in ERR_SUFFIXES for n in names]
                 + [f"sigma_{n}" for n in names])


_ALIASES: dict[str, tuple[str, ...]] = {
    **_BASE_ALIASES,
    **{f"{role}_err": _err_aliases(role) for role in _BASE_ALIASES},
    "dataset": ("dataset",),
    "mode_id": ("mode_id",),
}
_FORMS: tuple[tuple[str, tuple[str, ...], tuple[str, ...]], ...] = (
    ("re/im", ("re", "im"), ("re_err", "im_err")),
    ("omega", ("omega",), ("re_err", "im_err", "omega_err")),
    ("f_n/zeta", ("f_n", "zeta"), ("f_n_err", "zeta_err")),
    ("f_n/Q", ("f_n", "q"), ("f_n_err", "q_err")),
    ("laplace", ("s_re", "s_im"), ("s_re_err", "s_im_err")),
)
_ERR_ROLES = ("re_err", "im_err", "omega_err", "f_n_err", "zeta_err", "q_err",
              "s_re_err", "s_im_err")


def _norm_name(name: object) -> str:
    return re.sub(r"\s+", "_", str(name).strip().lower())


_UNIT_IN_NAME = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


def _unit_hint(names: list) -> str:
    """' (...)' hint for an Excel ``sep=;`` line or a column named like ``Re [Hz]``, else ''."""
    if names and re.match(r"^\s*sep=.?\s*$", str(names[0]), re.IGNORECASE):
        return (f" (the first line {str(names[0])!r} is Excel's separator line: delete it; "
                "tab and semicolon separators are recognised without it)")
    known = {a for aliases in _ALIASES.values() for a in aliases}
    for name in names:
        mt = _UNIT_IN_NAME.match(str(name))
        if mt and _norm_name(mt.group(1)) in known:
            return (f" (column names carry no unit: rename {str(name)!r} to "
                    f"{_norm_name(mt.group(1))!r} and give the unit in a header line "
                    f"'# unit: {mt.group(2)}' or with --unit)")
    return ""



def _resolve_columns(names: list, err) -> tuple[str, dict[str, object]]:
    """The form and the column of each role (role -> original column name)."""
    normed = [_norm_name(n) for n in names]
    roles: dict[str, object] = {}
    for role, aliases in _ALIASES.items():
        hits = [names[i] for i, n in enumerate(normed) if n in aliases]
        if len(hits) > 1:
            raise err("ambiguous columns: " + ", ".join(repr(str(h)) for h in hits)
                      + f" all give {role!r}; keep one")
        if hits:
            roles[role] = hits[0]
    complete = [f for f in _FORMS if all(r in roles for r in f[1])]
    found = ", ".join(repr(str(n)) for n in names) or "none"
    if len(complete) > 1:
        forms = " and ".join("(" + ", ".join(str(roles[r]) for r in f[1]) + ")"
                             for f in complete)
        raise err(f"ambiguous columns: both {forms} give the modes; keep one form "
                  f"(columns found: {found})")
    if not complete:
        raise err("no columns giving the modes: need (re, im), omega, (f_n, zeta), "
                  f"(f_n, Q) or (s_re, s_im); columns found: {found}" + _unit_hint(names))
    form, _, errs = complete[0]
    for role in _ERR_ROLES:
        if role in roles and role not in errs:
            raise err(f"column {str(roles[role])!r} does not belong to the {form} form; "
                      f"its uncertainties are {', '.join(errs)}")
    if "omega_err" in roles and ("re_err" in roles or "im_err" in roles):
        raise err("ambiguous columns: omega_err and re_err/im_err both give σ; keep one")
    return form, roles


# --------------------------------------------------------------------------- written

#: Columns of modes.csv, in order (docs/outputs.md).
MODES_COLUMNS = ("dataset", "row", "mode_id", "re", "im", "class", "branch", "omega0",
                 "omega0_err", "delta_theta", "dB_nn", "dB_nn_err", "dB_nn_lo", "dB_nn_hi",
                 "mode_flags")
#: Columns of dos.csv, in order (docs/outputs.md).
DOS_COLUMNS = ("dataset", "part", "omega0_lo", "omega0_hi", "count", "density", "density_err",
               "density_lo", "density_hi")
#: The column of flag words of modes.csv was called ``flags`` before 0.2 (pandas'
#: ``DataFrame.flags`` shadowed it as an attribute); readers of old files rename it.
OLD_FLAGS_COLUMN = "flags"
