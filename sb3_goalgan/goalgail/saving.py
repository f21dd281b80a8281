"""The goalGAIL model zip: SB3's own layout plus one member for the discriminator, and who saved a zip.

SB3's ``save`` stores a model's attributes in the member ``data`` and the state dicts that
``_get_torch_save_params`` names as ``<name>.pth`` members; ``load`` hands every ``.pth`` of the zip to
``set_parameters``. goalGAIL's settings, demonstrations, annealing state (``num_timesteps``) and learner class
(``goalgail_learner``) are attributes, so SB3 saves them in ``data``. The discriminator and its optimiser cannot be
``.pth`` members: DDPG's ``set_parameters`` refuses a ``discriminator`` it does not have (and SB3's DQN fallback then
raises ``KeyError: 'policy.optimizer'``), and ``DDPG.load`` of a GoalGAIL zip is to give its policy. Their state is
the member :data:`DISCRIMINATOR_MEMBER` instead, which SB3 ignores and goalGAIL reads with ``weights_only=True``.
Zips of the earlier layout (``discriminator.pth``, ``discriminator.optimizer.pth``) still load.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import zipfile
from typing import Any

import torch as th
from stable_baselines3.common.save_util import open_path

#: The zip member of the discriminator's and its optimiser's state dicts (not a ``.pth``: SB3 reads only those).
DISCRIMINATOR_MEMBER = "goalgail_discriminator.pt"
#: The names of that state, as entries of the member and of a ``set_parameters`` dict.
DISCRIMINATOR_STATE = ("discriminator", "discriminator.optimizer")
# Saved attributes every GoalGAIL zip has and other algorithms' zips do not.
_GOALGAIL_DATA_KEYS = ("mode", "demo_batch_size", "gail_weight")


def describe_path(path: Any) -> str:
    """A zip's path, or the file object, for messages."""
    return os.fspath(path) if isinstance(path, (str, os.PathLike)) else f"the file object {path!r}"


def read_zip(
    path: str | pathlib.Path | io.BufferedIOBase, device: th.device
) -> tuple[list[str], dict[str, Any] | None, dict[str, Any]]:
    """A model zip's member names, its raw ``data`` JSON (not deserialised) and the discriminator state of
    :data:`DISCRIMINATOR_MEMBER` (``{}`` without it); ``([], None, {})`` if the file is no zip (SB3's ``load``
    then raises its own error).

    :param path: The zip (or a readable file object)
    :param device: Where to load the discriminator's tensors
    """
    file = open_path(path, "r", verbose=0, suffix="zip")
    try:
        with zipfile.ZipFile(file) as archive:
            members = archive.namelist()
            data = json.loads(archive.read("data")) if "data" in members else None
            state: dict[str, Any] = {}
            if DISCRIMINATOR_MEMBER in members:
                with archive.open(DISCRIMINATOR_MEMBER) as member:
                    state = th.load(member, map_location=device, weights_only=True)
    except zipfile.BadZipFile:
        return [], None, {}
    finally:
        if isinstance(path, (str, pathlib.Path)):
            file.close()
    return members, data, state


def write_zip(path: str | pathlib.Path | io.BufferedIOBase, archive: io.BytesIO, state: dict[str, Any]) -> None:
    """Write the zip SB3 saved into ``archive`` to ``path``, with the discriminator ``state`` added as
    :data:`DISCRIMINATOR_MEMBER`."""
    with zipfile.ZipFile(archive, mode="a") as zip_file:
        with zip_file.open(DISCRIMINATOR_MEMBER, mode="w", force_zip64=True) as member:
            th.save(state, member)
    file = open_path(path, "w", verbose=0, suffix="zip")
    try:
        file.write(archive.getvalue())
    finally:
        if isinstance(path, (str, pathlib.Path)):
            file.close()


def check_saved_by(cls: type[Any], data: dict[str, Any], name: str) -> None:
    """Raise ValueError unless the zip's raw ``data`` was saved by the goalGAIL learner ``cls``, naming the class
    that saved it.

    The learner class is the recorded ``goalgail_learner``; in zips saved before it was recorded it is told from the
    settings (DDPG and TD3 share one policy class). Other algorithms' zips have none of goalGAIL's settings.

    :param cls: The goalGAIL learner class that is to load the zip
    :param data: The zip's raw ``data``
    :param name: The zip, for the message
    """
    policy = data.get("policy_class")
    saved_module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    own_module = cls.policy_aliases["MultiInputPolicy"].__module__
    if not all(key in data for key in _GOALGAIL_DATA_KEYS):
        guess = guess_algorithm(data) or "another algorithm"
        raise ValueError(
            f"{name} was saved by {guess}{f' (policy from {saved_module})' if saved_module else ''}, not "
            f"{cls.__name__}: it has no goalGAIL settings (mode, demo_batch_size, gail_weight, ...) and no "
            "discriminator; load it with that algorithm's class"
        )
    saved_learner = data.get("goalgail_learner")
    if saved_learner is None and saved_module == own_module:
        saved_learner = {"DDPG": "GoalGAIL", "TD3": "GoalGAILTD3"}.get(guess_algorithm(data) or "")
    if saved_learner is not None and saved_learner != cls.__qualname__:
        raise ValueError(
            f"{name} was saved by {saved_learner}, not by {cls.__qualname__}: load it with {saved_learner}.load (its "
            "learner's settings, e.g. TD3's policy_delay and target noise, would otherwise train under another "
            "algorithm)"
        )
    if saved_module and saved_module != own_module:
        raise ValueError(
            f"{name} was saved by a goalGAIL learner with a policy from {saved_module}, not by {cls.__name__} "
            f"(policy from {own_module}); load it with the class that saved it"
        )


def guess_algorithm(data: dict[str, Any]) -> str | None:
    """The SB3 algorithm that most likely saved a zip's raw ``data`` (the zip stores no class name; DDPG is TD3 with
    ``policy_delay=1`` and no target noise), None where its settings do not tell."""
    if "ent_coef" in data:
        return "SAC"
    if "policy_delay" in data:
        return "DDPG" if data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0 else "TD3"
    if "exploration_rate" in data:
        return "DQN"
    if "gae_lambda" in data:
        return "PPO" if "n_epochs" in data else "A2C"
    return None
