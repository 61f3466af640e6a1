"""The reproduction report (``report.md``): linear vs nonlinear metrics of the paper's three
experiments, solver statistics, and each finding of Lee et al. 2016 (section 3) judged from
the measured metrics, never assumed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from edmsim.parameters.units import display
from edmsim.reporting.markdown import markdown_table
from edmsim.simulation.experiments import FIG12_LEVEL_M, Model
from edmsim.simulation.result import SimulationResult
from edmsim.solver.metrics import SETTLING_BAND

__all__ = ["MODELS", "Finding", "Results", "build_report", "findings", "format_metric", "significant"]

MODELS: tuple[Model, ...] = ("linear", "nonlinear")
"""The two models every experiment of ``edmsim reproduce`` runs on."""
Results = Mapping[str, Mapping[str, SimulationResult]]
"""Experiment name -> model name -> result."""

SAME_TOLERANCE = 0.01
"""Relative differences up to 1 % count as equal ("lower", "later" need more)."""
STEADY_STATE_TOLERANCE = 0.005
"""A steady-state error up to 0.5 % of the travel counts as none."""
A_LITTLE_LATER = 2.0
"""The most a nonlinear/linear settling-time ratio can be and still be "a little later" (Fig. 9)."""
EDM_SLOWDOWN = 9.0
"""The paper's nonlinear/linear time to the reference gap (Fig. 12); within 2x counts."""

Metric = float | bool | None
DIGITS = 3
"""Significant digits of every number in the report."""


def significant(value: float, digits: int = DIGITS) -> str:
    """``value`` to ``digits`` significant digits, in plain notation from 0.001 to 99 999.

    >>> significant(0.0823e3), significant(-0.10977), significant(123456.0), significant(0.000987)
    ('82.3', '-0.110', '1.23e+05', '9.87e-04')
    """
    if value == 0.0 or not math.isfinite(value):
        return f"{value:g}"
    rounded = float(f"{value:.{digits}g}")
    exponent = math.floor(math.log10(abs(rounded)))
    if -3 <= exponent < 5:
        return f"{rounded:.{max(0, digits - 1 - exponent)}f}"
    return f"{rounded:.{digits - 1}e}"


def _number(name: str, value: Metric) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "never" if name.startswith("time_to_") else "—"
    return significant(value * display(name).scale)


def format_metric(name: str, value: Metric) -> str:
    """A metric value in its display unit, 3 significant digits ("never" if never reached).

    Each metric has one unit throughout the report, the one :func:`~edmsim.parameters.units.display`
    gives without values, so that numbers side by side compare.

    >>> format_metric("settling_time_s", 0.0823)
    '82.3 ms'
    >>> format_metric("time_to_reference_s", None)
    'never'
    """
    unit = display(name).unit if isinstance(value, float) else ""
    return f"{_number(name, value)} {unit}".rstrip()


def resolution(result: SimulationResult, name: str) -> float:
    """The amount below which metric ``name`` of ``result`` counts as none: the settling band
    for amounts of the tracked signal, the band over the travel for stepinfo's overshoot (the
    band itself, 2 % of the scale, for the overshoot past the reference), the band
    over the run's length for the end slope, the output interval for times; else 0."""
    spec = result.experiment
    band = SETTLING_BAND * spec.scale(result.params)
    unit = spec.tracked_unit
    if name == "overshoot_past_reference_pct":
        return 100.0 * SETTLING_BAND
    if name == "overshoot_pct":
        travel = abs(float(result[spec.tracked][-1]) - spec.initial(result.params))
        return 100.0 * band / travel if travel else math.inf
    if name == f"end_slope_{unit}_s":
        return band / float(result.time_s[-1])
    if name.endswith(f"_{unit}") and not name.startswith("peak_velocity_"):
        return band
    if name.endswith("_time_s") or name.startswith("time_to_"):
        return result.solver.output_interval_s
    return 0.0


def _ratio(results: Results, experiment: str, name: str, linear: Metric, nonlinear: Metric) -> float | None:
    """``nonlinear / linear``, or None when either is not a number or within its resolution
    (a ratio of amounts that count as none says nothing)."""
    if not isinstance(linear, float) or not isinstance(nonlinear, float):
        return None
    floors = [resolution(results[experiment][m], name) for m in MODELS]
    if abs(linear) <= floors[0] or abs(nonlinear) <= floors[1] or linear == 0.0:
        return None
    return nonlinear / linear


