"""``spacebot train`` on the discrete tasks (issue 30, item 2): the evaluation maps the
policy's continuous output to the action index as training does, so CartPole and MountainCar
train, evaluate, report and resume like the space robot."""

import json

import pytest
import torch

from warp_spacebot.cli import main


def _train(out, task, *extra):
    argv = ["train", "--task", task, "--preset", "tiny", "--out", str(out), "--no-progress"]
    return main([*argv, *extra])


@pytest.mark.parametrize(("task", "length"), [("CartPole-v1", 500), ("MountainCar-v0", 200)])
def test_train_a_discrete_task_writes_its_report(tmp_path, capsys, task, length):
    out = tmp_path / "run"
    assert _train(out, task) == 0
    stdout = capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["task"] == task and report["iterations"] == 2
    assert [c["iteration"] for c in report["curve"]] == [1, 2]
    assert 1 <= report["mean_length"] <= length  # episodes were flown, within the time limit
    assert "oracle" not in report  # the oracle flies space robots only
    assert abs(sum(report["end_causes"].values()) - 1.0) < 1e-9
    # a classic task's line gives the return and episode length, no success rate or distance
    assert f"{task}: return " in stdout and "success" not in stdout.split("\n")[0]


def test_a_discrete_run_resumes_where_it_stopped(tmp_path, capsys):
    out = tmp_path / "run"
    assert _train(out, "CartPole-v1") == 0
    first = json.loads((out / "report.json").read_text())["curve"]
    assert _train(out, "CartPole-v1", "--iterations", "3") == 0
    report = json.loads((out / "report.json").read_text())
    assert report["iterations"] == 3
    assert report["curve"][:2] == first  # the first two entries are the first run's
    assert sorted(p.name for p in out.glob("model_*.pt")) == [
        "model_1.pt",
        "model_2.pt",
        "model_3.pt",
    ]


@pytest.mark.parametrize(("task", "n"), [("CartPole-v1", 2), ("MountainCar-v0", 3)])
def test_policy_fn_with_the_env_gives_action_indices(task, n):
    """What the evaluation rolls out: the inference policy's continuous actions binned to an
    index of the Discrete(n) space (the rollout used to get the raw floats, a ValueError)."""
    import dataclasses

    import warp_spacebot.envs as envs
    from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner
    from warp_spacebot.training.ppo.space import policy_fn

    runner = make_runner(task, dataclasses.replace(PPOConfig(**TINY), init_noise_std=3.0))
    env = envs.make(task, num_envs=64, seed=3)
    obs, _ = env.reset()
    raw = policy_fn(runner)(obs)
    acts = policy_fn(runner, env)(obs)
    assert acts.shape == (64, 1)
    assert set(acts.flatten().tolist()) <= set(map(float, range(n)))
    expect = torch.clamp(torch.floor(raw.reshape(-1, 1) + 0.5 * n), 0, n - 1)
    assert torch.equal(acts, expect)
