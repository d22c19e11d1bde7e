"""The rsl_rl boundary: only ``warp_spacebot.training.rsl_compat`` reaches into rsl_rl beyond
its public runner API (read from the source with ``ast``), and that module's runner and
helpers do what the rest of the package relies on."""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Source folders scanned: the package (pyproject.toml's package-dir) and the benchmarks.
SOURCES = ("warp_spacebot", "kernels", "training", "benchmarks")

#: The one module allowed to touch rsl_rl internals.
COMPAT = Path("training/rsl_compat.py")

#: Attributes of rsl_rl's runner and logger that are not its public runner API.
INTERNAL_ATTRS = frozenset(
    {
        "logger",
        "current_learning_iteration",
        "init_logging_writer",
        "stop_logging_writer",
        "abort_logging_writer",
        "save_model",
        "git_status_repos",
        "ep_extras",
        "rewbuffer",
        "lenbuffer",
        "tot_timesteps",
        "tot_time",
        "_configure_multi_gpu",
    }
)

#: Steps of rsl_rl's rollout loop: a module calling them on an algorithm forks ``learn``
#: (a PPO subclass overriding them calls them through ``super()``, which is allowed).
ROLLOUT_STEPS = frozenset({"process_env_step", "compute_returns"})

#: rsl_rl modules behind the runner (its logger and writers).
INTERNAL_MODULES = ("rsl_rl.utils.logger", "rsl_rl.utils.log_writer", "rsl_rl.utils.wandb")

#: Accesses that read the same names from the package's own objects: ``(file, source)``.
ALLOWED = frozenset(
    {
        # PPOConfig.logger: the writer's name in the train cfg rsl_rl is given
        ("training/ppo/config.py", "cfg.logger"),
    }
)


def _is_super_call(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "super"
    )


def rsl_internals(source: str, filename: str = "<string>") -> list[str]:
    """``"file:line: what"`` for every use of an rsl_rl internal in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        what = None
        if isinstance(node, ast.Attribute) and node.attr in INTERNAL_ATTRS | ROLLOUT_STEPS:
            # the source segment only for the few candidates: it re-reads the source each time
            segment = ast.get_source_segment(source, node)
            if node.attr in INTERNAL_ATTRS and (filename, segment) not in ALLOWED:
                what = f"rsl_rl internal attribute {segment}"
            elif node.attr in ROLLOUT_STEPS and not _is_super_call(node.value):
                what = f"rsl_rl rollout step {segment} (a forked learn loop)"
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            if any(m.startswith(INTERNAL_MODULES) for m in mods):
                what = f"import from {node.module}"
        elif isinstance(node, ast.Import):
            if any(a.name.startswith(INTERNAL_MODULES) for a in node.names):
                what = "import of " + ", ".join(a.name for a in node.names)
        if what is not None:
            found.append(f"{filename}:{node.lineno}: {what}")
    return found


def _scan(files) -> dict[Path, list[str]]:
    out = {}
    for f in files:
        rel = f.relative_to(ROOT)
        out[rel] = rsl_internals(f.read_text(encoding="utf-8"), rel.as_posix())
    return out


def _sources() -> list[Path]:
    files = [f for d in SOURCES for f in sorted((ROOT / d).rglob("*.py"))]
    return [f for f in files if ".venv" not in f.parts]


def test_only_the_compat_module_touches_rsl_rl_internals():
    files = _sources()
    assert ROOT / COMPAT in files and ROOT / "training/orchid/mission.py" in files
    scanned = _scan(files)
    outside = [hit for path, hits in scanned.items() if path != COMPAT for hit in hits]
    assert outside == [], "move these behind warp_spacebot.training.rsl_compat:\n" + "\n".join(
        outside
    )
    # not vacuous: the compat module's own uses are seen
    inside = "\n".join(scanned[COMPAT])
    for name in ("logger", "current_learning_iteration", "init_logging_writer"):
        assert name in inside, name


def test_the_check_finds_a_forked_learn_loop():
    """The rollout and logging calls of a hand-written ``learn`` (as the hard-gated mission
    trainer once had them) are each reported; a PPO subclass's hooks are not."""
    forked = """
from rsl_rl.utils.logger import Logger
def collect(runner, alg, env, obs):
    runner.logger.init_logging_writer()
    obs, rewards, dones, extras = env.step(alg.act(obs))
    alg.process_env_step(obs, rewards, dones, extras)
    runner.logger.process_env_step(rewards, dones, extras, None)
    alg.compute_returns(obs)
    runner.current_learning_iteration = 3
    lg = runner.logger
    if lg.writer is not None:
        lg.writer.flush()
"""
    hits = rsl_internals(forked)
    lines = sorted({int(h.split(":")[1]) for h in hits})
    assert lines == [2, 4, 6, 7, 8, 9, 10], hits
    hook = """
class P(PPO):
    def process_env_step(self, obs, rewards, dones, extras):
        super().process_env_step(obs, rewards, dones, extras)
    def compute_returns(self, obs):
        return super().compute_returns(obs)
"""
    assert rsl_internals(hook) == []
    assert rsl_internals("x = cfg.logger", "training/ppo/config.py") == []
    assert rsl_internals("x = cfg.logger", "training/harl.py") != []


# ------------------------------------------------------------------------------ the helpers


def _runner(tmp_path, runner_class=None):
    from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner

    cfg = dataclasses.replace(PPOConfig(**TINY), save_interval=1)
    kw = {} if runner_class is None else {"runner_class": runner_class}
    with contextlib.redirect_stdout(io.StringIO()):
        return make_runner("Pendulum-v1", cfg, log_dir=str(tmp_path), **kw)


def test_outer_loop_runner_keeps_one_writer_and_writes_no_checkpoints(tmp_path):
    from warp_spacebot.training.rsl_compat import (
        OuterLoopRunner,
        after_each_log,
        last_iteration,
    )

    runner = _runner(tmp_path, OuterLoopRunner)
    logged = []
    after_each_log(runner, lambda it, c, u: logged.append((it, c > 0, u > 0)))
    with contextlib.redirect_stdout(io.StringIO()):
        for it in (0, 1, 2):
            runner.learn_iteration(it)
            assert last_iteration(runner) == it
        runner.close_logs()
    assert logged == [(0, True, True), (1, True, True), (2, True, True)]
    assert len(list(tmp_path.glob("events.out.tfevents.*"))) == 1  # one writer, three calls
    assert list(tmp_path.glob("model_*.pt")) == []
    assert (tmp_path / "git").is_dir()  # rsl_rl's code state, written by the first learn


def test_iteration_helpers_and_a_plain_runner(tmp_path):
    """A plain rsl_rl runner: a second learn() repeats the last index unless stepped past."""
    from warp_spacebot.training.rsl_compat import (
        last_iteration,
        start_next_learn_at,
        step_past_last_iteration,
    )

    runner = _runner(tmp_path)
    with contextlib.redirect_stdout(io.StringIO()):
        runner.learn(num_learning_iterations=2)
        assert last_iteration(runner) == 1
        assert step_past_last_iteration(runner) == 2
        runner.learn(num_learning_iterations=1)
    assert last_iteration(runner) == 2
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == [
        "model_0.pt",
        "model_1.pt",
        "model_2.pt",
    ]
    start_next_learn_at(runner, 7)
    assert last_iteration(runner) == 7


def test_update_on_threads_sets_the_update_threads_and_restores_the_rollouts():
    """make_runner(update_threads=n): the update runs on n torch threads, the rollout and the
    caller keep theirs (also when the update raises); the losses are rsl_rl's."""
    import pytest
    import torch

    from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner
    from warp_spacebot.training.rsl_compat import update_on_threads

    with contextlib.redirect_stdout(io.StringIO()):
        runner = make_runner("Pendulum-v1", PPOConfig(**TINY), update_threads=2)
    seen = []
    update = runner.alg.update
    runner.alg.update = lambda: (seen.append(torch.get_num_threads()), update())[1]
    update_on_threads(runner, 2)  # the outer wrapper sets 2, the recording one sees it
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            runner.learn(num_learning_iterations=2)
        assert seen == [2, 2]
        assert torch.get_num_threads() == 1
        runner.alg.update = lambda: 1 / 0
        update_on_threads(runner, 2)
        with pytest.raises(ZeroDivisionError):
            runner.alg.update()
        assert torch.get_num_threads() == 1
        with pytest.raises(ValueError, match="threads"):
            update_on_threads(runner, 0)
    finally:
        torch.set_num_threads(before)
