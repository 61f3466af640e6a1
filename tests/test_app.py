"""The playground's logic without a browser (``edmsim.app``): the sliders set the parameters
they name in their display units, a refused value is one sentence and leaves the last good
run in place, the downloaded TOML is accepted by ``edmsim simulate --config`` and gives the
metrics the page shows, and ``edmsim app`` refuses a port in use in one sentence. Served on
127.0.0.1, the app answers 403 to a request (page or websocket) that names another host
(DNS rebinding)."""

from __future__ import annotations

import asyncio
import base64
import dataclasses
import http.client
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from tornado.ioloop import IOLoop

pytest.importorskip("panel")

from edmsim import ParameterError, SystemParams, load_config, simulate
from edmsim.app import (
    PLOT_ROWS,
    REDRAW_PAUSE_MS,
    SLIDERS,
    Playground,
    allowed_host,
    build_params,
    page_params,
    slider_value,
)
from edmsim.cli import main
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process.equations import reference_gap_m
from edmsim.reporting.report import format_metric


@pytest.fixture(scope="module")
def page(preset: SystemParams) -> Playground:
    return Playground(preset)


def test_sliders_start_at_the_preset_and_set_it_in_display_units(preset: SystemParams) -> None:
    shown = {s.path: slider_value(preset, s) for s in SLIDERS}
    assert shown["friction.coulomb_torque_nm"] == pytest.approx(2.0)  # mN·m
    assert shown["backlash.half_width_rad"] == pytest.approx(1.75)  # mrad
    assert shown["experiment.servo_target_position_m"] == pytest.approx(21.13)  # µm
    assert build_params(preset, "pid", {}) == preset  # nothing moved: the preset to the bit
    moved = build_params(preset, "pid", {"friction.coulomb_torque_nm": 2.5, "controller.kp_v_per_m": 3e5,
                                         "reference_gap_m": 25.0})
    assert moved.friction.coulomb_torque_nm == pytest.approx(2.5e-3, rel=1e-12)
    assert moved.controller.kp_v_per_m == 3e5
    assert reference_gap_m(moved) == pytest.approx(25e-6, rel=1e-12)  # through eq. (6)
    # the gains are the PID's: another kind keeps its own defaults
    fuzzy = build_params(preset, "fuzzy", {"controller.kp_v_per_m": 3e5})
    assert fuzzy.controller.kind == "fuzzy"


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("friction.coulomb_torque_nm", -1.0,
         "friction.coulomb_torque_nm = -0.001 is not allowed: it must be a finite number >= 0."),
        ("friction.coulomb_torque_nm", None, "Coulomb torque = None is not allowed: type a finite number in mN·m."),
        ("friction.coulomb_torque_nm", math.nan, "Coulomb torque = nan is not allowed: type a finite number in mN·m."),
        ("reference_gap_m", 0.0, "reference gap = 0 µm is not allowed: it must be a finite gap > 0 µm."),
        pytest.param("reference_gap_m", 1e308, "reference gap = 1e+308 µm is not allowed: its ignition delay (eq. 6) "
                     "overflows; type a gap of a few µm to a few hundred µm.", marks=pytest.mark.robustness),
    ],
)
def test_a_refused_value_shows_one_sentence_and_keeps_the_last_run(page: Playground, path: str, value: float,
                                                                    message: str) -> None:
    before = np.array(page.sources["nonlinear"].data["y"])
    kept = page.params
    page.sliders[path].value = value
    assert page.message.visible and page.message.object == message
    assert page.params is kept and np.array_equal(page.sources["nonlinear"].data["y"], before)
    page.sliders[path].value = page.initial[path]  # the server goes on simulating
    assert not page.message.visible and page.params == kept