def _fmt_ratio(ratio: float | None) -> str:
    return "—" if ratio is None else significant(ratio)


@dataclass(frozen=True)
class Finding:
    """One finding of the paper, the verdict on it, and the measured numbers behind it."""

    claim: str
    verdict: str  # "reproduced", "partly", "not reproduced" or "not judged" (a run did not move)
    evidence: str
    why: str = ""  # where the calibration search explains a finding that does not hold


CALIBRATION = "docs/findings_calibration.md"
"""The page of the calibration search (``edmsim fit examples/fit_lee2016_findings.toml``),
which explains why some findings do not hold."""

WHY_F2 = (
    "the open loop stays a first-order system: friction and the dead band lower its final speed, not its time "
    "constant, so with less travel to its final value the nonlinear run enters the fixed 2 % band earlier "
    "(t_nonlinear / t_linear = 1 + ln(ω_final / ω_ideal) / ln 50 < 1); no parameter set within the calibration "
    f"search's cited ranges made it hold ({CALIBRATION}, \"Why F2 cannot hold\")."
)
WHY_F6 = (
    "both models approach the workpiece with the same saturated error, so the amplifier's rail slows the "
    "nonlinear run only when Kp times that error exceeds the supply; the paper's ratio needs a linear model that "
    "commands many times its supply, and it never held within the calibration search's ranges "
    f"({CALIBRATION}, \"Why F6 cannot hold within the ranges\")."
)
WHY_F7 = (
    "it depends on the gains, not on the model: the calibration search found sets where it holds, and the "
    "ratio of the two overshoots rises with Kd (strong derivative damping removes the linear run's small "
    f"overshoot) ({CALIBRATION}, \"Feasibility\" and \"Sensitivity\")."
)


def _pair(results: Results, experiment: str, metric: str) -> tuple[Metric, Metric]:
    linear, nonlinear = (results[experiment][m].reported_metrics for m in MODELS)
    return linear.get(metric), nonlinear.get(metric)


def _compare(results: Results, experiment: str, metric: str) -> tuple[float | None, str]:
    """The nonlinear/linear ratio of a metric and a sentence quoting both values."""
    lin, nl = _pair(results, experiment, metric)
    label = display(metric).label
    ratio = _ratio(results, experiment, metric, lin, nl)
    text = f"{label} {format_metric(metric, lin)} (linear) vs {format_metric(metric, nl)} (nonlinear)"
    return ratio, f"{text}, ratio {_fmt_ratio(ratio)}"


def _later(results: Results, experiment: str, metric: str) -> tuple[bool, float | None, str]:
    """Whether the nonlinear run reaches a time metric later (never reaching counts as later)."""
    lin, nl = _pair(results, experiment, metric)
    ratio, text = _compare(results, experiment, metric)
    later = (nl is None and lin is not None) or (ratio is not None and ratio > 1.0 + SAME_TOLERANCE)
    return later, ratio, text


def _steady_state(results: Results, experiment: str, model: str) -> tuple[float, float, str]:
    """|steady-state error| (SI), as a fraction of the travel, and a sentence quoting both."""
    res = results[experiment][model]
    spec = res.experiment
    key = f"steady_state_error_{spec.tracked_unit}"
    error = abs(res.metrics[key] or 0.0)
    travel = abs(spec.reference(res.params) - spec.initial(res.params))
    fraction = error / travel if travel else 0.0
    shown = format_metric(key, res.metrics[key])
    return error, fraction, f"{model} {shown} ({significant(100 * fraction)} % of the travel)"


def _sse_ratio(results: Results, experiment: str) -> float | None:
    """The ratio of the two |steady-state errors| (None within the band)."""
    key = f"steady_state_error_{results[experiment]['linear'].experiment.tracked_unit}"
    lin, nl = _pair(results, experiment, key)
    return _ratio(results, experiment, key, *(abs(v) if isinstance(v, float) else v for v in (lin, nl)))


