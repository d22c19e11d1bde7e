"""Every registered task: create, reset, step, shapes, spaces, no NaN; both adapters."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from warp_spacebot.envs import (
    BatchedEnv,
    CartPoleConfig,
    GymVectorEnv,
    RslRlVecEnv,
    continuous_to_discrete,
    get_task,
    make,
    names,
    register_task,
)
from warp_spacebot.envs.classic import CartPole

GYMNASIUM_NAMES = ("CartPole-v1", "Pendulum-v1", "MountainCarContinuous-v0", "MountainCar-v0")


def test_gymnasium_and_thesis_names_are_registered():
    registered = names()
    assert set(GYMNASIUM_NAMES) <= set(registered)
    thesis = {
        "CartPole-Thesis-v0",
        "CartPoleContinuous-Thesis-v0",
        "CartPoleSameMaterial-Thesis-v0",
    }
    assert thesis <= set(registered)


def test_thesis_cartpole_variants():
    """Sec. 5.2.1: +1 only while within 15 deg, up to 1000 steps; sec. 6.2.1: same material."""
    cfg = get_task("CartPole-Thesis-v0").make_env_cfg()
    assert cfg.max_episode_steps == 1000 and cfg.upright_reward_only
    assert cfg.theta_threshold == pytest.approx(np.deg2rad(15))
    assert get_task("CartPoleContinuous-Thesis-v0").make_env_cfg().continuous
    same = get_task("CartPoleSameMaterial-Thesis-v0").make_env_cfg()
    assert same.pole_mass_model == "same_material"
    assert (same.design_low, same.design_high) == ((0.5, 0.5), (10.0, 10.0))
    env = make("CartPole-Thesis-v0", num_envs=2)
    env.set_state(np.array([[0.0, 0.0, 0.25, 0.0], [0.0, 0.0, 0.0, 0.0]]))  # 14.3 deg and upright
    _, rew, term, _, _ = env.step(torch.tensor([[1.0], [1.0]]))
    assert rew.tolist() == [1.0, 1.0] and not term.any()
    env.set_state(np.array([0.0, 0.0, 0.3, 0.0]))  # 17 deg: out, no reward on that step
    _, rew, term, _, _ = env.step(torch.ones(2, 1))
    assert rew.tolist() == [0.0, 0.0] and term.all()


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("name", names())
def test_task_create_reset_step(name, dtype):
    n = 3
    env = make(name, num_envs=n, dtype=dtype)
    assert isinstance(env, BatchedEnv)
    obs, _ = env.reset()
    assert set(obs) == {"policy", "critic", "design", "failure_mask"}
    assert all(env.single_observation_space.contains(o) for o in obs["critic"].numpy())
    space = env.single_action_space
    gen = torch.Generator().manual_seed(0)
    alive = torch.ones(n, dtype=torch.bool)
    for _ in range(20):
        if isinstance(space, gym.spaces.Discrete):
            a = torch.randint(0, space.n, (n, 1), generator=gen).float()
        else:
            a = torch.rand(n, env.num_actions, generator=gen) * 2 - 1
        obs, rew, term, trunc, extras = env.step(a)
        widths = {"policy": env.obs_dim, "critic": env.obs_dim, "design": env.design_dim,
                  "failure_mask": env.obs_dim}  # fmt: skip
        for group, width in widths.items():
            t = obs[group]
            assert t.shape == (n, width) and t.dtype == torch.float32 and torch.isfinite(t).all()
        # (an env stepped on past its termination may leave the observation box, as in gymnasium)
        alive &= ~term
        assert all(env.single_observation_space.contains(o) for o in obs["critic"][alive].numpy())
        assert rew.shape == (n,) and rew.dtype == torch.float32 and torch.isfinite(rew).all()
        assert term.dtype == torch.bool and trunc.dtype == torch.bool
        terms = {k: v for k, v in extras["log"].items() if k.startswith("/reward/")}
        assert set(terms) == {f"/reward/{t}" for t in env.reward_terms}
        if "/env/nonfinite" in extras["log"]:  # BatchedEnv.step's fault rule: nothing flagged
            assert extras["log"]["/env/nonfinite"] == 0 and not extras["nonfinite"].any()
        total = sum(terms.values())
        assert torch.isclose(total, rew.mean(), atol=1e-5)  # the logged terms add up to the reward
    assert env.state.shape == (n, env.state_dim) and env.state.dtype == getattr(torch, dtype)


@pytest.mark.parametrize("name", names())
def test_rsl_rl_adapter(name):
    n = 4
    # 5-step episodes exercise the autoreset; the space robot refuses episodes shorter than
    # its feasibility bound unless told not to check it
    extra = {"check_feasibility": False} if name.startswith("space-robot/") else {}
    vec = RslRlVecEnv(make(name, num_envs=n, max_episode_steps=5, **extra))
    obs = vec.get_observations()
    assert isinstance(obs, TensorDict) and obs.batch_size == torch.Size([n])
    g = torch.Generator().manual_seed(0)
    age = torch.zeros(n, dtype=torch.long)  # steps since each env's last reset
    with torch.inference_mode():  # as OnPolicyRunner rolls out
        for _ in range(10):
            obs, rew, dones, extras = vec.step(torch.randn(n, vec.num_actions, generator=g))
            assert rew.shape == (n,) and dones.shape == (n,) and dones.dtype == torch.long
            assert extras["time_outs"].dtype == torch.bool
            age += 1
            # Every env whose episode reached the 5-step limit is done; envs may also end
            # earlier (a space robot that collides or exceeds a limit) and restart then.
            assert dones[age >= 5].all()
            age[dones.bool()] = 0
            assert (extras["time_outs"] <= dones.bool()).all()
            assert (vec.episode_length_buf < 5).all()  # finished envs were reset in step
    vec.episode_length_buf = torch.full((n,), 2)  # rsl_rl's init_at_random_ep_len assigns
    assert vec.env.episode_length_buf.tolist() == [2] * n


def test_rsl_rl_time_outs_exclude_terminations():
    vec = RslRlVecEnv(CartPole(CartPoleConfig(num_envs=2, max_episode_steps=1)))
    vec.env.set_state(np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0]]))
    _, _, dones, extras = vec.step(torch.ones(2, 1))
    assert dones.tolist() == [1, 1] and extras["time_outs"].tolist() == [True, False]


def test_continuous_to_discrete_bins():
    a = torch.tensor([-2.0, -0.6, -0.4, 0.0, 0.4, 0.6, 2.0])
    assert continuous_to_discrete(a, 2).squeeze(-1).tolist() == [0, 0, 0, 1, 1, 1, 1]
    assert continuous_to_discrete(a, 3).squeeze(-1).tolist() == [0, 0, 1, 1, 1, 2, 2]


@pytest.mark.parametrize("name", GYMNASIUM_NAMES)
def test_gym_vector_adapter_spaces_and_step(name):
    vec = GymVectorEnv(make(name, num_envs=3))
    obs, info = vec.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == vec.observation_space.shape
    assert vec.observation_space.contains(obs)
    vec.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = vec.step(vec.action_space.sample())
        assert obs.shape == (3, vec.single_observation_space.shape[0]) and rew.shape == (3,)
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_
    again, _ = vec.reset(seed=1)
    first, _ = GymVectorEnv(make(name, num_envs=3)).reset(seed=1)
    np.testing.assert_array_equal(again, first)  # seeding makes resets reproducible


def test_gym_vector_adapter_same_step_mode():
    mode = gym.vector.AutoresetMode.SAME_STEP
    vec = GymVectorEnv(CartPole(CartPoleConfig(num_envs=2)), autoreset_mode=mode)
    vec.reset(seed=0)
    vec.env.set_state(np.array([0.0, 0.0, 0.5, 0.0]), env_ids=[1])
    obs, rew, term, trunc, info = vec.step(np.array([1, 1]))
    assert term.tolist() == [False, True] and info["_final_obs"].tolist() == [False, True]
    assert info["final_obs"][1, 2] > 0.2 and abs(obs[1, 2]) <= 0.05  # terminal obs kept, env reset


def test_registry_errors_and_overrides():
    with pytest.raises(ValueError, match=r"task='Nope-v0' is not registered; allowed: \("):
        get_task("Nope-v0")
    with pytest.raises(
        ValueError,
        match=r"env config override\(s\) \['cart_masss'\] are not "
        r"fields of CartPoleConfig; allowed fields: \[",
    ):
        make("CartPole-v1", num_envs=2, cart_masss=2.0)  # num_envs is not blamed
    with pytest.raises(ValueError, match="already registered"):
        register_task("CartPole-v1", CartPole, CartPoleConfig, "mod:fn")
    assert make("CartPole-v1", num_envs=2, cart_mass=3.0).design[:, 0].tolist() == [3.0, 3.0]


@pytest.mark.parametrize("name", names())
def test_train_config_factory_resolves(name):
    from warp_spacebot.training.ppo import PPOConfig

    cfg = get_task(name).make_train_cfg(seed=3)
    assert isinstance(cfg, PPOConfig) and cfg.seed == 3


def test_older_names_are_aliases():
    """``make_env`` and ``task_names`` are the same functions as ``make`` and ``names``."""
    from warp_spacebot import envs
    from warp_spacebot.envs import registry

    for mod in (envs, registry):
        assert mod.make is registry.make and mod.names is registry.names
    for mod in (envs, registry):
        assert mod.make_env is registry.make and mod.task_names is registry.names
    assert registry.make("CartPole-v1", 2, cart_mass=3.0).design[:, 0].tolist() == [3.0, 3.0]
