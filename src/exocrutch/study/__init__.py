"""The paper's study (§II-F, §III): the Table IV sweep, Table V evaluation, gait analysis, Fig. 4 and Fig. 5, an
HTML report.

    from exocrutch.study import SweepSpec, run_sweep, evaluate_run, analyse, make_table, make_plots, render_run
    from exocrutch.study import make_report

Heavy dependencies (torch, matplotlib, ray) are imported inside the functions; mujoco comes with the
environment's configuration and the model's names (``EnvConfig``, ``model.SPRINGS``).
"""

from .evaluate import (EvaluationError, Trajectory, aggregate, cost_of_transport, crutch_cost, episode_metrics,
                       evaluate_run, lateral_displacement, orientation_mape, rollout, velocity_mape)
from .gait import render_run
from .gaitanalysis import GaitAnalysis, GaitCriteria, GaitCriteriaError, analyse
from .plots import make_plots, moving_average
from .report import make_report
from .sweep import PAPER_SEEDS, PAPER_WEIGHTS, SweepError, SweepSpec, load_manifest, run_sweep, sweep_runs
from .table import bootstrap_reduction, make_table, reduction

__all__ = ["EvaluationError", "Trajectory", "aggregate", "cost_of_transport", "crutch_cost", "episode_metrics",
           "evaluate_run", "lateral_displacement", "orientation_mape", "rollout", "velocity_mape", "render_run",
           "GaitAnalysis", "GaitCriteria", "GaitCriteriaError", "analyse", "make_plots", "moving_average",
           "make_report", "PAPER_SEEDS", "PAPER_WEIGHTS", "SweepError", "SweepSpec", "load_manifest", "run_sweep",
           "sweep_runs", "bootstrap_reduction", "make_table", "reduction"]