def _open_loop(results: Results) -> list[Finding]:
    ratio, text = _compare(results, "open-loop", "peak_velocity_rad_s")
    lower = ratio is not None and ratio < 1.0 - SAME_TOLERANCE
    peak = Finding(
        "Open loop (Fig. 9): the nonlinear motor reaches a lower maximum speed.",
        "reproduced" if lower else "not reproduced",
        text + ".",
    )
    later, ratio, text = _later(results, "open-loop", "settling_time_s")
    little = ratio is None or ratio <= A_LITTLE_LATER
    verdict = "reproduced" if later and little else "partly" if later else "not reproduced"
    if ratio is not None and abs(ratio - 1.0) <= SAME_TOLERANCE:
        note = f" (equal within {100 * SAME_TOLERANCE:g} %)"
    else:
        note = "" if little else f" (more than {A_LITTLE_LATER:g}x is not \"a little\")"
    settle = Finding("Open loop (Fig. 9): the nonlinear motor settles a little later.", verdict, f"2 % {text}{note}.",
                     WHY_F2)
    return [peak, settle]


def _servo(results: Results) -> list[Finding]:
    tol = f"threshold {100 * STEADY_STATE_TOLERANCE:g} % of the travel"
    lin_err, lin_frac, lin_text = _steady_state(results, "servo", "linear")
    checks = [_later(results, "servo", m) for m in ("time_to_reference_s", "settling_time_s")]
    fast, no_error = checks[0][0], lin_frac <= STEADY_STATE_TOLERANCE
    linear = Finding(
        "Servo (Figs. 10-11), linear model: fast, with no steady-state error.",
        "reproduced" if fast and no_error else "partly" if fast or no_error else "not reproduced",
        f"{checks[0][2]} ({'faster' if fast else 'not faster'} than nonlinear); steady-state error {lin_text}; {tol}.",
    )
    slower_count = sum(later for later, _, _ in checks)
    slower = Finding(
        "Servo (Figs. 10-11), nonlinear model with the same gains: slower.",
        ("not reproduced", "partly", "reproduced")[slower_count],
        "; ".join(text for _, _, text in checks) + ".",
    )
    nl_err, nl_frac, nl_text = _steady_state(results, "servo", "nonlinear")
    has_error = nl_frac > STEADY_STATE_TOLERANCE
    larger = nl_err > lin_err * (1.0 + SAME_TOLERANCE)
    run = results["servo"]["nonlinear"]
    speed = float(run["motor_speed_rad_s"][-1])
    moving = (f"; the motor still turns at {significant(speed)} rad/s at the end "
              f"({significant(1e3 * run.time_s[-1])} ms), so this "
              "is the error at the end of the run, not of a steady state") if speed != 0.0 else ""
    error = Finding(
        "Servo (Figs. 10-11), nonlinear model: a steady-state error.",
        "reproduced" if has_error and larger else "partly" if has_error else "not reproduced",
        f"steady-state error {nl_text} vs {lin_text}, ratio {_fmt_ratio(_sse_ratio(results, 'servo'))}; {tol}{moving}.",
    )
    return [linear, slower, error]


