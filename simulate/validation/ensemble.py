"""Validation ensembles: K independent packings × the ξ list, with error bars over packings.

``granular-dos validate --packings K --seed S`` runs K independent validation
runs (:func:`simulate.validation.pipeline.run`: settle a packing of frictionless Hertz
spheres, Eqs. 19-20; K of Eq. 21 and B of Eq. 22; damped roots of Eq. 23 at each
ξ written to CSV; inversion by the circle of Eq. 11, Eqs. 18 and 25 for ω0,
Eq. 17 for ΔB̃_nn) and reports, per damping level, how the comparison with the
truth scatters over packings: bias and spread of ξ̂ (against the simulated ξ
and against the median of the true per-mode ξ_n = ξ B̃_nn/ω_n0², Eq. 6), the DOS
errors (KS, L1), the median |Δω0|/ω0 of Eqs. 18 and 25, the ΔB̃_nn correlation.

Seeds: member k (0-based, k < K) uses the seed

    int(numpy.random.SeedSequence(S).spawn(K)[k].generate_state(1, numpy.uint64)[0] >> 1)

(63 bits: fits int64 everywhere), for its packing and its bootstrap. Child k of
a SeedSequence does not depend on K, so a larger ensemble with the same S
extends a smaller one by new packings.

The members are independent tasks run through :mod:`simulate.validation.executor`
(serial, ``--workers`` local processes or a dask ``--scheduler``): one function,
:func:`run_member`, takes plain data, works in a temporary folder on whichever
machine runs it and returns plain data (its ``validation.json`` dict), so the
local and the distributed runs give the same ``ensemble.json`` numbers.
A member whose packing does not settle (:class:`simulate.packing.settle.NotConvergedError`)
is reported with its seed and message and left out of the statistics.

Output folder (built in a temporary folder beside ``--out``, then renamed)::

    ensemble.json  ensemble.md  ensemble.html  fig_ensemble.png
    members/packing_<k>/validation.json      (k = 0 … K−1, settled members)
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from invert.common.render import CSS_PLAIN as _CSS
from simulate.validation.report import get_path

SCHEMA = "granular-dos/ensemble/1"
SEED_RULE = ("member k (0-based) uses seed int(numpy.random.SeedSequence(seed).spawn(K)[k]"
             ".generate_state(1, numpy.uint64)[0] >> 1), for its packing and its bootstrap")


def _xi_ratio_minus_one(ds: Mapping[str, Any]) -> float | None:
    rec, true = get_path(ds, "xi", "recovered"), get_path(ds, "xi", "true")
    if rec is None or not true:
        return None
    return float(rec) / float(true) - 1.0


def _path(*keys: str) -> Callable[[Mapping[str, Any]], Any]:
    return lambda ds: get_path(ds, *keys)


#: name -> (what it is, how to read it from one dataset summary of validation.json);
#: all dimensionless. Metrics absent from every member (older validation.json) get n = 0.
METRICS: dict[str, tuple[str, Callable[[Mapping[str, Any]], Any]]] = {
    "xi_rel_err": ("ξ̂/ξ − 1 against the simulated ξ", _xi_ratio_minus_one),
    "xi_rel_err_vs_per_mode_median": (
        "ξ̂/median(ξ_n) − 1, ξ_n = ξ B̃_nn/ω_n0² over all true modes (Eq. 6)",
        _path("xi", "rel_err_vs_per_mode_median")),
    "xi_rel_err_vs_first_order": (
        "ξ̂/ξ_eff − 1, ξ_eff the estimator on the first-order roots (Eq. 6)",
        _path("xi", "rel_err_vs_first_order")),
    "dos_ks": ("KS distance, recovered vs true ω0 (total DOS)",
               _path("dos", "ks_total_vs_truth")),
    "dos_l1": ("L1 distance of the normalised ω0 histograms (total DOS; 0 same, 2 disjoint)",
               _path("dos", "l1_total_vs_truth")),
    "dos_ks_underdamped": ("KS distance, underdamped part", _path("dos", "ks_underdamped")),
    "dos_l1_underdamped": ("L1 distance, underdamped part", _path("dos", "l1_underdamped")),
    "dos_ks_overdamped": ("KS distance, overdamped part", _path("dos", "ks_overdamped")),
    "dos_l1_overdamped": ("L1 distance, overdamped part", _path("dos", "l1_overdamped")),
    "omega0_under_median_abs": ("median |Δω0|/ω0, underdamped modes (Eq. 18)",
                                _path("omega0", "underdamped", "matched", "median_abs")),
    "omega0_over_median_abs": ("median |Δω0|/ω0, overdamped modes (Eq. 25)",
                               _path("omega0", "overdamped", "matched", "median_abs")),
    "dB_pearson_at_xi_hat": ("Pearson r of deduced ΔB̃_nn (Eq. 17) vs the truth at ξ̂",
                             _path("dB_nn", "at_recovered_xi", "pearson")),
    "dB_rms_err_at_xi_hat": ("RMS of (ΔB̃ − ΔB̃_ref)/ω0² at ξ̂",
                             _path("dB_nn", "at_recovered_xi", "rms_err_rel")),
    "dB_fraction_true_inside_bounds": (
        "fraction of the true ΔB̃_nn (re-expressed at ξ̂) inside the Fig. 6 bounds",
        _path("dB_nn", "at_recovered_xi", "fraction_true_inside_bounds")),
    "n_underdamped": ("underdamped roots listed", _path("counts", "underdamped")),
    "n_overdamped": ("overdamped modes (− roots)", _path("counts", "overdamped_minus")),
    "n_true_modes": ("nonzero undamped modes of the packing", _path("counts", "true_modes")),
    "counted_minus_true": ("counted modes − true modes", _path("counts", "counted_minus_true")),
}


# --------------------------------------------------------------------------- pure helpers


def member_seeds(seed: int, k: int) -> list[int]:
    """The seeds of the K members of an ensemble (the rule in :data:`SEED_RULE`).

    Parameters
    ----------
    seed : int
        The ensemble's seed (``--seed``), ≥ 0.
    k : int
        Number of members K, ≥ 1.

    Returns
    -------
    list of int
        K seeds in [0, 2⁶³), member k's from child k of ``SeedSequence(seed)``.

    Raises
    ------
    ValueError
        If ``seed`` < 0 or ``k`` < 1 (or either is not an integer).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {seed!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"--packings must be an integer >= 1, got {k!r}")
    children = np.random.SeedSequence(int(seed)).spawn(int(k))
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]


