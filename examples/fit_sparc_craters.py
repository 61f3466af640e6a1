"""Calibrate eq. (5)'s removal constant to SPARC's measured single-discharge craters.

    PYTHONPATH=src python examples/fit_sparc_craters.py

Weighted least squares (scipy.optimize.curve_fit, the measured standard deviations as
absolute errors) of ``process.removal_constant`` at SPARC's modes I1-I7 (30-80 A), where the
measured volume grows in proportion to the current, as eq. (5) does; the discharge voltage
and duration are SPARC's generator defaults (24 V, 3 µs), the material factor the lee2016
preset's. It prints the fit and the law against every mode, calibrated and as in the preset.

Why a script and not an ``edmsim fit`` spec: that command's targets are metrics of runs of
the paper's experiments, and a crater volume belongs to one discharge, with no run to
simulate (edmsim.studies.craters says the same).
"""

from __future__ import annotations

import edmsim
from edmsim.studies.craters import crater_table, fit_removal_constant


def main() -> None:
    preset = edmsim.lee2016()
    fit = fit_removal_constant(preset)
    print(f"process.removal_constant = {fit.removal_constant:.4f} ± {fit.standard_error:.4f} "
          f"(chi2/dof {fit.chi2_per_dof:.2f} over {', '.join(fit.modes)}; the preset's: "
          f"{preset.process.removal_constant:g})")
    calibrated = crater_table(preset.with_values({"process.removal_constant": fit.removal_constant}))
    calibrated["preset_law_um3"] = crater_table(preset)["law_um3"]
    print(calibrated.round({"law_um3": 0, "law_std_um3": 0, "z": 2, "preset_law_um3": 0}).to_string(index=False))


if __name__ == "__main__":
    main()
