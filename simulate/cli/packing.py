"""``granular-dos simulate packing``: settle frictionless Hertz spheres under gravity.

Builds the paper's Sec. III system (Eq. 19 contacts, gravity, rigid floor and
side walls, periodic y), settles it with :func:`simulate.packing.settle.settle` and
writes ``packing.npz``, ``packing.json``, ``side_view.png`` and
``profiles.png`` into ``--out`` (through a temporary folder and a rename).
With ``--container periodic``: a periodic cell (a cube unless ``--cell-aspect``)
without walls or gravity, compressed to ``--pressure`` by
:func:`simulate.packing.compress.compress` (docs/jamming.md); ``packing.npz``,
``packing.json``, ``cell_view.png`` (the contact network, seen along ``--view-axis``,
default z) and ``structure.png`` (g(r), P(z)).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from invert.cli.common import CommandFailed, parse_and_run
from invert.common.errors import ParameterError
from invert.common.output import check_out, interruptible, publish
from invert.common.versions import __version__
from simulate.cli.common import add_out_options, command_parser, finish_parser, progress_of
from simulate.limits import GRAVITY_RANGE, MAX_SIDE_RADII, MAX_SPHERES, RADIUS_RANGE, TOL_RANGE
from simulate.model.material import PRESETS
from simulate.packing.compress import compress
from simulate.packing.compress_params import (
    MAX_CELL_ASPECT_RATIO,
    PRESSURE_RANGE,
    SIZE_RATIO_RANGE,
    CompressionParams,
)
from simulate.packing.params import STANDARD_GRAVITY, PackingParams
from simulate.packing.result import Packing, shallow_bed_note
from simulate.packing.settle import NotConvergedError, settle
from simulate.plots.packing import profile_figure, side_view
from simulate.plots.periodic import periodic_figures

__all__ = ["COMMAND", "PROG", "get_parser", "main", "params_from_args", "run",
           "shallow_bed_note"]

PROG = "granular-dos simulate packing"


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos simulate packing``."""
    p = command_parser(
        PROG,
        "Settle N frictionless Hertz spheres under gravity in a box with rigid walls"
        " at x=0 and x=width, a rigid floor at z=0 and periodic y (length), to"
        " max_i |F_net,i| <= tol m_i g. All lengths in metres.",
        "example: granular-dos simulate packing --spheres 314 --radius 1e-3 --seed 1 "
        "--out packing314.",
        {1: "the packing did not settle to --tol (nothing written), or any other failure"})
    p.add_argument("--container", default="walls", choices=["walls", "periodic"],
                   help="walls: the box with rigid walls and floor under gravity (default);"
                        " periodic: a cell periodic in x, y and z (a cube unless --cell-aspect),"
                        " no walls, no gravity,"
                        " compressed isotropically to --pressure (bidisperse, 50:50 by"
                        " default)")
    p.add_argument("--pressure", type=float, default=None,
                   help=f"periodic only: target virial pressure in Pa, {PRESSURE_RANGE[0]:g}"
                        f" to {PRESSURE_RANGE[1]:g} (default 1e6)")
    p.add_argument("--size-ratio", type=float, default=None,
                   help="periodic only: diameter ratio of the large to the small spheres,"
                        f" {SIZE_RATIO_RANGE[0]:g} to {SIZE_RATIO_RANGE[1]:g} (default 1.4;"
                        " --radius is then the small radius)")
    p.add_argument("--small-fraction", type=float, default=None, metavar="F",
                   help="periodic only: number fraction of small spheres, 0 to 1 (default"
                        " 0.5: a 50:50 mix; round(F N) small, halves up)")
    p.add_argument("--cell-aspect", type=float, nargs=3, default=None,
                   metavar=("AX", "AY", "AZ"),
                   help="periodic only: proportions of the cell lengths L_x:L_y:L_z (default"
                        " 1 1 1, a cube; the volume is set by the compression; longest at"
                        f" most {MAX_CELL_ASPECT_RATIO:g} x the shortest)")
    p.add_argument("--view-axis", default=None, choices=["x", "y", "z"],
                   help="periodic only: the axis cell_view.png looks along (default z; the"
                        " plane is y-z seen along x, x-z along y, x-y along z)")
    p.add_argument("--spheres", type=int, default=314,
                   help=f"number of spheres N, 1 to {MAX_SPHERES} (default 314)")
    p.add_argument("--material", default="glass", choices=sorted(PRESETS),
                   help="grain material preset (default glass)")
    p.add_argument("--radius", type=float, default=1e-3,
                   help=f"mean radius in m, {RADIUS_RANGE[0]:g} to {RADIUS_RANGE[1]:g} "
                        "(default 1e-3); --width, --length, --height: 2 to "
                        f"{MAX_SIDE_RADII} mean radii")
    p.add_argument("--width", type=float, default=None,
                   help="distance between the walls in m (default 10 mean diameters)")
    p.add_argument("--length", type=float, default=None,
                   help="periodic length along y in m (default 10 mean diameters)")
    p.add_argument("--height", type=float, default=None,
                   help="depth of the cup in m, only checked against the spheres' volume")
    p.add_argument("--polydispersity", type=float, default=None,
                   help="relative standard deviation of the radii, 0 to 0.5 (uniform: < 0.577)"
                        " (default 0)")
    p.add_argument("--distribution", default=None, choices=["uniform", "lognormal"],
                   help="radius distribution when polydisperse (default uniform)")
    p.add_argument("--gravity", type=float, default=None,
                   help=f"g in m/s^2, {GRAVITY_RANGE[0]:g} to {GRAVITY_RANGE[1]:g} "
                        f"(default {STANDARD_GRAVITY})")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--placement", default=None, choices=["insertion", "deposition"],
                   help="walls only: start of the settling: insertion (a random sequential"
                        " insertion gas, deposited by damped MD; default) or deposition (a"
                        " hard-sphere bed from ballistic deposition with rolling, then FIRE;"
                        " experimental, no faster on average: benchmarks/README.md)")
    p.add_argument("--relaxation", default=None, choices=["fire", "slp"],
                   help="walls only: how the bed reaches its equilibrium before Newton: fire"
                        " (MD deposition and the FIRE stiffening ladder; default) or slp"
                        " (hard-sphere sequential linear programming, then Hertz overlaps"
                        " from its contact forces; experimental: benchmarks/README.md)")
    p.add_argument("--tol", type=float, default=None,
                   help=f"force tolerance in units of m_i g, {TOL_RANGE[0]:g} to "
                        f"{TOL_RANGE[1]:g} (default 1e-10); periodic: in units of the mean"
                        " contact force (default 1e-9)")
    add_out_options(p, reads_packing=False)
    return finish_parser(p)


