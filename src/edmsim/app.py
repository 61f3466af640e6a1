"""``edmsim app``: a browser playground. Sliders (each with a number box) for the main
parameters and for the chosen controller kind's own ones, a choice of experiment, models
and controller kind, live linear-against-
nonlinear plots in display units, the metrics table, and a download of the current
parameters as a TOML file that ``edmsim simulate --config`` accepts.

Why Panel (on Bokeh): the page's callbacks run in the Python process that holds the warm
compiled kernels, so a change costs one simulation per model and no start-up; Bokeh sends
only the changed curve arrays over its websocket (binary, not a re-serialised figure);
Panel has sliders with number entry (``EditableFloatSlider``) and a file download that
calls back into Python; and both are well kept (HoloViz and Bokeh, NumFOCUS-sponsored,
released every few weeks). Streamlit re-runs the whole script on each change, Dash
rebuilds the figure's JSON on each callback, and Voilà needs a Jupyter kernel per page.
Panel 1.9 because it is the newest line pip installs on Python 3.11 (1.10 needs 3.12).

Each change rebuilds the :class:`~edmsim.config.blocks.SystemParams` from the widgets (so every
value passes the same validation as a parameter file) and re-simulates both models side by
side (the compiled kernels release the GIL), recording at most :data:`PLOT_ROWS` rows
(:func:`page_params`; the downloaded file holds that output interval, so ``simulate
--config`` reproduces the page's metrics). A refused value or a failed run shows one red
sentence and leaves the last good curves in place, and the server keeps running. The
download holds the parameters of the curves on the page.

Latency (``benchmarks/bench_app.py``): a change calls back at once (Panel's 50 ms wait to
merge bursts is off); the runs go off the event loop and a change during a run is merged
into one next run with the latest values, which starts :data:`REDRAW_PAUSE_MS` after the
redraw, so a dragged slider queues no backlog; the curves, the table and the widgets reach
the browser in one batched message.
"""

from __future__ import annotations

import dataclasses
import io
import ipaddress
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from typing import Any

from edmsim.compiler.jit import python_function
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process.equations import ignition_delay_s, reference_gap_m
from edmsim.config.blocks import SystemParams, parameter_info
from edmsim.config.presets import get_preset
from edmsim.config.toml import to_toml
from edmsim.errors import ParameterError, SimulationError
from edmsim.parameters.units import display
from edmsim.reporting.report import format_metric
from edmsim.simulation.experiments import EXPERIMENTS, Model, simulate
from edmsim.simulation.result import SimulationResult

__all__ = [
    "KIND_SLIDERS", "PLOT_ROWS", "REDRAW_PAUSE_MS", "SLIDERS", "Playground", "Slider", "acts_on", "allowed_host",
    "build_params", "is_loopback", "kind_block", "metrics_rows", "page_params", "serve", "slider_value", "warm",
]

MODELS: tuple[Model, ...] = ("linear", "nonlinear")


@dataclass(frozen=True)
class Slider:
    """One slider: the parameter path it sets, shown in ``unit`` (SI value times ``scale``)
    over ``[low, high]`` in that unit (a typed value may go beyond; the parameter's own rule
    decides)."""

    path: str
    label: str
    scale: float
    unit: str
    low: float
    high: float
    step: float
    kind: str | None = None
    """A controller kind whose own parameter this is: the slider acts, and shows, for that kind only."""

    @property
    def key(self) -> str:
        """The slider's name on the page: its path, or ``"kind:path"`` for a kind's own parameter."""
        return self.path if self.kind is None else f"{self.kind}:{self.path}"


def _slider(path: str, label: str, low_si: float, high_si: float, step_si: float, unit_of: str | None = None) -> Slider:
    """A slider over ``[low_si, high_si]`` (SI), shown in the unit that suits ``high_si``."""
    shown = display(unit_of or path, [high_si])
    scale = shown.scale
    return Slider(path, label, scale, shown.unit, low_si * scale, high_si * scale, step_si * scale)


REFERENCE_GAP = "reference_gap_m"
"""The reference gap's pseudo-path: it sets ``process.reference_ignition_delay_s`` through eq. (6)."""

