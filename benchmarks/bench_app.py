"""Playground responsiveness: the time from a changed slider to redrawn curves in ``edmsim app``.

* Server side (always): the widget callback (:meth:`edmsim.app.Playground.update`: the
  parameters rebuilt and validated, both models simulated side by side, the curves and the
  metrics table rebuilt) for Kp changes on the warm kernels, next to its peer, the two
  ``edmsim.simulate`` calls one after the other with nothing else (what the callback would
  cost without threads and without any redraw).
* ``--browser``: the round trip in a real headless Chromium against ``edmsim app`` on a
  loopback port, for a value typed into the Kp box (a ``change`` event, as on Enter), in
  phases: *server*, the change to its redraw as the page reports it (the status line);
  *new data*, until the browser's nonlinear curve data are new (the source's change event);
  *drawn*, until the last canvas stroke of BokehJS's repaint after that (two frames without
  a stroke end it). The first change after the page loads is reported apart (BokehJS's
  first redraw). Then a burst: 40 typed values 16 ms apart (a drag's pace), how many runs
  reached the page and how long after the last value the last new curve data came.

Run: ``python benchmarks/bench_app.py [--browser] [--changes N]``. The target is under 100 ms
on the warm kernel; these machines are shared, so quote the load with the numbers.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import edmsim
from edmsim.app import Playground, page_params

_KP = "controller.kp_v_per_m"
_FIND_JS = (Path(__file__).resolve().parents[1] / "tests" / "find_in_shadow_roots.js").read_text()
_KP_BOX = _FIND_JS + """
const host = find(document, '.slider-controller-kp_v_per_m');
const box = find(host.shadowRoot || host, 'input');
const status = find(document, '.status');
if (!window.edmsimChanges) {  // when the curve data change, and when the canvases stroke lines
  const [changes, strokes] = [window.edmsimChanges = [], window.edmsimStrokes = []];
  const source = Bokeh.documents[0].get_model_by_name('curve_nonlinear');
  source.connect(source.change, () => changes.push(performance.now()));
  const stroke = CanvasRenderingContext2D.prototype.stroke;
  CanvasRenderingContext2D.prototype.stroke = function (...args) {
    strokes.push(performance.now());
    return stroke.apply(this, args);
  };
}
const [changes, strokes] = [window.edmsimChanges, window.edmsimStrokes];
function type(value) { box.value = String(value); box.dispatchEvent(new Event('change')); }
"""
_ROUND_TRIP = _KP_BOX + """
const [value, done] = [arguments[0], arguments[arguments.length - 1]];
const seen = changes.length;
const t0 = performance.now();
type(value);
(function poll() {
  if (changes.length === seen || !(strokes.length && strokes[strokes.length - 1] > changes[seen])) {
    requestAnimationFrame(poll);
    return;
  }
  (function settle(count) {  // the repaint is over when two frames pass without a stroke
    requestAnimationFrame(() => requestAnimationFrame(() => {
      if (strokes.length !== count) { settle(strokes.length); return; }
      const status_text = (status.shadowRoot || status).textContent;
      done([changes[seen] - t0, strokes[strokes.length - 1] - t0, status_text]);
    }));
  })(strokes.length);
})();
"""
_BURST = _KP_BOX + """
const [values, done] = [arguments[0], arguments[arguments.length - 1]];
const seen = changes.length;
let k = 0, last = 0;
const timer = setInterval(() => {
  type(values[k]);
  last = performance.now();
  if (++k < values.length) return;
  clearInterval(timer);
  (function idle(count) {  // wait until no new curves for a second
    setTimeout(() => changes.length === count ? done([count - seen, changes[count - 1] - last])
                                              : idle(changes.length), 1000);
  })(changes.length);
}, 16);
"""


def _summary(label: str, seconds: list[float]) -> str:
    ms = sorted(1e3 * s for s in seconds)
    median = statistics.median(ms)
    return f"{label}: median {median:.1f} ms, best {ms[0]:.1f} ms, worst {ms[-1]:.1f} ms ({len(ms)} changes)"


def _reported_s(status: str) -> float:
    """The server's time from a change to its redraw, as the page's status line reports it."""
    found = re.search(r"in (\d+) ms", status)
    if found is None:
        raise SystemExit(f"the page's status line {status!r} reports no time")
    return 1e-3 * float(found.group(1))


def server_side(changes: int) -> None:
    page = Playground()
    params = edmsim.lee2016()
    for experiment in ("edm", "servo"):
        page.experiment.value = experiment
        callback, serial = [], []
        for k in range(changes):
            kp = 1.5e5 + 1e5 * (k % 2) + 1e3 * k  # a new value each time
            page.sliders[_KP].value = kp
            callback.append(page.last_update_s)
            variant = page_params(params.with_values({_KP: kp}), experiment)  # the rows the page records
            t0 = time.perf_counter()
            for model in ("linear", "nonlinear"):
                edmsim.simulate(variant, experiment, model)
            serial.append(time.perf_counter() - t0)
        ratio = statistics.median(callback) / statistics.median(serial)
        print(_summary(f"{experiment:5s} callback (both models, redraw)", callback))
        print(_summary(f"{experiment:5s} peer: two simulate() in a row  ", serial))
        print(f"{experiment:5s} callback / peer (medians): {ratio:.2f}")


def browser(changes: int) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    command = [sys.executable, "-c", "from edmsim.cli import main; main()", "app", "--port", str(port)]
    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or "chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "chromedriver"), options=options)
    try:
        url = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + 900
        while True:
            try:
                with urllib.request.urlopen(url, timeout=5):
                    break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise SystemExit("edmsim app did not start") from None
                time.sleep(0.2)
        driver.get(url)
        driver.set_script_timeout(60)
        while not driver.execute_script("return !!(window.Bokeh && Bokeh.documents.length && "
                                        "Bokeh.documents[0].get_model_by_name('curve_nonlinear').data.y.length)"):
            time.sleep(0.1)
        values = [1.5e5 + 1e5 * (k % 2) + 1e3 * k for k in range(changes + 1)]
        trips = [driver.execute_async_script(_ROUND_TRIP, kp) for kp in values]
        first, trips = trips[0], trips[1:]
        served = [_reported_s(status) for *_, status in trips]
        print(f"first change after the page loaded: new data {first[0]:.0f} ms, drawn {first[1]:.0f} ms")
        print(_summary("browser: server (change to redraw)", served))
        data = [1e-3 * new for new, *_ in trips]
        print(_summary("browser: typed Kp to new curve data", data))
        print(_summary("browser: typed Kp to curves drawn  ", [1e-3 * drawn for _, drawn, _ in trips]))
        print(_summary("browser: new data minus server     ", [d - s for d, s in zip(data, served, strict=True)]))
        burst = [1.5e5 + 2e3 * k for k in range(40)]
        runs, lag = driver.execute_async_script(_BURST, burst)
        print(f"burst of {len(burst)} typed values 16 ms apart: {runs} runs reached the page, "
              f"the last {lag:.0f} ms after the last value")
    finally:
        driver.quit()
        server.terminate()
        server.wait(timeout=30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--browser", action="store_true", help="also measure the round trip in headless Chromium")
    parser.add_argument("--changes", type=int, default=20, help="slider changes per measurement")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    server_side(args.changes)
    if args.browser:
        browser(args.changes)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
