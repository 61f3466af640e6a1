"""Eq. (5)'s crater law against SPARC's measured single-discharge craters: the shipped table
is the published one (half-ellipsoid volumes; SPARC's I17 depth disagrees with its own
volume), the removal constant calibrated at 30-80 A puts the law inside the measured band
there, the law grows with the current, its lognormal scatter is that of the measurements,
and above 215 A the measured craters outgrow it."""

from __future__ import annotations

import numpy as np
import pytest

from edmsim import SystemParams
from edmsim.data import sparc_craters
from edmsim.errors import ParameterError
from edmsim.studies.craters import CALIBRATION_MODES, crater_table, crater_volume_m3, fit_removal_constant


def test_the_shipped_table_is_sparcs_half_ellipsoid_volumes() -> None:
    data = sparc_craters()
    assert list(data["mode"]) == ["I1", "I3", "I5", "I7", "I9", "I11", "I13", "I15", "I17"]
    assert list(data["current_a"]) == [30, 40, 60, 80, 110, 155, 215, 305, 425]
    # SPARC's volume is the half ellipsoid over the crater's area and depth, 2/3 A d, as is its scatter,
    # except at I17: its volume and scatter are 2/3 A d with d = 8.2647 um, its depth column says 6.2647 um
    depth = data["depth_um"].where(data["mode"] != "I17", 8.2647)
    np.testing.assert_allclose(data["volume_um3"], 2.0 / 3.0 * data["area_um2"] * depth, rtol=1e-4)
    np.testing.assert_allclose(data["volume_std_um3"], 2.0 / 3.0 * data["area_std_um2"] * depth, rtol=1e-4)
    i17 = data.set_index("mode").loc["I17"]
    assert i17["volume_um3"] / (2.0 / 3.0 * i17["area_um2"] * i17["depth_um"]) == pytest.approx(1.319, abs=1e-3)
    assert data.loc[0, "volume_um3"] == pytest.approx(2164, abs=0.5) and data.loc[8, "volume_um3"] == pytest.approx(
        59550, abs=0.5)


def test_the_calibrated_law_lies_in_the_measured_band_at_the_calibration_currents(preset: SystemParams) -> None:
    fit = fit_removal_constant(preset)
    calibrated = preset.with_values({"process.removal_constant": fit.removal_constant})
    table = crater_table(calibrated)
    print(f"\nremoval constant {fit.removal_constant:.4f} ± {fit.standard_error:.4f}, chi2/dof {fit.chi2_per_dof:.2f}")
    print(table.assign(preset_law_um3=crater_table(preset)["law_um3"]).round(2).to_string(index=False))
    at = table["mode"].isin(CALIBRATION_MODES)
    assert (table.loc[at, "z"].abs() <= 1.0).all()  # within one measured standard deviation
    assert fit.chi2_per_dof < 2.0
    assert 0.0 < fit.removal_constant < 1.0  # the preset's C = 1 overestimates these craters
    assert (crater_table(preset).loc[at, "z"] > 0.0).all()


def test_the_law_grows_with_the_current_in_proportion(preset: SystemParams) -> None:
    currents = np.linspace(1.0, 500.0, 200)
    volumes = crater_volume_m3(preset, currents)
    assert np.all(np.diff(volumes) > 0.0)
    np.testing.assert_allclose(volumes / currents, volumes[0] / currents[0], rtol=1e-12)


def test_the_lognormal_scatter_is_within_the_measured_scatter(preset: SystemParams) -> None:
    data = sparc_craters()
    cv = data["volume_std_um3"] / data["volume_um3"]
    assert cv.min() <= preset.pulse.crater_cv <= cv.max()  # 0.15-0.33 measured, 0.3 in lee2016


def test_above_215_a_the_measured_craters_outgrow_the_linear_law(preset: SystemParams) -> None:
    """A finding, not a fit: the measured volume rises 6.7-fold from 215 A to 425 A, the
    proportional law 2-fold, so at 425 A the calibrated law lies over two standard deviations low."""
    fit = fit_removal_constant(preset)
    table = crater_table(preset.with_values({"process.removal_constant": fit.removal_constant})).set_index("mode")
    assert table.loc["I17", "z"] < -2.0
    assert table.loc["I17", "measured_um3"] / table.loc["I13", "measured_um3"] > 2.0 * 425 / 215


def test_a_calibration_on_unknown_modes_is_refused(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"modes = \['I2', 'I3'\] is not allowed"):
        fit_removal_constant(preset, ["I2", "I3"])
