"""Fuzz tests of the demonstration loader: every bad file raises DemonstrationError naming it, and nothing runs code.

All cases are deterministic (seeded RNG) and small, so the whole file runs in a few seconds on one core.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sb3_goalgan.demos import DemonstrationError, Demonstrations

FIELDS = ("observation", "achieved_goal", "desired_goal", "episode_lengths", "actions", "success")


class _WritesMarker:
    """Unpickling this object calls ``open(marker, "w")``, creating the marker file: proof that code ran."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (self.marker, "w")


def _demos() -> Demonstrations:
    """A small synthetic dataset in the package's layout (three episodes, with actions and success flags)."""
    rng = np.random.default_rng(0)
    lengths = np.array([5, 3, 4], dtype=np.int64)
    n_obs, n_act = int((lengths + 1).sum()), int(lengths.sum())
    return Demonstrations(
        observation=rng.normal(size=(n_obs, 6)).astype(np.float32),
        achieved_goal=rng.normal(size=(n_obs, 3)).astype(np.float32),
        desired_goal=rng.normal(size=(n_obs, 3)).astype(np.float32),
        episode_lengths=lengths,
        actions=rng.uniform(-1, 1, size=(n_act, 4)).astype(np.float32),
        success=np.array([True, False, True]),
    )


@pytest.fixture(scope="module")
def valid_archive(tmp_path_factory) -> tuple[Demonstrations, bytes]:
    """The synthetic dataset and the bytes of its archive, written by the package's own save function."""
    demos = _demos()
    path = tmp_path_factory.mktemp("valid") / "demos.npz"
    demos.save(path)
    return demos, path.read_bytes()


def _assert_refused(path: Path) -> DemonstrationError:
    """Loading ``path`` must raise DemonstrationError (and nothing else) with the path in its message."""
    with pytest.raises(DemonstrationError) as info:
        Demonstrations.load(path)
    assert str(path) in str(info.value), f"message does not name the file: {info.value}"
    return info.value


def _load_or_refuse(path: Path) -> Demonstrations | None:
    """None if the loader refused ``path`` properly; the loaded (and re-validated) data otherwise."""
    try:
        loaded = Demonstrations.load(path)
    except DemonstrationError as exc:
        assert str(path) in str(exc), f"message does not name the file: {exc}"
        return None
    assert loaded.validate() is loaded
    return loaded


@pytest.mark.parametrize("size", [1, 2, 4, 7, 22, 64, 300, 4096])
def test_random_bytes_are_refused(tmp_path, size):
    rng = np.random.default_rng(size)
    for i in range(5):
        path = tmp_path / f"random_{i}.npz"
        path.write_bytes(rng.integers(0, 256, size=size, dtype=np.uint8).tobytes())
        # Not numpy's misleading "contains pickled (object) data": the file is simply no archive.
        assert "not a demonstration archive" in str(_assert_refused(path))
    # Random bytes behind a zip signature get past the magic check and reach the zip reader.
    path = tmp_path / "random_pk.npz"
    path.write_bytes(b"PK\x03\x04" + rng.integers(0, 256, size=size, dtype=np.uint8).tobytes())
    _assert_refused(path)


def test_truncated_archive_is_refused(tmp_path, valid_archive):
    _, data = valid_archive
    offsets = np.unique(np.linspace(1, len(data) - 1, 40).astype(int))
    assert len(offsets) == 40
    for offset in offsets:
        path = tmp_path / f"truncated_{offset}.npz"
        path.write_bytes(data[:offset])
        _assert_refused(path)


def test_altered_archive_is_refused_or_intact(tmp_path, valid_archive):
    """Flipped bytes either raise DemonstrationError or load the original data (zip CRCs catch altered data)."""
    demos, data = valid_archive
    rng = np.random.default_rng(1234)
    n_variants, n_refused = 200, 0
    for i in range(n_variants):
        altered = bytearray(data)
        n_flips = 1 if i < n_variants // 2 else int(rng.integers(2, 9))
        for pos in rng.choice(len(data), size=n_flips, replace=False):
            altered[pos] ^= int(rng.integers(1, 256))
        path = tmp_path / f"altered_{i}.npz"
        path.write_bytes(bytes(altered))
        loaded = _load_or_refuse(path)
        if loaded is None:
            n_refused += 1
            continue
        # Only bytes the zip reader ignores (timestamps, attributes, local-header copies) can have changed.
        for key in FIELDS:
            np.testing.assert_array_equal(getattr(loaded, key), getattr(demos, key), err_msg=f"variant {i}: {key}")
    assert n_refused >= 0.8 * n_variants, f"only {n_refused}/{n_variants} altered archives were refused"


def _zip_with_member(path: Path, base: dict[str, np.ndarray], name: str, member: bytes) -> None:
    """Write an archive of the valid ``base`` arrays with member ``name`` replaced by the raw ``member`` bytes."""
    with zipfile.ZipFile(path, "w") as zf:
        for key, value in base.items():
            if f"{key}.npy" == name:
                continue
            buf = io.BytesIO()
            np.lib.format.write_array(buf, value, allow_pickle=False)
            zf.writestr(f"{key}.npy", buf.getvalue())
        zf.writestr(name, member)


