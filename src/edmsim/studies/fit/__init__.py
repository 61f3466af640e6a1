"""Calibrate parameters to measured traces or to target metrics: ``edmsim fit SPEC.toml``.

* :mod:`~edmsim.studies.fit.spec`: the spec (``[fit]``, ``[parameters]``, ``[base]``,
  ``[[data]]`` or ``[[target]]``) and its checks.
* :mod:`~edmsim.studies.fit.traces`: least squares on traces, after a multi-start global
  stage, with profile-likelihood intervals, goodness of fit, a check of the Jacobian's
  step and the information each data set carries.
* :mod:`~edmsim.studies.fit.design`: the experiment to record next when a parameter is
  not identifiable.
* :mod:`~edmsim.studies.fit.targets`: target metrics by differential evolution.
* :mod:`~edmsim.studies.fit.output`: the files ``edmsim fit`` writes and what it prints.
"""

from edmsim.studies.fit.design import Suggestion
from edmsim.studies.fit.output import plot_trace_fit, run_fit, summary, trace_report
from edmsim.studies.fit.spec import DataSet, FitSpec, Target, load_fit_spec, parse_fit_spec
from edmsim.studies.fit.targets import TargetFit, fit_targets, target_report
from edmsim.studies.fit.traces import Goodness, Start, TraceFit, fit_traces, simulate_data_set

__all__ = [
    "DataSet",
    "FitSpec",
    "Goodness",
    "Start",
    "Suggestion",
    "Target",
    "TargetFit",
    "TraceFit",
    "fit_targets",
    "fit_traces",
    "load_fit_spec",
    "parse_fit_spec",
    "plot_trace_fit",
    "run_fit",
    "simulate_data_set",
    "summary",
    "target_report",
    "trace_report",
]
