"""core.trajectory_io: .npz round trip, and refusal of every malformed or unsafe file."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from core import geometry as geo
from core.errors import TrajectoryError
from core.trajectory import Trajectory
from core.trajectory_io import FIELDS, load_trajectory, save_trajectory


class CodeOnLoad:
    """Unpickling this runs ``code`` (it reduces to ``exec``): the attack a file must not carry out."""

    def __init__(self, code: str) -> None:
        self.code = code

    def __reduce__(self):
        return (exec, (self.code,))


def sample_trajectory(frame: str = "task") -> Trajectory:
    times = np.array([0.0, 0.25, 0.5, 1.0])
    positions = np.array([[0.1, 0.2, 0.3], [0.2, 0.2, 0.3], [0.3, 0.1, 0.3], [0.3, 0.0, 0.4]])
    quats = geo.rotvec_to_quat(np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.2, 0], [0, 0, 1.0]]))
    return Trajectory(times, positions, quats, np.array([0.08, 0.06, 0.04, 0.02]), frame)


def valid_arrays() -> dict[str, np.ndarray]:
    traj = sample_trajectory()
    return {k: getattr(traj, k) for k in FIELDS}


@pytest.mark.parametrize("frame", ["task", "tcp"])
def test_round_trip_is_exact(tmp_path, frame):
    traj = sample_trajectory(frame)
    path = tmp_path / "deep" / "dir" / "traj.npz"  # parent folders are created
    save_trajectory(path, traj)
    back = load_trajectory(path)
    for k in FIELDS:
        np.testing.assert_array_equal(getattr(back, k), getattr(traj, k))
    assert back.frame == frame


def test_file_is_written_to_exactly_the_given_path(tmp_path):
    path = tmp_path / "square.traj"  # not .npz: must not become square.traj.npz
    save_trajectory(path, sample_trajectory())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["square.traj"]
    np.testing.assert_array_equal(load_trajectory(path).times, sample_trajectory().times)
    # and accepts a str path
    save_trajectory(str(tmp_path / "b.npz"), sample_trajectory())
    assert load_trajectory(str(tmp_path / "b.npz")).frame == "task"


def test_saved_file_holds_no_pickled_data(tmp_path):
    path = tmp_path / "t.npz"
    save_trajectory(path, sample_trajectory("tcp"))
    with np.load(path, allow_pickle=False) as data:
        assert sorted(data.files) == sorted([*FIELDS, "frame"])
        assert data["frame"].dtype.kind == "U" and data["frame"].shape == ()
        for k in FIELDS:
            assert data[k].dtype == np.float64


def test_frame_defaults_to_task(tmp_path):
    path = tmp_path / "noframe.npz"
    np.savez(path, **valid_arrays())
    assert load_trajectory(path).frame == "task"


def test_missing_file(tmp_path):
    with pytest.raises(TrajectoryError, match="does not exist"):
        load_trajectory(tmp_path / "nope.npz")
    with pytest.raises(TrajectoryError, match="does not exist"):
        load_trajectory(tmp_path)  # a folder is not a file


def test_missing_arrays_are_named(tmp_path):
    path = tmp_path / "partial.npz"
    arrays = valid_arrays()
    del arrays["quats"], arrays["gripper"]
    np.savez(path, **arrays)
    with pytest.raises(TrajectoryError) as info:
        load_trajectory(path)
    message = str(info.value)
    assert "missing arrays ['quats', 'gripper']" in message
    assert "not a readable" not in message  # reported once, not wrapped as an unreadable file
    assert str(path) in message


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("garbage.npz", b"this is not a numpy file at all\n" * 4),
        ("empty.npz", b""),
        ("truncated.npz", b"PK\x03\x04" + b"\x00" * 40),  # zip magic, nothing behind it
    ],
)
def test_garbage_files_are_refused(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(TrajectoryError, match="not a readable .npz trajectory file"):
        load_trajectory(path)


def test_bare_npy_array_is_refused(tmp_path):
    path = tmp_path / "times.npy"
    np.save(path, np.arange(4.0))
    with pytest.raises(TrajectoryError, match="single .npy array"):
        load_trajectory(path)


def test_bad_frame_array_is_refused(tmp_path):
    path = tmp_path / "frame.npz"
    np.savez(path, **valid_arrays(), frame=np.array([1.0, 2.0]))
    with pytest.raises(TrajectoryError, match="'frame' must be a 0-d string"):
        load_trajectory(path)


def test_invalid_contents_name_the_file_and_the_problem(tmp_path):
    path = tmp_path / "unsorted.npz"
    arrays = valid_arrays()
    arrays["times"] = arrays["times"][::-1].copy()
    np.savez(path, **arrays)
    with pytest.raises(TrajectoryError, match=r"unsorted\.npz: trajectory timestamps must be strictly increasing"):
        load_trajectory(path)
    arrays = valid_arrays()
    arrays["positions"] = arrays["positions"][:, :2].copy()
    np.savez(path, **arrays)
    with pytest.raises(TrajectoryError, match=r"positions must have shape \(4, 3\)"):
        load_trajectory(path)


def _payload(sentinel: Path) -> CodeOnLoad:
    return CodeOnLoad(f"open({str(sentinel)!r}, 'w').write('code ran')")


def test_the_payload_would_run_if_unpickled(tmp_path):
    """Control: the payload really executes under a permissive load, so the next tests mean something."""
    sentinel = tmp_path / "ran"
    path = tmp_path / "evil.npz"
    np.savez(path, **valid_arrays(), extra=np.array([_payload(sentinel)], dtype=object))
    with np.load(path, allow_pickle=True) as data:
        data["extra"]
    assert sentinel.read_text() == "code ran"


@pytest.mark.parametrize("field", [*FIELDS, "frame"])
def test_pickled_object_array_is_refused_without_running_code(tmp_path, field):
    sentinel = tmp_path / "ran"
    path = tmp_path / "evil.npz"
    arrays = valid_arrays()
    arrays[field] = np.array([_payload(sentinel)] * 4, dtype=object)
    np.savez(path, **arrays)  # np.savez pickles object arrays
    with zipfile.ZipFile(path) as z:  # the file really carries a pickle
        assert b"exec" in z.read(f"{field}.npy")
    with pytest.raises(TrajectoryError, match="pickled"):
        load_trajectory(path)
    assert not sentinel.exists()


def test_plain_pickle_file_is_refused_without_running_code(tmp_path):
    sentinel = tmp_path / "ran"
    path = tmp_path / "evil.npz"
    path.write_bytes(pickle.dumps(_payload(sentinel)))
    with pytest.raises(TrajectoryError, match="not a readable"):
        load_trajectory(path)
    assert not sentinel.exists()
