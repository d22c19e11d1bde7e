"""A run folder that is damaged, edited by hand or shared: nothing damaged is used, nothing
finished is lost, one writer at a time, and a resumed seed is the same seed.

Damaged HARL progress and model files (the intact-newest rule), damaged job results of a
sweep (rerun, not a traceback), job keys and checkpoint names that point outside ``--out``,
the run-folder lock (live, stale, nested), ``--dry-run`` reading the folder, the hard-gated
mission's previous checkpoint, and an ORCHID run stopped and resumed that ends bit-identical
to the uninterrupted one.
"""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
import warnings

import pytest
import torch

from warp_spacebot.cli import main
from warp_spacebot.training.checkpoint import load_checkpoint, save_checkpoint
from warp_spacebot.training.experiments.common import (
    ExperimentFolderError,
    load_results,
    read_experiment,
    run_file,
)
from warp_spacebot.training.parallel import Job, read_result, run_jobs
from warp_spacebot.training.run_lock import LOCK_FILE, RunLockedError, read_lock, run_lock


def _damage_tensor(path) -> None:
    """Flip a byte inside the largest tensor record of a torch checkpoint."""
    import struct
    import zipfile

    with zipfile.ZipFile(path) as archive:
        info = max(archive.infolist(), key=lambda i: i.file_size)
    with open(path, "rb") as f:
        f.seek(info.header_offset + 26)
        name_len, extra_len = struct.unpack("<HH", f.read(4))
    data = bytearray(path.read_bytes())
    data[info.header_offset + 30 + name_len + extra_len + info.file_size // 2] ^= 0xFF
    path.write_bytes(bytes(data))


class _Cut(Exception):
    """A run killed mid-way (raised by the progress callback of :func:`_cut_at`)."""


def _cut_at(update: int):
    """A ``progress`` callback of ``train_harl`` that stops the run at system update
    ``update`` (after its checkpoint)."""

    def cut(entry):
        if entry.get("update") == update:
            raise _Cut

    return cut


# ---------------------------------------------------------------------------------------------
# HARL: a damaged progress or model file falls back to the newest intact outer update
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("damaged", ["progress", "model"])
def test_harl_resume_skips_a_damaged_newest_update(tmp_path, damaged):
    """3 outer updates, cut after 2; the second update's progress file (or its model file) is
    damaged: the resume warns, goes on after update 1 and ends with 3 updates, the first one
    kept as it was; no --no-resume needed."""
    from warp_spacebot.training.harl import harl_config, train_harl
    from warp_spacebot.training.ppo import TINY

    tiny = {"expert_iterations": 1, "policy_iterations": 1, "eval_designs": 2}
    cfg = harl_config(algo="hcp")  # no expert, no adversary: seconds
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY), system_updates=3,
                              **tiny)  # fmt: skip

    with pytest.raises(_Cut):
        train_harl(cfg, log_dir=str(tmp_path), progress=_cut_at(1))
    assert sorted(p.name for p in tmp_path.glob("progress_*.pt")) == [
        "progress_1.pt",
        "progress_2.pt",
    ]
    first = load_checkpoint(tmp_path / "progress_1.pt")["history"]
    it = first[-1]["iteration"]  # PPO iterations after update 1
    bad = tmp_path / ("progress_2.pt" if damaged == "progress" else f"model_{2 * it - 1}.pt")
    _damage_tensor(bad)
    with pytest.warns(UserWarning, match=rf"skipping outer update of .*progress_2\.pt.*{bad.name}"):
        res = train_harl(cfg, log_dir=str(tmp_path))
    assert [h["update"] for h in res.history] == [0, 1, 2]
    assert json.loads(json.dumps(res.history[:1])) == json.loads(json.dumps(first))
    assert res.history[-1]["iteration"] == 3 * it
    load_checkpoint(tmp_path / "progress_3.pt")  # the newest update is intact again
    load_checkpoint(bad)  # rewritten by the resumed run

    # started afresh in the same folder (resume=False) and cut after its first update: the
    # old run's later progress files are gone, so a resume continues this run, not that one
    with pytest.raises(_Cut):
        train_harl(cfg, log_dir=str(tmp_path), progress=_cut_at(1), resume=False)
    assert sorted(p.name for p in tmp_path.glob("progress_*.pt")) == [
        "progress_1.pt",
        "progress_2.pt",
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # nothing damaged: nothing skipped
        again = train_harl(cfg, log_dir=str(tmp_path))
    assert [h["update"] for h in again.history] == [0, 1, 2]


def test_harl_resume_retrains_a_damaged_expert_checkpoint(tmp_path):
    """HARL with an expert trained into expert/: its final checkpoint damaged after the first
    outer update, the resume warns and trains the expert again from its newest intact
    checkpoint (none here: from the start) instead of stopping at the damaged file."""
    from warp_spacebot.training.harl import harl_config, train_harl
    from warp_spacebot.training.ppo import TINY

    cfg = harl_config(algo="harl")
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **TINY),
                              expert_ppo=dataclasses.replace(cfg.ppo, **TINY), system_updates=2,
                              expert_iterations=1, policy_iterations=1, eval_designs=2)  # fmt: skip

    with pytest.raises(_Cut):
        train_harl(cfg, log_dir=str(tmp_path), progress=_cut_at(0))
    expert = tmp_path / "expert" / "model_0.pt"
    _damage_tensor(expert)
    with pytest.warns(UserWarning, match=r"model_0\.pt.*the expert's training resumes"):
        res = train_harl(cfg, log_dir=str(tmp_path))
    assert [h["update"] for h in res.history] == [0, 1]
    load_checkpoint(expert)  # trained again: intact


