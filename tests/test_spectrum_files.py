"""Spectrum files: every common way eigenvalues are stored reads the same, anything else is one clear line."""

import json

import numpy as np
import pytest

from hearshape.errors import ShapeIOError
from hearshape.spectrum_files import is_spectrum_file, read_spectra, read_spectrum

LAM = np.array([1.5, 2.25, 2.5, 6.125, 7.0])


def _write_all(tmp_path) -> dict:
    files = {}
    np.save(files.setdefault("npy", tmp_path / "s.npy"), LAM)
    np.save(files.setdefault("npy2", tmp_path / "many.npy"), np.stack([LAM, 2 * LAM]))
    np.savez(files.setdefault("npz", tmp_path / "s.npz"), eigenvalues=LAM, config=json.dumps({"k": 5}))
    np.savez(files.setdefault("npz1", tmp_path / "plain.npz"), LAM)  # a single unnamed array
    files["json"] = tmp_path / "s.json"
    files["json"].write_text(json.dumps(LAM.tolist()))
    files["jsonobj"] = tmp_path / "obj.json"
    files["jsonobj"].write_text(json.dumps({"eigenvalues": LAM.tolist(), "k": 5}))
    files["jsonl"] = tmp_path / "s.jsonl"  # as hearshape spectrum --format json writes
    files["jsonl"].write_text("\n".join(json.dumps({"path": f"{i}.ply", "k": 5, "eigenvalues": (LAM * (i + 1)).tolist()}) for i in range(2)) + "\n")
    files["txt"] = tmp_path / "s.txt"
    files["txt"].write_text("# my eigenvalues\n" + "\n".join(repr(float(x)) for x in LAM) + "\n")
    files["csv"] = tmp_path / "s.csv"
    files["csv"].write_text("\n".join(f"{x}," for x in LAM) + "\n")
    return files


def test_every_format_reads_the_same_spectrum(tmp_path):
    files = _write_all(tmp_path)
    for name, path in files.items():
        evals, info = read_spectrum(path)
        assert np.array_equal(evals, LAM), name
        assert is_spectrum_file(path), name
    assert read_spectra(files["npy2"])[0].shape == (2, 5)
    assert np.array_equal(read_spectrum(files["npy2"], 1)[0], 2 * LAM)
    evals, infos = read_spectra(files["jsonl"])
    assert evals.shape == (2, 5) and infos[1]["path"] == "1.ply" and infos[1]["k"] == 5
    assert read_spectrum(files["npz"])[1] == {"k": 5}


def test_a_shape_file_is_not_a_spectrum_file(tmp_path):
    np.save(tmp_path / "points.npy", np.zeros((10, 3)))
    (tmp_path / "cloud.txt").write_text("0 0 0\n1 0 0\n")
    np.savez(tmp_path / "mesh.npz", verts=np.zeros((3, 3)), faces=np.array([[0, 1, 2]]))
    for name in ("points.npy", "cloud.txt", "mesh.npz"):
        assert not is_spectrum_file(tmp_path / name), name


@pytest.mark.parametrize("content,suffix,message", [
    (b"ply\nformat ascii 1.0\n", ".ply", "unknown spectrum format .ply"),
    (b"\x93NUMPY garbage", ".npy", "cannot read as a npy spectrum file"),
    (b"[1, 2, \"three\"]", ".json", "expected numbers"),
    (b"{\"values\": [1, 2]}", ".json", "expected objects with 'eigenvalues'"),
    (b"1 2\n3 4\n", ".txt", "expected one eigenvalue per line"),
    (b"1\nnan\n", ".txt", "NaN or inf"),
    (b"\xff\xfe\x00binary", ".txt", "cannot read"),
    (b"[[1, 2], [1, 2, 3]]", ".json", "different lengths"),
])
def test_bad_spectrum_files_say_what_was_expected(tmp_path, content, suffix, message):
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(content)
    with pytest.raises(ShapeIOError, match=message):
        read_spectra(path)
    with pytest.raises(ShapeIOError, match="no such file"):
        read_spectra(tmp_path / "missing.npy")


def test_empty_cut_short_or_foreign_binary_files_are_one_line_in_every_reader(tmp_path):
    """An empty .npy or .npz, an .npz cut short, or bytes that are no NumPy file: each one line, from
    the reader of spectra and from the check of whether a file holds one (numpy's EOFError and
    zipfile's BadZipFile had escaped both as tracebacks)."""
    np.savez(tmp_path / "whole.npz", eigenvalues=LAM)
    cases = {"empty.npy": b"", "empty.npz": b"", "cut.npz": (tmp_path / "whole.npz").read_bytes()[:200],
             "text.npy": b"not numpy at all", "cut.npy": b"\x93NUMPY\x01\x00v\x00{'descr': '<f8',"}
    expected = {"empty": "file is empty", "cut.npz": "cannot read as a npz spectrum file: BadZipFile",
                "text.npy": "not a NumPy .npy file", "cut.npy": "cannot read as a npy spectrum file"}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        message = next(v for k, v in expected.items() if name.startswith(k) or name == k)
        with pytest.raises(ShapeIOError, match=message):
            read_spectra(tmp_path / name)
        assert not is_spectrum_file(tmp_path / name), name
    np.savez(tmp_path / "nothing.npz")  # a whole zip archive that holds no array
    with pytest.raises(ShapeIOError, match="expected an array 'eigenvalues'"):
        read_spectra(tmp_path / "nothing.npz")


def test_index_out_of_range(tmp_path):
    np.save(tmp_path / "s.npy", LAM)
    with pytest.raises(ShapeIOError, match="holds 1 spectra, index 3 is out of range"):
        read_spectrum(tmp_path / "s.npy", 3)
