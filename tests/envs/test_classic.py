"""Classic-control envs: gymnasium equality, gradients, physics, failures, config checks."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from warp_spacebot.envs import (
    CartPole,
    CartPoleConfig,
    EnvConfig,
    FailureConfig,
    GymVectorEnv,
    MountainCar,
    MountainCarConfig,
    MountainCarContinuous,
    MountainCarContinuousConfig,
    Pendulum,
    PendulumConfig,
)

# Stated tolerances of the gymnasium comparison. The float64 envs reproduce gymnasium's
# arithmetic operation by operation (NumPy 2 float32 roundings included), so the errors
# measured on our machine are exactly 0; the bounds leave room for another libm's last bit.
STATE_ATOL = 1e-9  # float64 physical state
OBS_ATOL = 1e-6  # float32 observations (one float32 ulp of |x| <= 8 is 5e-7)
REWARD_RTOL = 1e-6  # float32 rewards against gymnasium's float64 ones

GYM_KINDS = {
    "CartPole-v1": CartPole,
    "Pendulum-v1": Pendulum,
    "MountainCar-v0": MountainCar,
    "MountainCarContinuous-v0": MountainCarContinuous,
}


def _start(name: str, rng: np.random.Generator) -> np.ndarray:
    """A start state that also reaches the clips, walls and thresholds gymnasium's reset avoids."""
    if name == "CartPole-v1":
        if rng.random() < 0.7:
            return rng.uniform(-0.05, 0.05, 4)
        return rng.uniform([-2.4, -2, -0.2, -2], [2.4, 2, 0.2, 2])
    if name == "Pendulum-v1":
        return np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-8, 8)])
    return np.array([rng.uniform(-1.2, 0.6), rng.uniform(-0.07, 0.07)])


