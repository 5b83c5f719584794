"""Crafted simulator files (packing.npz, packing.json, K.npz) are refused with one line.

Issue 15 measured on the code before :mod:`simulate.files`: positions of the
wrong shape, NaN positions, float contact indices and wrong-dtype rattler flags
were accepted (exit 0); missing keys, a truncated zip, a JSON list, a string
stiffness and a huge declared array gave exit 1 with a traceback. Each case
below checks exit 2, one stderr line naming the file and the key, no traceback,
no output folder, the input untouched.
"""

from __future__ import annotations

import io
import json
import pathlib
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from simulate.files import SimulatorFileError, npz_headers, read_matrix_npz


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    from simulate.cli.packing import main

    out = tmp_path_factory.mktemp("good") / "packing"
    assert main(["--spheres", "10", "--radius", "1e-3", "--width", "0.005", "--length",
                 "0.005", "--seed", "1", "--quiet", "--out", str(out)]) == 0
    return out


def _arrays(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "packing.npz") as z:
        return {k: z[k] for k in z.files}


def _copy(good: Path, tmp_path: Path) -> Path:
    pk = tmp_path / "pk"
    shutil.copytree(good, pk)
    return pk


def _save(pk: Path, arrays: dict[str, np.ndarray]) -> None:
    (pk / "packing.npz").unlink()
    np.savez(pk / "packing.npz", **arrays)


def _edit_npz(key: str, fn):
    def edit(pk: Path) -> None:
        a = _arrays(pk)
        if fn is None:
            del a[key]
        else:
            a[key] = fn(a[key])
        _save(pk, a)
    return edit


def _nan_at_3(x):
    x = x.copy()
    x[3, 1] = np.nan
    return x


def _edit_json(fn):
    def edit(pk: Path) -> None:
        p = pk / "packing.json"
        p.write_text(fn(json.loads(p.read_text())))
    return edit


def _truncate(pk: Path) -> None:
    p = pk / "packing.npz"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _huge_header(pk: Path) -> None:
    # a member whose header declares 10^12 float64 (8 TB) over a few bytes of data
    a = _arrays(pk)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                               "shape": (10 ** 12,)})
    (pk / "packing.npz").unlink()
    with zipfile.ZipFile(pk / "packing.npz", "w") as zf:
        for k, v in a.items():
            if k != "radii":
                b = io.BytesIO()
                np.save(b, v)
                zf.writestr(f"{k}.npy", b.getvalue())
        zf.writestr("radii.npy", buf.getvalue() + b"\0" * 64)


def _dict(d, **kw):
    return json.dumps({**d, **kw})