def describe(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, spread and standard error of the finite values of one metric over members.

    Parameters
    ----------
    values : sequence of float or None
        One value per member (the metric's unit; None/NaN: not available).

    Returns
    -------
    dict
        ``n`` (finite values), ``mean``, ``std`` (sample, ddof = 1), ``sem``
        (std/√n, the error bar of the mean), ``min``, ``max``, ``median`` in the
        metric's unit, and ``values`` (the input, None where not finite). std
        and sem are None for n < 2; everything but ``n`` and ``values`` is None
        for n = 0.
    """
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]
    x = np.array([v for v in vals if v is not None], dtype=float)
    out: dict[str, Any] = {"n": int(x.size), "mean": None, "std": None, "sem": None,
                           "min": None, "max": None, "median": None, "values": vals}
    if x.size:
        out.update(mean=float(x.mean()), min=float(x.min()), max=float(x.max()),
                   median=float(np.median(x)))
    if x.size >= 2:
        std = float(x.std(ddof=1))
        out.update(std=std, sem=std / math.sqrt(x.size))
    return out


def ensemble_statistics(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per damping level, the statistics over members of every metric in :data:`METRICS`.

    Parameters
    ----------
    results : sequence of dict
        The ``validation.json`` dicts of the members that ran (same ξ list each).

    Returns
    -------
    dict
        ``n_members``; ``definitions`` (metric -> what it is; all dimensionless);
        ``levels``: one entry per simulated damping level, in increasing ξ, with
        ``name``, ``two_pi_xi_ms`` (ms), ``xi_true`` (s) and ``metrics``
        (metric -> :func:`describe` of its values over the members, in member order;
        None for a member that had to leave the level out of its inversion).

    Raises
    ------
    ValueError
        If there is no member or the members' damping levels differ.
    """
    if not results:
        raise ValueError("no member to compute ensemble statistics from")

    def simulated(r: Mapping[str, Any]) -> list[tuple[str, float]]:
        # every level a member simulated: the inverted ones and those it had to leave out
        levels = [(d["name"], float(d["xi"]["true"])) for d in r["datasets"]]
        levels += [(d["dataset"], float(d["two_pi_xi_ms"]) * 1e-3 / (2 * math.pi))
                   for d in r.get("skipped_levels") or []]
        return sorted(levels, key=lambda t: t[0])

    ref = simulated(results[0])
    for i, r in enumerate(results[1:], start=1):
        got = simulated(r)
        if [n for n, _ in got] != [n for n, _ in ref] or not np.allclose(
                [x for _, x in got], [x for _, x in ref], rtol=1e-12, atol=0.0):
            raise ValueError(f"member {i} has damping levels {got}, member 0 has {ref}")
    levels = []
    for name, xi_true in sorted(ref, key=lambda t: t[1]):
        # a member that could not invert this level (too few underdamped modes) counts as
        # missing (None) in every metric; "n" of each metric says how many members had it
        dsets = [next((d for d in r["datasets"] if d["name"] == name), None) for r in results]
        metrics = {m: describe([get(d) if d is not None else None for d in dsets])
                   for m, (_, get) in METRICS.items()}
        levels.append({"name": name, "two_pi_xi_ms": 2e3 * math.pi * xi_true,
                       "xi_true": xi_true, "metrics": metrics})
    return {"n_members": len(results),
            "definitions": {m: text for m, (text, _) in METRICS.items()},
            "units": "dimensionless (relative errors, distances, correlations, counts)",
            "levels": levels}


# --------------------------------------------------------------------------- arguments


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def add_ensemble_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the "ensembles" group (``--packings``, ``--workers``, ``--scheduler``) to a parser.

    Adding it twice is a no-op (the options are detected).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser of ``granular-dos validate``.
    """
    if "--packings" in parser._option_string_actions:
        return
    g = parser.add_argument_group(
        "ensembles", "K independent packings x the xi list, statistics over packings "
                     "(ensemble.json, ensemble.md, ensemble.html)")
    g.add_argument("--packings", type=_positive_int, default=1, metavar="K",
                   help="number of independent packings, member seeds spawned from --seed "
                        "(default 1: a single run)")
    g.add_argument("--workers", type=_positive_int, default=1, metavar="W",
                   help="local processes running the members (default 1: in this process)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the members on a dask.distributed scheduler, e.g. "
                        "tcp://host:8786 (needs the optional extra 'dist')")


# --------------------------------------------------------------------------- one member


def _replace_strings(obj: Any, old: str, new: str) -> Any:
    """``obj`` with ``old`` replaced by ``new`` in every string (dict keys and values)."""
    if isinstance(obj, str):
        return obj.replace(old, new)
    if isinstance(obj, dict):
        return {_replace_strings(k, old, new): _replace_strings(v, old, new)
                for k, v in obj.items()}
    if isinstance(obj, list):
        return [_replace_strings(v, old, new) for v in obj]
    return obj


def member_folder(k: int) -> str:
    """Folder of member k inside the ensemble's output folder (``members/packing_<k>``)."""
    return f"members/packing_{k}"


def run_member(task: Mapping[str, Any]) -> dict[str, Any]:
    """One member of an ensemble: a full validation run in a temporary folder, plain data back.

    Runs where the executor puts it (this process, a local process, a dask
    worker); nothing of it stays on that machine.

    Parameters
    ----------
    task : dict
        ``k`` (member index), ``seed`` (int), ``args`` (dict of the validate
        arguments, as ``vars(Namespace)``).

    Returns
    -------
    dict
        ``k``, ``seed``, ``status`` (``"ok"`` or ``"failed"``), ``seconds`` (wall
        time, s); with ``"ok"``: ``validation`` (the member's ``validation.json``
        dict, its worker-side folder named ``members/packing_<k>``); with
        ``"failed"``: ``error`` (exception type) and ``message``.

    Raises
    ------
    ValueError
        Bad parameters or files (not caught: the same for every member).
    """
    from simulate.packing.settle import NotConvergedError
    from simulate.validation import pipeline as validate

    k, seed = int(task["k"]), int(task["seed"])
    args = argparse.Namespace(**dict(task["args"]))
    args.seed = seed
    args.no_figures, args.quiet, args.force, args.trajectories = True, True, False, 0
    args.packings, args.workers, args.scheduler = 1, 1, None
    if hasattr(args, "paper"):
        args.paper = False  # the preset's values are in args already; no paper extras per member
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"granular-dos-member{k}-") as tmp:
        args.out = str(Path(tmp) / "validation")
        try:
            result = validate.run(args)
        except NotConvergedError as exc:
            return {"k": k, "seed": seed, "status": "failed", "error": type(exc).__name__,
                    "message": " ".join(str(exc).split()),
                    "seconds": time.perf_counter() - t0}
    result = _replace_strings(result, args.out, member_folder(k))
    return {"k": k, "seed": seed, "status": "ok", "validation": result,
            "seconds": time.perf_counter() - t0}


# --------------------------------------------------------------------------- the driver


def check_ensemble_args(args: argparse.Namespace) -> None:
    """Raise ValueError naming the first bad ensemble parameter (before any work)."""
    k = getattr(args, "packings", 1)
    w = getattr(args, "workers", 1)
    for flag, v in (("--packings", k), ("--workers", w)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{flag} must be an integer >= 1, got {v!r}")
    if k > 1 and args.packing is not None:
        raise ValueError(f"--packings {k} settles {k} packings of its own: it cannot be "
                         f"combined with PACKING_DIR {args.packing} (use --packings 1 to "
                         "validate one given packing)")
    if getattr(args, "scheduler", None) is not None and w != 1:
        raise ValueError(f"--workers {w} and --scheduler exclude each other "
                         "(the scheduler's workers run the members)")
    member_seeds(args.seed, k)


def run_ensemble(args: argparse.Namespace) -> dict:
    """Run K independent packings × ``args.xi`` and write the ensemble report into ``args.out``.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`simulate.validation.pipeline.get_parser` with :func:`add_ensemble_arguments`
        (``packings``, ``workers``, ``scheduler``; missing ones default to 1, 1, None).

    Returns
    -------
    dict
        The content of ``ensemble.json``.

    Raises
    ------
    ValueError
        Bad parameters (``--packings`` > 1 with a PACKING_DIR, an existing
        ``--out`` without ``--force``, ...), an unreachable scheduler, or a
        member's bad input (its index in the message).
    simulate.packing.settle.NotConvergedError
        No member's packing settled (nothing written).

    Warns
    -----
    UserWarning
        Some members did not settle (their seeds and messages; they are in
        ``ensemble.json`` under ``failed``), or members ran with other software
        versions (numpy, scipy, granular-dos) than the first (dask workers).
    """
    from simulate.packing.settle import NotConvergedError
    from simulate.validation import pipeline as validate
    from simulate.validation.executor import make_executor

    check_ensemble_args(args)
    validate.check_args(args)   # --out, --xi, --n-boot, ... exactly as a single run
    k_members = int(getattr(args, "packings", 1))
    workers = int(getattr(args, "workers", 1))
    scheduler = getattr(args, "scheduler", None)
    seeds = member_seeds(args.seed, k_members)
    t_start = time.perf_counter()
    plain = {key: value for key, value in vars(args).items()
             if key not in ("packings", "workers", "scheduler")}
    tasks = [{"k": k, "seed": s, "args": plain} for k, s in enumerate(seeds)]
    with make_executor(workers, scheduler) as ex:
        backend = {"kind": ex.backend, "workers": workers, "scheduler": scheduler}
        outcomes = ex.map(run_member, tasks, desc="packings", progress=validate._progress(args))
    wall = time.perf_counter() - t_start

    ok = [o for o in outcomes if o["status"] == "ok"]
    failed = [{"k": o["k"], "seed": o["seed"], "error": o["error"], "message": o["message"]}
              for o in outcomes if o["status"] != "ok"]
    if not ok:
        raise NotConvergedError(
            f"none of the {k_members} packings settled: "
            + "; ".join(f"member {f['k']} (seed {f['seed']}): {f['message']}" for f in failed))
    if failed:
        warnings.warn(f"{len(failed)} of {k_members} packings did not settle and are left out "
                      "of the ensemble statistics: " + "; ".join(
                          f"member {f['k']} (seed {f['seed']}): {f['message']}" for f in failed),
                      UserWarning, stacklevel=2)
    from invert.common.jsonio import jsonable

    stats = ensemble_statistics([o["validation"] for o in ok])
    stats["members"] = [o["k"] for o in ok]
    members = []
    for o in outcomes:
        entry: dict[str, Any] = {"k": o["k"], "seed": o["seed"], "status": o["status"]}
        if o["status"] == "ok":
            v = o["validation"]
            entry.update(file=f"{member_folder(o['k'])}/validation.json",
                         n_spheres=get_path(v, "setup", "packing", "n_spheres"),
                         software=v.get("software"),
                         truth=v.get("truth"), datasets=v.get("datasets"),
                         collapse=v.get("collapse"))
        else:
            entry.update(error=o["error"], message=o["message"])
        members.append(entry)
    first = ok[0]["validation"]
    software = [o["validation"].get("software") for o in ok]
    mixed = [o["k"] for o, sw in zip(ok, software, strict=True) if sw != software[0]]
    if mixed:
        warnings.warn(f"members {mixed} ran with other software versions than member "
                      f"{ok[0]['k']} ({software[0]}): see members[].software in ensemble.json",
                      UserWarning, stacklevel=2)
    setup = dict(first.get("setup") or {})
    setup.pop("packing", None)
    setup.pop("inputs", None)
    setup.update(seed=args.seed, n_spheres=getattr(args, "spheres", None),
                 paper_preset=bool(getattr(args, "paper", False)))
    result = jsonable({
        "schema": SCHEMA,
        "software": first.get("software"),
        "software_mixed_members": mixed,
        "setup": {**setup, "packings": k_members, "seed_rule": SEED_RULE,
                  "member_seeds": seeds, "executor": backend},
        "members": members,
        "failed": failed,
        "statistics": stats,
        "units": {"xi": "s", "two_pi_xi_ms": "ms", "metrics": stats["units"]},
        "files": {"markdown": "ensemble.md", "html": "ensemble.html",
                  "figure": "fig_ensemble.png",
                  "members": [f"{member_folder(o['k'])}/validation.json" for o in ok]},
        "timing_s": {"members": {str(o["k"]): o["seconds"] for o in outcomes},
                     "members_wall": wall},
    })
    _write(args, result, ok, t_start)
    return result


def _write(args: argparse.Namespace, result: dict, ok: list[dict], t_start: float) -> None:
    """Build the output folder beside ``args.out`` and rename it into place."""
    import simulate
    from invert.common.files import write_bytes, write_text
    from invert.common.output import publish
    from simulate.plots.ensemble import ensemble_figure
    from simulate.validation.pipeline import COMMAND, protected_inputs

    def build(tmp: Path) -> None:
        for o in ok:
            folder = tmp / member_folder(o["k"])
            folder.mkdir(parents=True)
            write_text(folder / "validation.json",
                       json.dumps(o["validation"], indent=1, allow_nan=False) + "\n")
        fig_path = tmp / "fig_ensemble.png"
        ensemble_figure(result, fig_path)
        png = fig_path.read_bytes()
        result["timing_s"]["total"] = time.perf_counter() - t_start
        write_text(tmp / "ensemble.json", json.dumps(result, indent=1, allow_nan=False) + "\n")
        write_text(tmp / "ensemble.md", render_markdown(result))
        write_bytes(tmp / "ensemble.html", render_html(result, png).encode("utf-8"))

    # checked again (the folder may have appeared while the members ran)
    publish(args.out, build, command=COMMAND, version=simulate.__version__, force=args.force,
            protect=protected_inputs(args))


# --------------------------------------------------------------------------- reports

#: metrics shown in the reports' tables (all are in ensemble.json)
SHOWN = ("xi_rel_err", "xi_rel_err_vs_per_mode_median", "xi_rel_err_vs_first_order", "dos_ks",
         "dos_l1", "omega0_under_median_abs", "omega0_over_median_abs", "dB_pearson_at_xi_hat",
         "dB_rms_err_at_xi_hat", "n_underdamped", "n_overdamped", "counted_minus_true")


def _fmt(x: Any, digits: int = 3) -> str:
    from invert.common.render import fmt

    return fmt(x, digits)


def _intro(result: Mapping[str, Any]) -> list[str]:
    s = result["setup"]
    st = result["statistics"]
    ex = s["executor"]
    where = {"serial": "in one process", "processes": f"in {ex['workers']} local processes",
             "dask": f"on the dask scheduler {ex['scheduler']}"}.get(ex["kind"], ex["kind"])
    damping = ("Eq. 22 (every contact damped with the mean stiffness)"
               if s.get("damping") == "eq22" else "proportional, B = K (Eq. 8)")
    return [
        f"{s['packings']} independent packings of {s.get('n_spheres')} spheres (seed "
        f"{s['seed']}; {SEED_RULE}), run {where}; damping {damping}; "
        f"{st['n_members']} members settled and enter the statistics, "
        f"{len(result['failed'])} failed.",
        "Per damping level and metric: mean ± standard error of the mean (sem = std/√n, the "
        "error bar), sample standard deviation (ddof = 1, the spread over packings), min and "
        "max over the members. ξ̂/ξ − 1 is the bias against the simulated ξ; with Eq. 22 "
        "damping the circle sees per-mode ξ_n = ξ B̃_nn/ω_n0² (Eq. 6), so ξ̂/median(ξ_n) − 1 "
        "is the bias against the true per-mode values.",
    ]


def _member_rows(result: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["member", "seed", "status", "spheres", "true modes", "note"]
    rows = []
    for m in result["members"]:
        if m["status"] == "ok":
            rows.append([str(m["k"]), str(m["seed"]), "ok", str(m.get("n_spheres")),
                         str(get_path(m, "truth", "n_modes")), m["file"]])
        else:
            rows.append([str(m["k"]), str(m["seed"]), "FAILED", "–", "–",
                         f"{m['error']}: {m['message']}"])
    return header, rows


def _level_rows(level: Mapping[str, Any], definitions: Mapping[str, str]
                ) -> tuple[list[str], list[list[str]]]:
    header = ["metric", "mean ± sem", "std", "min", "max", "n"]
    rows = []
    for name in SHOWN:
        d = level["metrics"].get(name)
        if not d or d["n"] == 0:
            continue
        pm = _fmt(d["mean"]) + ("" if d["sem"] is None else f" ± {_fmt(d['sem'], 2)}")
        rows.append([definitions.get(name, name), pm, _fmt(d["std"], 2), _fmt(d["min"]),
                     _fmt(d["max"]), str(d["n"])])
    return header, rows


def render_markdown(result: Mapping[str, Any]) -> str:
    """``ensemble.md``: the ensemble's numbers as tables for people.

    Parameters
    ----------
    result : dict
        The content of ``ensemble.json`` (ξ in s, 2πξ in ms, metrics dimensionless).

    Returns
    -------
    str
        Markdown text.
    """
    from invert.common.render import md_table as _md_table

    out = ["# Validation ensemble: K packings × the ξ list", ""]
    for p in _intro(result):
        out += [p, ""]
    out += ["## Members", "", _md_table(*_member_rows(result)), ""]
    defs = result["statistics"]["definitions"]
    for lev in result["statistics"]["levels"]:
        out += [f"## 2πξ = {lev['two_pi_xi_ms']:.4g} ms ({lev['name']}, ξ = "
                f"{lev['xi_true']:.4g} s)", "", _md_table(*_level_rows(lev, defs)), ""]
    out += ["## Figure", "", f"![fig_ensemble]({result['files']['figure']})", ""]
    return "\n".join(out)


def render_html(result: Mapping[str, Any], png: bytes) -> str:
    """``ensemble.html``: one self-contained page (the figure embedded as a data URI).

    Parameters
    ----------
    result : dict
        The content of ``ensemble.json``.
    png : bytes
        ``fig_ensemble.png``.

    Returns
    -------
    str
        HTML text.
    """
    import base64
    import html

    from invert.common.render import html_table as _html_table

    esc = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>granular-dos validation ensemble</title>", f"<style>{_CSS}</style>",
             "</head><body>", "<h1>Validation ensemble: K packings × the ξ list</h1>"]
    parts += [f"<p>{esc(p)}</p>" for p in _intro(result)]
    if result["failed"]:
        parts.append('<p class="bad">Failed members (left out of the statistics): '
                     + esc("; ".join(f"{f['k']} (seed {f['seed']}): {f['message']}"
                                     for f in result["failed"])) + "</p>")
    parts += ["<h2>Members</h2>", _html_table(*_member_rows(result))]
    defs = result["statistics"]["definitions"]
    for lev in result["statistics"]["levels"]:
        parts += [f"<h2>2πξ = {lev['two_pi_xi_ms']:.4g} ms ({esc(lev['name'])}, ξ = "
                  f"{lev['xi_true']:.4g} s)</h2>", _html_table(*_level_rows(lev, defs))]
    b64 = base64.b64encode(png).decode("ascii")
    parts += ["<h2>Figure</h2>",
              f'<figure><img alt="fig_ensemble" src="data:image/png;base64,{b64}">'
              "<figcaption>Ensemble statistics against 2πξ: member values (dots), mean ± "
              "standard error of the mean (error bars).</figcaption></figure>",
              "</body></html>"]
    return "\n".join(parts) + "\n"