# ---------------------------------------------------------------------------------------------
# Sweeps: a damaged finished result is not done
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "damage",
    [b'{"value": 1', b"\xff\xfe\x00", b"[1, 2]", b""],  # cut, not text, not an object, empty
)
def test_a_damaged_job_result_is_run_again(tmp_path, damage):
    jobs = [Job(key=k, fn="builtins:dict", kwargs={"value": v}) for k, v in (("a", 1), ("b", 2))]
    assert run_jobs(jobs, out_dir=tmp_path, progress=False) == {"a": {"value": 1},
                                                                "b": {"value": 2}}  # fmt: skip
    (tmp_path / "a.json").write_bytes(damage)
    b_stat = (tmp_path / "b.json").stat()
    assert read_result(tmp_path / "a.json")[0] is None and read_result(tmp_path / "a.json")[1]
    with pytest.warns(UserWarning, match=r"job result '.*a\.json' is damaged .*running job 'a'"):
        again = run_jobs(jobs, out_dir=tmp_path, progress=False)
    assert again == {"a": {"value": 1}, "b": {"value": 2}}
    assert json.loads((tmp_path / "a.json").read_text()) == {"value": 1}  # rerun, rewritten
    assert (tmp_path / "a.json.damaged").read_bytes() == damage  # kept for a look
    assert (tmp_path / "b.json").stat().st_ino == b_stat.st_ino  # the intact one was reused


def test_a_baseline_rerun_runs_a_damaged_trial_again(tmp_path, monkeypatch):
    """A random search of 2 trials; trial 1's result file cut short by hand: the rerun warns,
    runs that trial again (and only it) and reports both, as the first run did."""
    from warp_spacebot.training.orchid import baselines
    from warp_spacebot.training.orchid.baselines import BaselineConfig, run_baseline
    from warp_spacebot.training.ppo import TINY, PPOConfig

    cfg = BaselineConfig(task="CartPole-Thesis-v0", method="random", ppo=PPOConfig(**TINY),
                         eval_envs=2, inner_iterations=1, trials=2)  # fmt: skip
    first = run_baseline(cfg, out_dir=str(tmp_path))
    (damaged,) = [p for p in (tmp_path / "trials").glob("*.json") if p.stem.endswith("1")]
    damaged.write_text(damaged.read_text()[:25])
    ran = []
    real = baselines.run_trial

    def spy(**kw):
        ran.append(kw)
        return real(**kw)

    monkeypatch.setattr(baselines, "run_trial", spy)
    with pytest.warns(UserWarning, match=rf"{damaged.name}' is damaged"):
        again = run_baseline(cfg, out_dir=str(tmp_path))
    assert len(ran) == 1 and again["resumed"] == 1
    assert [t["design"] for t in again["trials"]] == [t["design"] for t in first["trials"]]


