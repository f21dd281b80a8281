"""One check for the non-finite values (NaN, inf) that enter from outside: env observations, rewards, goals and
demonstrations. A NaN that gets into a replay buffer or a policy's input does not fail where it entered: it turns the
networks' weights into NaN a few gradient steps later, with ``actor_loss nan`` in the logs as the only trace. The
check is one ``np.isfinite(x).all()`` per array (the fast path); only a failing array is searched for its first bad
row, to name it."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

_sum = np.add.reduce


class NonFiniteError(ValueError):
    """A NaN or inf where a finite value is needed; the message names the key, the env index and the step."""


def all_finite(value: Any) -> bool:
    """Whether every entry of ``value`` (an array, a scalar) is finite; non-numeric dtypes count as finite."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fc":  # ints and bools are always finite; objects and strings are others' checks
        return True
    return bool(np.isfinite(arr).all())


def maybe_all_finite(values: Iterable[Any]) -> bool:
    """The fast path: ``True`` if every entry of every array of ``values`` is certainly finite (one sum per array:
    a NaN or inf makes the sum non-finite). ``False`` means "check properly": also a sum of huge finite values
    that overflows, which :func:`check_finite_values` then lets pass."""
    isfinite = math.isfinite
    for value in values:
        if not isfinite(_sum(value, axis=None)):
            return False
    return True


def first_nonfinite_row(value: Any) -> int:
    """Index of the first row (along axis 0) of ``value`` holding a NaN or inf; -1 if there is none."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        return -1 if all_finite(arr) else 0
    bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
    return int(np.flatnonzero(bad)[0]) if bad.any() else -1


def check_finite_values(owner: str, where: str, values: Mapping[str, Any], per_env: bool = False) -> None:
    """Raise :class:`NonFiniteError` if any of ``values`` holds a NaN or inf.

    :param owner: who checks (named first in the message)
    :param where: where the values come from, e.g. ``"step 12 of episode 3"``
    :param values: ``{name: array}``; a name such as ``"observation['desired_goal']"`` is quoted as given
    :param per_env: the arrays' first axis is the env index of a VecEnv (then named in the message)
    """
    for name, value in values.items():
        if all_finite(value):
            continue
        arr = np.asarray(value)
        if per_env and arr.ndim >= 1:
            env_index = first_nonfinite_row(arr)
            bad = arr[env_index]
            raise NonFiniteError(f"{owner}: {name} is not finite ({_brief(bad)}) for env index {env_index} at "
                                 f"{where}")
        raise NonFiniteError(f"{owner}: {name} is not finite ({_brief(arr)}) at {where}")


def _brief(value: np.ndarray, limit: int = 120) -> str:
    text = np.array2string(np.asarray(value), threshold=8, precision=4)
    return text if len(text) <= limit else text[:limit] + "..."
