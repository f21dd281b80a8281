"""Demonstration episodes for goal-conditioned imitation, stored as a flat ``.npz`` (no pickle).

Layout (the same as Minari's: an episode of ``L`` actions has ``L + 1`` observations):

==================  ============================  =========================================
key                 shape                         meaning
==================  ============================  =========================================
``observation``     ``(sum(L_i + 1), obs_dim)``   float, episodes one after the other
``achieved_goal``   ``(sum(L_i + 1), goal_dim)``  float
``desired_goal``    ``(sum(L_i + 1), goal_dim)``  float, the goal the expert was given
``actions``         ``(sum(L_i), act_dim)``       float, optional (state-only demonstrations)
``episode_lengths`` ``(n_episodes,)``             int, ``L_i >= 1`` actions per episode
``success``         ``(n_episodes,)``             bool, optional: did the expert reach its goal
==================  ============================  =========================================
"""

from __future__ import annotations

import io
import math
import os
import struct
import zipfile
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from sb3_goalgan.common.finite import first_nonfinite_row

OBS_KEYS = ("observation", "achieved_goal", "desired_goal")


class DemonstrationError(ValueError):
    """A demonstration file or array is malformed; the message names the offending field."""


@dataclass
class Demonstrations:
    """Demonstration episodes in the flat layout described in this module's docstring."""

    observation: np.ndarray
    achieved_goal: np.ndarray
    desired_goal: np.ndarray
    episode_lengths: np.ndarray
    actions: np.ndarray | None = None
    success: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.validate()

    @property
    def n_episodes(self) -> int:
        return int(len(self.episode_lengths))

    @property
    def n_transitions(self) -> int:
        return int(self.episode_lengths.sum())

    @property
    def has_actions(self) -> bool:
        return self.actions is not None

    @property
    def obs_starts(self) -> np.ndarray:
        """Index of each episode's first observation in the flat observation arrays."""
        return np.concatenate([[0], np.cumsum(self.episode_lengths + 1)[:-1]]).astype(np.int64)

    def final_achieved_goals(self) -> np.ndarray:
        """The achieved goal at the end of each episode (where the expert got to), shape ``(n_episodes, goal_dim)``."""
        return self.achieved_goal[self.obs_starts + self.episode_lengths].copy()

    def transition_indices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every transition: (index of its observation, its episode, its step within the episode)."""
        episode = np.repeat(np.arange(self.n_episodes), self.episode_lengths)
        act_starts = np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]])
        step = np.arange(self.n_transitions) - act_starts[episode]
        obs_index = self.obs_starts[episode] + step
        return obs_index.astype(np.int64), episode.astype(np.int64), step.astype(np.int64)

    def validate(
        self,
        observation_space: spaces.Dict | None = None,
        action_space: spaces.Box | None = None,
    ) -> Demonstrations:
        """Check every array (keys, shapes, dtypes, finite values, episode boundaries).

        :param observation_space: if given, the env's Dict observation space the demos must match
        :param action_space: if given, the env's action space the actions must match
        :raises DemonstrationError: naming the offending field
        """
        lengths = _as_array("episode_lengths", self.episode_lengths)
        # dtype kinds, not np.issubdtype: timedelta64 counts as an integer there, and bool is not one.
        if lengths.ndim != 1 or lengths.size == 0 or lengths.dtype.kind not in "iu":
            raise DemonstrationError(
                "episode_lengths must be a non-empty 1-D integer array, "
                f"got shape {lengths.shape} dtype {lengths.dtype}"
            )
        if (lengths < 1).any():
            first = int(np.flatnonzero(lengths < 1)[0])
            raise DemonstrationError(
                f"episode_lengths: every episode needs at least one action, episode {first} has {lengths[first]}"
            )
        # Summed as Python ints: absurd lengths (a corrupt file) must not wrap around int64 to a plausible total.
        n_obs = int(lengths.sum(dtype=object)) + int(lengths.size)
        if n_obs > np.iinfo(np.int64).max:
            raise DemonstrationError(f"episode_lengths sum to {n_obs - lengths.size} actions, beyond int64")
        self.episode_lengths = lengths.astype(np.int64)
        for key in OBS_KEYS:
            setattr(self, key, _float_rows(key, getattr(self, key), n_obs, "sum of L_i + 1", lengths + 1))
        if self.achieved_goal.shape[1] != self.desired_goal.shape[1]:
            raise DemonstrationError(
                f"achieved_goal dim {self.achieved_goal.shape[1]} != desired_goal dim {self.desired_goal.shape[1]}"
            )
        if self.actions is not None:
            self.actions = _float_rows("actions", self.actions, self.n_transitions, "sum of L_i", lengths)
        if self.success is not None:
            succ = _as_array("success", self.success)
            if succ.shape != lengths.shape:
                raise DemonstrationError(f"success must have shape {lengths.shape}, got {succ.shape}")
            # Only exact 0/1 values are flags: casting e.g. NaN or 0.5 to bool would silently give True.
            if succ.dtype.kind != "b" and not (succ.dtype.kind in "iuf" and np.isin(succ, (0, 1)).all()):
                raise DemonstrationError(f"success must be a bool (or 0/1) array, got dtype {succ.dtype}")
            self.success = succ.astype(bool)
        if observation_space is not None:
            for key in OBS_KEYS:
                if key not in observation_space.spaces:
                    raise DemonstrationError(f"the env's observation space has no '{key}' key")
                want = observation_space.spaces[key].shape
                if getattr(self, key).shape[1:] != want:
                    raise DemonstrationError(
                        f"{key} rows have shape {getattr(self, key).shape[1:]}, env expects {want}"
                    )
        if action_space is not None and self.actions is not None:
            if self.actions.shape[1:] != action_space.shape:
                raise DemonstrationError(
                    f"actions rows have shape {self.actions.shape[1:]}, env expects {action_space.shape}"
                )
            # float32 storage may round a bound by one ulp; anything beyond that is a real violation.
            tol = 1e-5
            low, high = np.asarray(action_space.low), np.asarray(action_space.high)
            if (self.actions < low - tol).any() or (self.actions > high + tol).any():
                raise DemonstrationError(
                    f"actions lie outside the action space bounds [{low.min()}, {high.max()}] "
                    f"(range found [{self.actions.min()}, {self.actions.max()}])"
                )
        return self

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """The arrays of episode ``i`` (observations ``L + 1`` rows, actions ``L`` rows)."""
        start = int(self.obs_starts[i])
        length = int(self.episode_lengths[i])
        out = {key: getattr(self, key)[start : start + length + 1] for key in OBS_KEYS}
        if self.actions is not None:
            act_start = int(self.episode_lengths[:i].sum())
            out["actions"] = self.actions[act_start : act_start + length]
        return out

    def subset(self, n_episodes: int) -> Demonstrations:
        """The first ``n_episodes`` episodes."""
        if not 1 <= n_episodes <= self.n_episodes:
            raise DemonstrationError(f"asked for {n_episodes} episodes, the demonstrations have {self.n_episodes}")
        n_obs = int((self.episode_lengths[:n_episodes] + 1).sum())
        n_act = int(self.episode_lengths[:n_episodes].sum())
        return Demonstrations(
            observation=self.observation[:n_obs],
            achieved_goal=self.achieved_goal[:n_obs],
            desired_goal=self.desired_goal[:n_obs],
            episode_lengths=self.episode_lengths[:n_episodes],
            actions=None if self.actions is None else self.actions[:n_act],
            success=None if self.success is None else self.success[:n_episodes],
        )

    def without_actions(self) -> Demonstrations:
        """The same episodes as state-only demonstrations (actions dropped)."""
        return Demonstrations(
            observation=self.observation,
            achieved_goal=self.achieved_goal,
            desired_goal=self.desired_goal,
            episode_lengths=self.episode_lengths,
            actions=None,
            success=self.success,
        )

    @classmethod
    def from_episodes(cls, episodes: list[dict[str, np.ndarray]]) -> Demonstrations:
        """Build from per-episode dicts with keys of :data:`OBS_KEYS` (``L + 1`` rows), optional
        ``actions`` (``L`` rows) and optional ``success`` (a bool).

        :param episodes: the episodes; ``actions`` and ``success`` must be in all of them or in none
        :raises DemonstrationError: naming the offending field
        """
        if not episodes:
            raise DemonstrationError("episodes: no episodes given")
        for i, ep in enumerate(episodes):
            missing = [key for key in OBS_KEYS if key not in ep]
            if missing:
                raise DemonstrationError(f"episode {i} has no {missing} key(s)")
        has_actions = all("actions" in ep for ep in episodes)
        has_success = all("success" in ep for ep in episodes)
        # Silently dropping the actions of all episodes because one lacks them would turn a bug into
        # state-only demonstrations.
        for key, has_all in (("actions", has_actions), ("success", has_success)):
            if not has_all and any(key in ep for ep in episodes):
                raise DemonstrationError(f"{key}: given for some episodes but not for all")
        return cls(
            **{key: np.concatenate([np.asarray(ep[key], dtype=np.float32) for ep in episodes]) for key in OBS_KEYS},
            episode_lengths=np.array([len(ep["observation"]) - 1 for ep in episodes], dtype=np.int64),
            actions=np.concatenate([np.asarray(ep["actions"], dtype=np.float32) for ep in episodes])
            if has_actions
            else None,
            success=np.array([bool(ep["success"]) for ep in episodes]) if has_success else None,
        )

    def save(self, path: str | os.PathLike) -> None:
        """Write the compressed ``.npz`` layout of this module (plain arrays, loadable without pickle).

        :param path: the file path (``numpy`` appends ``.npz`` if it has another suffix)
        """
        arrays = {key: getattr(self, key) for key in OBS_KEYS}
        arrays["episode_lengths"] = self.episode_lengths
        if self.actions is not None:
            arrays["actions"] = self.actions
        if self.success is not None:
            arrays["success"] = self.success
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Demonstrations:
        """Load the ``.npz`` layout of this module, checking the file where it enters.

        The archive is read member by member with ``allow_pickle=False`` semantics: an object array is refused
        from its header, before any of its (pickled) data is touched, so loading never runs code from the file.
        Every zip member is read in full, so its CRC is checked. The arrays then go through :meth:`validate`.

        :param path: the ``.npz`` file
        :raises DemonstrationError: with ``path`` and what is wrong in its message, for any unreadable, corrupt,
            truncated, pickled or malformed file (chained to the underlying error, if any)
        """
        arrays = _read_npz(path)
        missing = [key for key in (*OBS_KEYS, "episode_lengths") if key not in arrays]
        if missing:
            names = ", ".join(f"'{key}'" for key in missing)
            raise DemonstrationError(f"{path}: missing array(s) {names}; found {sorted(arrays)}")
        unknown = set(arrays) - {*OBS_KEYS, "episode_lengths", "actions", "success"}
        if unknown:
            raise DemonstrationError(f"{path}: unknown array(s) {sorted(unknown)}")
        try:
            return cls(
                **{key: arrays[key] for key in OBS_KEYS},
                episode_lengths=arrays["episode_lengths"],
                actions=arrays.get("actions"),
                success=arrays.get("success"),
            )
        except DemonstrationError as exc:
            raise DemonstrationError(f"{path}: {exc}") from exc


def _as_array(key: str, value: object) -> np.ndarray:
    """``value`` as an array; a ragged or otherwise unconvertible value is a DemonstrationError naming ``key``."""
    try:
        return np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise DemonstrationError(f"{key} is not an array ({exc})") from exc


def _float_rows(key: str, value: object, n_rows: int, why: str, rows_per_episode: np.ndarray) -> np.ndarray:
    """``value`` checked to be a finite 2-D float array of ``n_rows`` rows and at least one column, as float32.

    :param why: how ``n_rows`` follows from ``episode_lengths``, for the message
    :param rows_per_episode: rows of each episode (``L_i + 1`` observations or ``L_i`` actions), to name the
        episode and step of a non-finite value
    """
    arr = _as_array(key, value)
    if arr.ndim != 2:
        raise DemonstrationError(f"{key} must be 2-D (steps, dim), got shape {arr.shape}")
    if arr.shape[0] != n_rows:
        raise DemonstrationError(f"{key} has {arr.shape[0]} rows but episode_lengths implies {n_rows} ({why})")
    if arr.shape[1] == 0:
        raise DemonstrationError(f"{key} has rows of width 0, expected at least one value per step")
    # kind 'f' only: ints, bools, complex, strings, objects, datetimes and structured dtypes are all refused.
    if arr.dtype.kind != "f":
        raise DemonstrationError(f"{key} must be a float array, got dtype {arr.dtype}")
    with np.errstate(over="ignore"):
        out = arr.astype(np.float32)
    if not np.isfinite(out).all():
        # Checked after the cast: a finite float64 beyond float32's range would become inf.
        row = first_nonfinite_row(out)
        episode = int(np.searchsorted(np.cumsum(rows_per_episode), row, side="right"))
        step = row - int(np.sum(rows_per_episode[:episode]))
        raise DemonstrationError(f"{key} contains NaN or inf (or values beyond float32 range): row {row}, "
                                 f"episode {episode}, step {step}: {out[row]}")
    return out


def _brief(exc: BaseException, limit: int = 200) -> str:
    """``Type: message`` of ``exc``, cut to ``limit`` characters (numpy quotes whole corrupt headers)."""
    cls = type(exc)
    kind = cls.__qualname__ if cls.__module__ == "builtins" else f"{cls.__module__}.{cls.__qualname__}"
    text = f"{kind}: {exc}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


_EOCD_SIZE = 22  # bytes of a zip's end-of-central-directory record without its comment
_ZIP_MAGICS = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first local header, or the end record of an empty zip


def _read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` archive at ``path``, by name (without ``.npy``), read without pickle.

    :raises DemonstrationError: naming ``path`` and the problem, if the file is missing, not a zip, a truncated or
        corrupt zip, or holds a member that is not a plain ``.npy`` array
    """
    fspath = os.fspath(path)  # TypeError for anything but a path: an int would be taken for a file descriptor
    if not os.path.exists(fspath):
        raise DemonstrationError(f"{path}: the path does not exist")
    if os.path.isdir(fspath):
        raise DemonstrationError(f"{path}: is a directory, not a demonstration archive (.npz zip)")
    try:
        f = open(fspath, "rb")
    except OSError as exc:
        raise DemonstrationError(f"{path}: cannot be opened ({exc})") from exc
    with f:
        try:
            head = f.read(len(np.lib.format.MAGIC_PREFIX))
            f.seek(0)
        except OSError as exc:
            raise DemonstrationError(f"{path}: cannot be read ({exc})") from exc
        if not head:
            raise DemonstrationError(f"{path}: empty file, not a demonstration archive (.npz zip)")
        if head.startswith(np.lib.format.MAGIC_PREFIX):
            raise DemonstrationError(f"{path}: a single .npy array, expected a .npz archive of named arrays")
        if head.startswith(b"\x80"):
            raise DemonstrationError(
                f"{path}: not a demonstration archive (.npz zip); it looks like a pickle, which is never loaded"
            )
        if not head.startswith(_ZIP_MAGICS):
            raise DemonstrationError(f"{path}: not a demonstration archive (.npz zip)")
        try:
            with zipfile.ZipFile(f) as zf:
                names = zf.namelist()
                declared = _zip_declared_entries(f)
                if declared != len(names):
                    # zipfile walks the central directory by its byte size: a corrupt size or length field can
                    # make it skip entries silently, which would drop e.g. the optional actions without a word.
                    raise DemonstrationError(
                        f"{path}: truncated or corrupt zip: its end record declares {declared} member(s), "
                        f"the central directory yields {len(names)}"
                    )
                if len(set(names)) != len(names):
                    raise DemonstrationError(f"{path}: corrupt zip: duplicate member names {sorted(names)}")
                members = {name: zf.read(name) for name in names}  # read in full: checks each member's CRC
        except DemonstrationError:
            raise
        # Any failure of the zip reader means the bytes are not a sound archive: zipfile.BadZipFile (bad
        # signature or CRC), EOFError/OSError/zlib.error/lzma.LZMAError (truncated or garbled stream),
        # NotImplementedError (unknown compression), RuntimeError (encryption flag), struct.error, ValueError...
        # Nothing here runs code from the file, so catching them all only changes the message.
        except Exception as exc:
            raise DemonstrationError(f"{path}: truncated or corrupt zip ({_brief(exc)})") from exc
    arrays: dict[str, np.ndarray] = {}
    for name, raw in members.items():
        key = name[: -len(".npy")] if name.endswith(".npy") else name
        arrays[key] = _read_npy(path, key, raw)
    return arrays


