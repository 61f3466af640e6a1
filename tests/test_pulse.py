"""The pulse-level process: its random numbers, its laws (KS tests at fixed seeds), its
mean removal and voltage against eqs. (5) and (7), debris, and reproducibility to the bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from edmsim import SystemParams, simulate
from edmsim.components.process import pulse
from edmsim.components.process.equations import gap_voltage_v, ignition_delay_s, reference_gap_m, removal_rate_m3_s
from edmsim.components.process.rng import splitmix64, uniform
from edmsim.errors import ParameterError
from edmsim.studies.pulse_analysis import confidence_interval, pulse_train

CLEAN = {"pulse.arcs_enabled": False, "pulse.debris_enabled": False}


@pytest.fixture(scope="module")
def clean(preset: SystemParams) -> SystemParams:
    """The pulse model with debris and arcs off: only eq. (6)'s delay law and the craters."""
    return preset.with_values({"process.model": "pulse", **CLEAN})


def test_splitmix64_matches_vignas_reference_vectors() -> None:
    seed = np.uint64(1234567)
    assert [int(splitmix64(seed, np.uint64(k))) for k in range(5)] == [
        6457827717110365317, 3203168211198807973, 9817491932198370423, 4593380528125082431, 16408922859458223821,
    ]
    assert [int(splitmix64(np.uint64(0), np.uint64(k))) for k in range(3)] == [
        0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F,
    ]


def test_uniforms_are_uniform_and_streams_of_seeds_independent() -> None:
    a = np.array([uniform(7.0, float(k)) for k in range(20000)])
    b = np.array([uniform(8.0, float(k)) for k in range(20000)])
    assert a.min() >= 0.0 and a.max() < 1.0
    assert stats.kstest(a, "uniform").pvalue > 1e-3
    assert abs(np.corrcoef(a, b)[0, 1]) < 4.0 / math.sqrt(a.size)  # 4 standard errors of independence


@pytest.mark.parametrize("law", ["exponential", "weibull"])
def test_sampled_ignition_delays_follow_the_law_ks(clean: SystemParams, law: str) -> None:
    params = clean.with_values({"pulse.delay_law": law, "pulse.weibull_shape": 2.5, "pulse.seed": 11})
    gap = reference_gap_m(params)
    pulses = pulse_train(params, gap, 0.3)  # about 13 000 pulses
    mean = ignition_delay_s(gap, params.process.breakdown_coefficient, params.process.breakdown_exponent)
    delays = pulses["ignition_delay_s"].to_numpy()
    assert delays.size > 10000
    if law == "exponential":
        law_cdf = stats.expon(scale=mean).cdf
    else:
        law_cdf = stats.weibull_min(2.5, scale=mean * pulse.weibull_scale_per_mean(2.5)).cdf
    assert stats.kstest(delays, law_cdf).pvalue > 1e-3
    assert stats.kstest(delays, stats.expon(scale=2 * mean).cdf).pvalue < 1e-6  # the test can fail


def test_weibull_scale_keeps_the_mean_of_eq6() -> None:
    for shape in (0.7, 1.0, 2.0, 4.0):
        law = stats.weibull_min(shape, scale=2e-6 * pulse.weibull_scale_per_mean(shape))
        assert law.mean() == pytest.approx(2e-6, rel=1e-12)


