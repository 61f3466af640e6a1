"""The optional ignition-delay laws beside eq. (6) (``pulse.delay_law``): each reproduces its
own median delay, sampled by the pulse process's own window function at a fixed gap, within
5 % (20 000 draws: the sample median's standard error is about 1 %), and bad laws are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, stats

from edmsim import SystemParams
from edmsim.components.process import pulse
from edmsim.components.process.equations import ignition_delay_s
from edmsim.errors import ParameterError
from edmsim.studies.pulse_analysis import pulse_train

CLEAN = {"process.model": "pulse", "pulse.debris_enabled": False, "pulse.arcs_enabled": False, "pulse.seed": 5}
PULSES = 20000


def sampled_delays_s(params: SystemParams, gap_m: float, mean_delay_s: float) -> np.ndarray:
    """The drawn delays of about ``PULSES`` pulses at ``gap_m`` (none open at these gaps)."""
    period = params.process.pulse_on_time_s + params.process.pulse_off_time_s + mean_delay_s
    train = pulse_train(params, gap_m, PULSES * period)
    assert (train["state"] == "open").mean() < 0.01
    return train["ignition_delay_s"].to_numpy()


def sparc_median_us(gap_um: float) -> float:
    """SPARC's published median, the denominator of its hazard ln 2 / (0.48 g² - 3.69 g + 14.05)."""
    return 0.48 * gap_um**2 - 3.69 * gap_um + 14.05


@pytest.mark.parametrize("gap_um", [5.0, 10.0, 20.0])
def test_sparc_law_reproduces_its_median_delay(preset: SystemParams, gap_um: float) -> None:
    params = preset.with_values({**CLEAN, "pulse.delay_law": "sparc"})
    median_s = sparc_median_us(gap_um) * 1e-6
    assert pulse.sparc_median_delay_s(gap_um * 1e-6) == pytest.approx(median_s, rel=1e-12)
    delays = sampled_delays_s(params, gap_um * 1e-6, median_s / math.log(2.0))
    assert np.median(delays) == pytest.approx(median_s, rel=0.05)
    assert stats.kstest(delays, stats.expon(scale=median_s / math.log(2.0)).cdf).pvalue > 1e-3  # a constant hazard
    assert abs(np.median(delays) / median_s - math.log(2.0)) > 0.2  # not a law of mean = the median


def test_sparc_median_is_held_at_its_minimum_below_the_quadratics_vertex() -> None:
    vertex_us = 3.69 / (2 * 0.48)
    vertex_m = pulse.SPARC_VERTEX_GAP_M
    assert vertex_m == pytest.approx(vertex_us * 1e-6, rel=1e-12)
    assert pulse.sparc_median_delay_s(2e-6) == pytest.approx(sparc_median_us(vertex_us) * 1e-6, rel=1e-12)
    gaps = np.linspace(0.5e-6, 40e-6, 400)
    medians = np.array([pulse.sparc_median_delay_s(g) for g in gaps])
    assert np.all(np.diff(medians) >= 0.0)  # a narrower gap never ignites later
    assert medians.min() == pytest.approx(6.96e-6, rel=1e-3)


def mixture_median_s(params: SystemParams, gap_m: float) -> float:
    """The mixture's analytic median: the root of w F_fast + (1 - w) F_slow = 1/2."""
    pu, pr = params.pulse, params.process
    weight = 1.0 / (1.0 + math.exp((gap_m - pu.mixture_critical_gap_m) / pu.mixture_transition_gap_m))
    mean = ignition_delay_s(gap_m, pr.breakdown_coefficient, pr.breakdown_exponent)
    fast = stats.weibull_min(pu.mixture_fast_shape, scale=pu.mixture_fast_delay_fraction * mean
                             * pulse.weibull_scale_per_mean(pu.mixture_fast_shape))
    slow = stats.weibull_min(pu.weibull_shape, scale=mean * pulse.weibull_scale_per_mean(pu.weibull_shape))
    return optimize.brentq(lambda t: weight * fast.cdf(t) + (1.0 - weight) * slow.cdf(t) - 0.5, 0.0, 20.0 * mean,
                           xtol=1e-6 * mean)


@pytest.mark.parametrize("gap_um", [8.0, 9.0, 10.0, 12.0])
def test_weibull_mixture_reproduces_its_median_delay(preset: SystemParams, gap_um: float) -> None:
    params = preset.with_values({**CLEAN, "pulse.delay_law": "weibull_mixture"})
    gap = gap_um * 1e-6
    mean = ignition_delay_s(gap, params.process.breakdown_coefficient, params.process.breakdown_exponent)
    median = mixture_median_s(params, gap)
    assert np.median(sampled_delays_s(params, gap, mean)) == pytest.approx(median, rel=0.05)


def test_the_mixtures_regimes_split_at_the_critical_gap(preset: SystemParams) -> None:
    """Narrow gaps ignite in the fast regime, wide ones in the slow one: the median over
    eq. (6)'s mean falls from the slow Weibull's to the fast one's across the critical gap."""
    params = preset.with_values({**CLEAN, "pulse.delay_law": "weibull_mixture"})
    pr = params.process
    ratio = [mixture_median_s(params, g) / ignition_delay_s(g, pr.breakdown_coefficient, pr.breakdown_exponent)
             for g in (3e-6, 9e-6, 16e-6)]
    slow = stats.weibull_min(2.0, scale=pulse.weibull_scale_per_mean(2.0)).median()
    fast = 0.1 * stats.weibull_min(1.0, scale=1.0).median()
    assert ratio[0] == pytest.approx(fast, rel=0.02) and ratio[2] == pytest.approx(slow, rel=0.02)
    assert fast < ratio[1] < slow


def test_an_unknown_law_is_refused(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"pulse\.delay_law = 'lognormal' is not allowed: choose one of "
                                             r"'exponential', 'weibull', 'sparc', 'weibull_mixture'"):
        preset.with_values({"pulse.delay_law": "lognormal"})
    with pytest.raises(ParameterError, match=r"pulse\.mixture_transition_gap_m = 0\.0 is not allowed"):
        preset.with_values({"pulse.mixture_transition_gap_m": 0.0})
