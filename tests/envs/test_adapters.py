"""The one rsl_rl adapter's hooks (reset sampler, on_step, after_reset, observations) and the
one roll-out loop's options used by the training evaluations (max_steps, reset_kwargs,
rsl_rl_policy)."""

import torch
from tensordict import TensorDict

from warp_spacebot.envs import make
from warp_spacebot.envs.adapters import RslRlVecEnv
from warp_spacebot.envs.rollout import rollout, rsl_rl_policy

TASK = "CartPole-Thesis-v0"  # Discrete(2), design [cart_mass, pole_length]


def _env(n=3, steps=4):
    return make(
        TASK, num_envs=n, seed=0, design_low=None, design_high=None, max_episode_steps=steps
    )


def test_reset_sampler_draws_the_design_of_the_envs_that_reset_and_hooks_run_in_order():
    env = _env()
    calls = []

    def sampler(ids):
        calls.append(("sample", ids.tolist()))
        full = env.design[ids].clone()
        full[:, 1] = 2.0 + ids.to(full.dtype)
        return {"design": full}

    class Traced(RslRlVecEnv):
        def on_step(self, rewards, dones):
            calls.append(("on_step", int(dones.sum()), float(env.design[0, 1])))

        def after_reset(self, groups, dones):
            calls.append(("after_reset", int(dones.sum()), float(groups["design"][0, 1])))

        def observations(self, groups):
            return TensorDict(
                {**groups, "extra": torch.ones(self.num_envs, 1)}, batch_size=[self.num_envs]
            )

    venv = Traced(env, reset_sampler=sampler)
    nominal = float(env.design[0, 1])
    for _ in range(3):
        obs, _, done, extras = venv.step(torch.zeros(3, 1))
        assert not done.any() and "extra" in obs.keys()
    obs, _, done, extras = venv.step(torch.zeros(3, 1))  # the time limit: every env resets
    assert done.tolist() == [1, 1, 1] and extras["time_outs"].all()
    assert env.design[:, 1].tolist() == [2.0, 3.0, 4.0]
    assert obs["design"][:, 1].tolist() == [2.0, 3.0, 4.0] and obs["extra"].shape == (3, 1)
    assert calls[-3:] == [("on_step", 3, nominal), ("sample", [0, 1, 2]), ("after_reset", 3, 2.0)]
    assert env.episode_length_buf.tolist() == [0, 0, 0]


def test_without_a_sampler_the_env_keeps_its_own_reset_sampling():
    a, b = _env(), _env()
    venv = RslRlVecEnv(a)
    for _ in range(5):
        obs, rew, done, _ = venv.step(torch.ones(3, 1))
        _, rew_b, term_b, trunc_b, _ = b.step(torch.ones(3, 1, dtype=torch.long))
        if bool((term_b | trunc_b).any()):
            b.reset(mask=term_b | trunc_b)
        assert torch.equal(rew, rew_b)
        assert torch.equal(obs["policy"], b.get_observations()["policy"])


def test_rollout_caps_steps_resets_with_kwargs_and_maps_rsl_rl_actions():
    env = _env(n=2, steps=50)
    design = env.design[0].clone()
    design[1] = 1.5
    seen = []

    def policy(obs):  # rsl_rl's interface: a TensorDict, continuous actions
        assert isinstance(obs, TensorDict)
        seen.append(obs["design"][:, 1].tolist())
        return torch.full((2, 1), 0.7)  # -> index 1 (push right)

    recs = rollout(env, rsl_rl_policy(policy, env), max_steps=3, reset_kwargs={"design": design})
    assert seen[0] == [1.5, 1.5]
    assert [r.length for r in recs] == [3, 3] and {r.end for r in recs} == {"time_limit"}
    assert recs[0].episode_return == recs[1].episode_return  # same design, same action
