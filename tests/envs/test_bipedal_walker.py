"""BipedalWalker with per-env leg morphology (warp_spacebot.envs.bipedal_walker).

Gymnasium-exact at 1.0, scaled Box2D legs, standing starts, design checks, failure masks,
HARL's adapter and PPO through rsl_rl.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.envs.box2d import bipedal_walker as bw

from warp_spacebot.envs import FailureConfig, RslRlVecEnv, get_task, make
from warp_spacebot.envs.bipedal_walker import (
    DESIGN_NAMES,
    MORPHOLOGY_RANGES,
    SEGMENT_NAMES,
    BipedalWalkerConfig,
    BipedalWalkerEnv,
    MorphologyBipedalWalker,
    leg_scales,
    morphology,
)

TASK = "BipedalWalker-v3"
# an 8-D design with every column different from 1, and a leg_scale multiplying them all
DESIGN_8D = (0.8, 1.2, 1.3, 0.9, 1.1, 0.7, 0.75, 1.25, 1.1)


def _random_actions(seed: int, steps: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, n, 4)).astype(np.float32)


@pytest.mark.parametrize("hardcore", [False, True], ids=["normal", "hardcore"])
def test_nominal_design_equals_gymnasium_step_for_step(hardcore):
    """Design 1.0 gives gymnasium's BipedalWalker-v3 step for step.

    Observations, rewards and terminations, env i seeded seed + i, through terminations and
    the resets after them.
    """
    seed, steps = 7, 400
    env = make(TASK, num_envs=2, seed=seed, hardcore=hardcore)
    refs = [gym.make("BipedalWalker-v3", hardcore=hardcore) for _ in range(2)]
    ref_obs = [r.reset(seed=seed + i)[0] for i, r in enumerate(refs)]
    obs = env.get_observations()["critic"].numpy()
    for i in range(2):
        np.testing.assert_array_equal(obs[i], ref_obs[i])
    acts = _random_actions(0, steps, 2)
    compared = terminations = 0
    for t in range(steps):
        obs, rew, term, trunc, _ = env.step(torch.from_numpy(acts[t]))
        for i, ref in enumerate(refs):
            o, r, te, tr, _ = ref.step(acts[t, i])
            np.testing.assert_array_equal(obs["critic"][i].numpy(), o, err_msg=f"t={t} env {i}")
            assert rew[i].item() == np.float32(r) and bool(term[i]) == te, (t, i)
            assert not trunc[i] and not tr
            compared += 1
            if te:  # restart both: gymnasium's reset continues the env's np_random
                terminations += 1
                ref_o, _ = ref.reset()
                new, _ = env.reset(env_ids=[i])
                np.testing.assert_array_equal(new["critic"][i].numpy(), ref_o)
    assert terminations >= 2 and compared == 2 * steps  # random actions fall over


def test_truncation_at_max_episode_steps():
    env = make(TASK, num_envs=1, max_episode_steps=3)
    flags = [env.step(torch.zeros(1, 4))[3].item() for _ in range(3)]
    assert flags == [False, False, True]
    assert get_task("BipedalWalker-Thesis-v0").make_env_cfg().max_episode_steps == 250
    assert BipedalWalkerConfig().max_episode_steps == 1600


def _half_extents(body) -> tuple[float, float]:
    """(half width, half length) [m] of a leg segment's box fixture, from its vertices."""
    (fixture,) = body.fixtures
    v = np.array(fixture.shape.vertices)
    return float(np.abs(v[:, 0]).max()), float(np.abs(v[:, 1]).max())


