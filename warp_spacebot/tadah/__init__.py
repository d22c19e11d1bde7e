"""Ta-DAH Design (thesis ch. 4): task-driven automated sizing of arm and base.

* :mod:`~warp_spacebot.tadah.tracking`: batched PID tracking (eq. 4.1), free-flying or floating;
* :mod:`~warp_spacebot.tadah.rollout`: the same closed loop, whole trajectories in one launch;
* :mod:`~warp_spacebot.tadah.objectives`: F1-F5 (eqs. 4.4-4.11), eq. 4.12, eq. 4.13;
* :mod:`~warp_spacebot.tadah.arm`: grid (one batched simulation) + Nelder-Mead (sec. 4.4.1);
* :mod:`~warp_spacebot.tadah.analysis`: why the arm optimum lies where it does (table 4.7);
* :mod:`~warp_spacebot.tadah.duration`: minimum trajectory duration per base and condition;
* :mod:`~warp_spacebot.tadah.spacecraft`: base sizing, conditions 1-3 (eqs. 4.14-4.17), sweeps;
* :mod:`~warp_spacebot.tadah.components`: tables 4.4-4.6 (and 4.7, 4.8 as printed);
* :mod:`~warp_spacebot.tadah.pipeline`: :func:`run_tadah` (the Python API);
* :mod:`~warp_spacebot.tadah.report`: the run folder; :mod:`~warp_spacebot.cli.tadah`;
* :mod:`~warp_spacebot.tadah.design_file`: the optimal robot as JSON for ``--design FILE``;
* :mod:`~warp_spacebot.tadah.summary`: all three missions beside tables 4.7 / 4.8.
"""

from warp_spacebot.tadah.config import TadahConfig
from warp_spacebot.tadah.pipeline import DesignOutcome, TadahResult, run_tadah
from warp_spacebot.tadah.tracking import PIDConfig

__all__ = ["TadahConfig", "PIDConfig", "TadahResult", "DesignOutcome", "run_tadah"]