SLIDERS = (
    _slider("controller.kp_v_per_m", "Kp", 0.0, 1e6, 1e4),
    _slider("controller.ki_v_per_m_s", "Ki", 0.0, 2e5, 1e3),
    _slider("controller.kd_v_s_per_m", "Kd", 0.0, 2e4, 100.0),
    _slider("friction.coulomb_torque_nm", "Coulomb torque", 0.0, 10e-3, 0.1e-3),
    _slider("friction.breakaway_torque_nm", "breakaway torque", 0.0, 15e-3, 0.1e-3),
    _slider("backlash.half_width_rad", "backlash half width", 0.0, 10e-3, 0.05e-3),
    _slider("dead_zone.half_width_v", "dead zone half width", 0.0, 3.0, 0.05),
    _slider(REFERENCE_GAP, "reference gap", 10e-6, 40e-6, 0.1e-6, unit_of="gap_m"),
    _slider("experiment.servo_target_position_m", "servo target", 0.0, 270e-6, 1e-6),
)
"""The playground's sliders, in page order (ranges in display units)."""

_PID_KINDS = tuple(
    kind for kind, module in CONTROLLERS.items()
    if all(s.path.removeprefix("controller.") in module.Params.__dataclass_fields__
           for s in SLIDERS if s.path.startswith("controller."))
)
"""The controller kinds whose block has the PID gains of :data:`SLIDERS` (the others get sliders of their own)."""


def kind_block(base: SystemParams, kind: str) -> SystemParams:
    """``base`` with controller ``kind`` (that kind's default block unless ``base`` has it)."""
    return base if base.controller.kind == kind else base.with_values({"controller.kind": kind})


def _kind_sliders(kind: str) -> tuple[Slider, ...]:
    """One slider per number of controller ``kind``'s own block (``sample_period_s`` aside: a
    sampled or a continuous law is chosen in a file), over the typical range its
    declaration gives (widened to hold the kind's default), in display units."""
    block = kind_block(get_preset("lee2016"), kind).controller
    sliders = []
    for field in dataclasses.fields(block):
        value = getattr(block, field.name)
        if field.name == "sample_period_s" or isinstance(value, bool) or not isinstance(value, float):
            continue
        path = f"controller.{field.name}"
        typical = parameter_info(path).typical
        low, high = typical if typical is not None else (0.0, 4.0 * value)
        low, high = min(low, value), max(high, value)
        step = float(f"{(high - low) / 200:.1g}")
        label = display(path).label.removeprefix("controller: ")
        slider = _slider(path, label, low, high, step)
        sliders.append(dataclasses.replace(slider, kind=kind))
    return tuple(sliders)


KIND_SLIDERS = tuple(s for kind in CONTROLLERS if kind not in _PID_KINDS for s in _kind_sliders(kind))
"""The sliders of each non-PID controller kind's own parameters (fuzzy scales, the sliding
surface, the self-tuning regulator's design), generated from its parameter block; the page
shows those of the chosen kind."""


def _with_reference_gap(params: SystemParams, gap_m: float) -> SystemParams:
    """``params`` whose reference ignition delay is eq. (6) at ``gap_m``."""
    if not (math.isfinite(gap_m) and gap_m > 0.0):
        raise ParameterError(f"reference gap = {gap_m * 1e6:g} µm is not allowed: it must be a finite gap > 0 µm.")
    pr = params.process
    try:
        delay_s = python_function(ignition_delay_s)(gap_m, pr.breakdown_coefficient, pr.breakdown_exponent)
    except OverflowError:
        raise ParameterError(
            f"reference gap = {gap_m * 1e6:g} µm is not allowed: its ignition delay (eq. 6) overflows; "
            "type a gap of a few µm to a few hundred µm."
        ) from None
    return params.with_values({"process.reference_ignition_delay_s": delay_s})


def slider_value(params: SystemParams, slider: Slider) -> float:
    """The value ``slider`` shows for ``params``: in its display unit, to 6 significant digits."""
    if slider.path == REFERENCE_GAP:
        value = reference_gap_m(params)
    else:
        section, field = slider.path.split(".")
        value = float(getattr(getattr(params, section), field))
    return float(f"{value * slider.scale:.6g}")