def test_box2d_leg_fixtures_have_the_scaled_sizes_per_column():
    env = make(TASK, num_envs=2)
    env.reset(design=torch.tensor([[1.0] * 9, DESIGN_8D], dtype=torch.float64))
    base = {"upper": (bw.LEG_W, bw.LEG_H), "lower": (0.8 * bw.LEG_W, bw.LEG_H)}
    for row, walker in zip(([1.0] * 9, DESIGN_8D), env.walkers, strict=True):
        scale = leg_scales(row)
        # legs: [left upper, left lower, right upper, right lower]
        for k, body in enumerate(walker.legs):
            seg = "upper" if k % 2 == 0 else "lower"
            hw, hl = _half_extents(body)
            w_col, l_col = 2 * k + 1, 2 * k  # design columns of this segment
            assert SEGMENT_NAMES[l_col].endswith(f"{seg}_length")
            # Box2D stores float32 vertices
            assert 2 * hl == pytest.approx(base[seg][1] * row[l_col] * row[8], rel=1e-6)
            assert 2 * hw == pytest.approx(base[seg][0] * row[w_col] * row[8], rel=1e-6)
            assert scale[l_col] == row[l_col] * row[8]
            # same material: the segment mass follows its area (density 1 kg/m^2)
            assert body.mass == pytest.approx(4 * hw * hl, rel=1e-5)
        # the joints sit at the segments' ends (the anchors are the bodies' local anchor
        # points in world coordinates)
        for k in (0, 2):
            up, lo = walker.legs[k], walker.legs[k + 1]
            hip, knee = walker.joints[k], walker.joints[k + 1]
            h_up, h_lo = _half_extents(up)[1], _half_extents(lo)[1]
            anchors = ((hip.anchorA, walker.hull, (0, bw.LEG_DOWN)), (hip.anchorB, up, (0, h_up)),
                       (knee.anchorA, up, (0, -h_up)), (knee.anchorB, lo, (0, h_lo)))  # fmt: skip
            for anchor, body, local in anchors:
                assert tuple(anchor) == pytest.approx(tuple(body.GetWorldPoint(local)), abs=1e-5)
    # gymnasium starts each upper segment 16/30 m above its hip anchor; the joint solver
    # closes that gap within a few steps, for scaled legs as for the nominal ones
    for _ in range(10):
        env.step(torch.zeros(2, 4))
    for walker in env.walkers:
        for joint in walker.joints:
            gap = np.subtract(tuple(joint.anchorA), tuple(joint.anchorB))
            assert np.linalg.norm(gap) < 1e-2


def test_legs_change_only_at_reset():
    env = make(TASK, num_envs=1)
    before = _half_extents(env.walkers[0].legs[0])
    env.set_design([1.0] * 8 + [1.2])
    assert _half_extents(env.walkers[0].legs[0]) == before
    env.reset()
    assert _half_extents(env.walkers[0].legs[0])[1] == pytest.approx(1.2 * before[1], rel=1e-6)


@pytest.mark.parametrize(
    "design",
    [(1.0,) * 8 + (0.75,), (1.0,) * 8 + (1.25,), (1.25, 1, 1.25, 1, 0.75, 1, 0.75, 1, 1.0)],
    ids=["short", "long", "uneven"],
)
def test_walker_starts_standing_on_the_ground(design):
    """Short, long and uneven legs start standing, as the nominal walker does.

    Zero action: a foot touches the ground at the first observation, the hull starts as high
    above the ground as the nominal walker's relative to the longer leg, and nothing falls
    through or ends in the first 30 steps (it slowly folds later, as gymnasium's does).
    """
    env = make(TASK, num_envs=2, seed=1)
    env.reset(design=torch.tensor([(1.0,) * 9, design], dtype=torch.float64))
    scale = leg_scales(np.array([(1.0,) * 9, design]))
    longest = np.maximum(scale[:, 0] + scale[:, 2], scale[:, 4] + scale[:, 6]) * bw.LEG_H
    first = env.get_observations()["critic"]
    assert (first[:, [8, 13]].sum(dim=1) >= 1).all()  # ground contact
    clearance = env.state[:, 1].numpy() - bw.TERRAIN_HEIGHT - longest
    # the same standing start (unscaled it would be off by a quarter leg, 0.28-0.57 m)
    assert abs(clearance[1] - clearance[0]) < 0.1
    legs = torch.from_numpy(longest)
    for _ in range(30):
        _, _, term, _, _ = env.step(torch.zeros(2, 4))
        assert not term.any()
        height = env.state[:, 1] - bw.TERRAIN_HEIGHT  # of the hull centre [m]
        assert (height > 0.5 * legs).all() and (height < legs + 0.3).all()  # no fall, no launch