def test_the_page_records_fewer_rows_of_the_same_solution(preset: SystemParams) -> None:
    """At most PLOT_ROWS rows: the same solver steps and events, the same trace at the rows it
    keeps, the metrics within one (coarser) output interval of the full record's."""
    assert page_params(preset, "open-loop") is preset  # 0.1 s at 20 us is already 5000 rows
    for experiment in ("servo", "edm"):
        page = page_params(preset, experiment)
        assert page.solver.output_interval_s == pytest.approx(1e-4, rel=1e-12)
        full, coarse = simulate(preset, experiment, "nonlinear"), simulate(page, experiment, "nonlinear")
        assert coarse.time_s.size == PLOT_ROWS + 1 and coarse.stats == full.stats
        tracked = full.experiment.tracked
        assert np.max(np.abs(coarse[tracked] - full[tracked][::5])) <= 1e-12 * abs(full[tracked][0] - full[tracked][-1])
        assert abs(coarse.metrics["settling_time_s"] - full.metrics["settling_time_s"]) <= 1e-4


def test_moving_kp_redraws_both_models_and_the_table(page: Playground) -> None:
    before = {m: np.array(page.sources[m].data["y"]) for m in ("linear", "nonlinear")}
    table = page.table.object.copy()
    page.sliders["controller.kp_v_per_m"].value = 4e5
    try:
        for model, y in before.items():
            assert not np.array_equal(page.sources[model].data["y"], y)
        assert not page.table.object.equals(table)
        # a stiffer loop rises faster, on both models
        rise = page.table.object.set_index("metric").loc["rise time"]
        assert all(float(rise[m].split()[0]) < float(table.set_index("metric").loc["rise time", m].split()[0])
                   for m in ("linear", "nonlinear"))
    finally:
        page.sliders["controller.kp_v_per_m"].value = page.initial["controller.kp_v_per_m"]


class _ServedDoc:
    """What :meth:`Playground.update` needs of a served document: a session, and a next tick
    whose callbacks this test runs itself."""

    session_context = object()

    def __init__(self) -> None:
        self.ticks: list[Callable[[], None]] = []

    def add_next_tick_callback(self, callback: Callable[[], None]) -> None:
        self.ticks.append(callback)

    def add_timeout_callback(self, callback: Callable[[], None], timeout_ms: int) -> None:
        assert timeout_ms == REDRAW_PAUSE_MS
        self.ticks.append(callback)


