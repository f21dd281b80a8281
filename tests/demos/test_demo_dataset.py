"""Validation of the Demonstrations layout: every malformed field raises DemonstrationError naming it."""

import pickle

import numpy as np
import pytest
from gymnasium import spaces

from sb3_goalgan.demos import DemonstrationError, Demonstrations


def make_arrays(lengths=(3, 2), obs_dim=4, goal_dim=2, act_dim=2, seed=0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    n_obs = sum(length + 1 for length in lengths)
    return {
        "observation": rng.normal(size=(n_obs, obs_dim)).astype(np.float32),
        "achieved_goal": rng.normal(size=(n_obs, goal_dim)).astype(np.float32),
        "desired_goal": rng.normal(size=(n_obs, goal_dim)).astype(np.float32),
        "episode_lengths": np.array(lengths, dtype=np.int64),
        "actions": rng.uniform(-1, 1, size=(sum(lengths), act_dim)).astype(np.float32),
        "success": np.array([True, False][: len(lengths)] + [True] * max(0, len(lengths) - 2)),
    }


def spaces_for(obs_dim=4, goal_dim=2, act_dim=2) -> tuple[spaces.Dict, spaces.Box]:
    obs_space = spaces.Dict(
        {
            "observation": spaces.Box(-np.inf, np.inf, (obs_dim,)),
            "achieved_goal": spaces.Box(-np.inf, np.inf, (goal_dim,)),
            "desired_goal": spaces.Box(-np.inf, np.inf, (goal_dim,)),
        }
    )
    return obs_space, spaces.Box(-1.0, 1.0, (act_dim,))


def test_layout_indices_and_episodes():
    arrays = make_arrays(lengths=(3, 2))
    demos = Demonstrations(**arrays)
    assert demos.n_episodes == 2 and demos.n_transitions == 5
    np.testing.assert_array_equal(demos.obs_starts, [0, 4])
    obs_index, episode, step = demos.transition_indices()
    np.testing.assert_array_equal(obs_index, [0, 1, 2, 4, 5])
    np.testing.assert_array_equal(episode, [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(step, [0, 1, 2, 0, 1])
    ep1 = demos.episode(1)
    np.testing.assert_array_equal(ep1["observation"], arrays["observation"][4:7])
    np.testing.assert_array_equal(ep1["actions"], arrays["actions"][3:5])
    first = demos.subset(1)
    assert first.n_episodes == 1 and first.n_transitions == 3
    np.testing.assert_array_equal(first.desired_goal, arrays["desired_goal"][:4])
    with pytest.raises(DemonstrationError, match="asked for 3 episodes"):
        demos.subset(3)


def test_save_load_roundtrip_and_state_only(tmp_path):
    demos = Demonstrations(**make_arrays())
    demos.save(tmp_path / "d.npz")
    loaded = Demonstrations.load(tmp_path / "d.npz")
    for key in ("observation", "achieved_goal", "desired_goal", "episode_lengths", "actions", "success"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(demos, key))

    state_only = demos.without_actions()
    assert not state_only.has_actions and demos.has_actions
    state_only.save(tmp_path / "s.npz")
    reloaded = Demonstrations.load(tmp_path / "s.npz")
    assert reloaded.actions is None
    np.testing.assert_array_equal(reloaded.observation, demos.observation)
    obs_space, act_space = spaces_for()
    reloaded.validate(obs_space, act_space)  # no actions: nothing to check against the action space


def test_from_episodes_matches_flat_layout():
    arrays = make_arrays(lengths=(3, 2))
    demos = Demonstrations(**arrays)
    rebuilt = Demonstrations.from_episodes(
        [{**demos.episode(i), "success": bool(demos.success[i])} for i in range(demos.n_episodes)]
    )
    np.testing.assert_array_equal(rebuilt.observation, demos.observation)
    np.testing.assert_array_equal(rebuilt.actions, demos.actions)
    np.testing.assert_array_equal(rebuilt.success, demos.success)


@pytest.mark.parametrize("key", ["actions", "success"])
def test_from_episodes_rejects_partial_fields(key):
    demos = Demonstrations(**make_arrays(lengths=(3, 2)))
    episodes = [{**demos.episode(i), "success": True} for i in range(2)]
    del episodes[1][key]
    with pytest.raises(DemonstrationError, match=key):
        Demonstrations.from_episodes(episodes)


def _replace(key, value):
    arrays = make_arrays()
    arrays[key] = value(arrays[key]) if callable(value) else value
    return arrays


def _with_nan(a):
    a = a.copy()
    a[1, 0] = np.nan
    return a


MALFORMED = {
    "observation wrong rows": ("observation", lambda a: a[:-1]),
    "observation 1-D": ("observation", lambda a: a[:, 0]),
    "observation int dtype": ("observation", lambda a: a.astype(np.int64)),
    "observation NaN": ("observation", _with_nan),
    "achieved_goal wrong rows": ("achieved_goal", lambda a: a[:-2]),
    "achieved_goal inf": ("achieved_goal", lambda a: np.where(a > 0, np.inf, a)),
    "desired_goal int dtype": ("desired_goal", lambda a: a.astype(np.int32)),
    "desired_goal NaN": ("desired_goal", _with_nan),
    "actions wrong rows": ("actions", lambda a: a[:-1]),
    "actions 1-D": ("actions", lambda a: a[:, 0]),
    "actions int dtype": ("actions", lambda a: a.astype(np.int64)),
    "actions NaN": ("actions", _with_nan),
    "episode_lengths zero": ("episode_lengths", np.array([4, 0], dtype=np.int64)),
    "episode_lengths float": ("episode_lengths", np.array([3.0, 2.0])),
    "episode_lengths 2-D": ("episode_lengths", np.array([[3, 2]])),
    "episode_lengths empty": ("episode_lengths", np.array([], dtype=np.int64)),
    "success wrong shape": ("success", np.array([True])),
    "success non-binary": ("success", np.array([0.5, 1.0])),
    "observation object dtype": ("observation", lambda a: a.astype(object)),
    "observation zero width": ("observation", lambda a: a[:, :0]),
    "observation ragged list": ("observation", lambda a: [list(row) for row in a[:-1]] + [[0.0]]),
    "achieved_goal beyond float32": ("achieved_goal", lambda a: np.where(a > 0, 1e300, a.astype(np.float64))),
    "desired_goal complex": ("desired_goal", lambda a: a.astype(np.complex64)),
    "desired_goal strings": ("desired_goal", lambda a: a.astype(str)),
    "actions inf": ("actions", lambda a: np.where(a > 0, -np.inf, a)),
    "actions object dtype": ("actions", lambda a: a.astype(object)),
    "actions bool": ("actions", lambda a: a > 0),
    "episode_lengths negative": ("episode_lengths", np.array([4, -1], dtype=np.int64)),
    "episode_lengths bool": ("episode_lengths", np.array([True, True])),
    "episode_lengths timedelta": ("episode_lengths", np.array([3, 2], dtype="m8[s]")),
    "episode_lengths object": ("episode_lengths", np.array([3, 2], dtype=object)),
    "episode_lengths huge": ("episode_lengths", np.array([2**62, 2**62, 2**62], dtype=np.uint64)),
    "success strings": ("success", np.array(["yes", "no"])),
    "success NaN": ("success", np.array([np.nan, 1.0])),
    "success timedelta": ("success", np.array([0, 1], dtype="m8[s]")),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_field_is_named(case):
    key, value = MALFORMED[case]
    with pytest.raises(DemonstrationError, match=key):
        Demonstrations(**_replace(key, value))


def test_goal_dims_must_agree():
    arrays = make_arrays()
    arrays["desired_goal"] = np.zeros((arrays["desired_goal"].shape[0], 3), dtype=np.float32)
    with pytest.raises(DemonstrationError, match="desired_goal"):
        Demonstrations(**arrays)


@pytest.mark.parametrize("key", ["observation", "achieved_goal", "desired_goal"])
def test_validate_against_observation_space(key):
    demos = Demonstrations(**make_arrays())
    obs_space, act_space = spaces_for()
    wrong = spaces.Dict({**obs_space.spaces, key: spaces.Box(-np.inf, np.inf, (7,))})
    with pytest.raises(DemonstrationError, match=key):
        demos.validate(wrong, act_space)
    missing = spaces.Dict({k: v for k, v in spaces_for()[0].spaces.items() if k != key})
    with pytest.raises(DemonstrationError, match=key):
        demos.validate(missing)


def test_validate_against_action_space():
    demos = Demonstrations(**make_arrays())
    obs_space, act_space = spaces_for()
    assert demos.validate(obs_space, act_space) is demos
    with pytest.raises(DemonstrationError, match="actions"):
        demos.validate(obs_space, spaces.Box(-1.0, 1.0, (3,)))
    with pytest.raises(DemonstrationError, match="actions"):
        demos.validate(obs_space, spaces.Box(-0.5, 0.5, (2,)))


def test_load_rejects_missing_and_unknown_keys(tmp_path):
    arrays = make_arrays()
    for key in ("observation", "achieved_goal", "desired_goal", "episode_lengths"):
        np.savez(tmp_path / f"no_{key}.npz", **{k: v for k, v in arrays.items() if k != key})
        with pytest.raises(DemonstrationError, match=key):
            Demonstrations.load(tmp_path / f"no_{key}.npz")
    np.savez(tmp_path / "extra.npz", rewards=np.zeros(5), **arrays)
    with pytest.raises(DemonstrationError, match="rewards"):
        Demonstrations.load(tmp_path / "extra.npz")


def test_load_rejects_pickles(tmp_path):
    arrays = make_arrays()
    with open(tmp_path / "demos.pkl", "wb") as f:
        pickle.dump(arrays, f)
    with pytest.raises(DemonstrationError, match="pickle"):
        Demonstrations.load(tmp_path / "demos.pkl")
    # An .npz whose member is an object array: numpy only unpickles it when the member is read.
    objects = np.empty(arrays["success"].shape, dtype=object)
    objects[:] = [{"evil": 1}, {"evil": 2}]
    np.savez(tmp_path / "objects.npz", **{**arrays, "success": objects})
    with pytest.raises(DemonstrationError, match="success"):
        Demonstrations.load(tmp_path / "objects.npz")
    np.save(tmp_path / "single.npy", arrays["observation"])
    with pytest.raises(DemonstrationError, match="npz"):
        Demonstrations.load(tmp_path / "single.npy")


def test_load_validates_contents(tmp_path):
    np.savez(tmp_path / "nan.npz", **_replace("actions", _with_nan))
    with pytest.raises(DemonstrationError, match="actions"):
        Demonstrations.load(tmp_path / "nan.npz")
    np.savez(tmp_path / "lengths.npz", **_replace("episode_lengths", np.array([2, 2], dtype=np.int64)))
    with pytest.raises(DemonstrationError, match="episode_lengths"):
        Demonstrations.load(tmp_path / "lengths.npz")
