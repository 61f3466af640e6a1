"""``edmsim app`` in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``,
driven by Selenium): the page loads, dragging the Kp slider changes the curves and the
metrics table in the browser, a refused value shows its sentence on the page while the
server goes on simulating, and the download is a parameter file edmsim accepts.

Skipped when the browser is missing here; under ``CI=true`` a missing browser fails (``.ci/run``
installs it). The screenshot goes to pytest's ``tmp_path``, never into the repository."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from edmsim import SystemParams, load_config, simulate
from edmsim.app import build_params, page_params
from edmsim.parameters.units import display

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
_MISSING = [name for name, path in (("chromium", CHROMIUM), ("chromium-driver", DRIVER)) if path is None]
try:
    import panel  # noqa: F401 - the app's own dependency
    from selenium import webdriver
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.remote.webelement import WebElement
except ImportError as err:  # pragma: no cover - the test extra installs them
    _MISSING.append(str(err.name))

if _MISSING:
    reason = f"the browser test needs {', '.join(_MISSING)} (apt-get install chromium chromium-driver; the test extra)"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}, and CI must run it.", pytrace=False)
    pytest.skip(reason, allow_module_level=True)

STARTUP_S = 900.0
"""How long the server may take to start: a cold numba cache compiles every kernel first."""
WAIT_S = 60.0
"""How long one change may take to reach the page (a loaded CI machine)."""

# the first element matching a selector, searched through every shadow root (Panel renders in them)
_FIND_JS = (Path(__file__).parent / "find_in_shadow_roots.js").read_text()
_FIND = _FIND_JS + """
const host = find(document, arguments[0]);
return host && arguments[1] ? find(host.shadowRoot || host, arguments[1]) : host;
"""
_BURST = _FIND_JS + """
const host = find(document, '.slider-controller-kp_v_per_m');
const box = find(host.shadowRoot || host, 'input');
const source = Bokeh.documents[0].get_model_by_name('curve_nonlinear');
window.edmsimDrawn = 0;
source.connect(source.change, () => { window.edmsimDrawn += 1; });
for (const value of arguments[0]) { box.value = String(value); box.dispatchEvent(new Event('change')); }
"""
_CURVE = """
const doc = window.Bokeh && Bokeh.documents.length ? Bokeh.documents[0] : null;
const source = doc && doc.get_model_by_name(arguments[0]);
return source && source.data.y.length ? Array.from(source.data.y) : null;
"""


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _wait(what: str, check: Callable[[], Any], timeout_s: float = WAIT_S) -> Any:
    """``check()``'s first true value; an element not rendered yet, or re-rendered while read
    (a stale reference), counts as not yet."""
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            value = check()
        except (AssertionError, WebDriverException) as err:
            last, value = err, None
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}" + (f" ({last})" if last else ""))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``edmsim app`` on a free loopback port, as a user starts it."""
    port = _free_port()
    log = tmp_path_factory.mktemp("app") / "server.log"
    with log.open("w") as out:
        process = subprocess.Popen([sys.executable, "-c", "from edmsim.cli import main; main()", "app", "--port",
                                    str(port)], stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"

    def answers() -> bool:
        if process.poll() is not None:
            raise RuntimeError(f"edmsim app exited with {process.returncode}: {log.read_text()}")
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                return bool(response.status == 200)
        except OSError:
            return False

    try:
        _wait("edmsim app to serve", answers, STARTUP_S)
        yield url
    finally:
        process.terminate()
        process.wait(timeout=30)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Any, Path]]:
    """Headless Chromium with downloads going to a temporary folder."""
    downloads = tmp_path_factory.mktemp("downloads")
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        options.add_argument(argument)
    options.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                              "download.prompt_for_download": False})
    driver = webdriver.Chrome(service=Service(str(DRIVER)), options=options)
    driver.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    try:
        yield driver, downloads
    finally:
        driver.quit()


def _find(driver: Any, host: str, inner: str | None = None) -> WebElement:
    element = driver.execute_script(_FIND, host, inner)
    assert element is not None, f"no {inner or ''} in {host} on the page"
    return element


def _text(driver: Any, host: str, inner: str) -> str:
    return str(_find(driver, host, inner).text)


