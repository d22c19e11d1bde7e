"""The one module that reaches into rsl_rl beyond its public runner API (rsl-rl-lib 5.5).

Everywhere else the package uses rsl_rl through what it documents and keeps:
``OnPolicyRunner(env, train_cfg, log_dir, device)``, ``learn``, ``save``, ``load``,
``get_inference_policy``, ``runner.alg`` (and ``runner.env`` / ``runner.cfg``), the
``class_name`` entries of the train cfg, and the hooks of a ``PPO`` or ``MLPModel`` subclass
(``construct_algorithm``, ``update``, ``process_env_step`` through ``super()``, ``save``,
``load``). What is not in that list lives here, behind small functions, so that a change
upstream (the logger's keyword signatures, where the writer sits, the iteration counter) is
fixed in one file; ``tests/training/test_rsl_compat.py`` fails when another module of the
package touches these internals.

What this module knows about rsl_rl:

* ``runner.current_learning_iteration``: the index of the last iteration a ``learn`` ran (or
  a ``load`` restored); the next ``learn`` starts *at* it, so it repeats that index
  (:func:`last_iteration`, :func:`start_next_learn_at`, :func:`step_past_last_iteration`).
* ``runner.logger``: rsl_rl's ``Logger``. ``learn`` calls ``logger.log(it=..., collect_time=
  ..., learn_time=..., ...)`` once per iteration (:func:`after_each_log`), opens a new
  writer in every ``learn`` call (``init_logging_writer``: a new tensorboard event file and
  the ``git/`` folder) and stops it at the end (``stop_logging_writer``, which matters for
  the W&B and Neptune writers); ``logger.save_model`` uploads a checkpoint to those
  services (:func:`upload_checkpoint`); ``logger.writer`` is the writer
  (:func:`flush_logs`).
* ``runner.alg.update``: the one call of ``learn`` between two rollouts; :func:`update_on_threads`
  wraps it (on the instance) to run on more torch threads than the rollout (issue 27).
* :class:`OuterLoopRunner`: an ``OnPolicyRunner`` for a training loop of the package's own
  that calls ``learn(num_learning_iterations=1)`` once per outer iteration (the hard-gated
  ORCHID mission, :mod:`warp_spacebot.training.orchid.mission`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

__all__ = [
    "OuterLoopRunner",
    "after_each_log",
    "flush_logs",
    "last_iteration",
    "start_next_learn_at",
    "step_past_last_iteration",
    "update_on_threads",
    "upload_checkpoint",
]


# ---------------------------------------------------------------------------------------------
# The iteration counter
# ---------------------------------------------------------------------------------------------


def last_iteration(runner: OnPolicyRunner) -> int:
    """Index of the last iteration ``runner`` ran or loaded (0 for a new runner); the next
    ``learn`` starts at this index (rsl_rl repeats it)."""
    return int(runner.current_learning_iteration)


def start_next_learn_at(runner: OnPolicyRunner, iteration: int) -> None:
    """Make the next ``runner.learn`` start at iteration index ``iteration`` (its logs,
    checkpoint names and the index a ``save`` records)."""
    runner.current_learning_iteration = int(iteration)


def step_past_last_iteration(runner: OnPolicyRunner) -> int:
    """After a ``learn`` (or a ``load``): make the next ``learn`` start one index after the
    last one, so that indices (and checkpoint names) never repeat. Returns that index."""
    start_next_learn_at(runner, last_iteration(runner) + 1)
    return last_iteration(runner)


# ---------------------------------------------------------------------------------------------
# The logger
# ---------------------------------------------------------------------------------------------


def after_each_log(runner: OnPolicyRunner, callback: Callable[[int, float, float], None]) -> None:
    """Call ``callback(it, collect_time, learn_time)`` after rsl_rl logs each iteration of a
    ``learn`` (its index and rsl_rl's own rollout and update timings [s]).

    Callbacks chain: each call adds one, run in the order they were added.
    """
    log = runner.logger.log

    def logged(*args: Any, **kw: Any) -> None:
        log(*args, **kw)
        callback(int(kw["it"]), float(kw.get("collect_time", 0.0)), float(kw["learn_time"]))

    runner.logger.log = logged


def upload_checkpoint(runner: OnPolicyRunner, path: str) -> None:
    """Hand a checkpoint file the runner saved to its external log service (W&B, Neptune;
    nothing for tensorboard), as rsl_rl's own ``save`` does."""
    runner.logger.save_model(path, last_iteration(runner))


def flush_logs(runner: OnPolicyRunner) -> None:
    """Write the runner's buffered log entries to disk (tensorboard flushes every 10 s
    otherwise); nothing when the runner has no open writer (no log dir)."""
    writer = runner.logger.writer
    if writer is not None and hasattr(writer, "flush"):
        writer.flush()


# ---------------------------------------------------------------------------------------------
# Torch threads of the update
# ---------------------------------------------------------------------------------------------


def update_on_threads(runner: OnPolicyRunner, threads: int) -> None:
    """Run the algorithm's ``update`` (rsl_rl's PPO epochs, or a subclass's) on ``threads``
    torch intra-op threads and restore the caller's count after it, so that the rollout (one
    Warp CPU launch after another and small policy batches) keeps its own.

    The same algorithm and the same numbers up to float rounding (a matmul split over threads
    sums in another order). It pays only where a second core is free during the update: on a
    2-core machine that others load, libgomp's spin-waiting threads make it many times slower
    unless ``OMP_WAIT_POLICY=PASSIVE`` is set before torch loads (measured in
    ``benchmarks/bench_space_robot_env.py``, which times both).
    """
    if int(threads) < 1:
        raise ValueError(f"threads={threads!r} is invalid; allowed: an int >= 1")
    update = runner.alg.update

    def update_threaded(*args: Any, **kw: Any) -> Any:
        before = torch.get_num_threads()
        torch.set_num_threads(int(threads))
        try:
            return update(*args, **kw)
        finally:
            torch.set_num_threads(before)

    runner.alg.update = update_threaded


# ---------------------------------------------------------------------------------------------
# A runner driven one iteration at a time
# ---------------------------------------------------------------------------------------------


class OuterLoopRunner(OnPolicyRunner):
    """rsl_rl's ``OnPolicyRunner`` for an outer loop that runs one ``learn`` iteration at a
    time (``learn(num_learning_iterations=1)``, through :meth:`learn_iteration`).

    The rollout, ``alg.update()`` (the ``class_name`` algorithm's), the logging and the
    timings are rsl_rl's ``learn``, unchanged. Two things differ, both because the outer loop
    calls ``learn`` once per iteration:

    * one log writer for the runner's life: rsl_rl opens a new one in every ``learn`` (a new
      tensorboard event file each iteration, and writers that are never closed); here the
      first ``learn`` opens it, later calls keep it, and :meth:`close_logs` flushes and stops
      it;
    * ``save`` writes nothing: rsl_rl saves ``model_<it>.pt`` at the end of every ``learn``;
      the outer loop's own checkpoint holds ``alg.save()`` and is the run's commit point.

    Args:
        env, train_cfg, log_dir, device: As ``OnPolicyRunner``.
    """

    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu"):
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        logger = self.logger
        open_writer, self._stop_writer = logger.init_logging_writer, logger.stop_logging_writer
        opened = []

        def open_once() -> None:
            if not opened:
                open_writer()
                opened.append(True)

        logger.init_logging_writer = open_once
        logger.stop_logging_writer = lambda: None  # :meth:`close_logs` stops it

    def learn_iteration(self, iteration: int) -> None:
        """Run iteration ``iteration`` (index) of the outer loop: one rsl_rl ``learn``
        iteration logged under that index."""
        start_next_learn_at(self, iteration)
        self.learn(num_learning_iterations=1)

    def save(self, path: str, infos: dict | None = None) -> None:
        """Write nothing (see the class docstring)."""

    def close_logs(self) -> None:
        """Flush the writer and stop it (a no-op for a runner without log dir)."""
        flush_logs(self)
        self._stop_writer()