def test_pickled_payloads_are_refused_without_running_code(tmp_path):
    marker = tmp_path / "code_ran"
    payload = np.empty(3, dtype=object)
    payload[:] = [_WritesMarker(str(marker)), _WritesMarker(str(marker)), _WritesMarker(str(marker))]
    # Control: the payload really is live, unpickling it creates a marker file.
    control = tmp_path / "control_marker"
    pickle.loads(pickle.dumps(_WritesMarker(str(control)))).close()
    assert control.exists()

    demos = _demos()
    base = {key: getattr(demos, key) for key in FIELDS}
    # np.savez of an object array: the member's .npy header declares dtype |O and its data is a pickle.
    np.savez(tmp_path / "objects.npz", allow_pickle=True, **{**base, "success": payload})
    # The same object member hand-written into an uncompressed zip, under the name of a required array.
    buf = io.BytesIO()
    np.lib.format.write_array(buf, payload, allow_pickle=True)
    _zip_with_member(tmp_path / "object_actions.npz", base, "actions.npy", buf.getvalue())
    # A header that declares |O in front of a bare pickle stream (no numpy object array involved).
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "|O", "fortran_order": False, "shape": (3,)})
    raw = header.getvalue() + pickle.dumps(list(payload))
    _zip_with_member(tmp_path / "declared_object.npz", base, "observation.npy", raw)
    # A plain pickle file and a single object .npy (neither is an archive).
    (tmp_path / "demos.pkl").write_bytes(pickle.dumps({**base, "success": payload}))
    np.save(tmp_path / "single.npy", payload, allow_pickle=True)
    cases = {
        "objects.npz": "success",
        "object_actions.npz": "actions",
        "declared_object.npz": "observation",
        "demos.pkl": "pickle",
        "single.npy": "npz",
    }
    for name, reason in cases.items():
        exc = _assert_refused(tmp_path / name)
        assert reason in str(exc), f"{name}: {exc}"
        assert not marker.exists(), f"loading {name} ran code from the file"
    for name in ("objects.npz", "object_actions.npz", "declared_object.npz"):
        assert "pickled" in str(_assert_refused(tmp_path / name))


def test_empty_directory_and_missing_paths_are_refused(tmp_path):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    assert "empty" in str(_assert_refused(empty))
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    assert "directory" in str(_assert_refused(folder))
    assert "does not exist" in str(_assert_refused(tmp_path / "missing.npz"))


def test_central_directory_that_skips_members_is_refused(tmp_path, valid_archive):
    """A corrupt comment length that hides the entries after it must not silently drop the optional arrays."""
    _, data = valid_archive
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        start, infos = zf.start_dir, zf.infolist()
    entry = start + 46 + len(infos[0].filename)  # the second entry of the central directory onward is hidden
    end = data.rindex(b"PK\x05\x06")
    altered = bytearray(data)
    altered[start + 32 : start + 34] = (end - entry).to_bytes(2, "little")  # comment length of the first entry
    with zipfile.ZipFile(io.BytesIO(bytes(altered))) as zf:
        assert len(zf.namelist()) == 1  # what a plain zipfile reader makes of it
    path = tmp_path / "hidden.npz"
    path.write_bytes(bytes(altered))
    assert "declares 6 member(s)" in str(_assert_refused(path))


def _npy(header: dict, data: bytes) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + data


BAD_MEMBERS = {
    "huge shape": (_npy({"descr": "<f4", "fortran_order": False, "shape": (2**40, 6)}, b"\0" * 64), "declares"),
    "negative shape": (_npy({"descr": "<f4", "fortran_order": False, "shape": (-4, 6)}, b""), "negative"),
    "short data": (_npy({"descr": "<f4", "fortran_order": False, "shape": (15, 6)}, b"\0" * 10), "declares"),
    "no magic": (b"not an npy member", "not a valid .npy"),
    "bad header": (b"\x93NUMPY\x01\x00\x10\x00{'descr': '<f4',\n", "not a valid .npy"),
    "version 9": (b"\x93NUMPY\x09\x00\x10\x00" + b" " * 16, "not a valid .npy"),
}


@pytest.mark.parametrize("case", sorted(BAD_MEMBERS))
def test_bad_npy_member_is_refused(tmp_path, case):
    member, reason = BAD_MEMBERS[case]
    base = {key: getattr(_demos(), key) for key in FIELDS}
    path = tmp_path / "member.npz"
    _zip_with_member(path, base, "observation.npy", member)
    exc = _assert_refused(path)
    assert "'observation'" in str(exc) and reason in str(exc), f"{case}: {exc}"


def test_fortran_ordered_arrays_load(tmp_path):
    demos = _demos()
    arrays = {key: getattr(demos, key) for key in FIELDS}
    np.savez(tmp_path / "fortran.npz", **{**arrays, "observation": np.asfortranarray(arrays["observation"])})
    loaded = Demonstrations.load(tmp_path / "fortran.npz")
    np.testing.assert_array_equal(loaded.observation, demos.observation)