def _edm(results: Results) -> list[Finding]:
    checks = [_later(results, "edm", m) for m in ("time_to_level_s", "time_to_reference_s", "settling_time_s")]
    near = [r is not None and EDM_SLOWDOWN / 2 <= r <= EDM_SLOWDOWN * 2 for _, r, _ in checks]
    verdict = "reproduced" if all(near) else "partly" if any(later for later, _, _ in checks) else "not reproduced"
    slow = Finding(
        f"EDM (Fig. 12): the nonlinear system is about {EDM_SLOWDOWN:g}x slower to reach the reference gap.",
        verdict,
        f"the paper's own measure, the {significant(FIG12_LEVEL_M * 1e6)} µm level: {checks[0][2]}; {checks[1][2]}; "
        f"2 % {checks[2][2]}; the paper's ratio is about {EDM_SLOWDOWN:g} "
        f"(\"10 µs\" vs \"about 90 µs\"), counted as reproduced from {EDM_SLOWDOWN / 2:g} to {EDM_SLOWDOWN * 2:g}.",
        WHY_F6,
    )
    _, past_text = _compare(results, "edm", "overshoot_past_reference_pct")
    _, text = _compare(results, "edm", "overshoot_pct")
    lin_os, nl_os = _pair(results, "edm", "overshoot_pct")
    lower = lin_os is not None and nl_os is not None and nl_os < lin_os * (1.0 - SAME_TOLERANCE)
    past = {m: results["edm"][m].metrics["past_reference_m"] for m in MODELS}
    nonlinear = results["edm"]["nonlinear"]
    gap = format_metric("past_reference_m", nonlinear.experiment.scale(nonlinear.params))
    overshoot = Finding(
        "EDM (Fig. 12): the nonlinear run has a lower overshoot.",
        "reproduced" if lower else "not reproduced",
        f"beyond the {gap} reference gap the gap goes {format_metric('past_reference_m', past['linear'])} "
        f"(linear) and {format_metric('past_reference_m', past['nonlinear'])} (nonlinear): {past_text} "
        f"(of the reference gap); judged, as the calibration search judges F7, on the {text} "
        "(relative to the travel to the final gap).",
        WHY_F7,
    )
    lin_err, _, lin_text = _steady_state(results, "edm", "linear")
    nl_err, _, nl_text = _steady_state(results, "edm", "nonlinear")
    error_larger = nl_err > lin_err * (1.0 + SAME_TOLERANCE)
    error = Finding(
        "EDM (Fig. 12): the nonlinear run has a larger steady-state error.",
        "reproduced" if error_larger else "not reproduced",
        f"steady-state error {nl_text} vs {lin_text}, ratio {_fmt_ratio(_sse_ratio(results, 'edm'))}.",
    )
    iae_key = next(k for k in results["edm"]["linear"].metrics if k.startswith("iae_"))
    iae_ratio, iae_text = _compare(results, "edm", iae_key)
    worse = {
        "slower to the reference gap": checks[0][0],
        "larger steady-state error": error_larger,
        "larger IAE": iae_ratio is not None and iae_ratio > 1.0 + SAME_TOLERANCE,
    }
    hits = sum(worse.values())
    conclusion = Finding(
        "Conclusion: a PID tuned on the linear model is not good enough for the nonlinear plant.",
        "reproduced" if hits == len(worse) else "partly" if hits else "not reproduced",
        "the nonlinear EDM run, with the same gains, is "
        + ", ".join(f"{name}: {'yes' if hit else 'no'}" for name, hit in worse.items())
        + f" ({iae_text}).",
    )
    return [slow, overshoot, error, conclusion]


MOVED = 0.01
"""A run "moved" if its tracked signal went at least this fraction of the way from the
start towards the reference (a gap that only grows by erosion did not); a finding needs
both runs of its experiment to have moved."""


def _still(results: Results, experiment: str) -> list[str]:
    """The models whose run of ``experiment`` did not move (see :data:`MOVED`)."""
    still: list[str] = []
    for model in MODELS:
        res = results[experiment][model]
        spec = res.experiment
        start, reference = spec.initial(res.params), spec.reference(res.params)
        towards = np.sign(reference - start) * (np.asarray(res[spec.tracked]) - start)  # erosion alone does not count
        if not np.max(towards, initial=0.0) >= MOVED * abs(reference - start):
            still.append(model)
    return still


def _needs_motion(results: Results, experiment: str, found: list[Finding]) -> list[Finding]:
    """``found`` unchanged if both runs of ``experiment`` moved; else each finding is "not
    judged": a verdict needs a run in which the compared thing happened."""
    still = _still(results, experiment)
    if not still:
        return found
    spec = results[experiment][still[0]].experiment
    why = (
        f"the {' and the '.join(still)} run did not move (its {display(spec.tracked).label} stayed within "
        f"{100 * MOVED:g} % of the way to the reference), so there is nothing to compare; "
    )
    return [Finding(f.claim, "not judged", why + f.evidence) for f in found]


def findings(results: Results) -> list[Finding]:
    """Each finding of the paper's section 3 (MODEL.md), judged from the measured metrics;
    "not judged" where a run did not move at all."""
    return (
        _needs_motion(results, "open-loop", _open_loop(results))
        + _needs_motion(results, "servo", _servo(results))
        + _needs_motion(results, "edm", _edm(results))
    )


