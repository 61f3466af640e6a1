"""Eq. (5)'s crater law against measured single-discharge craters, and its removal
constant calibrated to them.

The pulse process removes, per discharge, a lognormal crater of mean eq. (5) per discharge,
``V = C alpha V_arc I t_on`` (:func:`~edmsim.components.process.equations.removal_rate_m3_s`
at one discharge per second), with coefficient of variation ``pulse.crater_cv``. SPARC's
measured craters (:func:`edmsim.data.sparc_craters`) give the mean and standard deviation of
the volume at nine discharge currents from 30 A to 425 A; the measurements do not state the
discharge voltage and duration, so the comparison uses SPARC's own generator defaults:
``V_arc`` 0.3 of its 80 V target voltage (24 V) and ``t_on`` = 3 µs.

:func:`fit_removal_constant` calibrates ``process.removal_constant`` by weighted least
squares (:func:`scipy.optimize.curve_fit`, ``sigma`` the measured standard deviations,
``absolute_sigma``) at the modes where eq. (5)'s proportionality to the current holds,
30-80 A; ``examples/fit_sparc_craters.py`` prints the result. It is not an ``edmsim fit``
spec: that command's targets are metrics of runs of the paper's experiments, and a crater
volume is a property of one discharge, with no run to simulate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from edmsim.components.process.equations import removal_rate_m3_s
from edmsim.config.blocks import SystemParams
from edmsim.data import sparc_craters
from edmsim.errors import ParameterError

__all__ = [
    "CALIBRATION_MODES", "SPARC_ARC_VOLTAGE_V", "SPARC_ON_TIME_S", "CraterFit", "crater_table", "crater_volume_m3",
    "fit_removal_constant",
]

SPARC_ARC_VOLTAGE_V = 24.0
"""SPARC's spark voltage: 0.3 of its default 80 V target voltage (its ignition module's defaults)."""
SPARC_ON_TIME_S = 3.0e-6
"""SPARC's default pulse on time."""
CALIBRATION_MODES = ("I1", "I3", "I5", "I7")
"""The modes the removal constant is calibrated at (30-80 A: where the volume grows in proportion to the current)."""
_UM3 = 1e18


def crater_volume_m3(params: SystemParams, current_a: np.ndarray | float, *, arc_voltage_v: float = SPARC_ARC_VOLTAGE_V,
                     on_time_s: float = SPARC_ON_TIME_S) -> np.ndarray:
    """The mean crater of eq. (5) per discharge, ``C alpha V_arc I t_on``, with ``params``'
    removal constant and material factor."""
    pr = params.process
    current = np.asarray(current_a, dtype=float)
    return np.array([removal_rate_m3_s(pr.removal_constant, pr.material_factor_m3_per_j, arc_voltage_v, float(i), 1.0,
                                       on_time_s) for i in current.ravel()]).reshape(current.shape)


def crater_table(params: SystemParams, *, arc_voltage_v: float = SPARC_ARC_VOLTAGE_V,
                 on_time_s: float = SPARC_ON_TIME_S) -> pd.DataFrame:
    """Per SPARC mode: the measured volume and its standard deviation, the law's mean and the
    standard deviation of its lognormal scatter (``pulse.crater_cv`` times the mean), and how
    many measured standard deviations the law lies from the measurement (``z``), in µm³."""
    data = sparc_craters()
    law = crater_volume_m3(params, data["current_a"].to_numpy(), arc_voltage_v=arc_voltage_v,
                           on_time_s=on_time_s) * _UM3
    return pd.DataFrame({
        "mode": data["mode"], "current_a": data["current_a"],
        "measured_um3": data["volume_um3"], "measured_std_um3": data["volume_std_um3"],
        "law_um3": law, "law_std_um3": law * params.pulse.crater_cv,
        "z": (law - data["volume_um3"]) / data["volume_std_um3"],
    })


@dataclass(frozen=True)
class CraterFit:
    """The calibrated removal constant, its standard error, chi-square per degree of freedom and the modes used."""

    removal_constant: float
    standard_error: float
    chi2_per_dof: float
    modes: tuple[str, ...]


def fit_removal_constant(params: SystemParams, modes: Sequence[str] = CALIBRATION_MODES, *,
                         arc_voltage_v: float = SPARC_ARC_VOLTAGE_V, on_time_s: float = SPARC_ON_TIME_S) -> CraterFit:
    """``process.removal_constant`` fitted to the measured volumes of ``modes`` (weighted least
    squares, the measured standard deviations as absolute errors), the rest of eq. (5) from
    ``params``."""
    from scipy.optimize import curve_fit

    data = sparc_craters().set_index("mode")
    unknown = [m for m in modes if m not in data.index]
    if len(modes) < 2 or unknown:
        raise ParameterError(f"modes = {list(modes)!r} is not allowed: choose at least 2 of {list(data.index)}.")
    rows = data.loc[list(modes)]
    unit = crater_volume_m3(params.with_values({"process.removal_constant": 1.0}), rows["current_a"].to_numpy(),
                            arc_voltage_v=arc_voltage_v, on_time_s=on_time_s) * _UM3

    def law(per_unit: np.ndarray, constant: float) -> np.ndarray:
        return constant * per_unit

    measured, sigma = rows["volume_um3"].to_numpy(), rows["volume_std_um3"].to_numpy()
    (constant,), covariance = curve_fit(law, unit, measured, p0=[1.0], sigma=sigma, absolute_sigma=True)
    chi2 = float((((law(unit, constant) - measured) / sigma) ** 2).sum())
    return CraterFit(float(constant), float(np.sqrt(covariance[0, 0])), chi2 / (len(modes) - 1), tuple(modes))