def build_params(base: SystemParams, kind: str, changed: dict[str, float | None]) -> SystemParams:
    """``base`` with controller ``kind`` and the ``changed`` slider values (display units, by
    slider key; a slider left where it started keeps ``base``'s exact value). The gains apply
    to the PID kinds only, a kind's own sliders to that kind only; other values of the
    controller keep the kind's defaults. Raises :class:`ParameterError` with the
    parameter's one-sentence rule for a refused value."""
    params = kind_block(base, kind)
    by_key = {s.key: s for s in (*SLIDERS, *KIND_SLIDERS)}
    changes: dict[str, Any] = {}
    for key, value in changed.items():
        slider = by_key[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParameterError(f"{slider.label} = {value!r} is not allowed: type a finite number in {slider.unit}.")
        if slider.kind is not None:
            if slider.kind == kind:
                changes[slider.path] = value / slider.scale
        elif key != REFERENCE_GAP and not (key.startswith("controller.") and kind not in _PID_KINDS):
            changes[key] = value / slider.scale
    params = params.with_values(changes)
    gap = changed.get(REFERENCE_GAP)
    if gap is not None:
        params = _with_reference_gap(params, gap / by_key[REFERENCE_GAP].scale)
    return params


PLOT_ROWS = 5000
"""A run in the page records at most this many output rows (0.1 ms apart over the 0.5 s EDM
run): the recorded rows cost more than the integration itself, and the screen has fewer
pixels. The solver's steps, tolerances and events are unchanged."""


def page_params(params: SystemParams, experiment: str) -> SystemParams:
    """``params`` with an output interval that gives at most :data:`PLOT_ROWS` rows of
    ``experiment`` (a whole fraction of its duration); the page runs and downloads these."""
    duration = EXPERIMENTS[experiment].duration_s(params)
    if duration / params.solver.output_interval_s <= PLOT_ROWS + 0.5:
        return params
    return params.with_values({"solver.output_interval_s": duration / PLOT_ROWS})


def acts_on(path: str, experiment: str, kind: str) -> bool:
    """Whether the slider named ``path`` (a :attr:`Slider.key`) changes a run of
    ``experiment`` with controller ``kind``: the gains are the PID kinds' and a kind's own
    sliders that kind's, and both need a closed loop; the reference gap is the EDM loop's,
    the servo target the servo's."""
    owner, _, path = path.rpartition(":")
    if owner:
        return kind == owner and EXPERIMENTS[experiment].closed_loop
    if path.startswith("controller."):
        return kind in _PID_KINDS and EXPERIMENTS[experiment].closed_loop
    if path == REFERENCE_GAP:
        return experiment == "edm"
    if path == "experiment.servo_target_position_m":
        return experiment == "servo"
    return True


_TABLE_METRICS = (
    "rise_time_s", "settling_time_s", "overshoot_past_reference_pct", "overshoot_pct", "steady_state_error_{u}",
    "iae_{u}_s", "short_circuit_time_s", "tail_peak_to_peak_{u}", "drifting", "limit_cycle",
)


def metrics_rows(results: dict[str, SimulationResult]) -> list[dict[str, str]]:
    """The metrics table: one row per metric (label with its unit), one column per model."""
    first = next(iter(results.values()))
    unit = first.experiment.tracked_unit
    rows = []
    for template in _TABLE_METRICS:
        name = template.format(u=unit)
        row = {"metric": display(name).label}
        for model, result in results.items():
            value = result.reported_metrics[name]
            row[model] = ("yes" if value else "no") if isinstance(value, bool) else format_metric(name, value)
        rows.append(row)
    return rows


_POOL = ThreadPoolExecutor(max_workers=len(MODELS), thread_name_prefix="edmsim-app-model")
"""Runs the linear and the nonlinear model of one change in parallel (shared by the sessions)."""
_RUNS = ThreadPoolExecutor(max_workers=4, thread_name_prefix="edmsim-app-run")
"""Waits for a change's models off the server's event loop (one thread per session's run in flight)."""


def _simulate_models(params: SystemParams, experiment: str, models: list[Model]) -> dict[str, SimulationResult]:
    """Each of ``models`` run on ``experiment``, side by side (the compiled kernels release the GIL)."""
    runs = [_POOL.submit(simulate, params, experiment, model) for model in models]
    return {model: run.result() for model, run in zip(models, runs, strict=True)}


REDRAW_PAUSE_MS = 50
"""While changes keep coming (a dragged slider), a run's redraw and the start of the next run
are this far apart: about the browser's time to take in and paint one redraw (30 to 50 ms
measured in headless Chromium on a loaded 2-core machine), so it is not sent redraws faster
than it draws them. A single change is drawn as soon as its run ends."""


def _without_debounce(widget: Any) -> None:
    """Let ``widget``'s browser changes call back at once. Panel otherwise waits 50 ms
    (``Syncable._debounce``) after a browser change to merge a burst; the page merges bursts
    itself (:meth:`Playground.update`), so the wait would only add latency."""
    widget._debounce = 0


class Playground:
    """The page: widgets, the two plots (tracked signal and voltage command against time,
    linear dashed and nonlinear solid), the metrics table, the message line and the
    download. :meth:`update` is the callback every widget triggers; ``last_update_s`` is
    the wall time from a change to its redraw (simulations, waiting for the server's next
    tick and the redraw), which the page shows and ``benchmarks/bench_app.py`` reads."""

    def __init__(self, base: SystemParams | None = None) -> None:
        import panel as pn
        from bokeh.models import ColumnDataSource
        from bokeh.models.annotations.geometry import Span
        from bokeh.plotting import figure

        self.base = base or get_preset("lee2016")
        self.initial = {s.key: slider_value(kind_block(self.base, s.kind) if s.kind else self.base, s)
                        for s in (*SLIDERS, *KIND_SLIDERS)}
        self.sliders = {
            s.key: pn.widgets.EditableFloatSlider(
                label=f"{s.label} ({s.unit})" if s.unit else s.label, start=s.low, end=s.high, step=s.step,
                value=self.initial[s.key], css_classes=[f"slider-{s.key.replace('.', '-').replace(':', '-')}"],
                sizing_mode="stretch_width", visible=s.kind in (None, self.base.controller.kind),
            )
            for s in (*SLIDERS, *KIND_SLIDERS)
        }
        self._kind_of = {s.key: s.kind for s in (*SLIDERS, *KIND_SLIDERS)}
        self.experiment = pn.widgets.Select(label="experiment", options=list(EXPERIMENTS), value="edm",
                                            css_classes=["choice-experiment"])
        self.models = pn.widgets.CheckButtonGroup(label="models", options=list(MODELS), value=list(MODELS),
                                                  css_classes=["choice-models"])
        self.kind = pn.widgets.Select(label="controller kind", options=list(CONTROLLERS),
                                      value=self.base.controller.kind, css_classes=["choice-kind"])
        self.message = pn.pane.Alert("", alert_type="danger", visible=False, css_classes=["message"],
                                     sizing_mode="stretch_width")
        self.status = pn.pane.Markdown("", css_classes=["status"])
        self.table = pn.pane.DataFrame(None, index=False, css_classes=["metrics"], sizing_mode="stretch_width")
        self.download = pn.widgets.FileDownload(callback=self._toml_file, filename="edmsim_params.toml",
                                                label="Download parameters (TOML)", color="primary",
                                                css_classes=["download"])
        empty: dict[str, list[float]] = {"time_ms": [], "y": [], "u": []}
        self.sources: dict[str, Any] = {m: ColumnDataSource(dict(empty), name=f"curve_{m}") for m in MODELS}
        tools = "pan,box_zoom,wheel_zoom,reset,save"
        self.tracked_plot = figure(height=320, sizing_mode="stretch_width", tools=tools, x_axis_label="time (ms)")
        self.command_plot = figure(height=220, sizing_mode="stretch_width", tools=tools, x_axis_label="time (ms)",
                                   y_axis_label="voltage command (V)", x_range=self.tracked_plot.x_range)
        self.reference = Span(dimension="width", line_color="gray", line_dash="dotted", line_width=1.5)
        self.tracked_plot.add_layout(self.reference)
        for model, colour, dash in (("linear", "#1f77b4", "dashed"), ("nonlinear", "#d62728", "solid")):
            self.tracked_plot.line("time_ms", "y", source=self.sources[model], color=colour, line_dash=dash,
                                   line_width=2, legend_label=model)
            self.command_plot.line("time_ms", "u", source=self.sources[model], color=colour, line_dash=dash,
                                   line_width=1.5, legend_label=model)
        for plot in (self.tracked_plot, self.command_plot):
            plot.legend.location = "top_right"
        self.params = self.base
        self.last_update_s = 0.0
        self._running = self._stale = False
        for widget in (*self.sliders.values(), self.experiment, self.models, self.kind):
            widget.param.watch(self.update, "value")
        for slider in self.sliders.values():  # the box and the slider inside each
            _without_debounce(slider._value_edit)
            _without_debounce(slider._slider)
        for choice in (self.experiment, self.models, self.kind):
            _without_debounce(choice)
        self.update()

    def changed(self) -> dict[str, float | None]:
        """The values of the sliders moved from where they started (display units, by slider key)."""
        return {key: w.value for key, w in self.sliders.items() if w.value != self.initial[key]}

    def update(self, *_: Any) -> None:
        """Rebuild the parameters from the widgets, re-simulate each chosen model and redraw;
        a refused value or a failed run shows its one-sentence message instead.

        Served, the models run off the event loop, so the page's next changes arrive while they
        run; a change during a run only marks it stale, and after the run has been drawn (and
        :data:`REDRAW_PAUSE_MS`), one new run takes the widgets' latest values (a dragged
        slider queues no backlog of runs).
        Without a server (a script, the tests) the call returns when the page is redrawn."""
        import panel as pn

        if self._running:
            self._stale = True
            return
        self._stale = False
        start = time.perf_counter()
        experiment, kind = self.experiment.value, self.kind.value
        try:
            params = page_params(build_params(self.base, kind, self.changed()), experiment)
            if not self.models.value:
                raise ParameterError("models = [] is not allowed: choose linear, nonlinear or both.")
        except ParameterError as err:
            self._show_error(err, start)
            return
        job = _RUNS.submit(_simulate_models, params, experiment, [m for m in MODELS if m in self.models.value])
        doc = pn.state.curdoc
        if doc is None or doc.session_context is None:
            self._finish(start, params, experiment, kind, job)
            return
        from tornado.ioloop import IOLoop

        self._running = True
        finish = partial(self._finish, start, params, experiment, kind, job, doc)
        # back on the server's event loop first: a callback added from the run's thread while
        # Bokeh sets up the page's session can be lost, and the page would wait for it forever
        IOLoop.current().add_future(job, lambda _: doc.add_next_tick_callback(finish))

    def _finish(self, start: float, params: SystemParams, experiment: str, kind: str,
                job: Future[dict[str, SimulationResult]], doc: Any = None) -> None:
        """Draw ``job``'s runs of ``params`` in one batch (or show its failure). If a change
        came during the run (served, on ``doc``), the run of the latest values starts
        :data:`REDRAW_PAUSE_MS` later, and changes until then merge into it."""
        import panel as pn

        try:
            results = job.result()
        except SimulationError as err:
            self._show_error(err, start)
        else:
            with pn.io.hold():  # one message to the browser for the curves, the table and the widgets
                self.params = params
                self._redraw(results)
                for key, widget in self.sliders.items():
                    widget.visible = self._kind_of[key] in (None, kind)  # the chosen kind's own sliders
                    widget.disabled = not acts_on(key, experiment, kind)
                self.message.visible = False
                self.message.object = ""
                self.last_update_s = time.perf_counter() - start
                self.status.object = f"Simulated {', '.join(results)} in {1e3 * self.last_update_s:.0f} ms."
        finally:  # even after an unforeseen error (the server logs it), the page takes changes again
            if self._stale:
                doc.add_timeout_callback(self._resume, REDRAW_PAUSE_MS)
            else:
                self._running = False

    def _resume(self) -> None:
        """Run the latest values after a burst's pause (:meth:`_finish`)."""
        self._running = False
        self.update()

    def _show_error(self, err: Exception, start: float) -> None:
        """Show ``err``'s sentence; the last good curves stay."""
        self.message.object = str(err)
        self.message.visible = True
        self.last_update_s = time.perf_counter() - start

    def _redraw(self, results: dict[str, SimulationResult]) -> None:
        import pandas as pd

        spec = next(iter(results.values())).experiment
        tracked = display(spec.tracked)
        for model, source in self.sources.items():
            run = results.get(model)
            if run is None:
                source.data = {"time_ms": [], "y": [], "u": []}  # a model left out
                continue
            source.data = {"time_ms": run.time_s * 1e3, "y": run[spec.tracked] * tracked.scale,
                           "u": run["voltage_cmd_v"]}
        self.tracked_plot.yaxis.axis_label = tracked.axis_label
        self.tracked_plot.title.text = f"{spec.title(self.params)} ({spec.figure}); dotted: the reference"
        self.reference.location = spec.reference(self.params) * tracked.scale
        self.table.object = pd.DataFrame(metrics_rows(results))

    def toml_text(self) -> str:
        """The current (last simulated) parameters as a TOML parameter file."""
        return to_toml(self.params)

    def _toml_file(self) -> io.BytesIO:
        return io.BytesIO(self.toml_text().encode("utf-8"))

    def view(self) -> Any:
        """The page layout."""
        import panel as pn

        controls = pn.Column(
            "## edmsim playground", self.experiment, self.models, self.kind, *self.sliders.values(), self.download,
            width=340,
        )
        plots = (pn.pane.Bokeh(self.tracked_plot), pn.pane.Bokeh(self.command_plot))
        output = pn.Column(self.message, self.status, *plots, "### Metrics", self.table, sizing_mode="stretch_width")
        return pn.Row(controls, output, sizing_mode="stretch_width")


def warm(base: SystemParams | None = None) -> None:
    """Compile, or load from the disk cache, the kernel of every experiment with every
    controller kind, so that no change in the page waits for numba."""
    params = base or get_preset("lee2016")
    for kind in CONTROLLERS:
        variant = params if params.controller.kind == kind else params.with_values({"controller.kind": kind})
        for experiment in EXPERIMENTS:
            simulate(variant.with_values({"solver.output_interval_s": 1e-3, "experiment.open_loop_duration_s": 1e-3,
                                          "experiment.servo_duration_s": 1e-3, "experiment.edm_duration_s": 1e-3}),
                     experiment, "linear")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine's loopback: ``localhost`` or
    an address in 127.0.0.0/8 or ``::1``."""
    name = host.strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def allowed_host(host_header: str, served: str) -> bool:
    """Whether a request's ``Host`` header (``name`` or ``name:port``) names this machine's
    loopback or the served address ``served``."""
    name = host_header.strip().lower()
    if name.startswith("["):  # [::1]:5006
        if "]" not in name:
            return False
        name = name[1:name.find("]")]
    elif name.count(":") == 1:  # 127.0.0.1:5006
        name = name.partition(":")[0]
    return is_loopback(name) or name == served.strip("[]").lower()


def _refuse_foreign_hosts(application: Any, served: str) -> None:
    """Answer 403 to every request of the Tornado ``application`` (HTTP and websocket
    upgrades alike) whose ``Host`` header :func:`allowed_host` refuses."""
    from tornado.web import RequestHandler

    class ForeignHost(RequestHandler):
        def prepare(self) -> None:
            self.set_status(403)
            self.finish(f"Forbidden: Host {self.request.host!r} is neither this machine's loopback nor {served!r}.\n")

    find = application.find_handler

    def find_handler(request: Any, **kwargs: Any) -> Any:
        if not allowed_host(request.host, served):
            return application.get_handler_delegate(request, ForeignHost)
        return find(request, **kwargs)

    application.find_handler = find_handler


def serve(host: str = "127.0.0.1", port: int = 5006, *, base: SystemParams | None = None, show: bool = False) -> None:
    """Serve the playground on ``host:port`` until interrupted; each browser session gets its
    own :class:`Playground` (call :func:`warm` first, or the first changes wait for numba).
    Requests must name a loopback address or ``host`` in their ``Host`` header (else 403)."""
    import panel as pn

    origins = [f"{name}:{port}" for name in dict.fromkeys((host, "127.0.0.1", "localhost"))]
    server = pn.serve({"/": lambda: Playground(base).view()}, address=host, port=port, show=show,
                      title="edmsim playground", websocket_origin=origins, print_url=False, start=False)
    # Bokeh's Server has no public handle on its Tornado application: the check goes on it here
    _refuse_foreign_hosts(server._tornado, host)
    server.start()
    server.io_loop.start()
