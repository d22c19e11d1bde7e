"""The fault rule of BatchedEnv (warp_spacebot/envs/base.py).

A non-finite action or state, or a state past its bound, flags that env alone; bad input types
are errors naming the field.
"""

import math
import re

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from warp_spacebot.envs import make
from warp_spacebot.envs.adapters import GymVectorEnv, RslRlVecEnv, continuous_to_discrete
from warp_spacebot.envs.base import FAULT_KEY, FAULT_LOG_KEY

CLASSIC = [
    "CartPole-v1",
    "CartPoleContinuous-v1",
    "Pendulum-v1",
    "MountainCar-v0",
    "MountainCarContinuous-v0",
]


def _actions(env, steps: int) -> list[torch.Tensor]:
    """Seeded valid actions (indices for Discrete spaces)."""
    g = torch.Generator().manual_seed(1)
    if env.is_discrete:
        n = int(env.single_action_space.n)
        return [torch.randint(0, n, (env.num_envs, 1), generator=g).double() for _ in range(steps)]
    high = float(env.single_action_space.high[0])
    return [
        high * (2 * torch.rand(env.num_envs, 1, generator=g, dtype=torch.float64) - 1)
        for _ in range(steps)
    ]


@pytest.mark.parametrize("task", CLASSIC)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nonfinite_action_flags_that_env_alone(task, bad):
    """Env 1 gets a bad action at step 3: it alone is flagged, terminated and rewarded 0, and
    its step ran with the neutral action; envs 0 and 2 match a clean run bit for bit at every
    step.
    """
    clean, faulty = make(task, num_envs=3, seed=4), make(task, num_envs=3, seed=4)
    for k, a in enumerate(_actions(clean, 6)):
        c = clean.step(a)
        fa = a.clone()
        if k == 3:
            fa[1] = bad
        f = faulty.step(fa)
        others = [0, 2]
        assert torch.equal(faulty.state[others], clean.state[others])
        for i in (0, 1, 2, 3):  # obs groups, reward, terminated, truncated
            if i == 0:
                for g in c[0]:
                    assert torch.equal(f[0][g][others], c[0][g][others])
            else:
                assert torch.equal(f[i][others], c[i][others])
        assert f[4][FAULT_KEY].tolist() == [False, k == 3, False]
        assert float(f[4]["log"][FAULT_LOG_KEY]) == float(k == 3)
        if k == 3:
            assert bool(f[2][1]) and float(f[1][1]) == 0.0
            assert bool(torch.isfinite(faulty.state[1]).all())  # stepped with a neutral action
            assert all(bool(torch.isfinite(v).all()) for v in f[0].values())
            assert all(math.isfinite(float(v)) for v in f[4]["log"].values())
    assert faulty.nonfinite_count == 1 and clean.nonfinite_count == 0


#: A state column that the dynamics do not clip (MountainCar clips both of its columns).
UNCLIPPED = {"CartPole-v1": 1, "CartPoleContinuous-v1": 1, "Pendulum-v1": 0}


@pytest.mark.parametrize("task", CLASSIC)
def test_nonfinite_or_diverged_state_flags_and_terminates(task):
    env = make(task, num_envs=3, seed=0, state_limit=1e3)
    s = env.state
    s[0, 0] = math.nan  # e.g. written through set_state or produced by an extreme design
    col = UNCLIPPED.get(task)
    if col is not None:
        s[2, col] = 5e3  # past state_limit after the step too
    env.set_state(s)
    a = _actions(env, 1)[0]
    obs, rew, term, _, extras = env.step(a)
    expected = [True, False, col is not None]
    assert extras[FAULT_KEY].tolist() == expected
    assert term[expected].all() and (rew[expected] == 0).all()
    assert all(bool(torch.isfinite(v).all()) for v in obs.values())  # zeroed for the policy
    assert env.nonfinite_count == sum(expected)


def test_cartpole_nan_state_no_longer_runs_for_499_steps():
    """The issue's case: a NaN cart-pole used to give NaN observations and +1 for 499 steps."""
    vec = GymVectorEnv(make("CartPole-v1", num_envs=2, seed=0))
    vec.reset(seed=0)
    s = vec.env.state
    s[1] = math.nan
    vec.env.set_state(s)
    obs, rew, term, trunc, info = vec.step(np.array([1, 1]))
    assert info[FAULT_KEY].tolist() == [False, True] and term.tolist() == [False, True]
    assert rew[1] == 0.0 and np.isfinite(obs).all()
    obs, rew, term, trunc, info = vec.step(np.array([1, 1]))  # NEXT_STEP: reset now
    assert info[FAULT_KEY].tolist() == [False, False] and bool(torch.isfinite(vec.env.state).all())
    assert rew[1] == 0.0 and not term[1]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_gym_adapter_reports_and_resets_a_flagged_env(mode):
    vec = GymVectorEnv(make("Pendulum-v1", num_envs=3, seed=1), autoreset_mode=mode)
    vec.reset(seed=1)
    obs, rew, term, trunc, info = vec.step(np.array([[0.0], [np.nan], [1.0]]))
    assert info[FAULT_KEY].tolist() == [False, True, False] and term.tolist() == [0, 1, 0]
    assert np.isfinite(obs).all() and np.isfinite(rew).all()
    if mode == AutoresetMode.SAME_STEP:
        assert info["_final_obs"].tolist() == [False, True, False]
    assert vec.env.episode_length_buf.tolist()[1] == (0 if mode == AutoresetMode.SAME_STEP else 1)