#: options of one container kind only (option, attribute)
_WALLS_ONLY = (("--width", "width"), ("--length", "length"), ("--height", "height"),
               ("--polydispersity", "polydispersity"), ("--distribution", "distribution"),
               ("--gravity", "gravity"), ("--placement", "placement"),
               ("--relaxation", "relaxation"))
_PERIODIC_ONLY = (("--pressure", "pressure"), ("--size-ratio", "size_ratio"),
                  ("--small-fraction", "small_fraction"), ("--cell-aspect", "cell_aspect"))
#: options of the periodic kind's figures (not parameters of the packing)
_PERIODIC_FIGURE_ONLY = (("--view-axis", "view_axis"),)


def params_from_args(args: argparse.Namespace) -> PackingParams | CompressionParams:
    """The parameters of parsed arguments (raises ParameterError naming an option).

    ``--container walls`` gives :class:`PackingParams`, ``--container periodic``
    :class:`CompressionParams`; an option of the other kind is refused (never
    silently ignored).
    """
    periodic = getattr(args, "container", "walls") == "periodic"
    other = _WALLS_ONLY if periodic else _PERIODIC_ONLY
    figure_only = () if periodic else _PERIODIC_FIGURE_ONLY
    for option, attr in other + figure_only:
        if getattr(args, attr, None) is not None:
            kind = "walls" if periodic else "periodic"
            raise ParameterError(f"{option}: only with --container {kind}")
    # an option left unset (None) takes the library's default, stated once in from_options
    names = ["tol", *(attr for _, attr in _WALLS_ONLY + _PERIODIC_ONLY)]
    given = {a: getattr(args, a) for a in names if getattr(args, a, None) is not None}
    common = {"spheres": args.spheres, "material": args.material, "radius": args.radius,
              "seed": args.seed}
    if periodic:
        return CompressionParams.from_options(**common, **given)
    return PackingParams.from_options(**common, **given)