@pytest.mark.parametrize("bad", [0.0, -0.5, float("nan"), float("inf")])
@pytest.mark.parametrize("col", [3, 8])
def test_design_validation_names_the_column(bad, col):
    env = make(TASK, num_envs=2)
    design = torch.ones(2, 9, dtype=torch.float64)
    design[1, col] = bad
    with pytest.raises(ValueError, match=rf"{DESIGN_NAMES[col]!r} got .* in row 1; allowed"):
        env.reset(design=design)
    with pytest.raises(ValueError, match=DESIGN_NAMES[col]):
        env.set_design(design[1])
    low = tuple(1.0 if c != col else bad for c in range(9))
    with pytest.raises(ValueError, match="design_low"):
        make(TASK, num_envs=1, design_low=low, design_high=(2.0,) * 9)
    scales = np.ones(8)
    scales[col % 8] = bad
    with pytest.raises(ValueError, match=SEGMENT_NAMES[col % 8]):
        MorphologyBipedalWalker(morphology=scales)
    with pytest.raises(ValueError, match="9 values"):
        make(TASK, num_envs=1, design_low=(1.0,) * 8, design_high=(1.0,) * 8)


def test_design_sampling_at_reset_and_morphology_ranges():
    cols, low, high = morphology(1, "C")
    assert (cols, low, high) == ((8,), (0.75,), (1.25,))
    assert morphology(8, "A") == (tuple(range(8)), (1.0,) * 8, (1.25,) * 8)
    assert MORPHOLOGY_RANGES["B"] == (0.75, 1.0)
    for bad in (2, 1.0, True):
        with pytest.raises(ValueError, match=f"dim={bad!r} is invalid"):
            morphology(bad, "A")
    with pytest.raises(ValueError, match="range_name='D' is invalid"):
        morphology(1, "D")
    lo, hi = [1.0] * 9, [1.0] * 9
    lo[8], hi[8] = low[0], high[0]
    env = make(TASK, num_envs=4, design_low=tuple(lo), design_high=tuple(hi))
    d = env.design
    assert (d[:, :8] == 1).all() and ((d[:, 8] >= 0.75) & (d[:, 8] < 1.25)).all()
    assert len(set(d[:, 8].tolist())) == 4
    for row, walker in zip(d.numpy(), env.walkers, strict=True):  # the legs follow the drawn scale
        assert 2 * _half_extents(walker.legs[3])[1] == pytest.approx(row[8] * bw.LEG_H, rel=1e-6)


def test_failure_mask_zeroes_the_masked_sensors():
    env = make(TASK, num_envs=2)
    mask = torch.zeros(2, 24)
    mask[0, [0, 8, 23]] = 1.0
    env.set_failure_mask(mask)
    obs, *_ = env.step(torch.full((2, 4), 0.3))
    assert (obs["policy"][0, [0, 8, 23]] == 0).all() and (obs["failure_mask"] == mask).all()
    assert (obs["critic"][0, [8, 23]] != 0).all()  # contact and the last lidar ray see ground
    keep = mask[0] == 0
    assert torch.equal(obs["policy"][0, keep], obs["critic"][0, keep])
    assert torch.equal(obs["policy"][1], obs["critic"][1])
    sampled = make(TASK, num_envs=3, failure=FailureConfig(probability=1.0, entries=(4, 9)))
    o = sampled.get_observations()
    assert (o["policy"][:, [4, 9]] == 0).all() and (o["failure_mask"].sum(dim=1) == 2).all()