def test_mean_removal_rate_converges_to_eq5(clean: SystemParams) -> None:
    """With debris and arcs off, each pulse is a spark after an exponential delay of mean
    t_d(gap); by the renewal theorem the rate is eq. (5) with F_s = 1 / (t_d + t_on + t_off)."""
    pr = clean.process
    gap = reference_gap_m(clean)
    pulses = pulse_train(clean, gap, 0.4)
    blocks = 40  # batch means over 10 ms blocks
    block_of = (pulses["end_s"].to_numpy() // (0.4 / blocks)).astype(int)
    rates = np.bincount(block_of, weights=pulses["crater_m3"].to_numpy(), minlength=blocks)[:blocks] / (0.4 / blocks)
    td = ignition_delay_s(gap, pr.breakdown_coefficient, pr.breakdown_exponent)
    eq5 = removal_rate_m3_s(pr.removal_constant, pr.material_factor_m3_per_j, pr.arc_voltage_v, pr.gap_current_a,
                            1.0 / (td + pr.pulse_on_time_s + pr.pulse_off_time_s), pr.pulse_on_time_s)
    _, low, high = confidence_interval(rates, 0.99)
    assert low <= eq5 <= high
    assert (high - low) / eq5 < 0.05  # the interval is narrow enough to mean something


def test_mean_gap_voltage_converges_to_eq7(clean: SystemParams) -> None:
    """Renewal reward: the mean voltage over many pulses is eq. (7) at the mean delay."""
    pr = clean.process
    gap = reference_gap_m(clean)
    p = np.array(pulse.COMPONENT.packed(clean))
    c = np.zeros(len(pulse.MEMORY))
    c[pulse.C_PKIND] = pulse.PENDING
    window = 1e-3
    voltages = []
    for k in range(300):
        pulse.run_window(k * window, (k + 1) * window, gap, 0.0, c, p, c[0:0])
        voltages.append(c[pulse.C_VWIN])
    eq7 = gap_voltage_v(pr.reference_ignition_delay_s, pr.open_circuit_voltage_v, pr.arc_voltage_v,
                        pr.pulse_on_time_s, pr.pulse_off_time_s)
    _, low, high = confidence_interval(voltages, 0.99)
    assert low <= eq7 <= high


def test_window_voltage_is_the_exact_time_average_of_the_simulated_waveform(preset: SystemParams) -> None:
    """What the servo sees: each window's gap voltage is the waveform's exact mean over the
    window (open-circuit voltage during the delay, the discharge level during the on-time, 0
    in the off-time), with the pulses that straddle window ends split between them; the short
    fraction likewise. Windows at a working gap, a wide gap (open pulses of 1 ms span many
    windows) and contact."""
    params = preset.with_values({"process.model": "pulse", "pulse.seed": 4})
    pr, window = params.process, params.pulse.window_s
    p = np.array(pulse.COMPONENT.packed(params))
    c = np.zeros(len(pulse.MEMORY))
    c[pulse.C_PKIND] = pulse.PENDING
    log = np.empty((int(window / (pr.pulse_on_time_s + pr.pulse_off_time_s)) + 2) * pulse.N_LOG)
    gaps = [reference_gap_m(params)] * 100 + [50e-6] * 100 + [0.0] * 20
    rows, seen = [], []
    for k, gap in enumerate(gaps):
        n = pulse.run_window(k * window, (k + 1.0) * window, gap, float(gap <= 0.0), c, p, log)
        rows.append(log[: n * pulse.N_LOG].reshape(n, pulse.N_LOG).copy())
        seen.append((c[pulse.C_VWIN], c[pulse.C_SHORT_FRAC]))
    table = np.concatenate(rows)
    start, delay, state, end = (table[:, f] for f in (pulse.L_START, pulse.L_DELAY, pulse.L_STATE, pulse.L_END))
    discharge = np.where(state == pulse.SHORT, pr.short_circuit_voltage_v, pr.arc_voltage_v)
    burn = np.where(state == pulse.OPEN, 0.0, pr.pulse_on_time_s)

    def overlap(a: np.ndarray, b: np.ndarray, t0: float, t1: float) -> np.ndarray:
        return np.clip(np.minimum(b, t1) - np.maximum(a, t0), 0.0, None)

    complete = int(end.max() // window)  # the windows before the unfinished pulse
    for k in range(complete):
        t0, t1 = k * window, (k + 1.0) * window
        volt_s = pr.open_circuit_voltage_v * overlap(start, start + delay, t0, t1) + discharge * overlap(
            start + delay, start + delay + burn, t0, t1)
        short_s = np.where(state == pulse.SHORT, overlap(start, end, t0, t1), 0.0)
        assert seen[k][0] == pytest.approx(volt_s.sum() / window, rel=1e-12, abs=1e-9), k
        assert seen[k][1] == pytest.approx(short_s.sum() / window, rel=1e-12, abs=1e-12), k
    straddling = np.floor(start / window + 1e-9) != np.floor(end / window - 1e-9)
    assert complete > 200 and straddling.sum() > 100
    assert {pulse.OPEN, pulse.NORMAL, pulse.ARC, pulse.SHORT} <= set(state.astype(int))


def test_contact_is_a_short_and_removes_nothing(clean: SystemParams) -> None:
    pulses = pulse_train(clean, 0.0, 0.01)
    assert (pulses["state"] == "short").all()
    assert (pulses["crater_m3"] == 0.0).all()
    period = clean.process.pulse_on_time_s + clean.process.pulse_off_time_s
    assert np.allclose(np.diff(pulses["start_s"]), period)


def test_an_open_gap_gives_open_pulses_at_the_timeout(clean: SystemParams) -> None:
    pulses = pulse_train(clean, 100e-6, 0.02)  # eq. (6): 0.1 mm gives a mean delay of 0.07 s
    assert (pulses["state"] == "open").all()
    assert np.allclose(pulses["ignition_delay_s"], clean.pulse.open_timeout_s)


def test_debris_raises_arcs_and_shorts_and_lowers_the_delay(preset: SystemParams) -> None:
    params = preset.with_values({"process.model": "pulse", "pulse.seed": 3})
    gap = reference_gap_m(params)
    dirty = pulse_train(params.with_values({"pulse.flushing_time_s": 0.05}), gap, 0.1)  # poor flushing
    flushed = pulse_train(params.with_values({"pulse.flushing_time_s": 5e-4}), gap, 0.1)

    def share(table, state):
        return float((table["state"] == state).mean())

    assert share(dirty, "arc") > 2 * share(flushed, "arc")
    assert share(dirty, "short") > share(flushed, "short")
    normal = lambda t: t.loc[t["state"] == "normal", "ignition_delay_s"].mean()  # noqa: E731
    assert normal(dirty) < normal(flushed)


def test_clean_gap_arcs_follow_deionisation(clean: SystemParams) -> None:
    params = clean.with_values({"pulse.arcs_enabled": True, "pulse.deionisation_time_s": 5e-6, "pulse.seed": 5})
    pulses = pulse_train(params, reference_gap_m(params), 0.2)
    expected = math.exp(-params.process.pulse_off_time_s / 5e-6)  # 13.5 % plus the delay-detected sparks
    td = params.process.reference_ignition_delay_s
    detected = (1.0 - expected) * (1.0 - math.exp(-params.pulse.arc_delay_threshold_s / td))
    n = len(pulses)
    p = expected + detected
    assert abs(float((pulses["state"] == "arc").mean()) - p) < 4.0 * math.sqrt(p * (1 - p) / n)


def test_pulse_parameters_are_validated(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"pulse\.delay_law = 'gamma' is not allowed"):
        preset.with_values({"pulse.delay_law": "gamma"})
    with pytest.raises(ParameterError, match=r"pulse\.seed = 9007199254740992"):
        preset.with_values({"pulse.seed": 2**53})
    with pytest.raises(ParameterError, match=r"pulse\.seed = 1\.5 is not allowed: it must be a whole number"):
        preset.with_values({"pulse.seed": 1.5})
    with pytest.raises(ParameterError, match=r"pulse\.window_s = 0"):
        preset.with_values({"pulse.window_s": 0.0})
    with pytest.raises(ParameterError, match=r"process\.model = 'spark'"):
        preset.with_values({"process.model": "spark"})


def test_pulse_block_round_trips_through_toml(preset: SystemParams) -> None:
    import tomllib

    from edmsim.config.toml import parse_config, to_toml

    params = preset.with_values({"process.model": "pulse", "pulse.seed": 42, "pulse.delay_law": "weibull"})
    assert parse_config(tomllib.loads(to_toml(params))) == params


@pytest.fixture(scope="module")
def short_pulse(preset: SystemParams) -> SystemParams:
    return preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.04, "pulse.seed": 1})


def test_reruns_are_bitwise_identical_and_seeds_differ(short_pulse: SystemParams) -> None:
    a, b = simulate(short_pulse, "edm"), simulate(short_pulse, "edm")
    for name in a.signals:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    other = simulate(short_pulse.with_values({"pulse.seed": 2}), "edm")
    assert not np.array_equal(a["pulses_normal"], other["pulses_normal"])


def test_batch_rows_equal_single_runs_for_the_pulse_model(short_pulse: SystemParams) -> None:
    from edmsim.simulation.batch import simulate_batch

    variants = [short_pulse.with_values({"pulse.seed": s}) for s in (1, 2)]
    table = simulate_batch(variants, "edm")
    for k, v in enumerate(variants):
        single = simulate(v, "edm").metrics
        assert table.loc[k, "steady_state_error_m"] == single["steady_state_error_m"]