def test_load_results_leaves_out_a_damaged_result(tmp_path):
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    (jobs / "a.json").write_text(json.dumps({"experiment": "orchid", "seed": 0}))
    (jobs / "b.json").write_text('{"experiment": "orchid", "se')
    with pytest.warns(UserWarning, match=r"damaged job result '.*b\.json'"):
        assert load_results(str(tmp_path), "orchid") == [{"experiment": "orchid", "seed": 0}]


def test_dry_run_reads_the_folder_it_reports_on(tmp_path, capsys):
    out = tmp_path / "exp"
    argv = ["experiment", "orchid", "--tiny", "--dry-run", "--seeds", "3", "--out", str(out)]
    argv += ["--only", "cartpole.ppo.orchid-k1"]
    (out / "jobs").mkdir(parents=True)
    (out / "jobs" / "cartpole.ppo.orchid-k1.s0.json").write_text('{"experiment": "orchid"}')
    (out / "jobs" / "cartpole.ppo.orchid-k1.s1.json").write_text('{"experiment": "orc')
    (out / "runs" / "cartpole.ppo.orchid-k1.s2").mkdir(parents=True)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "3 run(s)" in text and "1 done, 2 to run" in text
    assert "cartpole.ppo.orchid-k1.s0: done" in text
    assert "cartpole.ppo.orchid-k1.s1: to run again (its result file is damaged)" in text
    assert "cartpole.ppo.orchid-k1.s2: to run (resumes in its run folder)" in text
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before  # nothing written


# ---------------------------------------------------------------------------------------------
# Hand-edited experiment folders cannot point outside --out
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["../../outside", "runs/x", "/abs/path", ".hidden", 7])
def test_a_job_key_read_back_that_is_a_path_is_refused(tmp_path, key, capsys):
    exp = {"experiment": "orchid", "budget": {}, "jobs": [{"key": "ok.s0"}, {"key": key}]}
    (tmp_path / "experiment.json").write_text(json.dumps(exp))
    with pytest.raises(ExperimentFolderError, match=r"experiment\.json: jobs\[1\]\.key="):
        read_experiment(str(tmp_path))
    argv = ["experiment", "orchid", "--tiny", "--dry-run", "--out", str(tmp_path)]
    assert main([*argv, "--only", "cartpole.ppo.orchid-k1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spacebot experiment orchid: error: ")
    assert "jobs[1].key=" in err[0] and "no path separators" in err[0]


def test_a_damaged_experiment_json_is_refused_naming_it(tmp_path):
    (tmp_path / "experiment.json").write_text('{"experiment": "orchid", "jo')
    with pytest.raises(ExperimentFolderError, match=r"experiment\.json' cannot be read"):
        read_experiment(str(tmp_path))


@pytest.mark.parametrize(
    "value",
    [
        "../../../etc/passwd",
        "runs/expert.s0/../../../x.pt",
        "runs/other.s0/model_1.pt",  # another job's folder
        "runs/expert.s0/sub/model_1.pt",
        os.path.join(os.sep, "elsewhere", "model_1.pt"),  # absolute
        None,
    ],
)
def test_a_checkpoint_name_read_back_must_lie_in_its_run_folder(tmp_path, value):
    with pytest.raises(ExperimentFolderError, match=r"jobs/expert\.s0\.json: checkpoint="):
        run_file(str(tmp_path), value, "expert.s0", "jobs/expert.s0.json: checkpoint")
    good = run_file(str(tmp_path), "runs/expert.s0/model_1.pt", "expert.s0", "x")
    assert good == os.path.join(str(tmp_path), "runs", "expert.s0", "model_1.pt")


# ---------------------------------------------------------------------------------------------
# One writer per run folder
# ---------------------------------------------------------------------------------------------

_HOLDER = textwrap.dedent(
    """
    import sys, time
    from warp_spacebot.training.run_lock import run_lock
    with run_lock(sys.argv[1], "orchid"):
        print("held", flush=True)
        sys.stdin.read()  # until the test closes our stdin
    """
)


@pytest.fixture
def holder(tmp_path):
    """A live process that holds the lock of ``tmp_path / "run"``."""
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(run)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "held"
    yield run, proc
    proc.stdin.close()
    proc.wait(timeout=60)


def test_a_live_lock_refuses_a_second_writer(holder, capsys):
    run, proc = holder
    assert read_lock(run)["pid"] == proc.pid
    with pytest.raises(RunLockedError, match=rf"in use by another run: pid {proc.pid} on host"):
        with run_lock(run, "orchid"):
            pass
    argv = ["orchid", "--task", "CartPole-Thesis-v0", "--iterations", "1", "--out", str(run)]
    assert main(argv) == 2  # refused before any work
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spacebot orchid: error: run folder ")
    assert f"pid {proc.pid}" in err[0] and "allowed: wait for that run to end" in err[0]
    assert sorted(p.name for p in run.iterdir()) == [LOCK_FILE]  # nothing written
    assert read_lock(run)["pid"] == proc.pid  # the owner's lock untouched


def test_the_lock_is_released_at_exit(holder):
    run, proc = holder
    proc.stdin.close()
    assert proc.wait(timeout=60) == 0
    assert not (run / LOCK_FILE).exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean release leaves nothing to take over
        with run_lock(run, "harl"):
            assert read_lock(run)["pid"] == os.getpid()


@pytest.mark.parametrize("content", ["dead-pid", "garbage", "empty-but-there"])
def test_a_stale_lock_is_taken_over_with_a_warning(tmp_path, content):
    run = tmp_path / "run"
    run.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)  # that process has ended: its lock is stale
    text = {
        "dead-pid": json.dumps({"pid": pid, "host": "h1", "command": "orchid"}),
        "garbage": "\x00\x01 not json",
        "empty-but-there": " ",
    }[content]
    (run / LOCK_FILE).write_text(text)
    with pytest.warns(UserWarning, match=r"taking over the lock left by"):
        with run_lock(run, "train"):
            info = read_lock(run)
            assert info["pid"] == os.getpid() and info["command"] == "train"
            with run_lock(run, "train"):  # nested in the same process: allowed
                pass
            assert (run / LOCK_FILE).exists()  # still held after the nested block
    assert not (run / LOCK_FILE).exists()


