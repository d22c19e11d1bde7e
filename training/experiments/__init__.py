"""The thesis experiments: ORCHID (sec. 5.2) and HARL (sec. 6.2), from runs to tables and figures.

``spacebot experiment orchid`` (tables 5.1-5.4, figs. 5.4-5.5) runs, for every classic task of
sec. 5.2 and every seed, one job per method:

* ``orchid-k1`` ... ``orchid-k10``, ``orchid-episode``: ORCHID with the PPO controller and
  gradient horizon k (sec. 5.2.3; ``orchid-k1`` is "ORCHID" in tables 5.2-5.3);
  ``orchid-k1`` with ``control="pid"``: ORCHID-PID (algorithm 2) on CartPole and Pendulum;
* ``ppo``: PPO on the initial design alone (the controller without design updates, sec. 5.2.5);
* ``grid``, ``random``, ``cmaes``: the design searches of sec. 5.2.2
  (:func:`~warp_spacebot.training.orchid.baselines.run_baseline`), with a PPO inner loop and, where
  ORCHID-PID runs, with a PID inner loop too ("the same baselines are used for the PPO and
  PID control options"); their results fill the PID rows of tables 5.2-5.3 and fig. 5.5;

``spacebot experiment space`` (table 5.4 and sec. 5.2.7 on the space robot) runs, per mission
and seed, hard-gated ORCHID and the Ta-DAH robot with plain PPO at the same env-step budget
(:func:`space_job`), scores both sub-mission by sub-mission beside the oracle on the same
robot, flies whole missions with both, and writes table 5.4, the final designs (a table, USD
robots, one design-trajectory figure per mission) and the best ORCHID inner-BP mission as a
USD rollout with a picture strip.

``spacebot experiment harl`` (tables 6.2-6.5, figs. 6.4-6.6) runs, per setting of table 6.1
(cart-pole pole length, cart-pole cart mass and pole length, failure modes, BipedalWalker 1-D
and 8-D over ranges A/B/C, the space robot at +-2 %), every algorithm of
:data:`~warp_spacebot.training.harl.ALGOS` and every seed through
:func:`~warp_spacebot.training.harl.run_harl`. One frozen expert per task (and budget) is
trained first and shared by all runs on that task, as in sec. 6.2.1 ("the same expert network
is used for all experiments"). With ``orchid_runs`` (``--orchid-run DIR``, one hard-gated ORCHID
mission run per mission) the space-robot settings are centred on the run's final design and
use its sub-mission policies as the experts (sec. 6.2.7), with the run's env settings; without,
their centre is the env's nominal design and their expert is trained there.

Layout of an experiment folder ``out``::

    experiment.json        resolved experiment config, the planned jobs, skipped settings
    jobs/<key>.json        each finished job's result (run_jobs: a rerun skips these)
    runs/<key>/            each run's own config, tensorboard logs, checkpoints, console.log
    report.json, report.md the aggregated tables (every finished job in jobs/)
    *.png                  the figures

Every job is a :class:`~warp_spacebot.training.parallel.Job` of a module-level function of this
package (``orchid_job``, ``ppo_job``, ``baseline_job``, ``space_job``, ``expert_job``,
``harl_job``; ``Job.fn`` names them through the package, which re-exports them) returning a
JSON-able dict that names its setting (``system``/``control``/``method`` or ``setting``/
``algo``) and ``seed``, so the aggregation works on the job files alone. The aggregation
functions (:func:`aggregate_orchid`, :func:`aggregate_harl`, the Markdown and plot functions)
take lists of such dicts and are usable on their own.

Numbers in tables are the mean and the sample standard deviation (``ddof=1``; 0 for a single
run) over seeds.

The modules (their public names are re-exported here):

* :mod:`~warp_spacebot.training.experiments.common`: run folders, ``--only`` (:func:`select`),
  the experiment folder (``experiment.json``, :func:`load_results`), :func:`summarise`, plot
  helpers;
* :mod:`~warp_spacebot.training.experiments.orchid_config`: the ORCHID systems, horizons,
  methods and missions, :class:`OrchidExperimentConfig`;
* :mod:`~warp_spacebot.training.experiments.orchid_jobs`: the ORCHID jobs,
  :func:`plan_orchid`, :func:`run_orchid_experiment`;
* :mod:`~warp_spacebot.training.experiments.orchid_report`: tables 5.1-5.3, figs. 5.4-5.5;
* :mod:`~warp_spacebot.training.experiments.space_config`, ``space_jobs``, ``space_report``:
  the space-robot experiment (:class:`SpaceExperimentConfig`, :func:`run_space_experiment`,
  table 5.4, :func:`parse_markdown_tables`);
* :mod:`~warp_spacebot.training.experiments.harl_config`: the HARL algorithms,
  :class:`HarlExperimentConfig`, the settings of tables 6.1 and 6.5 (:class:`HarlSetting`);
* :mod:`~warp_spacebot.training.experiments.harl_jobs`: the HARL jobs, :func:`plan_harl`,
  :func:`run_harl_experiment`;
* :mod:`~warp_spacebot.training.experiments.harl_report`: tables 6.2-6.5, figs. 6.4-6.6.
"""