CASES = {
    # name: (edit, key the message must name)
    "positions wrong shape": (_edit_npz("positions", lambda x: x[:, :2]), "positions"),
    "positions NaN": (_edit_npz("positions", _nan_at_3), "positions"),
    "radii negative": (_edit_npz("radii", lambda x: -x), "radii"),
    "contact_i float": (_edit_npz("contact_i", lambda x: x.astype(float)), "contact_i"),
    "contact_i out of range": (_edit_npz("contact_i", lambda x: x + 1000), "contact_i"),
    "contact_j bad wall code": (_edit_npz("contact_j", lambda x: np.where(x < 0, -9, x)),
                                "contact_j"),
    "rattler as float": (_edit_npz("rattler", lambda x: x.astype(float)), "rattler"),
    "stiffness as text": (_edit_npz("contact_stiffness", lambda x: x.astype(str)),
                          "contact_stiffness"),
    "masses missing": (_edit_npz("masses", None), "masses"),
    "more spheres than json": (_edit_npz("masses", lambda x: np.r_[x, x]), "masses"),
    "truncated zip": (_truncate, None),
    "huge declared array": (_huge_header, "radii"),
    "json list": (lambda pk: (pk / "packing.json").write_text("[1, 2]"), None),
    "json not json": (lambda pk: (pk / "packing.json").write_text("{\"schema\": "), None),
    "json wrong schema": (_edit_json(lambda d: _dict(d, schema="other/9")), "schema"),
    "json n_spheres text": (_edit_json(lambda d: _dict(d, n_spheres="ten")), "n_spheres"),
    "json converged missing": (_edit_json(lambda d: json.dumps(
        {k: v for k, v in d.items() if k != "converged"})), "converged"),
    "json params broken": (_edit_json(lambda d: _dict(d, params={"n_spheres": 10})),
                           "params"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_a_crafted_packing_is_refused_by_spectrum(good, tmp_path, capsys, name):
    from simulate.cli.spectrum import main

    edit, key = CASES[name]
    pk = _copy(good, tmp_path)
    edit(pk)
    before = {p.name: p.read_bytes() for p in pk.iterdir()}
    rc = main([str(pk), "--xi", "1e-5", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("granular-dos simulate spectrum: error: ") and err.count("\n") == 1
    assert "Traceback" not in err and len(err) < 400
    assert str(pk / "packing.") in err                     # names the file
    if key is not None:
        assert f"key {key!r}" in err, err
    assert not (tmp_path / "o").exists()
    assert {p.name: p.read_bytes() for p in pk.iterdir()} == before


@pytest.mark.parametrize("command", ["effective-mass", "validate"])
def test_every_reader_refuses_the_same_way(good, tmp_path, capsys, command):
    from invert.cli.dispatcher import main

    pk = _copy(good, tmp_path)
    _edit_npz("contact_i", lambda x: x.astype(float))(pk)
    argv = (["simulate", "effective-mass", str(pk), "--xi", "1e-5", "--freq", "0:5:5",
             "--no-progress"] if command == "effective-mass"
            else ["validate", str(pk), "--xi", "0.01", "--quiet"])
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "key 'contact_i'" in err and "packing.npz" in err
    assert not (tmp_path / "o").exists()


class _Evil:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.path),))


def test_object_arrays_are_never_unpickled(good, tmp_path, capsys):
    from simulate.cli.spectrum import main

    pk = _copy(good, tmp_path)
    pwned = tmp_path / "pwned"
    a = _arrays(pk)
    a["radii"] = np.array([_Evil(str(pwned))] * a["radii"].size, dtype=object)
    _save(pk, a)
    rc = main([str(pk), "--xi", "1e-5", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "key 'radii'" in err and "never read" in err
    assert not pwned.exists()


def test_declared_sizes_are_bounded_before_reading(tmp_path):
    p = tmp_path / "big.npz"
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        b = io.BytesIO()
        np.save(b, np.zeros(2_000_000))          # 16 MB of zeros, a few kB compressed
        zf.writestr("x.npy", b.getvalue())
    assert p.stat().st_size < 100_000
    with pytest.raises(SimulatorFileError, match="declares 16000128 bytes of arrays"):
        npz_headers(p, max_bytes=10 ** 6)


def _csr_npz(path: Path, **override) -> None:
    import scipy.sparse as sp

    m = sp.csr_array(np.arange(1, 37, dtype=float).reshape(6, 6))
    arrays = {"format": np.array(b"csr"), "shape": np.array(m.shape), "data": m.data,
              "indices": m.indices, "indptr": m.indptr}
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})


@pytest.mark.parametrize("override, key", [
    ({"indices": np.full(36, 7, dtype=np.int32)}, "indices"),
    ({"indptr": np.array([0, 6, 3, 18, 24, 30, 36], dtype=np.int32)}, "indptr"),
    ({"data": np.full(36, np.inf)}, "data"),
    ({"data": np.ones(36, dtype=complex)}, "data"),
    ({"shape": np.array([6, 9])}, "shape"),
    ({"format": np.array(b"dok")}, "format"),
    ({"indptr": None}, "indptr"),
])
def test_crafted_matrices_are_refused_naming_the_key(tmp_path, override, key):
    from simulate.spectrum.matrices import load_matrix

    p = tmp_path / "K.npz"
    _csr_npz(p, **override)
    with pytest.raises(SimulatorFileError, match=f"K.npz: key '{key}'"):
        load_matrix(p)


def test_a_good_matrix_reads_back_exactly(tmp_path):
    p = tmp_path / "K.npz"
    _csr_npz(p)
    m = read_matrix_npz(p, n_dof=6)
    assert np.array_equal(m.toarray(), np.arange(1, 37, dtype=float).reshape(6, 6))
    with pytest.raises(SimulatorFileError, match="3N = 9"):
        read_matrix_npz(p, n_dof=9)