def _metrics_table(results: Results, experiment: str) -> list[str]:
    """The paper's metrics of ``experiment``, linear beside nonlinear, with their ratio."""
    lin, nl = results[experiment]["linear"].reported_metrics, results[experiment]["nonlinear"].reported_metrics
    rows = []
    for name in lin:
        _, unit, label = display(name)
        ratio = _ratio(results, experiment, name, lin[name], nl.get(name))
        rows.append([label, unit, _number(name, lin[name]), _number(name, nl.get(name)), _fmt_ratio(ratio)])
    return markdown_table(["metric", "unit", "linear", "nonlinear", "nonlinear / linear"], rows)


def supply_notes(results: Results) -> list[str]:
    """One sentence per run whose motor gets more than the amplifier's supply."""
    notes = []
    for experiment, by_model in results.items():
        for model, res in by_model.items():
            beyond = res.beyond_supply()
            if beyond is not None:
                notes.append(
                    f"{experiment} ({model}): {significant(beyond[0])} V at t = {significant(1e3 * beyond[1])} ms "
                    f"on a {res.params.saturation.voltage_limit_v:g} V supply"
                )
    return notes


_INTRO = """\
# edmsim: reproduction of Lee et al. 2016

Lee, Yahya, Khamis & Samion, "Nonlinear Servomotor in Single Pulse Simulation of Electrical \
Discharge Machining System Modeling", IJEECS 1(2), 319-328, 2016, section 3.

edmsim ran the paper's three experiments with the parameters of {source}: the open-loop motor \
step (Fig. 9), the closed-loop PID servo (Figs. 10-11) and the complete EDM system (Fig. 12), \
each on the linear model (friction, dead zone, saturation and backlash off) and on the \
nonlinear model, with the same PID gains.

**Time axis.** The paper's Fig. 12 has the linear electrode at the reference after "10 µs" and \
the nonlinear one after "about 90 µs". That is physically impossible: 262.5 µm in 10 µs is \
26 m/s, while real EDM axes move at tens of mm/s and settle in milliseconds. edmsim therefore \
reproduces the shapes and the linear/nonlinear ratios on a realistic time axis in ms; its \
absolute times are not comparable with the paper's.

**Metrics.** The overshoot past the reference is how far the signal went beyond the reference \
(`past reference`) in % of the experiment's own scale (the ideal speed, the commanded move, the \
reference gap): in the EDM run, the overshoot past the reference gap, as the paper means it. \
As MATLAB's `stepinfo`: rise time 10-90 %, 2 % settling time and the *stepinfo overshoot* are \
relative to the travel from the start to the *final* value, which in the EDM run is about twelve \
times the reference gap. The settling band is 2 % of the experiment's scale, so on the \
21 µm gap it is 0.42 µm, not 2 % of the 259 µm travel. The steady-state error is the final \
value minus the reference at the end of the run, so a slow tail that has not decayed by then \
counts as error; `drifting` says when the run is still moving at its end (`end slope`). Time to \
reference is the first time the reference is reached ("never" if it is not); time to level, in \
the EDM run, the first time the gap reaches 17.5 µm, the level at which the paper reads Fig. 12. \
Every time is interpolated between output samples. IAE and ITAE integrate |signal − reference|. \
A ratio is left out (—) where either value is within its resolution (the band, for amounts of \
the tracked signal), as a ratio of amounts that count as none says nothing. Numbers have 3 \
significant digits."""

def _plant_choices(results: Results) -> str:
    """What the plant does that the paper does not say: the amplifier order, the ram's weight
    and the guideway friction, as the parameters set them."""
    d = next(iter(results.values()))["nonlinear"].params.drivetrain
    axis = (f"a vertical axis (the ram's weight, g = {d.gravity_acceleration_m_s2:g} m/s², loads the screw)"
            if d.gravity_acceleration_m_s2 > 0 else "a horizontal axis (no weight on the ram)")
    guide = (f"a {d.guideway_friction_n:g} N Coulomb guideway friction" if d.guideway_friction_n > 0
             else "no guideway friction")
    return (
        "**Plant choices.** The amplifier's dead band acts on its input and its rail limits the terminal voltage "
        "(the motor can get the whole supply; the controllers limit their command at rail plus dead band). "
        f"These runs have {axis} and {guide}; docs/guide/model.md says what a vertical axis and a "
        "guideway change."
    )


