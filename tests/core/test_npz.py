"""Untrusted .npz reading: arrays come back, anything else is one error of the caller's type."""

from __future__ import annotations

import numpy as np
import pytest

from core.npz import read_npz


class Refused(Exception):
    pass


def test_reads_every_array(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, x=np.arange(3), y=np.eye(2))
    arrays = read_npz(path, Refused, "test file")
    assert sorted(arrays) == ["x", "y"]
    np.testing.assert_array_equal(arrays["y"], np.eye(2))


@pytest.mark.parametrize(
    "write, match",
    [
        (lambda p: np.savez(p, x=np.array([{"run": "code"}], dtype=object)), "pickles are refused"),
        (lambda p: p.write_bytes(b"PK\x03\x04 truncated"), "not a readable .npz test file"),
        (lambda p: np.save(p.open("wb"), np.arange(3)), "single .npy array"),
    ],
)
def test_bad_files_raise_the_callers_error(tmp_path, write, match):
    path = tmp_path / "bad.npz"
    write(path)
    with pytest.raises(Refused, match=match):
        read_npz(path, Refused, "test file")


def test_missing_file_names_it_and_the_hint(tmp_path):
    with pytest.raises(Refused, match=r"test file .*nope.npz does not exist; make one"):
        read_npz(tmp_path / "nope.npz", Refused, "test file", "; make one")