def test_harl_morphology_vec_env_and_evaluate_designs():
    from warp_spacebot.training.harl import MorphologyVecEnv, evaluate_designs

    cols, low, high = morphology(1, "C")
    g = torch.Generator().manual_seed(0)
    draws = []

    def sampler(k):
        v = low[0] + (high[0] - low[0]) * torch.rand(k, 1, generator=g, dtype=torch.float64)
        draws.append(v)
        return v

    env = make(TASK, num_envs=3, max_episode_steps=4)
    venv = MorphologyVecEnv(env, cols, sampler=sampler, record=True)
    assert torch.equal(env.design[:, 8:], draws[0]) and (env.design[:, :8] == 1).all()
    with torch.inference_mode():
        for _ in range(8):
            venv.step(torch.zeros(3, 4))
    assert len(draws) == 3 and len(venv.episodes) == 6  # two 4-step episodes per env
    assert torch.equal(env.design[:, 8:], draws[-1])
    # the legs were rebuilt at the restart
    for v, walker in zip(draws[-1][:, 0].tolist(), env.walkers, strict=True):
        assert 2 * _half_extents(walker.legs[2])[1] == pytest.approx(v * bw.LEG_H, rel=1e-6)

    designs = torch.tensor([[0.8], [1.0], [1.2]], dtype=torch.float64)
    policy = lambda obs: torch.full((obs.batch_size[0], 4), 0.5)  # noqa: E731
    ret = evaluate_designs(policy, TASK, designs, cols, max_steps=20)
    assert ret.shape == (3,) and torch.isfinite(ret).all() and len(set(ret.tolist())) == 3
    # the same as rolling out one walker with that design and evaluate_designs' seed
    one = make(TASK, num_envs=1, seed=12345 + 2)
    one.set_design([1.0] * 8 + [1.2])
    one.reset()
    total = sum(one.step(torch.full((1, 4), 0.5))[1].double() for _ in range(20))
    assert ret[2].item() == pytest.approx(total.item(), rel=1e-9)


def test_two_ppo_iterations_through_rsl_rl(tmp_path):
    from warp_spacebot.training.ppo import TINY, make_runner

    cfg = get_task(TASK).make_train_cfg(**TINY)
    runner = make_runner(TASK, cfg, log_dir=str(tmp_path), env_overrides={"max_episode_steps": 6})
    assert isinstance(runner.env, RslRlVecEnv) and isinstance(runner.env.env, BipedalWalkerEnv)
    runner.learn(num_learning_iterations=2)
    assert (tmp_path / "model_1.pt").is_file()
    runner.load(str(tmp_path / "model_1.pt"))
    act = runner.get_inference_policy()(runner.env.get_observations())
    assert act.shape == (cfg.num_envs, 4) and torch.isfinite(act).all()


def test_state_and_transition_are_explicit_about_box2d():
    env = make(TASK, num_envs=1)
    s = env.state
    assert s.shape == (1, 6) and s[0, 0] == pytest.approx(bw.TERRAIN_STEP * bw.TERRAIN_STARTPAD / 2,
                                                         abs=0.1)  # fmt: skip
    with pytest.raises(NotImplementedError, match="set_state"):
        env.set_state(s)
    with pytest.raises(NotImplementedError, match="differentiable"):
        env.transition(s, torch.zeros(1, 4), env.design)


def test_gym_vector_adapter_seeds_like_gymnasium_and_torch_copy_path_agrees():
    """GymVectorEnv seeds like gymnasium's vector envs; the torch-copy path agrees.

    ``reset(seed=s)`` seeds walker i with s + i; the torch-copy path (for non-CPU devices)
    gives the same numbers as the NumPy views.
    """
    from warp_spacebot.envs import GymVectorEnv

    vec = GymVectorEnv(make(TASK, num_envs=2))
    obs, _ = vec.reset(seed=11)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make("BipedalWalker-v3")] * 2)
    ref_obs, _ = ref.reset(seed=11)
    np.testing.assert_array_equal(obs, ref_obs)
    acts = _random_actions(1, 30, 2)
    copies = make(TASK, num_envs=2, seed=11)
    copies._np = None  # as on a CUDA device: torch copies instead of host views
    for t in range(30):
        o, r, te, _, _ = vec.step(acts[t])
        ro, rr, rte, _, _ = ref.step(acts[t])
        co, cr, cte, _, _ = copies.step(torch.from_numpy(acts[t]))
        np.testing.assert_array_equal(o, ro)
        np.testing.assert_array_equal(co["critic"].numpy(), ro)
        np.testing.assert_array_equal(r, rr.astype(np.float32))
        np.testing.assert_array_equal(cr.numpy(), rr.astype(np.float32))
        assert te.tolist() == rte.tolist() == cte.tolist()