# ---------------------------------------------------------------------------------------------
# The hard-gated mission's checkpoint keeps the one before
# ---------------------------------------------------------------------------------------------


class _Trainer:
    """What train_mission_orchid's checkpoint helpers need of a MissionOrchid."""

    def __init__(self, iteration=0):
        self.iteration = iteration

    def save(self, path):
        save_checkpoint(path, {"iteration": self.iteration, "w": torch.arange(64.0)})

    def load(self, path, resume=False):
        self.iteration = load_checkpoint(path)["iteration"]


@pytest.mark.parametrize("damage", ["flip", "truncate"])
def test_mission_checkpoint_falls_back_to_the_previous_one(tmp_path, damage):
    from warp_spacebot.training.orchid import mission as om

    ckpt = str(tmp_path / om.CHECKPOINT)
    for it in (4, 8):
        om._save_keeping_previous(_Trainer(it), ckpt)
    assert load_checkpoint(tmp_path / om.PREVIOUS_CHECKPOINT)["iteration"] == 4
    if damage == "flip":
        _damage_tensor(tmp_path / om.CHECKPOINT)
    else:
        data = (tmp_path / om.CHECKPOINT).read_bytes()
        (tmp_path / om.CHECKPOINT).write_bytes(data[:-30])
    trainer = _Trainer()
    with pytest.warns(UserWarning, match=r"skipping checkpoint '.*checkpoint\.pt'"):
        om._resume_newest_intact(trainer, ckpt)
    assert trainer.iteration == 4


# ---------------------------------------------------------------------------------------------
# ORCHID: stopped and resumed, the same seed ends where the uninterrupted one does
# ---------------------------------------------------------------------------------------------


def _orchid_cfg(controller="ppo"):
    from warp_spacebot.training.orchid import orchid_config
    from warp_spacebot.training.ppo import TINY

    task = "CartPole-Thesis-v0" if controller == "ppo" else "CartPoleContinuous-Thesis-v0"
    cfg = orchid_config(task, "quick", controller=controller)
    # 32 steps per rollout: episodes finish inside rollouts and run across them (ORCHID's
    # direct objective keeps their running returns and designs between iterations)
    tiny = {**TINY, "logger": "tensorboard", "save_interval": 50, "num_steps_per_env": 32}
    return dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **tiny), design_lr=0.2)


