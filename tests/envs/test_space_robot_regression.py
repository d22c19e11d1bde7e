"""Bit-exact regression of the space robot's step on all 12 registry tasks.

Each case builds an env, draws seeded random actions (some outside [-1, 1], so the clipping
runs), steps, moves every robot's moving element onto its target and steps once more (the
requirement, the grasp's latch), and hashes everything the env hands out: the observation
groups, rewards, per-term logs, terminations, truncations, events, the target group and the
differentiable (taped) observation. The digests were recorded with the env as it is; a
change of its behaviour (even in the last bit) fails here. Cases: the registry defaults
(float64, relative observation, progress reward), the thesis's settings (thesis observation
and reward, torque mode) and a float32 pair.

To re-record after an intended change: ``python tests/envs/test_space_robot_regression.py``
prints the table (CPU, Warp's CPU build: other devices round differently).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pytest
import torch

from warp_spacebot.envs.factory import make, names
from warp_spacebot.envs.space_robot import THESIS_SETTINGS

SPACE_TASKS = [n for n in names() if n.startswith("space-robot/")]
VARIANTS = {
    "default": {},
    "thesis": THESIS_SETTINGS,
    "float32": {"dtype": "float32"},
}
CASES = [(t, "default") for t in SPACE_TASKS] + [(t, "thesis") for t in SPACE_TASKS]
CASES += [("space-robot/inner-bp/grasp", "float32"), ("space-robot/pm/relocate", "float32")]
NUM_ENVS, STEPS = 3, 12

#: sha256 (first 16 hex digits) per ``task|variant``, recorded with the env before the
#: post-step kernel took its task parameters as a struct; the three fine-manipulation
#: defaults re-recorded when the registry gave them the axis weight 10 (no other changed).
RECORDED = {
    "space-robot/inner-bp/relocate|default": "271cabf615c5d427",
    "space-robot/inner-bp/grasp|default": "1c3c35c1e6fc7073",
    "space-robot/inner-bp/relocate-payload|default": "8ca9b5f41b2f4fb4",
    "space-robot/inner-bp/fine-manipulation|default": "572978013bee4e55",
    "space-robot/outer-bp/relocate|default": "271cabf615c5d427",
    "space-robot/outer-bp/grasp|default": "1c3c35c1e6fc7073",
    "space-robot/outer-bp/relocate-payload|default": "8ca9b5f41b2f4fb4",
    "space-robot/outer-bp/fine-manipulation|default": "572978013bee4e55",
    "space-robot/pm/relocate|default": "f888cfacb8049322",
    "space-robot/pm/grasp|default": "f783661048b9be05",
    "space-robot/pm/relocate-payload|default": "e932f1ec5f3b8c17",
    "space-robot/pm/fine-manipulation|default": "06a3badf30976ce1",
    "space-robot/inner-bp/relocate|thesis": "0a3cc173d072af8a",
    "space-robot/inner-bp/grasp|thesis": "5c38cf2dcf33603f",
    "space-robot/inner-bp/relocate-payload|thesis": "d6b1970e942a022f",
    "space-robot/inner-bp/fine-manipulation|thesis": "c7a71f1ea81f9f62",
    "space-robot/outer-bp/relocate|thesis": "0a3cc173d072af8a",
    "space-robot/outer-bp/grasp|thesis": "5c38cf2dcf33603f",
    "space-robot/outer-bp/relocate-payload|thesis": "e7d1ca3df959003a",
    "space-robot/outer-bp/fine-manipulation|thesis": "180c0b8676015703",
    "space-robot/pm/relocate|thesis": "251324c0936edb22",
    "space-robot/pm/grasp|thesis": "1d8a02565bfbb6de",
    "space-robot/pm/relocate-payload|thesis": "49c9ece71efe939c",
    "space-robot/pm/fine-manipulation|thesis": "758addb10bbe0e44",
    "space-robot/inner-bp/grasp|float32": "9c1d9e7d88b57591",
    "space-robot/pm/relocate|float32": "2ff63b4d0975ebc3",
}


def _update(h: Any, *xs) -> None:
    for x in xs:
        if isinstance(x, dict):
            for k in sorted(x):
                h.update(k.encode())
                _update(h, x[k])
        elif isinstance(x, torch.Tensor):
            h.update(np.ascontiguousarray(x.detach().cpu().numpy()).tobytes())
        else:
            h.update(np.asarray(x).tobytes())


def _step(env, h: Any, a: torch.Tensor) -> None:
    obs, rew, term, trunc, ex = env.step(a)
    log = {k: float(v) for k, v in ex["log"].items()}
    _update(h, obs, rew, term, trunc, ex["events"], log, env.target_observation())


def digest(task: str, variant: str) -> str:
    """The case's digest (module docstring)."""
    env = make(task, num_envs=NUM_ENVS, seed=5, **VARIANTS[variant])
    h = hashlib.sha256()
    obs, _ = env.reset()
    _update(h, obs)
    gen = torch.Generator().manual_seed(9)
    for _ in range(STEPS):
        a = torch.rand(NUM_ENVS, env.nv, generator=gen, dtype=torch.float64) * 2.4 - 1.2
        _step(env, h, a)
    state = env.state
    _update(h, env.differentiable_observation(state, context=env.step_context()))
    # every moving element onto its target (the base translated): requirement and latch
    s = state.clone()
    s[:, :3] += env.target_observation()[:, :3].double()
    env.set_state(s)
    _step(env, h, torch.zeros(NUM_ENVS, env.nv, dtype=torch.float64))
    _step(env, h, torch.zeros(NUM_ENVS, env.nv, dtype=torch.float64))
    return h.hexdigest()[:16]


@pytest.mark.parametrize(("task", "variant"), CASES)
def test_step_is_bit_identical_to_the_recording(task, variant):
    assert digest(task, variant) == RECORDED[f"{task}|{variant}"]


if __name__ == "__main__":
    for t, v in CASES:
        print(f'    "{t}|{v}": "{digest(t, v)}",')
