"""edmsim: EDM servo gap control simulation (Lee et al. 2016, and beyond).

>>> import edmsim
>>> result = edmsim.simulate(edmsim.lee2016(), "edm", model="nonlinear")
>>> round(result.metrics["overshoot_pct"], 1) >= 0.0
True
"""

from __future__ import annotations

from importlib import import_module as _import_module
from typing import TYPE_CHECKING

from edmsim.components.controllers.pid import PIDParams
from edmsim.config.blocks import (
    BacklashParams,
    DeadZoneParams,
    DrivetrainParams,
    ExperimentParams,
    FrictionParams,
    MotorParams,
    ProcessParams,
    SaturationParams,
    SolverParams,
    SystemParams,
    all_parameter_info,
    matched_control_gain_m_per_v,
    parameter_info,
)
from edmsim.config.presets import PRESETS, get_preset, lee2016
from edmsim.config.toml import load_config, parse_config, to_toml
from edmsim.errors import ParameterError, PlausibilityWarning, SimulationError
from edmsim.parameters.block import ControllerParams
from edmsim.parameters.info import ParameterInfo

if TYPE_CHECKING:  # pragma: no cover - imported on first use (see __getattr__)
    from edmsim.simulation import batch
    from edmsim.simulation.experiments import EXPERIMENTS, Experiment, simulate
    from edmsim.simulation.result import SimulationResult
    from edmsim.simulation.stepping import Stepper
    from edmsim.studies.linearize import linearize, predict_limit_cycles, to_nlsys
    from edmsim.studies.model_comparison import Comparison, compare

_LAZY = {
    "linearize": ".studies.linearize",
    "predict_limit_cycles": ".studies.linearize",
    "to_nlsys": ".studies.linearize",
    "Comparison": ".studies.model_comparison", "compare": ".studies.model_comparison",
    "EXPERIMENTS": ".simulation.experiments", "Experiment": ".simulation.experiments",
    "simulate": ".simulation.experiments",
    "SimulationResult": ".simulation.result",
    "Stepper": ".simulation.stepping",
}
"""Public names imported on first use, so that ``import edmsim`` (and the command line's
``--help`` and ``params``) stays quick."""

__all__ = [
    "EXPERIMENTS",
    "PRESETS",
    "BacklashParams",
    "Comparison",
    "DeadZoneParams",
    "DrivetrainParams",
    "Experiment",
    "ExperimentParams",
    "FrictionParams",
    "MotorParams",
    "ControllerParams",
    "PIDParams",
    "ParameterError",
    "ParameterInfo",
    "PlausibilityWarning",
    "ProcessParams",
    "SaturationParams",
    "SimulationError",
    "SimulationResult",
    "SolverParams",
    "Stepper",
    "SystemParams",
    "batch",
    "compare",
    "get_preset",
    "all_parameter_info",
    "linearize",
    "matched_control_gain_m_per_v",
    "parameter_info",
    "predict_limit_cycles",
    "to_nlsys",
    "lee2016",
    "load_config",
    "parse_config",
    "simulate",
    "to_toml",
]


def __getattr__(name: str) -> object:
    """The names of :data:`_LAZY`, ``edmsim.simulation.batch`` (it imports pandas) and ``__version__``
    on first use."""
    if name in _LAZY:
        value = getattr(_import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    if name == "batch":
        return _import_module(".simulation.batch", __name__)
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("edmsim")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree that is not installed
            return "unknown"
    raise AttributeError(f"module 'edmsim' has no attribute {name!r}")