def _type(driver: Any, slider: str, text: str) -> None:
    """Type ``text`` into a slider's number box as a user does, replacing what it shows."""
    box = _find(driver, f".slider-{slider}", "input")
    box.send_keys(Keys.END, *[Keys.BACKSPACE] * 24, text, Keys.ENTER)


def test_the_playground_in_a_real_browser(server: str, browser: tuple[Any, Path], tmp_path: Path) -> None:
    driver, downloads = browser
    driver.get(server)
    curve = _wait("the nonlinear curve", lambda: driver.execute_script(_CURVE, "curve_nonlinear"))
    linear = driver.execute_script(_CURVE, "curve_linear")
    assert linear and len(linear) == len(curve) == 5001  # 0.5 s at 0.1 ms
    table = _wait("the metrics table", lambda: _text(driver, ".metrics", "table"))
    assert "settling time" in table and "µm" in table

    # drag Kp to the right: both curves and the table change, and the box shows a larger Kp
    kp_before = float(_find(driver, ".slider-controller-kp_v_per_m", "input").get_attribute("value"))
    ActionChains(driver).drag_and_drop_by_offset(_find(driver, ".slider-controller-kp_v_per_m", ".noUi-handle"),
                                                 60, 0).perform()
    _wait("new curves", lambda: driver.execute_script(_CURVE, "curve_nonlinear") != curve
          and driver.execute_script(_CURVE, "curve_linear") != linear)
    _wait("a new metrics table", lambda: _text(driver, ".metrics", "table") != table)
    kp = float(_find(driver, ".slider-controller-kp_v_per_m", "input").get_attribute("value"))
    assert kp > kp_before

    # a refused value: one visible sentence, the curves stay
    curve = driver.execute_script(_CURVE, "curve_nonlinear")
    _type(driver, "friction-coulomb_torque_nm", "-1")
    expected = "friction.coulomb_torque_nm = -0.001 is not allowed: it must be a finite number >= 0."
    message = _wait("the message", lambda: (m := _find(driver, ".message", "div")).is_displayed() and m.text == expected
                    and m)
    assert message.size["height"] > 0
    assert driver.execute_script(_CURVE, "curve_nonlinear") == curve
    driver.save_screenshot(str(tmp_path / "refused.png"))

    # the server still simulates: a good value clears the message and redraws
    _type(driver, "friction-coulomb_torque_nm", "2.5")
    _wait("the message to go", lambda: not _find(driver, ".message").is_displayed())
    _wait("the redraw", lambda: driver.execute_script(_CURVE, "curve_nonlinear") != curve)

    # the download is the page's parameter set, as edmsim reads it
    _find(driver, ".download", "button").click()
    saved = downloads / "edmsim_params.toml"
    _wait("the download", saved.exists)
    _wait("the download to finish", lambda: not list(downloads.glob("*.crdownload")))
    params = load_config(saved)
    assert params.controller.kp_v_per_m == pytest.approx(kp, rel=1e-12)
    assert params.friction.coulomb_torque_nm == pytest.approx(2.5e-3, rel=1e-12)
    assert (tmp_path / "refused.png").stat().st_size > 10_000


def test_a_burst_of_changes_is_merged_and_ends_on_the_last_value(server: str, browser: tuple[Any, Path],
                                                                 preset: SystemParams) -> None:
    """Typed values arriving faster than the runs: the server merges them (no backlog of
    runs), and the curves it leaves are the last value's (to the bit: the same run)."""
    driver, _ = browser
    driver.get(server)
    _wait("the nonlinear curve", lambda: driver.execute_script(_CURVE, "curve_nonlinear"))
    values = [150_000 + 4_000 * k for k in range(30)]  # V/m, the Kp box's unit
    driver.execute_script(_BURST, values)
    last = page_params(build_params(preset, "pid", {"controller.kp_v_per_m": float(values[-1])}), "edm")
    run = simulate(last, "edm", "nonlinear")
    expected = run[run.experiment.tracked] * display(run.experiment.tracked).scale  # as drawn
    _wait("the last value's curve", lambda: np.array_equal(driver.execute_script(_CURVE, "curve_nonlinear"), expected))
    drawn = driver.execute_script("return window.edmsimDrawn")
    assert 1 <= drawn < len(values)
