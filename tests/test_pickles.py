"""sb3_goalgan.common.pickles lists what a pickle-based file would import, without loading it."""

from __future__ import annotations

import os
import pickle
import pickletools

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

import sb3_goalgan.envs  # noqa: F401
from sb3_goalgan.common.pickles import PickleInspectionError, file_globals, main, pickle_globals, suspicious


class _Runs:
    """Unpickling this would call ``os.system``."""

    def __reduce__(self):
        return os.system, ("echo unpickled",)


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_a_code_running_global_is_found_at_every_protocol(protocol):
    names = pickle_globals(pickle.dumps({"a": np.zeros(2), "b": _Runs()}, protocol=protocol))
    assert any(n.endswith(".system") and suspicious(n) for n in names)
    assert any(n.startswith("numpy.") and not suspicious(n) for n in names)


def test_a_global_whose_name_is_not_a_plain_string_is_marked():
    # "os" and "system" pushed, then a DUP and a POP between them and STACK_GLOBAL: not the pickler's layout.
    data = b"\x80\x04\x8c\x02os\x8c\x06system20\x93\x8c\x02hi\x85R."
    pickletools.dis(data)  # a well-formed pickle
    assert pickle_globals(data) == ["?"] and suspicious("?")


def test_files_of_sb3_and_torch_list_only_expected_globals(tmp_path, capsys):
    model = PPO("MultiInputPolicy", gym.make("sb3_goalgan/PointMass2D-v0"), n_steps=64, batch_size=64, device="cpu")
    model.save(tmp_path / "model.zip")
    th.save({"w": th.zeros(3), "n": [1, 2]}, tmp_path / "state.pt")
    with open(tmp_path / "evil.pkl", "wb") as f:
        pickle.dump(_Runs(), f)
    parts = file_globals(str(tmp_path / "model.zip"))
    assert any(":data[observation_space]" in p for p in parts) and any("policy.pth" in p for p in parts)
    assert not [n for names in parts.values() for n in names if suspicious(n)]
    assert main([str(tmp_path / "model.zip"), str(tmp_path / "state.pt")]) == 0
    assert main([str(tmp_path / "model.zip"), str(tmp_path / "evil.pkl")]) == 1
    assert "evil.pkl: 1 globals; NOT EXPECTED: posix.system" in capsys.readouterr().out or os.name != "posix"


@pytest.mark.parametrize("data", [b"", b"\x00" * 10, np.random.default_rng(0).bytes(200), b"PK\x03\x04broken"])
def test_garbage_is_refused_with_the_file_named(tmp_path, data):
    path = tmp_path / "x.pkl"
    path.write_bytes(data)
    with pytest.raises(PickleInspectionError, match=str(path)):
        file_globals(str(path))