def _zip_declared_entries(f: io.BufferedIOBase) -> int:
    """The member count declared by the zip's end-of-central-directory record (its zip64 record if it has one).

    Found the way :mod:`zipfile` finds it: the last end-record signature that leaves room for a full record.
    """
    f.seek(0, os.SEEK_END)
    size = f.tell()
    tail_len = min(size, _EOCD_SIZE + 0xFFFF)  # the record, then a comment of at most 64 KiB
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    pos = tail.rfind(b"PK\x05\x06", 0, max(0, tail_len - _EOCD_SIZE + 4))
    if pos < 0:
        raise zipfile.BadZipFile("no end-of-central-directory record")
    entries = struct.unpack_from("<H", tail, pos + 10)[0]
    if entries == 0xFFFF:  # zip64: the 20-byte locator sits just before, and points at the zip64 end record
        locator_at = size - tail_len + pos - 20
        if locator_at >= 0:
            f.seek(locator_at)
            sig, _, zip64_at, _ = struct.unpack("<4sLQL", f.read(20))
            if sig == b"PK\x06\x07":
                f.seek(zip64_at)
                record = f.read(56)
                if len(record) == 56 and record[:4] == b"PK\x06\x06":
                    entries = struct.unpack_from("<Q", record, 32)[0]
    return int(entries)