_UNKNOWN_PARAMETERS = (
    "The paper's parameter tables did not survive (docs/MODEL.md, \"What is not known\"), so these values "
    "are chosen, not the paper's; the numbers above are what they give."
)


def _findings_section(results: Results) -> list[str]:
    found = findings(results)
    lines = [
        "## Findings",
        "",
        (
            f"Each finding of the paper, judged from the metrics above. Differences below {100 * SAME_TOLERANCE:g} % "
            f"count as equal; a steady-state error up to {100 * STEADY_STATE_TOLERANCE:g} % of the travel "
            "counts as none."
        ),
        "",
        *markdown_table(["paper's finding", "verdict", "measured"],
                        [[f.claim, f"**{f.verdict}**", f.evidence] for f in found]),
    ]
    counts = {v: sum(f.verdict == v for f in found) for v in ("reproduced", "partly", "not reproduced", "not judged")}
    if not counts["not judged"]:
        del counts["not judged"]
    lines += ["", f"Of {len(found)} findings: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + "."]
    runs = [r for by in results.values() for r in by.values()]
    cycling = []
    for r in (r for r in runs if r.metrics.get("limit_cycle")):
        shown = {name: format_metric(name, r.metrics[name]) for name in (
            "limit_cycle_period_s", f"limit_cycle_peak_to_peak_{r.experiment.tracked_unit}", "limit_cycle_onset_s")}
        period, swing, onset = shown.values()
        cycling.append(f"{r.experiment.name} ({r.model}): period {period}, swing {swing}, from {onset}")
    lines += [
        "",
        (
            "**Limit cycles** (band-sized turning points sustained to the end of the run, as hunting or a stick-slip "
            f"sawtooth): {'; '.join(cycling) or 'none detected'}."
        ),
    ]
    slopes = {r: f"end_slope_{r.experiment.tracked_unit}_s" for r in runs if r.metrics.get("drifting")}
    drifting = [f"{r.experiment.name} ({r.model}), end slope {format_metric(k, r.metrics[k])}"
                for r, k in slopes.items()]
    lines += [
        "",
        (
            "**Still drifting at the end** (its settling time and steady-state error are of the end of the run, "
            f"not of a steady state): {'; '.join(drifting) or 'none'}."
        ),
    ]
    notes = supply_notes(results)
    lines += [
        "",
        (
            "**Beyond the supply** (the motor gets more than the amplifier can give; the linear model has no "
            "rail, so a real amplifier would be slower): " + ("; ".join(notes) if notes else "none") + "."
        ),
    ]
    disagree = [f"- {f.verdict}: {f.claim}" + (f" Why: {f.why}" if f.why and f.verdict != "not judged" else "")
                for f in found if f.verdict != "reproduced"]
    if disagree:
        lines += ["", "With these parameters edmsim disagrees with the paper, fully or in part, on:", "", *disagree]
        lines += ["", _UNKNOWN_PARAMETERS]
    return lines


def build_report(results: Results, source: str, figures: Mapping[str, str] | None = None) -> str:
    """The markdown report of a full ``reproduce`` run.

    ``results`` maps experiment -> model -> result for both models; ``source`` says where the
    parameters came from; ``figures`` maps a caption to a PNG file name next to the report.
    """
    lines = [_INTRO.format(source=source), "", _plant_choices(results)]
    for by_model in results.values():
        spec = by_model["linear"].experiment
        end_ms = by_model["linear"].time_s[-1] * 1e3
        lines += ["", f"## {spec.title(by_model['nonlinear'].params)} ({spec.figure})", ""]
        lines += [f"Tracked signal `{spec.tracked}`, run for {end_ms:g} ms.", ""]
        lines += _metrics_table(results, spec.name)
    lines += ["", *_findings_section(results), "", "## Solver statistics", ""]
    runs = [(e, m, res) for e, by in results.items() for m, res in by.items()]
    keys = list(runs[0][2].stats)
    rows = [[e, m, *(str(res.stats.get(k, "—")) for k in keys)] for e, m, res in runs]
    lines += markdown_table(["experiment", "model", *(k.replace("_", " ") for k in keys)], rows)
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{caption}]({filename})\n" for caption, filename in figures.items()]
    return "\n".join(lines).rstrip() + "\n"
