"""SIGKILL each long-running command mid-run, rerun it: at most one checkpoint interval is lost
(every checkpoint the killed run left is reused, not rewritten) and the final report has the
structure of an uninterrupted run's."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from warp_spacebot.cli import main

pytestmark = pytest.mark.slow


def _shape(x):
    """The structure of a report: keys, list element structure and value kinds, no values."""
    if isinstance(x, dict):
        return {k: _shape(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_shape(x[0])] if x else []
    if isinstance(x, bool) or x is None:
        return type(x).__name__
    return "number" if isinstance(x, (int, float)) else type(x).__name__


def _files(folder: Path, pattern: str) -> dict[str, tuple[int, int]]:
    """``{relative path: (inode, mtime_ns)}``: a rewritten file (atomic replace) changes both."""
    return {
        str(p.relative_to(folder)): (p.stat().st_ino, p.stat().st_mtime_ns)
        for p in folder.glob(pattern)
        if p.is_file()
    }


def _kill_when(argv: list[str], log: Path, ready, timeout: float = 240.0) -> str:
    """Run ``spacebot argv`` in a subprocess and SIGKILL it once ``ready()`` holds.

    Returns:
        The killed run's console output.
    """
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "warp_spacebot.cli", *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
        )
        t0 = time.monotonic()
        try:
            while not ready():
                assert proc.poll() is None, f"the run ended before the kill:\n{log.read_text()}"
                assert time.monotonic() - t0 < timeout, "the run reached no checkpoint"
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return log.read_text()


def _iterations_started(console: str) -> int:
    """The highest rsl_rl "Learning iteration i/N" index the console shows, -1 for none."""
    found = [int(i) for i in re.findall(r"Learning iteration\s+(\d+)/", console)]
    return max(found, default=-1)


def test_orchid_killed_mid_run_resumes_from_its_last_checkpoint(tmp_path):
    """Checkpoints every iteration: killed after iteration 1's checkpoint, the rerun loads
    the newest one, keeps every checkpoint there and trains the remaining iterations only."""
    run = tmp_path / "run"
    argv = [
        "orchid",
        "--task",
        "Pendulum-v1",
        "--iterations",
        "4",
        "--save-interval",
        "1",
        "--out",
        str(run),
    ]
    console = _kill_when(argv, tmp_path / "killed.log", lambda: (run / "model_1.pt").exists())
    started = _iterations_started(console)
    kept = _files(run, "model_*.pt")
    last = max(int(re.findall(r"\d+", k)[0]) for k in kept)  # 1, or later if killed late
    assert "report.json" not in os.listdir(run) and started >= 1
    assert main(argv) == 0
    report = json.loads((run / "report.json").read_text())
    assert report["resumed_iterations"] == last + 1 and started - last <= 1  # one interval
    assert {k: v for k, v in _files(run, "model_*.pt").items() if k in kept} == kept
    assert report["iterations"] == 4 and len(report["history"]) == 4
    assert report["env_steps_per_s"] == pytest.approx(report["env_steps"] / report["seconds"])
    fresh = tmp_path / "fresh"
    assert main(["orchid", "--task", "Pendulum-v1", "--iterations", "1", "--out", str(fresh)]) == 0
    assert _shape(report) == _shape(json.loads((fresh / "report.json").read_text()))
    # the same seed, never killed, ends exactly where the killed and resumed one does (the
    # checkpoints hold every RNG stream and the env's and ORCHID's buffers)
    whole = tmp_path / "whole"
    assert main([*argv[:-1], str(whole)]) == 0
    uninterrupted = json.loads((whole / "report.json").read_text())

    def timeless(history):
        return [{k: v for k, v in h.items() if "second" not in k} for h in history]

    assert report["design"] == uninterrupted["design"]
    assert report["design_std"] == uninterrupted["design_std"]
    assert timeless(report["history"]) == timeless(uninterrupted["history"])
    assert report["metrics"] == uninterrupted["metrics"]


def test_harl_killed_during_expert_training_resumes_the_expert(tmp_path):
    """--tiny (expert checkpointed every iteration): killed once the expert's first checkpoint
    is there, the rerun continues the expert from it instead of from iteration 0."""
    run = tmp_path / "run"
    argv = ["harl", "--algo", "harl", "--tiny", "--out", str(run)]
    expert = run / "expert"
    _kill_when(argv, tmp_path / "killed.log", lambda: (expert / "model_0.pt").exists())
    kept = _files(run, "expert/model_*.pt")
    if any(run.glob("progress_*.pt")):  # killed late: the outer update it commits is kept too
        kept.update({**_files(run, "model_*.pt"), **_files(run, "adversary_*.pt")})
    assert not (run / "report.json").exists()
    assert main(argv) == 0
    now = {
        **_files(run, "expert/model_*.pt"),
        **_files(run, "model_*.pt"),
        **_files(run, "adversary_*.pt"),
    }
    assert {k: v for k, v in now.items() if k in kept} == kept  # nothing redone
    assert "expert/model_1.pt" in now  # the expert finished (2 iterations in --tiny)
    report = json.loads((run / "report.json").read_text())
    fresh = tmp_path / "fresh"
    assert main(["harl", "--algo", "harl", "--tiny", "--out", str(fresh)]) == 0
    assert _shape(report) == _shape(json.loads((fresh / "report.json").read_text()))


def test_baselines_killed_mid_search_keep_their_finished_trials(tmp_path):
    run = tmp_path / "run"
    argv = [
        "baselines",
        "--task",
        "CartPole-v1",
        "--method",
        "random",
        "--trials",
        "2",
        "--inner-iterations",
        "1",
        "--backend",
        "serial",
        "--out",
        str(run),
    ]
    _kill_when(argv, tmp_path / "killed.log", lambda: (run / "trials" / "0000.json").exists())
    kept = _files(run, "trials/*.json")
    assert kept and len(kept) < 2 and not (run / "report.json").exists()
    assert main(argv) == 0
    report = json.loads((run / "report.json").read_text())
    assert report["resumed"] == len(kept) and len(report["trials"]) == 2  # one trial lost at most
    assert {k: v for k, v in _files(run, "trials/*.json").items() if k in kept} == kept
    fresh = tmp_path / "fresh"
    assert main([*argv[:6], "1", *argv[7:-1], str(fresh)]) == 0  # one trial: same structure
    assert _shape(report) == _shape(json.loads((fresh / "report.json").read_text()))


def test_experiment_killed_mid_job_resumes_the_job(tmp_path):
    """A PPO job (checkpoints every iteration in --tiny) killed after its second checkpoint:
    the rerun resumes it from its newest checkpoint, keeping every earlier one."""
    run = tmp_path / "run"
    argv = "experiment orchid --tiny --seeds 1 --backend serial --only pendulum.ppo.ppo".split()
    argv += ["--out", str(run)]
    job = run / "runs" / "pendulum.ppo.ppo.s0"
    _kill_when(argv, tmp_path / "killed.log", lambda: (job / "model_1.pt").exists())
    kept = _files(job, "model_*.pt")
    assert kept and not (run / "jobs" / "pendulum.ppo.ppo.s0.json").exists()
    assert main(argv) == 0
    assert {k: v for k, v in _files(job, "model_*.pt").items() if k in kept} == kept
    result = json.loads((run / "jobs" / "pendulum.ppo.ppo.s0.json").read_text())
    assert result["env_steps"] > 0 and result["seconds"] > 0
    report = json.loads((run / "report.json").read_text())
    fresh = tmp_path / "fresh"
    assert main([*argv[:-1], str(fresh)]) == 0
    assert _shape(report) == _shape(json.loads((fresh / "report.json").read_text()))


def test_train_killed_mid_run_resumes_from_its_last_checkpoint(tmp_path):
    """spacebot train checkpoints after every evaluation chunk (1 iteration in the tiny
    preset): killed after the first, the rerun keeps it, trains the rest and reports the
    uninterrupted run's structure; the learning curve holds every chunk once, also when the
    kill came between a checkpoint and ``curve.json`` (the race CI once hit)."""
    run = tmp_path / "run"
    argv = [
        "train",
        "--task",
        "space-robot/inner-bp/grasp",
        "--preset",
        "tiny",
        "--iterations",
        "4",
        "--no-progress",
        "--out",
        str(run),
    ]
    _kill_when(argv, tmp_path / "killed.log", lambda: (run / "model_1.pt").exists())
    kept = _files(run, "model_*.pt")
    assert "report.json" not in os.listdir(run) and "model_1.pt" in kept
    # the kill may land after model_1.pt and before curve.json: make that the case
    (run / "curve.json").unlink(missing_ok=True)
    assert main(argv) == 0
    after = _files(run, "model_*.pt")
    for name, stamp in kept.items():  # reused, not rewritten
        assert after[name] == stamp, name
    assert sorted(after) == [f"model_{i}.pt" for i in range(1, 5)]
    report = json.loads((run / "report.json").read_text())
    assert report["iterations"] == 4 and report["env_steps"] == 4 * 4 * 8
    assert [c["iteration"] for c in report["curve"]] == [1, 2, 3, 4]
    fresh = tmp_path / "fresh"
    assert main(argv[:-1] + [str(fresh)]) == 0
    assert _shape(json.loads((fresh / "report.json").read_text())) == _shape(report)