def _read_npy(path: str | os.PathLike, key: str, raw: bytes) -> np.ndarray:
    """Array ``key`` from the bytes of its ``.npy`` member: the header is parsed and checked before the data.

    An object dtype is refused from the header alone, and the declared shape must match the data size exactly
    (so a corrupt header cannot ask for a huge allocation).
    """
    fp = io.BytesIO(raw)
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran_order, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, fortran_order, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise ValueError(f"unsupported .npy format version {version[0]}.{version[1]}")
    # numpy's header parser raises ValueError, SyntaxError, tokenize.TokenError, struct.error, TypeError,
    # UnicodeDecodeError, RecursionError, MemoryError... on garbage; it only evaluates literals, never code.
    except Exception as exc:
        raise DemonstrationError(f"{path}: array '{key}' is not a valid .npy array ({_brief(exc)})") from exc
    if dtype.hasobject:
        raise DemonstrationError(f"{path}: array '{key}' is stored as pickled objects; refusing to load")
    if any(dim < 0 for dim in shape):
        raise DemonstrationError(f"{path}: array '{key}' has a negative dimension in its shape {shape}")
    n_bytes = math.prod(shape) * dtype.itemsize
    data = raw[fp.tell() :]
    if len(data) != n_bytes:
        raise DemonstrationError(
            f"{path}: array '{key}' is truncated or corrupt: its header declares shape {shape} of {dtype} "
            f"({n_bytes} bytes) but {len(data)} bytes follow"
        )
    try:
        array = np.frombuffer(data, dtype=dtype).copy()
        return array.reshape(shape[::-1]).T if fortran_order else array.reshape(shape)
    except Exception as exc:  # e.g. a zero-size or unusual dtype numpy cannot view the bytes as
        raise DemonstrationError(f"{path}: array '{key}' cannot be read ({_brief(exc)})") from exc