def _actions(name, space, env, rng, n):
    if isinstance(space, gym.spaces.Discrete):
        acts = rng.integers(space.n, size=n)
        if name == "CartPole-v1":
            # half the envs follow a noisy balancing rule so that episodes reach truncation
            s = env.state.numpy()
            rule = (s[:, 2] + 0.3 * s[:, 3] > 0).astype(int)
            use = (np.arange(n) >= n // 2) & (rng.random(n) > 0.1)
            acts = np.where(use, rule, acts)
        return acts, [int(a) for a in acts]
    # 1.5x the bounds: the clipping is part of what is compared
    acts = rng.uniform(1.5 * space.low, 1.5 * space.high, size=(n, 1)).astype(np.float32)
    return acts, list(acts)


@pytest.mark.parametrize("name", list(GYM_KINDS))
def test_step_for_step_equal_to_gymnasium(name):
    """1000 random actions on 8 envs: states, observations, rewards and flags equal gymnasium's."""
    n, steps = 8, 1000
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        refs = [gym.make(name) for _ in range(n)]
    cls = GYM_KINDS[name]
    env = cls(cls.cfg_class(num_envs=n))
    for i, ref in enumerate(refs):
        ref.reset(seed=i)
        ref.unwrapped.state = _start(name, rng)
    env.set_state(np.stack([np.asarray(r.unwrapped.state, np.float64) for r in refs]))
    counts = {"terminated": 0, "truncated": 0}
    err = {"state": 0.0, "obs": 0.0, "reward": 0.0}
    for t in range(steps):
        acts, ref_acts = _actions(name, refs[0].action_space, env, rng, n)
        obs, rew, term, trunc, _ = env.step(torch.as_tensor(np.asarray(acts), dtype=torch.float64))
        state = env.state.numpy()
        for i, ref in enumerate(refs):
            r_obs, r_rew, r_term, r_trunc, _ = ref.step(ref_acts[i])
            r_state = np.asarray(ref.unwrapped.state, np.float64)
            err["state"] = max(err["state"], np.abs(r_state - state[i]).max())
            err["obs"] = max(err["obs"], np.abs(r_obs - obs["policy"][i].numpy()).max())
            r_err = abs(float(r_rew) - float(rew[i])) / max(1.0, abs(float(r_rew)))
            err["reward"] = max(err["reward"], r_err)
            assert (bool(term[i]), bool(trunc[i])) == (r_term, r_trunc), f"env {i} step {t}"
            if r_term or r_trunc:
                counts["terminated"] += r_term
                counts["truncated"] += r_trunc
                ref.reset(seed=int(rng.integers(1 << 30)))
                ref.unwrapped.state = _start(name, rng)
                env.reset(env_ids=[i])
                env.set_state(np.asarray(ref.unwrapped.state, np.float64), env_ids=[i])
    print(f"{name}: max errors {err}, episode ends {counts}")
    assert err["state"] <= STATE_ATOL and err["obs"] <= OBS_ATOL and err["reward"] <= REWARD_RTOL
    # the comparison covered the episode ends it claims to
    assert counts["truncated"] > 0
    assert counts["terminated"] > 0 or name == "Pendulum-v1"


def test_gym_adapter_matches_cartpole_vector_env():
    """NEXT_STEP autoreset, reward 0 on the reset step and truncation as CartPoleVectorEnv."""
    n, horizon = 8, 40
    ref = CartPoleVectorEnv(num_envs=n, max_episode_steps=horizon)
    ours = GymVectorEnv(CartPole(CartPoleConfig(num_envs=n, max_episode_steps=horizon)))
    ref_obs, _ = ref.reset(seed=0)
    ours.reset(seed=0)
    ours.env.set_state(ref.state.T)
    rng = np.random.default_rng(1)
    seen_trunc = seen_term = 0
    for _ in range(1000):
        s = ref.state.T
        a = np.where(rng.random(n) < 0.3, rng.integers(2, size=n), (s[:, 2] + 0.3 * s[:, 3] > 0))
        a = a.astype(np.int64)
        ref_obs, ref_rew, ref_term, ref_trunc, _ = ref.step(a)
        obs, rew, term, trunc, _ = ours.step(a)
        reset_now = ref_rew == 0.0
        # the reset states come from each library's own RNG: copy gymnasium's into ours
        if reset_now.any():
            ours.env.set_state(ref.state.T[reset_now], env_ids=np.flatnonzero(reset_now))
            obs[reset_now] = ref_obs[reset_now]
        np.testing.assert_allclose(obs, ref_obs, atol=OBS_ATOL, rtol=0)
        np.testing.assert_array_equal(rew, ref_rew)
        np.testing.assert_array_equal(term, ref_term)
        np.testing.assert_array_equal(trunc, ref_trunc)
        assert (ours._prev_done.numpy() == ref.prev_done).all()
        seen_trunc += int(ref_trunc.sum())
        seen_term += int(ref_term.sum())
    assert seen_trunc > 0 and seen_term > 0


# ----------------------------------------------------------------------------------------------
# Gradients of the transition against central finite differences (float64)
# ----------------------------------------------------------------------------------------------

_CP_STATES = [[0.3, -0.4, 0.1, 0.5], [-1.0, 0.2, -0.15, -0.7]]
_MC_STATES = [[-0.5, 0.01], [0.2, -0.02]]
GRAD_CASES = {
    # env factory, states (away from clips, walls and kinks), actions, designs
    "cartpole": (
        lambda: CartPole(CartPoleConfig()), _CP_STATES, [[1.0], [0.0]], [[1.3, 0.8], [0.7, 1.6]]
    ),
    "cartpole_continuous_same_material": (
        lambda: CartPole(CartPoleConfig(continuous=True, pole_mass_model="same_material")),
        _CP_STATES,
        [[0.4], [-0.7]],
        [[1.3, 0.8], [0.7, 1.6]],
    ),
    "pendulum": (
        lambda: Pendulum(PendulumConfig()), [[0.5, 1.0], [2.5, -3.0]], [[0.7], [-1.2]],
        [[1.2, 0.9], [0.6, 1.5]],
    ),
    "mountain_car": (
        lambda: MountainCar(MountainCarConfig()), _MC_STATES, [[2.0], [0.0]], [[1.0], [2.5]]
    ),
    "mountain_car_continuous": (
        lambda: MountainCarContinuous(MountainCarContinuousConfig()), _MC_STATES, [[0.5], [-0.3]],
        [[0.8], [1.7]],
    ),
}  # fmt: skip


def _fd_grad(f, x, eps=1e-6):
    g = torch.zeros_like(x)
    for idx in np.ndindex(*x.shape):
        xp, xm = x.clone(), x.clone()
        xp[idx] += eps
        xm[idx] -= eps
        g[idx] = (f(xp) - f(xm)) / (2 * eps)
    return g


@pytest.mark.parametrize("case", list(GRAD_CASES))
def test_transition_gradients_match_finite_differences(case):
    """d(w . P(s, a, v)) / d(s, a, v) from the tape equals central differences, one and 5 steps."""
    make, s, a, d = GRAD_CASES[case]
    env = make()
    s, a, d = (torch.tensor(x, dtype=torch.float64) for x in (s, a, d))
    w = torch.linspace(0.5, 1.5, s.numel(), dtype=torch.float64).reshape(s.shape)

    def loss(s_, a_, d_, horizon):
        for _ in range(horizon):
            s_ = env.transition(s_, a_, d_)
        return (w * s_).sum()

    for horizon in (1, 5):
        inputs = [x.clone().requires_grad_(True) for x in (s, a, d)]
        loss(*inputs, horizon).backward()
        with torch.no_grad():
            fds = [
                _fd_grad(lambda x: loss(x, a, d, horizon), s),  # noqa: B023 - called at once
                _fd_grad(lambda x: loss(s, x, d, horizon), a),  # noqa: B023
                _fd_grad(lambda x: loss(s, a, x, horizon), d),  # noqa: B023
            ]
        for name, x, fd in zip(("state", "action", "design"), inputs, fds):
            msg = f"{case} {name} horizon {horizon}"
            torch.testing.assert_close(x.grad, fd, rtol=1e-6, atol=1e-8, msg=msg)
    # the design gradient is not trivially zero: morphology really enters the dynamics
    assert inputs[2].grad.abs().max() > 1e-6


def test_transition_gradcheck_and_repeated_backward():
    """torch.autograd.gradcheck (several backward passes on one graph) passes."""
    env = CartPole(CartPoleConfig(num_envs=1, continuous=True))
    s = torch.tensor([[0.1, 0.2, 0.05, -0.3]], dtype=torch.float64, requires_grad=True)
    a = torch.tensor([[0.3]], dtype=torch.float64, requires_grad=True)
    d = torch.tensor([1.0, 1.0], dtype=torch.float64, requires_grad=True)  # broadcast design row
    assert torch.autograd.gradcheck(env.transition, (s, a, d))


@pytest.mark.parametrize("cls", [CartPole, Pendulum, MountainCar, MountainCarContinuous])
def test_transition_equals_step(cls):
    """transition() is the map step() applies (up to gymnasium's float32 roundings)."""
    n = 16
    env = cls(cls.cfg_class(num_envs=n))
    gen = torch.Generator().manual_seed(0)
    env.set_design(0.5 + torch.rand(n, env.design_dim, generator=gen, dtype=torch.float64))
    env.reset(design=env.design)
    s0 = env.state
    a = torch.rand(n, env.num_actions, generator=gen, dtype=torch.float64) * 2 - 1
    if env.is_discrete:
        a = torch.randint(0, env.single_action_space.n, (n, 1), generator=gen).double()
    env.step(a)
    expected = env.transition(s0, a, env.design)
    tol = 0 if cls in (CartPole, MountainCar) else 1e-6
    torch.testing.assert_close(env.state, expected, rtol=0, atol=tol)


# ----------------------------------------------------------------------------------------------
# Physics sanity and morphology semantics
# ----------------------------------------------------------------------------------------------


def _period(angles: np.ndarray, dt: float) -> float:
    """Mean period [s] from upward zero crossings (linear interpolation)."""
    x = angles - angles.mean()
    idx = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    t = (idx + x[idx] / (x[idx] - x[idx + 1])) * dt
    return float(np.diff(t).mean())


def test_longer_pendulum_swings_slower():
    """Small oscillations about the hanging position: T = 2 pi sqrt(2 l / (3 g))."""
    lengths = np.array([0.5, 1.0, 2.0, 4.0])
    env = Pendulum(PendulumConfig(num_envs=4, max_episode_steps=10_000))
    env.set_design(np.stack([np.ones(4), lengths], axis=1))
    env.set_state(np.array([math.pi + 0.02, 0.0]))
    thetas = []
    for _ in range(600):
        env.step(torch.zeros(4, 1))
        thetas.append(env.state[:, 0].numpy())
    periods = np.array([_period(np.array(thetas)[:, i], 0.05) for i in range(4)])
    expected = 2 * math.pi * np.sqrt(2 * lengths / (3 * 10.0))
    print("pendulum periods", periods, "expected", expected)
    assert np.all(np.diff(periods) > 0)
    np.testing.assert_allclose(periods, expected, rtol=0.02)


@pytest.mark.parametrize("model", ["fixed", "same_material"])
def test_longer_cartpole_pole_swings_slower(model):
    """Hanging pole on a free cart: omega^2 = g / (l (4/3 - m_p / M)), l = L / 2."""
    full = np.array([0.5, 1.0, 2.0])
    cfg = CartPoleConfig(
        num_envs=3, continuous=True, pole_mass_model=model, max_episode_steps=10_000
    )
    env = CartPole(cfg)
    env.set_design(np.stack([np.ones(3), full], axis=1))
    env.set_state(np.array([0.0, 0.0, math.pi + 0.01, 0.0]))  # stepped past termination on purpose
    thetas = []
    for _ in range(400):
        env.step(torch.zeros(3, 1))
        thetas.append(env.state[:, 2].numpy())
    periods = np.array([_period(np.array(thetas)[:, i], 0.02) for i in range(3)])
    mp = 0.1 * full if model == "same_material" else np.full(3, 0.1)
    expected = 2 * math.pi * np.sqrt(full / 2 * (4 / 3 - mp / (1 + mp)) / 9.8)
    print(f"cart-pole periods ({model})", periods, "expected", expected)
    assert np.all(np.diff(periods) > 0)
    np.testing.assert_allclose(periods, expected, rtol=0.02)


def test_heavier_cart_accelerates_less():
    """Same force from rest, upright pole: x_ddot = F / M (1 + m_p / (M (4/3) - m_p))."""
    masses = np.array([0.5, 1.0, 2.0, 5.0])
    env = CartPole(CartPoleConfig(num_envs=4, continuous=True))
    env.set_design(np.stack([masses, np.ones(4)], axis=1))
    env.set_state(np.zeros(4))
    env.step(torch.ones(4, 1))  # +10 N
    acc = env.state[:, 1].numpy() / 0.02
    big_m = masses + 0.1
    expected = 10.0 / big_m * (1 + 0.1 / (big_m * 4 / 3 - 0.1))
    assert np.all(np.diff(acc) < 0)
    np.testing.assert_allclose(acc, expected, rtol=1e-12)


@pytest.mark.parametrize("cls", [MountainCar, MountainCarContinuous])
def test_heavier_car_accelerates_less(cls):
    """Where the slope is flat (cos 3p = 0) full throttle gives dv = force / car_mass."""
    masses = np.array([0.5, 1.0, 2.0])
    env = cls(cls.cfg_class(num_envs=3, float32_state=False))
    env.set_design(masses[:, None])
    env.set_state(np.array([-math.pi / 6, 0.0]))
    env.step(torch.full((3, 1), 2.0 if cls is MountainCar else 1.0))
    dv = env.state[:, 1].numpy()
    np.testing.assert_allclose(dv, env.cfg.force / masses, rtol=1e-12, atol=1e-15)


def test_same_material_pole_mass_scales_with_length():
    """Only the pole's mass changes between the two models, at any length but the default."""
    s = torch.tensor([[0.0, 0.0, 0.1, 0.0]] * 2, dtype=torch.float64)
    a = torch.ones(2, 1, dtype=torch.float64)
    d = torch.tensor([[1.0, 1.0], [1.0, 3.0]], dtype=torch.float64)
    fixed = CartPole(CartPoleConfig(continuous=True)).transition(s, a, d)
    same_cfg = CartPoleConfig(continuous=True, pole_mass_model="same_material")
    same = CartPole(same_cfg).transition(s, a, d)
    torch.testing.assert_close(fixed[0], same[0], rtol=0, atol=0)
    assert not torch.allclose(fixed[1], same[1])


# ----------------------------------------------------------------------------------------------
# Sensor failures, designs, resets, RNG
# ----------------------------------------------------------------------------------------------


def test_failure_mask_hides_entries():
    """Failed entries read 0 in "policy", stay in "critic", and the mask is its own group."""
    n = 64
    failure = FailureConfig(probability=0.5, entries=(0, 2))
    env = CartPole(CartPoleConfig(num_envs=n, init_range=0.5, failure=failure))
    obs, _ = env.reset()
    mask = obs["failure_mask"]
    assert set(mask.unique().tolist()) == {0.0, 1.0}
    assert (mask[:, [1, 3]] == 0).all()  # not eligible, never fail
    assert 0.3 < mask[:, [0, 2]].mean() < 0.7
    for _ in range(3):
        obs, *_ = env.step(torch.ones(n, 1))
        failed = obs["failure_mask"] == 1
        assert (obs["policy"][failed] == 0).all()
        assert (obs["critic"][failed] != 0).all()  # the sensor reads something; it is hidden
        torch.testing.assert_close(obs["policy"][~failed], obs["critic"][~failed])
        torch.testing.assert_close(obs["failure_mask"], mask)  # fixed for the episode
    # a reset draws new failures; an explicit mask wins
    env.reset()
    assert not torch.equal(env.failure_mask, mask)
    env.reset(env_ids=[3], failure_mask=[1.0, 1.0, 0.0, 0.0])
    assert env.get_observations()["policy"][3, :2].abs().sum() == 0
    # the gymnasium adapter returns the masked "policy" group
    gym_obs, _ = GymVectorEnv(env).reset()
    assert (gym_obs[env.failure_mask.numpy() == 1] == 0).all()


def test_failure_probability_one_hides_everything_and_zero_nothing():
    all_fail = Pendulum(PendulumConfig(num_envs=4, failure=FailureConfig(probability=1.0)))
    assert (all_fail.get_observations()["policy"] == 0).all()
    none_fail = Pendulum(PendulumConfig(num_envs=4))
    obs = none_fail.get_observations()
    assert (obs["failure_mask"] == 0).all() and torch.equal(obs["policy"], obs["critic"])


def test_state_roundtrip_and_partial_reset():
    env = CartPole(CartPoleConfig(num_envs=4))
    states = torch.arange(16, dtype=torch.float64).reshape(4, 4) / 100
    env.set_state(states)
    torch.testing.assert_close(env.state, states)
    torch.testing.assert_close(env.get_observations()["critic"], states.float())
    env.step(torch.ones(4, 1))
    after = env.state
    env.reset(mask=torch.tensor([False, True, False, True]))
    torch.testing.assert_close(env.state[[0, 2]], after[[0, 2]])
    assert (env.state[[1, 3]].abs() < 0.05).all()
    assert env.episode_length_buf.tolist() == [1, 0, 1, 0]
    env.set_state([0.0, 0.1, 0.0, 0.0], env_ids=[2])
    assert env.state[2, 1] == 0.1


def test_rng_streams_are_per_env_and_seeded():
    """Env i draws from rand_init(seed, i): independent of N, reproducible, seed-dependent."""
    a = CartPole(CartPoleConfig(num_envs=2, seed=7)).state
    b = CartPole(CartPoleConfig(num_envs=5, seed=7)).state
    c = CartPole(CartPoleConfig(num_envs=2, seed=8)).state
    torch.testing.assert_close(a, b[:2])
    assert not torch.allclose(a, c)
    assert not torch.allclose(a[0], a[1])


def test_design_per_env_set_at_reset_and_randomised():
    env = CartPole(CartPoleConfig(num_envs=3))
    torch.testing.assert_close(env.design, torch.tensor([[1.0, 1.0]] * 3, dtype=torch.float64))
    env.reset(env_ids=[1], design=[2.0, 0.5])
    assert env.design[1].tolist() == [2.0, 0.5] and env.design[0].tolist() == [1.0, 1.0]
    assert env.get_observations()["design"][1].tolist() == [2.0, 0.5]
    rnd = CartPole(CartPoleConfig(num_envs=256, design_low=(0.5, 0.5), design_high=(10.0, 10.0)))
    d0 = rnd.design
    assert (d0 >= 0.5).all() and (d0 < 10).all() and d0.std(0).min() > 2
    rnd.reset(env_ids=[0])
    assert not torch.equal(rnd.design[0], d0[0]) and torch.equal(rnd.design[1:], d0[1:])


def test_float32_env_tracks_float64_env():
    """The float32 physics follows the float64 one closely over a short horizon."""
    envs = [CartPole(CartPoleConfig(num_envs=8, dtype=dt)) for dt in ("float32", "float64")]
    for e in envs:
        e.set_state(envs[1].state)
    for _ in range(20):
        for e in envs:
            e.step(torch.ones(8, 1))
    torch.testing.assert_close(envs[0].state.double(), envs[1].state, rtol=0, atol=1e-5)


# ----------------------------------------------------------------------------------------------
# Bad input raises ValueError naming the field, the value and what is allowed
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (
            lambda: CartPoleConfig(pole_mass_model="wood"),
            ["pole_mass_model", "'wood'", "same_material"],
        ),
        (lambda: CartPoleConfig(cart_mass=-1.0), ["cart_mass", "-1.0", "> 0"]),
        (lambda: CartPoleConfig(continuous="yes"), ["continuous", "'yes'", "True or False"]),
        (lambda: PendulumConfig(length=float("nan")), ["length", "nan", "finite"]),
        (lambda: MountainCarConfig(init_low=-2.0), ["init_high", "init_low"]),
        (lambda: MountainCarConfig(float32_state=True), ["float32_state", "continuous=True"]),
        (lambda: EnvConfig(dtype="float16"), ["dtype", "'float16'", "float64"]),
        (lambda: EnvConfig(num_envs=0), ["num_envs", "0", "int >= 1"]),
        (lambda: EnvConfig(design_low=(1.0,)), ["design_high", "both or neither"]),
        (lambda: FailureConfig(probability=1.5), ["probability", "1.5", "[0, 1]"]),
        (
            lambda: CartPole(CartPoleConfig(design_low=(1.0,), design_high=(2.0,))),
            ["design_low", "2 values"],
        ),
        (
            lambda: CartPole(CartPoleConfig(design_low=(-1.0, 1.0), design_high=(2.0, 2.0))),
            ["design_low", "(-1.0, 1.0)", "cart_mass", "> 0"],
        ),
        (
            lambda: Pendulum(PendulumConfig(failure=FailureConfig(entries=(5,)))),
            ["entries", "(5,)", "below"],
        ),
        (lambda: CartPole().set_design([1.0, -2.0]), ["pole_length", "-2.0", "> 0"]),
        (lambda: CartPole().set_failure_mask([0.5, 0, 0, 0]), ["failure_mask", "0 or 1"]),
        (lambda: CartPole().step(torch.zeros(3, 1)), ["actions", "(1, 1)"]),
    ],
)
def test_bad_input_raises_value_error(make, words):
    with pytest.raises(ValueError) as info:
        make()
    for w in words:
        assert w in str(info.value), (w, str(info.value))