#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "simulate packing"


def run(args: argparse.Namespace) -> Packing:
    """Options -> parameters -> :func:`settle` (or :func:`compress`) -> the output folder.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`get_parser`.

    Returns
    -------
    Packing
        The settled (or compressed) packing, its files written into ``--out``.

    Raises
    ------
    invert.cli.common.CommandFailed
        Status 1 when the packing did not settle to ``--tol`` (its line written,
        nothing written into ``--out``).
    """
    params = params_from_args(args)
    out = Path(args.out)
    check_out(out, command=COMMAND, force=args.force)
    periodic = isinstance(params, CompressionParams)
    try:
        packing = (compress if periodic else settle)(params, progress=progress_of(args))
    except NotConvergedError as exc:
        sys.stderr.write(f"{PROG}: {exc}; nothing written\n")
        raise CommandFailed(1) from None

    def build(tmp: Path) -> None:
        packing.write_files(tmp)
        if periodic:
            periodic_figures(packing, tmp, view_axis=getattr(args, "view_axis", None) or "z")
            return
        side_view(packing, tmp / "side_view.png")
        profile_figure(packing, tmp / "profiles.png")

    publish(out, build, command=COMMAND, version=__version__, force=args.force)
    return packing


def _cell_text(per: dict) -> str:
    """'side L m' for a cube, 'L_x x L_y x L_z m' otherwise (packing.json's ``periodic``)."""
    lengths = per.get("lengths") or [per["side"]] * 3
    if len(set(lengths)) == 1:
        return f"side {lengths[0]:.6g} m"
    return " x ".join(f"{v:.6g}" for v in lengths) + " m"


def _report(args: argparse.Namespace, packing: Packing) -> int:
    """The note and the summary lines of a settled (or compressed) packing."""
    counts = packing.contact_counts()
    t = packing.timing["seconds"]
    if packing.periodic:
        if not args.quiet:
            per = packing.to_json_dict()["periodic"]
            sys.stdout.write(
                f"{packing.n} spheres compressed in a periodic cell of {_cell_text(per)}:"
                f" pressure {per['pressure_virial']:.6g} Pa (target {packing.params.pressure:g}),"
                f" packing fraction {per['packing_fraction']:.5f}, residual"
                f" {packing.residual:.2e} mean contact forces (tol {packing.params.tol:g}),"
                f" {counts['pairs']} contacts, Z = {counts['z_mean_nonrattler']:.4f} among"
                f" {packing.n - counts['rattlers']} non-rattlers, {counts['rattlers']} rattlers"
                f" (< 4 contacts), {t['total']:.1f} s\nwrote {args.out}/packing.npz,"
                " packing.json, cell_view.png, structure.png\n")
        return 0
    note = shallow_bed_note(packing)
    if note:
        sys.stderr.write(f"{PROG}: note: {note}\n")
    if not args.quiet:
        sys.stdout.write(
            f"{packing.n} spheres settled: residual {packing.residual:.2e} m g"
            f" (tol {packing.params.tol:g}), {counts['total']} contacts"
            f" ({counts['contacts_nonrattler']} among non-rattlers vs 3N = "
            f"{counts['isostatic_count']}), {counts['rattlers']} rattlers,"
            f" {t['total']:.1f} s\nwrote {args.out}/packing.npz, packing.json, side_view.png,"
            f" profiles.png\n")
    return 0


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (``sys.argv[1:]`` when None).

    Returns
    -------
    int
        0 on success, 2 on bad parameters, 1 if the packing did not converge or on any
        other failure (the one handler of :func:`invert.cli.common.guarded`).
    """
    return parse_and_run(PROG, get_parser(), argv, run, _report)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