def test_rsl_rl_training_goes_on_when_one_env_keeps_failing():
    """rsl_rl checks every step for NaN (check_for_nan) and would abort the run: a policy
    whose env 0 gets NaN actions every third step trains to the end, env 0 flagged.
    """
    import dataclasses

    from rsl_rl.runners import OnPolicyRunner

    from warp_spacebot.training.ppo import TINY, PPOConfig, to_rsl_rl

    class Poisoned(RslRlVecEnv):
        calls = 0
        flagged = 0

        def step(self, actions):
            self.calls += 1
            actions = actions.clone()
            if self.calls % 3 == 0:
                actions[0] = math.nan
            obs, rew, done, extras = super().step(actions)
            self.flagged += int(extras[FAULT_KEY].sum())
            return obs, rew, done, extras

    for task in ("CartPole-v1", "Pendulum-v1"):
        venv = Poisoned(make(task, num_envs=4, seed=0))
        cfg = dataclasses.replace(PPOConfig(**TINY), check_for_nan=True)
        runner = OnPolicyRunner(venv, to_rsl_rl(cfg), log_dir=None, device="cpu")
        runner.learn(num_learning_iterations=2)
        assert venv.flagged == venv.calls // 3 > 0
        assert venv.env.nonfinite_count == venv.flagged


def test_discrete_actions_outside_the_space_and_bad_types_are_errors():
    env = make("CartPole-v1", num_envs=2)
    for bad, what in (
        ([[2.0], [0.0]], "actions[0]=2.0 is outside Discrete(2)"),
        ([[0.5], [0.0]], "actions[0]=0.5 is outside Discrete(2)"),
        ([[1.0], [-1.0]], "actions[1]=-1.0 is outside Discrete(2)"),
        ("abc", "actions='abc' is invalid"),
        ([[1.0]], "actions of shape (1, 1) are invalid"),
        (torch.ones(2, 1, dtype=torch.bool), "dtype torch.bool"),
    ):
        with pytest.raises(ValueError, match=re.escape(what)):
            env.step(bad)
    assert env.nonfinite_count == 0 and int(env.episode_length_buf.sum()) == 0
    cont = make("Pendulum-v1", num_envs=2)
    with pytest.raises(ValueError, match="actions='abc' is invalid; allowed: a \\(2, 1\\)"):
        cont.step("abc")
    cont.step(np.array([[np.int64(1)], [0]]))  # integer arrays are numbers too


def test_continuous_to_discrete_keeps_nonfinite_as_nan():
    out = continuous_to_discrete(torch.tensor([0.3, math.inf, -math.inf, math.nan, -0.2]), 2)
    assert out[[0, 4], 0].tolist() == [1.0, 0.0] and bool(out[1:4].isnan().all())


def test_env_ids_and_counts_are_checked():
    env = make("CartPole-v1", num_envs=3)
    for ids in ([-1], [3], [True, False, True], [0.5], "abc"):
        with pytest.raises(ValueError, match="env_ids="):
            env.set_state(env.state[:1].expand(len(ids) if ids != "abc" else 1, -1), ids)
    with pytest.raises(ValueError, match=r"num_envs=True is invalid; allowed: int >= 1"):
        make("CartPole-v1", num_envs=True)
    env = make("CartPole-v1", num_envs=np.int64(2), seed=np.int64(3))
    assert env.num_envs == 2 and type(env.cfg.num_envs) is int and type(env.cfg.seed) is int
    from warp_spacebot.training.ppo import PPOConfig

    ppo = PPOConfig(num_envs=np.int64(8), seed=np.int64(2))
    assert type(ppo.num_envs) is int and type(ppo.seed) is int
    with pytest.raises(ValueError, match="PPOConfig.num_envs=True is invalid"):
        PPOConfig(num_envs=True)


def test_bipedal_walker_nan_action_flags_that_walker_alone():
    """Box2D has no kernel of ours: the same rule through BatchedEnv.step."""
    clean = make("BipedalWalker-v3", num_envs=2, seed=3)
    faulty = make("BipedalWalker-v3", num_envs=2, seed=3)
    for k in range(4):
        a = torch.full((2, 4), 0.3)
        c = clean.step(a)
        if k == 2:
            a[0, 1] = math.nan
        f = faulty.step(a)
        assert torch.equal(f[0]["critic"][1], c[0]["critic"][1]) and f[1][1] == c[1][1]
        assert f[4][FAULT_KEY].tolist() == [k == 2, False]
        if k == 2:
            assert bool(f[2][0]) and float(f[1][0]) == 0.0
            assert bool(torch.isfinite(f[0]["critic"]).all())
