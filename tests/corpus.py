"""A generated corpus of bad, hostile and interrupted runs of every command (issue 15).

Nothing here is a stored file: :func:`cases` builds every case from a few
valid inputs and lists of mutations, so the corpus is reviewed as code.
``python tests/corpus.py`` prints the number of cases per category;
tests/test_corpus.py runs them (the kill cases are in tests/test_corpus.py too,
the long ones behind ``-m slow``).

A case is a command line, the input files it needs (bytes, or a packing made by
a function), and what must hold after the run: the exit status, for a failure
one stderr line with ``error:`` that names the file, row, column, key or option
(the needles), no traceback, no raw Python warning, no output folder, the
inputs untouched; for a hostile-but-valid input exit 0 and inert text.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Case:
    """One run of the corpus.

    Attributes
    ----------
    category : str
        For the counts.
    name : str
        Unique id.
    argv : list of str
        Arguments after ``granular-dos``; ``{pk}`` is the packing folder, ``{out}``
        the output folder.
    files : dict
        Relative path -> bytes, written before the run.
    packing : callable or None
        ``packing(folder)`` edits a copy of a good packing in ``folder`` ("pk").
    rc : int
        Expected exit status.
    needles : list of str
        Text the error line must contain (file, row, column, key, option).
    cwd : str
        Relative folder to run in.
    links : dict
        Relative path -> target of a symbolic link made before the run.
    """

    category: str
    name: str
    argv: list[str]
    files: dict[str, bytes] = field(default_factory=dict)
    packing: Callable[[Path], None] | None = None
    rc: int = 2
    needles: list[str] = field(default_factory=list)
    cwd: str = "."
    links: dict[str, str] = field(default_factory=dict)


# --------------------------------------------------------------------------- valid inputs

def _eq9(xi: float, w0: np.ndarray) -> np.ndarray:
    return np.sqrt(w0 ** 2 - (xi * w0 ** 2 / 2) ** 2) - 0.5j * xi * w0 ** 2


N_ROWS = 12
_W = _eq9(1e-4, np.linspace(1e3, 8e3, N_ROWS))
GOOD_ROWS = [[repr(float(z.real)), repr(float(z.imag))] for z in _W.tolist()]
FAST = ["--n-boot", "0", "--format", "json,csv", "-q"]


def csv_bytes(rows: list[list[str]], header: str = "re,im", pre: str = "# unit: rad/s\n",
              sep: str = ",") -> bytes:
    """A modes CSV from cells (rows of strings)."""
    return (pre + header + "\n" + "".join(sep.join(r) + "\n" for r in rows)).encode("utf-8")


GOOD = csv_bytes(GOOD_ROWS)


# --------------------------------------------------------------------------- categories

BAD_CELLS = {
    "text": "abc", "empty": "", "nan": "nan", "inf": "inf", "minus-inf": "-inf",
    "overflow": "1e400", "two-dots": "1.0.0", "hex": "0x10", "formula": "=1+1",
    "ansi": "\x1b[31m1", "complex": "1e5j", "double-sign": "--1", "spaces-inside": "1 0",
    "huge": "9" * 100_000 + "x", "percent": "5%", "nul": "1\x002", "unit-suffix": "100Hz",
}


def _cell_cases() -> list[Case]:
    out = []
    for label, bad in BAD_CELLS.items():
        for row in (1, 7, N_ROWS):
            for col, k in (("re", 0), ("im", 1)):
                rows = [list(r) for r in GOOD_ROWS]
                rows[row - 1][k] = bad
                out.append(Case("invert: bad cell", f"cell-{label}-r{row}-{col}",
                                ["invert", "in.csv", "--out", "{out}", *FAST],
                                files={"in.csv": csv_bytes(rows)},
                                needles=["in.csv", f"row {row}", f"column '{col}'"]))
    return out


def _structure_cases() -> list[Case]:
    g = "# unit: rad/s\n"
    body = "".join(",".join(r) + "\n" for r in GOOD_ROWS)
    specs = {
        "empty-file": (b"", []),
        "only-header": ((g + "re,im\n").encode(), []),
        "only-comments": (b"# a comment\n# another\n", []),
        "no-known-columns": ((g + "a,b\n1,2\n").encode(), ["column"]),
        "missing-im": ((g + "re\n" + "".join(r[0] + "\n" for r in GOOD_ROWS)).encode(),
                       ["im"]),
        "duplicate-columns": ((g + "re,re,im\n" + "".join(
            f"{r[0]},{r[0]},{r[1]}\n" for r in GOOD_ROWS)).encode(), ["re"]),
        "ragged-row": ((g + "re,im\n" + body + "1,2,3\n").encode(), ["line"]),
        "utf16": ((g + "re,im\n" + body).encode("utf-16"), []),
        "latin1-byte": ((g + "re,im\n" + body).encode() + b"\xff\xfe1,2\n", []),
        "binary": (bytes(range(256)) * 40, []),
        "no-newline-huge": (b"re,im" + b",1.0" * 300_000, ["line 1"]),
        "unknown-unit": (("# unit: furlongs\nre,im\n" + body).encode(), ["unit"]),
        "unknown-convention": (("# convention: sideways\nre,im\n" + body).encode(),
                               ["convention"]),
        "unit-twice": (("# unit: Hz\n# unit: kHz\nre,im\n" + body).encode(), ["line 2"]),
        "unknown-quantity": (("# quantity: z\nre,im\n" + body).encode(), ["quantity"]),
        "positive-im": ((g + "re,im\n" + "".join(
            f"{r[0]},{-float(r[1])!r}\n" for r in GOOD_ROWS)).encode(), []),
        "one-row": ((g + "re,im\n" + ",".join(GOOD_ROWS[0]) + "\n").encode(), []),
        "directory": (None, []),
    }
    out = []
    for name, (data, needles) in specs.items():
        files = {} if data is None else {"in.csv": data}
        if data is None:
            files = {"in.csv/x": b""}
        out.append(Case("invert: bad file", f"file-{name}",
                        ["invert", "in.csv", "--out", "{out}", *FAST], files=files,
                        needles=["in.csv", *needles]))
    out.append(Case("invert: bad file", "file-missing", ["invert", "nope.csv", "--out",
                                                          "{out}", *FAST],
                    needles=["nope.csv", "no such file"]))
    out.append(Case("invert: bad file", "file-given-twice",
                    ["invert", "in.csv", "in.csv", "--out", "{out}", *FAST],
                    files={"in.csv": GOOD}, needles=["given twice"]))
    return out


def _flag_cases() -> list[Case]:
    bad = [
        (["--bins", "0"], "--bins"), (["--bins", "1000000000"], "--bins"),
        (["--seed", "-1"], "--seed"), (["--xi", "abc"], "--xi"), (["--xi", "-1"], "--xi"),
        (["--xi", "0"], "--xi"), (["--xi", "1e999"], "--xi"),
        (["--xi", "1", "--xi-unit", "furlong"], "--xi-unit"),
        (["--format", "docx"], "--format"), (["--format", ","], "--format"),
        (["--n-boot", "-1"], "--n-boot"), (["--smear", "0"], "--smear"),
        (["--smear", "nan"], "--smear"), (["--bin-width", "-1"], "--bin-width"),
        (["--zero-rtol", "2"], "--zero-rtol"), (["--axis-rtol", "-1"], "--axis-rtol"),
        (["--axis-nsigma", "inf"], "--axis-nsigma"), (["--xi-err", "0.1"], "--xi-err"),
        (["--dataset", "nope"], "--dataset"), (["--unit", "parsec"], "unit"),
        (["--convention", "x"], "convention"), (["--estimator", "magic"], "--estimator"),
        (["--bins", "x"], "--bins"), (["--bin-width", "1e-30"], "--bin-width"),
    ]
    return [Case("invert: bad option", f"flag-{'-'.join(a).strip('-')}",
                 ["invert", "in.csv", "--out", "{out}", "--n-boot", "0", "-q", *a],
                 files={"in.csv": GOOD}, needles=[n]) for a, n in bad]


#: command -> argv before --out (the inputs it reads)
def _command_argv(command: str) -> list[str]:
    return {
        "invert": ["invert", "in.csv", *FAST],
        "simulate packing": ["simulate", "packing", "--spheres", "4", "--quiet"],
        "simulate spectrum": ["simulate", "spectrum", "{pk}", "--xi", "1e-5", "--no-progress",
                              "--no-figures"],
        "simulate effective-mass": ["simulate", "effective-mass", "{pk}", "--xi", "1e-5",
                                    "--freq", "0:5:5", "--no-progress", "--no-figure"],
        "validate": ["validate", "{pk}", "--xi", "0.01", "--quiet", "--no-figures"],
    }[command]


COMMANDS = ("invert", "simulate packing", "simulate spectrum", "simulate effective-mass",
            "validate")


def _out_cases() -> list[Case]:
    out = []
    mine = {"thesis.tex": b"\\documentclass{article}", "data/raw.bin": b"\x00\x01"}
    for cmd in COMMANDS:
        base = _command_argv(cmd)
        files = {"in.csv": GOOD}
        tag = cmd.replace(" ", "-")
        specs = [
            ("out-is-a-file", ["--out", "afile"], {"afile": b"x"}, ["afile", "not a folder"],
             "."),
            ("out-below-a-file", ["--out", "afile/sub"], {"afile": b"x"}, ["afile"], "."),
            ("out-dot-force", ["--out", ".", "--force"], mine,
             ["--out: folder .", "even with --force"], "."),
            ("out-parent-force", ["--out", "..", "--force"], {"work/x": b"1", **mine},
             ["--out: folder ..", "even with --force"], "work"),
            ("out-foreign-no-force", ["--out", "mine"], {f"mine/{k}": v for k, v in
                                                        mine.items()}, ["--force"], "."),
            ("out-dangling-link", ["--out", "link"], {}, ["symbolic link"], "."),
        ]
        if cmd != "simulate packing":
            specs.append(("out-holds-input", ["--out", "{inputdir}", "--force"], {},
                          ["even with --force"], "."))
        for name, extra, more, needles, cwd in specs:
            argv = [*base, *extra]
            if cwd != ".":
                argv = [a.replace("in.csv", "../in.csv") for a in argv]
            if name == "out-holds-input" and cmd == "invert":
                argv = [a.replace("in.csv", "inp/in.csv") for a in argv]
                more = {"inp/in.csv": GOOD}
            out.append(Case("output folder", f"{tag}-{name}", argv, files={**files, **more},
                            packing=_keep if "{pk}" in " ".join(base) else None,
                            needles=needles, cwd=cwd,
                            links={"link": "missing"} if name == "out-dangling-link" else {}))
    return out


def _keep(pk: Path) -> None:
    """A good packing, unchanged."""


# --------------------------------------------------------------------------- simulator files


def _npz_edit(key: str, fn):
    def edit(pk: Path) -> None:
        with np.load(pk / "packing.npz") as z:
            a = {k: z[k] for k in z.files}
        if fn is None:
            del a[key]
        else:
            a[key] = fn(a[key])
        (pk / "packing.npz").unlink()
        np.savez(pk / "packing.npz", **a)
    return edit


def _json_edit(fn):
    def edit(pk: Path) -> None:
        p = pk / "packing.json"
        p.write_text(fn(json.loads(p.read_text())))
    return edit


def _write(name: str, data: bytes):
    def edit(pk: Path) -> None:
        (pk / name).write_bytes(data)
    return edit


def _nan(x):
    x = np.array(x, dtype=float)
    x.flat[min(4, x.size - 1)] = np.nan
    return x


PACKING_EDITS: dict[str, tuple[Callable[[Path], None], list[str]]] = {
    "positions-2d": (_npz_edit("positions", lambda x: x[:, :2]), ["'positions'"]),
    "positions-nan": (_npz_edit("positions", _nan), ["'positions'"]),
    "positions-text": (_npz_edit("positions", lambda x: x.astype(str)), ["'positions'"]),
    "radii-zero": (_npz_edit("radii", lambda x: 0 * x), ["'radii'"]),
    "masses-inf": (_npz_edit("masses", lambda x: x + np.inf), ["'masses'"]),
    "masses-missing": (_npz_edit("masses", None), ["'masses'"]),
    "contact_i-float": (_npz_edit("contact_i", lambda x: x.astype(float)), ["'contact_i'"]),
    "contact_i-negative": (_npz_edit("contact_i", lambda x: x - 100), ["'contact_i'"]),
    "contact_j-self": (_npz_edit("contact_j", lambda x: np.zeros_like(x)), ["'contact_j'"]),
    "contact_normal-1d": (_npz_edit("contact_normal", lambda x: x[:, 0]), ["'contact_normal'"]),
    "stiffness-text": (_npz_edit("contact_stiffness", lambda x: x.astype(str)),
                       ["'contact_stiffness'"]),
    "force-complex": (_npz_edit("contact_force", lambda x: x + 0j), ["'contact_force'"]),
    "rattler-float": (_npz_edit("rattler", lambda x: x.astype(float)), ["'rattler'"]),
    "rattler-short": (_npz_edit("rattler", lambda x: x[:-1]), ["'rattler'"]),
    "npz-truncated": (lambda pk: (pk / "packing.npz").write_bytes(
        (pk / "packing.npz").read_bytes()[:500]), ["packing.npz"]),
    "npz-empty": (_write("packing.npz", b""), ["packing.npz"]),
    "npz-text": (_write("packing.npz", b"not a zip at all"), ["packing.npz"]),
    "json-list": (_write("packing.json", b"[1, 2, 3]"), ["packing.json"]),
    "json-broken": (_write("packing.json", b'{"schema": "granular-dos/packing/1",'),
                    ["packing.json"]),
    "json-empty": (_write("packing.json", b""), ["packing.json"]),
    "json-binary": (_write("packing.json", b"\xff\xfe\x00"), ["packing.json"]),
    "json-schema": (_json_edit(lambda d: json.dumps({**d, "schema": "x"})), ["'schema'"]),
    "json-n-text": (_json_edit(lambda d: json.dumps({**d, "n_spheres": "ten"})),
                    ["'n_spheres'"]),
    "json-n-mismatch": (_json_edit(lambda d: json.dumps({**d, "n_spheres": d["n_spheres"] + 1})),
                        ["n_spheres"]),
    "json-params-null": (_json_edit(lambda d: json.dumps({**d, "params": None})),
                         ["'params'"]),
    "json-params-empty": (_json_edit(lambda d: json.dumps({**d, "params": {}})),
                          ["'params'"]),
    "json-residual-text": (_json_edit(lambda d: json.dumps({**d, "residual": {
        "max_all": "low", "max_float64_positions": 0}})), ["residual.max_all"]),
    "json-deep": (_write("packing.json", b"[" * 100_000 + b"]" * 100_000), ["packing.json"]),
    "json-missing": (lambda pk: (pk / "packing.json").unlink(), ["packing.json"]),
}


def _packing_cases() -> list[Case]:
    out = []
    for cmd in ("simulate spectrum", "simulate effective-mass", "validate"):
        for name, (edit, needles) in PACKING_EDITS.items():
            out.append(Case("simulator files", f"{cmd.replace(' ', '-')}-{name}",
                            [*_command_argv(cmd), "--out", "{out}"], packing=edit,
                            needles=["packing.", *needles]))
    return out


# --------------------------------------------------------------------------- parameters


def _parameter_cases() -> list[Case]:
    pk = ["simulate", "packing", "--quiet"]
    sp = ["simulate", "spectrum", "{pk}", "--no-progress"]
    em = ["simulate", "effective-mass", "{pk}", "--no-progress"]
    va = ["validate", "--quiet"]
    specs = [
        (pk, ["--radius", "1e300"], "--radius"), (pk, ["--radius", "1e-300"], "--radius"),
        (pk, ["--radius", "inf"], "--radius"), (pk, ["--spheres", "1000000000000"], "--spheres"),
        (pk, ["--spheres", "0"], "--spheres"),
        (pk, ["--distribution", "lognormal", "--polydispersity", "1e6"], "--polydispersity"),
        (pk, ["--polydispersity", "-0.1"], "--polydispersity"),
        (pk, ["--gravity", "1e300"], "--gravity"), (pk, ["--gravity", "0"], "--gravity"),
        (pk, ["--width", "1e300"], "--width"), (pk, ["--length", "-1"], "--length"),
        (pk, ["--height", "1e-9"], "--height"), (pk, ["--tol", "1e-300"], "--tol"),
        (pk, ["--tol", "nan"], "--tol"), (pk, ["--seed", "-5"], "--seed"),
        (pk, ["--spheres", "ten"], "--spheres"), (pk, ["--material", "cheese"], "--material"),
        (va, ["--radius", "1e300"], "--radius"), (va, ["--xi", "1e300"], "--xi"),
        (va, ["--xi", "-1"], "--xi"), (va, ["--spheres", "1"], "--spheres"),
        (va, ["--n-boot", "-1"], "--n-boot"),
        (sp, ["--xi", "1e300"], "--xi"), (sp, ["--xi", "nan"], "--xi"),
        (sp, ["--xi", *["1e-6"] * 101], "--xi"), (sp, ["--xi", "1e-5", "--trajectories", "-1"],
                                                   "--trajectories"),
        (sp, ["--xi", "1e-5", "--xi-nc-modes", "x"], "--xi-nc-modes"),
        (em, ["--xi", "1e300", "--freq", "0:1:10"], "--xi"),
        (em, ["--xi", "1e-5", "--freq", "0:1:10000000000"], "--freq"),
        (em, ["--xi", "1e-5", "--freq", "0:1e300:10"], "--freq"),
        (em, ["--xi", "1e-5", "--freq", "5:1:10"], "--freq"),
        (em, ["--xi", "1e-5", "--freq", "a:b:c"], "--freq"),
        (em, ["--xi", "1e-5", "--freq", "0:1:10", "--lanczos-tol", "-1"], "--lanczos-tol"),
    ]
    out = []
    for k, (base, extra, option) in enumerate(specs):
        argv = [*base, *extra, "--out", "{out}"]
        out.append(Case("simulator parameters", f"param-{k}-{base[0]}-{option}", argv,
                        packing=_keep if "{pk}" in argv else None, needles=[option]))
    return out


# --------------------------------------------------------------------------- hostile text

HOSTILE_NAMES = {
    "script": "<script>alert(1)</script>", "img": "<img src=x onerror=alert(1)>",
    "md-link": "[x](javascript:alert(1))", "md-image": "![x](http://evil/x.png)",
    "formula": "=HYPERLINK(\"http://x\")", "dde": "@SUM(1)|cmd", "plus": "+1+cmd",
    "mathtext": "$\\undefined{x}$", "dollars": "$$ and $", "ansi": "\x1b[2J\x1b[31mred",
    "bidi": "abc\u202edcba", "pipe": "a|b|c", "backslash": "\\\\server\\share",
    "long": "n" * 300,
}


def _hostile_cases() -> list[Case]:
    out = []
    for name, text in HOSTILE_NAMES.items():
        w = _eq9(1.2e-4, np.linspace(1e3, 8e3, N_ROWS))
        cells = "".join(f"\"{text.replace(chr(34), chr(34) * 2)}\",{float(z.real)!r},"
                        f"{float(z.imag)!r}\n" for z in w.tolist())
        data = ("# unit: rad/s\ndataset,re,im\n" + cells).encode("utf-8")
        fmt = "json,csv,md,html" + (",png" if name in ("mathtext", "dollars", "ansi") else "")
        out.append(Case("hostile text", f"hostile-{name}",
                        ["invert", "in.csv", "--out", "{out}", "--n-boot", "0", "-q",
                         "--format", fmt], files={"in.csv": data}, rc=0))
    return out


def cases() -> list[Case]:
    """Every in-process case of the corpus."""
    return [*_cell_cases(), *_structure_cases(), *_flag_cases(), *_out_cases(),
            *_packing_cases(), *_parameter_cases(), *_hostile_cases()]


#: The kill cases: (command, signal name, moment) — run as subprocesses (test_corpus.py).
KILLS = [(cmd, sig, moment) for cmd in ("invert", "simulate packing", "simulate spectrum",
                                        "validate")
         for sig in ("SIGINT", "SIGTERM", "SIGKILL")
         for moment in ("early", "building")]


def counts() -> Counter:
    """Number of cases per category (the kill cases as "interrupted")."""
    c = Counter(x.category for x in cases())
    c["interrupted"] = len(KILLS)
    return c


if __name__ == "__main__":
    total = 0
    for k, v in sorted(counts().items()):
        sys.stdout.write(f"{v:5d}  {k}\n")
        total += v
    sys.stdout.write(f"{total:5d}  total\n")