# ``X as X``: public names beyond ``__all__`` (the command line uses some), and
# ``_start_design`` (the tests use it).
from warp_spacebot.training.experiments.common import PRESETS as PRESETS
from warp_spacebot.training.experiments.common import (
    ExperimentFolderError as ExperimentFolderError,
)
from warp_spacebot.training.experiments.common import RunOptions, load_results, select, summarise
from warp_spacebot.training.experiments.common import job_states as job_states
from warp_spacebot.training.experiments.common import read_experiment as read_experiment
from warp_spacebot.training.experiments.harl_config import ALGO_LABELS as ALGO_LABELS
from warp_spacebot.training.experiments.harl_config import (
    HARL_ALGOS,
    HarlExperimentConfig,
    HarlSetting,
    harl_experiment_config,
    harl_setting_names,
    harl_settings,
)
from warp_spacebot.training.experiments.harl_config import (
    QUICK_HARL_OVERRIDES as QUICK_HARL_OVERRIDES,
)
from warp_spacebot.training.experiments.harl_config import (
    QUICK_HARL_SETTINGS as QUICK_HARL_SETTINGS,
)
from warp_spacebot.training.experiments.harl_config import (
    orchid_runs_by_mission as orchid_runs_by_mission,
)
from warp_spacebot.training.experiments.harl_jobs import (
    expert_job,
    harl_job,
    plan_harl,
    run_harl_experiment,
)
from warp_spacebot.training.experiments.harl_report import HARL_TABLES as HARL_TABLES
from warp_spacebot.training.experiments.harl_report import (
    aggregate_harl,
    harl_markdown,
    plot_harl,
)
from warp_spacebot.training.experiments.orchid_config import (
    HORIZONS,
    MISSIONS,
    ORCHID_METHODS,
    ORCHID_SYSTEMS,
    OrchidExperimentConfig,
    orchid_experiment_config,
    orchid_settings,
)
from warp_spacebot.training.experiments.orchid_config import METHOD_LABELS as METHOD_LABELS
from warp_spacebot.training.experiments.orchid_jobs import _start_design as _start_design
from warp_spacebot.training.experiments.orchid_jobs import (
    baseline_job,
    orchid_job,
    plan_orchid,
    ppo_job,
    run_orchid_experiment,
)
from warp_spacebot.training.experiments.orchid_report import (
    aggregate_orchid,
    orchid_markdown,
    plot_orchid,
)
from warp_spacebot.training.experiments.space_config import (
    SPACE_METHODS,
    SpaceExperimentConfig,
    space_experiment_config,
    space_settings,
)
from warp_spacebot.training.experiments.space_config import THESIS_DESIGNS as THESIS_DESIGNS
from warp_spacebot.training.experiments.space_jobs import gradient_split as gradient_split
from warp_spacebot.training.experiments.space_jobs import (
    plan_space,
    run_space_experiment,
    space_job,
)
from warp_spacebot.training.experiments.space_jobs import write_space_report as write_space_report
from warp_spacebot.training.experiments.space_report import (
    aggregate_space,
    parse_markdown_tables,
    space_markdown,
)

__all__ = [
    "HORIZONS",
    "ORCHID_SYSTEMS",
    "ORCHID_METHODS",
    "HARL_ALGOS",
    "MISSIONS",
    "SPACE_METHODS",
    "OrchidExperimentConfig",
    "SpaceExperimentConfig",
    "space_experiment_config",
    "space_settings",
    "plan_space",
    "run_space_experiment",
    "aggregate_space",
    "space_markdown",
    "parse_markdown_tables",
    "HarlExperimentConfig",
    "HarlSetting",
    "orchid_experiment_config",
    "harl_experiment_config",
    "orchid_settings",
    "harl_settings",
    "harl_setting_names",
    "select",
    "plan_orchid",
    "plan_harl",
    "run_orchid_experiment",
    "run_harl_experiment",
    "orchid_job",
    "ppo_job",
    "baseline_job",
    "space_job",
    "expert_job",
    "harl_job",
    "summarise",
    "aggregate_orchid",
    "orchid_markdown",
    "plot_orchid",
    "aggregate_harl",
    "harl_markdown",
    "plot_harl",
    "load_results",
    "RunOptions",
]