def _final(res):
    """Everything a run ends with: weights, optimiser, design distribution, history."""
    alg = res.runner.alg
    state = {f"actor.{k}": v for k, v in alg.actor.state_dict().items()}
    state.update({f"critic.{k}": v for k, v in alg.critic.state_dict().items()})
    state.update({f"design.{k}": v for k, v in alg.design_dist.state_dict().items()})
    history = [{k: v for k, v in h.items() if "second" not in k} for h in res.history]
    return state, history, res.metrics


@pytest.mark.parametrize("controller", ["ppo", "pid"])
def test_orchid_stopped_and_resumed_ends_where_the_uninterrupted_run_does(
    tmp_path, monkeypatch, controller
):
    """4 iterations at once, or 2 then a resume to 4 (a new runner in the same process, as a
    killed and restarted run builds it): bit-identical weights, design distribution, design
    history and evaluation."""
    from warp_spacebot.training import checkpoint as ck
    from warp_spacebot.training.orchid import train_orchid

    cfg = _orchid_cfg(controller)
    whole = _final(train_orchid(cfg, iterations=4, out_dir=str(tmp_path / "whole"), eval_envs=2))
    part = str(tmp_path / "part")
    train_orchid(cfg, iterations=2, out_dir=part, eval_envs=2)
    torch.manual_seed(12345)  # whatever ran in between: the resume restores the streams
    resumed = _final(train_orchid(cfg, iterations=4, out_dir=part, eval_envs=2))
    assert set(resumed[0]) == set(whole[0])
    assert all(torch.equal(resumed[0][k], whole[0][k]) for k in whole[0])
    assert resumed[1] == whole[1] and resumed[2] == whole[2]

    # the controls (so the comparison can fail): a resume that restores no run state, and one
    # whose checkpoint lacks the algorithm's buffers (ORCHID's running episodes), both differ
    with monkeypatch.context() as m:
        m.setattr(ck.CheckpointRunner, "restore_run_state", lambda self: False)
        train_orchid(cfg, iterations=2, out_dir=str(tmp_path / "blind"), eval_envs=2)
        blind = _final(train_orchid(cfg, iterations=4, out_dir=str(tmp_path / "blind"),
                                    eval_envs=2))  # fmt: skip
    assert not all(torch.equal(blind[0][k], whole[0][k]) for k in whole[0])
    if controller == "ppo":  # at this size the PID run does not depend on them
        real = ck.capture_run_state
        with monkeypatch.context() as m:
            m.setattr(ck, "capture_run_state", lambda env=None, alg=None: real(env))
            train_orchid(cfg, iterations=2, out_dir=str(tmp_path / "no-alg"), eval_envs=2)
            no_alg = _final(train_orchid(cfg, iterations=4, out_dir=str(tmp_path / "no-alg"),
                                         eval_envs=2))  # fmt: skip
        assert not all(torch.equal(no_alg[0][k], whole[0][k]) for k in whole[0])


@pytest.mark.slow
def test_a_mission_run_stopped_and_resumed_ends_where_the_uninterrupted_one_does(
    tmp_path, monkeypatch
):
    """Hard-gated ORCHID (one sub-mission, tiny): 4 iterations at once, or 2 then a resume to
    4: the same design and history; a resume that restores no run state differs."""
    from warp_spacebot.training.orchid import mission as om

    cfg = om.mission_orchid_config("inner-bp", "tiny", sub_missions=("relocate",),
                                   eval_episodes=2)  # fmt: skip

    def run(folder, iterations):
        return om.train_mission_orchid(cfg, out_dir=tmp_path / folder, iterations=iterations,
                                       evaluate=False)  # fmt: skip

    whole = run("whole", 4)
    run("part", 2)
    torch.manual_seed(999)  # whatever ran in between
    resumed = run("part", 4)
    assert resumed.design == whole.design and resumed.design_std == whole.design_std
    timeless = [{k: v for k, v in h.items() if "second" not in k} for h in whole.report["history"]]
    assert [
        {k: v for k, v in h.items() if "second" not in k} for h in resumed.report["history"]
    ] == timeless
    monkeypatch.setattr(om, "restore_run_state", lambda *a, **k: None)  # the control
    run("blind", 2)
    assert run("blind", 4).design != whole.design