def test_served_changes_during_a_run_merge_into_one_run_of_the_last_values(preset: SystemParams,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Served, a run goes off the event loop and a change during it only marks it stale;
    its redraw is followed by one run of the widgets' latest values, not one per change."""
    import panel as pn

    page = Playground(preset)
    kp = page.sliders["controller.kp_v_per_m"]
    doc, drawn = _ServedDoc(), page.params
    with monkeypatch.context() as served:
        served.setattr(type(pn.state), "curdoc", property(lambda _: doc))
        kp.value = 2.5e5  # starts a run (the preset has 2e5)
        kp.value = 3e5  # during it: merged ...
        kp.value = 4e5  # ... into one run of the last value
        assert page.params is drawn  # nothing drawn while the run is in flight
        loop, deadline = IOLoop.current(), time.monotonic() + 60  # the server's event loop
        while not doc.ticks and time.monotonic() < deadline:
            loop.run_sync(lambda: asyncio.sleep(0.01))
    assert len(doc.ticks) == 1
    doc.ticks.pop()()  # the server's next tick: draws the first run
    assert page.params.controller.kp_v_per_m == 2.5e5 and len(doc.ticks) == 1  # the pause before the next
    doc.ticks.pop()()  # after the pause: runs the last values (now unserved, so it redraws at once)
    assert page.params == page_params(build_params(preset, "pid", {"controller.kp_v_per_m": 4e5}), "edm")
    expected = simulate(page.params, "edm", "nonlinear")["gap_m"] * 1e6  # µm, as drawn
    assert np.array_equal(page.sources["nonlinear"].data["y"], expected)
    assert not doc.ticks and not page.message.visible


def test_the_downloaded_toml_runs_with_simulate_config_and_gives_the_pages_metrics(page: Playground,
                                                                                  tmp_path: Path) -> None:
    page.sliders["friction.coulomb_torque_nm"].value = 2.5
    page.sliders["controller.kd_v_s_per_m"].value = 5000.0
    try:
        path = tmp_path / "edmsim_params.toml"
        path.write_bytes(page._toml_file().getvalue())
        assert load_config(path) == page.params
        out = tmp_path / "run"
        result = CliRunner().invoke(main, ["simulate", "--config", str(path), "--experiment", "edm", "--model",
                                           "nonlinear", "--out", str(out), "--no-trace"])
        assert result.exit_code == 0, result.output
        metrics = json.loads((out / "metrics.json").read_text())["edm"]["nonlinear"]
        shown = page.table.object.set_index("metric")["nonlinear"]
        assert shown["settling time"] == format_metric("settling_time_s", metrics["settling_time_s"])
        assert shown["steady state error"] == format_metric("steady_state_error_m", metrics["steady_state_error_m"])
    finally:
        for path in ("friction.coulomb_torque_nm", "controller.kd_v_s_per_m"):
            page.sliders[path].value = page.initial[path]


def test_sliders_that_do_not_act_on_the_run_are_disabled(page: Playground) -> None:
    """The gains are the PID's (and need a loop), the reference gap is the EDM loop's, the
    servo target the servo's; the plant's sliders act everywhere."""
    def disabled() -> set[str]:  # among the sliders on show: a kind's own ones show for that kind only
        return {path for path, widget in page.sliders.items() if widget.visible and widget.disabled}

    gains = {"controller.kp_v_per_m", "controller.ki_v_per_m_s", "controller.kd_v_s_per_m"}
    assert disabled() == {"experiment.servo_target_position_m"}  # the EDM loop with the PID
    page.kind.value = "sliding_mode"
    try:
        assert page.params.controller.kind == "sliding_mode" and not page.message.visible
        assert disabled() == gains | {"experiment.servo_target_position_m"}
        page.experiment.value = "servo"
        assert disabled() == gains | {"reference_gap_m"}
        page.kind.value = "pid"
        page.experiment.value = "open-loop"
        assert disabled() == gains | {"reference_gap_m", "experiment.servo_target_position_m"}
    finally:
        page.kind.value = "pid"
        page.experiment.value = "edm"
    assert disabled() == {"experiment.servo_target_position_m"}


def test_every_experiment_plots_its_tracked_signal_with_its_unit(page: Playground) -> None:
    labels = {}
    for experiment in ("open-loop", "servo", "edm"):
        page.experiment.value = experiment
        labels[experiment] = page.tracked_plot.yaxis[0].axis_label
    assert labels == {"open-loop": "motor speed (rad/s)", "servo": "electrode position (µm)", "edm": "gap (µm)"}


def test_app_refuses_a_port_in_use_in_one_sentence() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = CliRunner().invoke(main, ["app", "--port", str(port)])
    assert result.exit_code == 1
    assert result.output.splitlines()[-1] == f"Error: cannot serve on 127.0.0.1:{port}: Address already in use."


@pytest.mark.robustness
def test_edmsim_app_without_panel_says_how_to_install_it_before_compiling(monkeypatch: pytest.MonkeyPatch) -> None:
    import edmsim.app

    monkeypatch.setitem(sys.modules, "panel", None)  # import panel raises ModuleNotFoundError, as without the extra
    monkeypatch.setattr(edmsim.app, "warm", lambda *a: pytest.fail("compiled before checking for Panel"))
    result = CliRunner().invoke(main, ["app"])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.strip().splitlines() == [
        'Error: edmsim app needs Panel and Bokeh (panel is missing): pip install -e ".[app]".'
    ]


@pytest.mark.robustness
def test_app_warns_in_one_line_when_it_would_serve_beyond_loopback() -> None:
    # 192.0.2.1 (TEST-NET-1) is no address of this machine: the bind fails, nothing listens beyond loopback
    result = CliRunner().invoke(main, ["app", "--host", "192.0.2.1", "--port", "5006"])
    warning = [line for line in result.stderr.splitlines() if line.startswith("Warning: ")]
    assert warning == ["Warning: --host 192.0.2.1 serves the playground beyond this machine: anyone who can reach it "
                       "can run simulations here (a request must name 192.0.2.1 or a loopback address as its Host, "
                       "else 403)."]
    assert result.exit_code == 1 and result.output.splitlines()[-1].startswith("Error: cannot serve on 192.0.2.1:5006")
    quiet = CliRunner().invoke(main, ["app", "--host", "localhost", "--port", "0"])
    assert "Warning" not in quiet.stderr


@pytest.mark.robustness
def test_allowed_host_names_loopback_or_the_served_address_only() -> None:
    for host in ("127.0.0.1:5006", "localhost:5006", "LOCALHOST", "127.0.0.2:80", "[::1]:5006", "::1"):
        assert allowed_host(host, "127.0.0.1"), host
    for host in ("evil.example:5006", "127.0.0.1.evil.example:5006", "localhost.evil.example", "0.0.0.0:5006",
                 "192.168.1.5:5006", "", "[::1"):
        assert not allowed_host(host, "127.0.0.1"), host
    assert allowed_host("192.168.1.5:5006", "192.168.1.5") and not allowed_host("192.168.1.6", "192.168.1.5")


def _request(port: int, host: str, path: str = "/", headers: dict[str, str] | None = None) -> tuple[int, str]:
    """A GET to the app on 127.0.0.1 that names ``host`` in its Host header."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    try:
        connection.request("GET", path, headers={"Host": host, **(headers or {})})
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()


@pytest.mark.robustness
def test_a_request_naming_another_host_gets_403_page_and_websocket(tmp_path: Path) -> None:
    """DNS rebinding: a page served as evil.example that resolves to 127.0.0.1 gets neither
    the page (and its session token) nor a websocket; the same requests naming 127.0.0.1 do."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    log = tmp_path / "server.log"
    with log.open("w") as out:
        server = subprocess.Popen([sys.executable, "-c", f"from edmsim.app import serve; serve('127.0.0.1', {port})"],
                                  stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 900  # a cold numba cache compiles the page's kernels first
        while True:
            assert server.poll() is None, log.read_text()
            try:
                status, page = _request(port, f"127.0.0.1:{port}")
                break
            except OSError:
                assert time.monotonic() < deadline, "the app did not start"
                time.sleep(0.2)
        assert status == 200 and "edmsim playground" in page and "token" in page
        evil = f"evil.example:{port}"
        sentence = f"Forbidden: Host {evil!r} is neither this machine's loopback nor '127.0.0.1'."
        for path in ("/", "/static/js/bokeh.min.js"):
            status, body = _request(port, evil, path)
            assert (status, body.strip()) == (403, sentence), path
        upgrade = {"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
                   "Sec-WebSocket-Key": base64.b64encode(os.urandom(16)).decode(), "Origin": f"http://{evil}"}
        status, body = _request(port, evil, "/ws", upgrade)
        assert (status, body.strip()) == (403, sentence)
        assert _request(port, f"localhost:{port}")[0] == 200
    finally:
        server.terminate()
        server.wait(timeout=30)


@pytest.mark.robustness
def test_the_host_check_answers_403_before_any_handler_runs() -> None:
    """``_refuse_foreign_hosts`` on a bare Tornado application: the handler runs for a
    loopback Host only (in-process, on a loopback port)."""
    from tornado.httpclient import AsyncHTTPClient, HTTPClientError
    from tornado.httpserver import HTTPServer
    from tornado.testing import bind_unused_port
    from tornado.web import Application, RequestHandler

    from edmsim.app import _refuse_foreign_hosts

    served: list[str] = []

    class Page(RequestHandler):
        def get(self) -> None:
            served.append(self.request.host)
            self.write("page")

    async def fetch_both(port: int) -> list[tuple[int, str]]:
        client, answers = AsyncHTTPClient(), []
        for host in (f"127.0.0.1:{port}", f"evil.example:{port}"):
            try:
                response = await client.fetch(f"http://127.0.0.1:{port}/", headers={"Host": host})
                answers.append((response.code, response.body.decode()))
            except HTTPClientError as err:
                assert err.response is not None
                answers.append((err.code, err.response.body.decode()))
        return answers

    application = Application([("/", Page)])
    _refuse_foreign_hosts(application, "127.0.0.1")
    sock, port = bind_unused_port()  # on 127.0.0.1
    server = HTTPServer(application)
    server.add_sockets([sock])
    try:
        answers = IOLoop.current().run_sync(lambda: fetch_both(port), timeout=30)
    finally:
        server.stop()
    assert answers == [(200, "page"), (403, f"Forbidden: Host 'evil.example:{port}' is neither this machine's "
                                          "loopback nor '127.0.0.1'.\n")]
    assert served == [f"127.0.0.1:{port}"]


def test_each_controller_kind_gets_sliders_for_its_own_parameters(page: Playground, preset: SystemParams) -> None:
    """Generated from the kind's parameter block: every number but the sample period, at the
    kind's default, shown and acting for that kind only; a moved one reaches the run."""
    from edmsim.app import KIND_SLIDERS, kind_block

    kinds = {s.kind for s in KIND_SLIDERS}
    assert kinds == {kind for kind, m in CONTROLLERS.items() if "kp_v_per_m" not in m.Params.__dataclass_fields__}
    for kind in kinds:
        block = kind_block(preset, kind).controller
        fields = {f.name for f in dataclasses.fields(block) if f.name not in ("kind", "sample_period_s")
                  and isinstance(getattr(block, f.name), float)}
        assert {s.path.removeprefix("controller.") for s in KIND_SLIDERS if s.kind == kind} == fields
        for s in (s for s in KIND_SLIDERS if s.kind == kind):
            assert page.initial[s.key] == pytest.approx(getattr(block, s.path.removeprefix("controller.")) * s.scale)
            assert s.low <= page.initial[s.key] <= s.high
    gain = "sliding_mode:controller.switching_gain_v"
    assert not page.sliders[gain].visible
    page.kind.value = "sliding_mode"
    try:
        assert page.sliders[gain].visible and not page.sliders[gain].disabled
        assert not page.sliders["fuzzy:controller.output_scale_v"].visible
        page.sliders[gain].value = 12.0
        assert page.params.controller.switching_gain_v == 12.0 and not page.message.visible
        assert build_params(preset, "fuzzy", {gain: 12.0}) == kind_block(preset, "fuzzy")  # not the fuzzy's
    finally:
        page.sliders[gain].value = page.initial[gain]
        page.kind.value = "pid"
    assert not page.sliders[gain].visible


def test_the_metrics_table_leads_with_the_overshoot_past_the_reference_and_says_drifting(page: Playground) -> None:
    table = page.table.object.set_index("metric")
    labels = list(table.index)
    assert labels.index("overshoot past reference") == labels.index("stepinfo overshoot") - 1
    assert table.loc["drifting"].to_dict() == {"linear": "no", "nonlinear": "yes"}  # the preset's EDM run (report.md)


@pytest.mark.robustness
def test_a_kinds_own_slider_refuses_a_bad_value_in_one_sentence(preset: SystemParams) -> None:
    key = "sliding_mode:controller.switching_gain_v"
    with pytest.raises(ParameterError, match=r"^switching gain = None is not allowed: type a finite number in V\.$"):
        build_params(preset, "sliding_mode", {key: None})
    with pytest.raises(ParameterError, match=r"^controller\.switching_gain_v = -1\.0? is not allowed"):
        build_params(preset, "sliding_mode", {key: -1.0})
