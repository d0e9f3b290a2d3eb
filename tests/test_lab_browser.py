"""The lab in a real browser: Playwright drives Debian's Chromium (found as ``chromium`` on the
path, or ``FURUTA_CHROMIUM``) against ``furuta lab``'s server on a free port of 127.0.0.1, with
the virtual QUBE.  The page loads offline with no console error; the default run swings up and
balances, the page says so, and its CSV download is ``furuta simulate --output`` byte for
byte; kappa = +1.5 as printed leaves the pendulum hanging (docs/sign-of-kappa.md); a poke is
the impulse it says; the URL holds the experiment; three pages run at once; bad messages are
shown and the server goes on; the stop button leaves the virtual QUBE at 0 V, amplifier off.

Without Chromium these tests skip (``apt-get install chromium``, or ``FURUTA_CHROMIUM=PATH``).
``FURUTA_LAB_SCREENSHOT=docs/figures/lab.png`` also writes the README's screenshot.
"""

from __future__ import annotations

import math
import os
import shlex
import shutil
import subprocess
import sys
import threading
import time
from types import SimpleNamespace
from urllib.parse import urlsplit

import pytest

playwright_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = os.environ.get("FURUTA_CHROMIUM") or shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium: apt-get install chromium (or set FURUTA_CHROMIUM to "
                             "a Chromium executable) to run the browser tests of furuta lab")
expect = playwright_api.expect
TIMEOUT = 20_000  # ms: generous for a loaded machine; a passing test takes a fraction of it


@pytest.fixture(scope="module")
def server():
    """``furuta lab --hardware virtual`` on a free port, in a thread of this process."""
    import uvicorn

    from furuta.cli.lab import lab_config, listen
    from furuta.lab.server import create_app, warm

    config = lab_config(hardware="virtual")
    warm(config)
    app = create_app(config)
    sock = listen("127.0.0.1", 0)
    srv = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=srv.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not srv.started:
        assert time.monotonic() < deadline and thread.is_alive(), "the lab did not start"
        time.sleep(0.02)
    yield SimpleNamespace(url=f"http://127.0.0.1:{sock.getsockname()[1]}", lab=app.state.lab)
    srv.should_exit = True
    thread.join(10)
    sock.close()


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


class Watch:
    """Every console error, page error and request to another host of a browser context."""

    def __init__(self, context):
        self.errors: list[str] = []
        self.foreign: list[str] = []
        context.route("**/*", self._route)

    def page(self, page):
        page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        page.on("pageerror", lambda e: self.errors.append(str(e)))
        page.on("websocket", lambda ws: self._local(ws.url))
        return page

    def _local(self, url: str) -> bool:
        if urlsplit(url).hostname == "127.0.0.1":
            return True
        self.foreign.append(url)
        return False

    def _route(self, route):
        if self._local(route.request.url):
            route.continue_()
        else:
            route.abort()


@pytest.fixture(scope="module")
def context(browser):
    ctx = browser.new_context(viewport={"width": 1280, "height": 860})
    ctx.watch = Watch(ctx)
    yield ctx
    ctx.close()


@pytest.fixture
def lab(context, server):
    """``lab(query)``: a new page of the lab at ``/?query``, loaded; at the end of the test no
    page had a console error or asked anything of another host (the page works offline)."""
    pages = []

    def open_page(query: str = ""):
        page = context.watch.page(context.new_page())
        pages.append(page)
        page.goto(f"{server.url}/{query}")
        expect(page.locator("#command")).to_contain_text("furuta", timeout=TIMEOUT)
        return page

    yield open_page
    for page in pages:
        page.close()
    assert context.watch.errors == [] and context.watch.foreign == []


def finished(page) -> str:
    expect(page.locator("#verdict")).not_to_be_empty(timeout=TIMEOUT)
    return page.inner_text("#verdict")


def plotted(page, key: str) -> list[float]:
    return page.evaluate(f"() => window.lab.plots[{key!r}]")


# ---- the tests ------------------------------------------------------------------------------
def test_the_controls_come_from_the_gains_and_the_url_holds_the_experiment(lab):
    from furuta.control.registry import GAINS

    page = lab("?kappa=-1.2&fidelity=realistic&seed=3&t_final=5&x0=0,0.3,0,0&speed=8")
    assert page.locator("#view3d canvas").count() == 1
    for key in ("kappa", "k_theta", "catch", "release", "arm_limit", "lqr_r"):
        info = GAINS[key][1]
        box = page.locator(f"#gain-{key}")
        assert float(box.input_value()) == (-1.2 if key == "kappa" else info.default)
        assert (box.get_attribute("min") is None) == (info.lo is None)
    assert page.locator("#gain-af_k").count() == 0  # astrom's gain: not this controller's
    expect(page.locator("#command")).to_have_text(
        "furuta simulate --controller tecs+lqr --kappa -1.2 --fidelity realistic --seed 3 "
        "--t-final 5 "
        "--x0 0 0.3 0 0 --output run.csv")
    page.fill("#gain-k_theta", "40")
    page.press("#gain-k_theta", "Enter")
    expect(page.locator("#command")).to_contain_text("--k-theta 40", timeout=TIMEOUT)
    assert "k_theta=40" in page.url and "speed=8" in page.url
    again = lab("?" + page.url.split("?", 1)[1])
    for sel in ("#gain-kappa", "#gain-k_theta", "#fidelity", "#seed", "#t_final", "#x0-1"):
        assert again.input_value(sel) == page.input_value(sel), sel
    assert again.inner_text("#command") == page.inner_text("#command")
    assert again.inner_text("#speed-value") == "×8"
    again.select_option("#controller", "astrom+lqr")
    expect(again.locator("#gain-af_k")).to_have_count(1)
    expect(again.locator("#command")).to_contain_text("--controller astrom+lqr", timeout=TIMEOUT)


def test_three_pages_at_once_swing_up_hang_and_poke(lab, tmp_path):
    """Three pages, each its own run, at the same time:

    * the default run swings up and balances, the page says so, and its CSV download is the
      file of ``furuta simulate --output`` (the command the page shows, run as a command);
    * kappa = +1.5 as printed leaves the pendulum hanging (docs/sign-of-kappa.md);
    * a poke of J = 0.2 mN m s on the pendulum hanging at rest at 0 V gives it
      alpha' = m11 J / det M (the mass matrix of eq. 1), so its energy jumps to
      1/2 m22 alpha'^2.
    """
    from furuta import simulate
    from furuta.cli.lab import plan_simulation
    from furuta.lab import Settings
    from furuta.lab.simrun import poke_velocity
    from furuta.plant.dynamics import mass_matrix, plant_array
    from furuta.plant.params import Params

    command = plan_simulation(Settings(t_final=7.5)).command
    out = tmp_path / "cli.csv"
    cli = subprocess.Popen([sys.executable, "-m", "furuta", *command[1:], "--output", str(out)],
                           stdout=subprocess.DEVNULL)  # meanwhile, in the browser:
    default = lab("?speed=64&t_final=7.5")
    hanging = lab("?kappa=1.5&speed=64&t_final=3")
    poked = lab("?controller=none&x0=0,0,0,0&t_final=0.5&speed=4")
    assert hanging.input_value("#gain-kappa") == "1.5"
    expect(hanging.locator("#command")).to_contain_text("--kappa 1.5")
    poked.fill("#poke-size", "0.2")
    poked.click("#poke")
    for page in (default, hanging, poked):
        page.click("#start")

    ref = simulate(t_final=7.5, rate=1000.0).metrics
    assert finished(default) == f"swung up at {ref['caught_at']:.3f} s and balanced"
    expect(default.locator("#mode")).to_have_text("balance")
    assert abs(abs(plotted(default, "alpha")[-1]) - math.pi) < 0.01
    assert shlex.split(default.inner_text("#command")) == [*command, "--output", "run.csv"]
    with default.expect_download() as dl:
        default.click("#csv")
    assert cli.wait(timeout=120) == 0
    assert open(dl.value.path(), "rb").read() == out.read_bytes()

    assert finished(hanging) == "never reached upright: the pendulum is still hanging"
    assert max(abs(a) for a in plotted(hanging, "alpha")) < 0.11  # decays from 0.1 rad

    assert "poked" in finished(poked)
    p = plant_array(Params())
    ald = poke_velocity((0.0, 0.0, 0.0, 0.0), 2e-4, p)[3]
    assert plotted(poked, "E")[0] == pytest.approx(0.5 * mass_matrix(0.0, p)[2] * ald**2,
                                                   rel=1e-12)
    assert max(plotted(poked, "alpha")) > 0.05


def test_bad_messages_are_shown_and_the_server_goes_on(lab):
    page = lab("?t_final=0.3&speed=8")
    for raw, error in [('{"type": "start"', "not valid JSON"),
                       ('{"type": "configure", "settings": {"gains": {"k_theta": -1}}}',
                        "k_theta must be >= 0, got -1"),
                       ('{"type": "speed", "value": 1e9}', "speed must be in"),
                       ('{"type": "warp"}', "unknown message type"),
                       ('{"type": "pause", "x": "' + "y" * 20000 + '"}', "message too long")]:
        page.evaluate("(raw) => window.lab.send(raw)", raw)
        expect(page.locator("#error-text")).to_contain_text(error, timeout=TIMEOUT)
    page.fill("#gain-catch", "5")  # out of the declared bounds, typed on the page
    page.press("#gain-catch", "Enter")
    expect(page.locator("#error-text")).to_contain_text("catch must be in (0, 3.14159)")
    page.fill("#gain-catch", "0.2")
    page.press("#gain-catch", "Enter")
    expect(page.locator("#error")).to_be_hidden(timeout=TIMEOUT)
    page.click("#start")
    assert finished(page).startswith("never reached upright")  # 0.3 s: still swinging


def test_the_stop_button_leaves_the_virtual_qube_at_0_v_with_the_amplifier_off(lab, server):
    page = lab("?target=qube&t_final=20")
    expect(page.locator("#stop-box")).to_be_visible()
    expect(page.locator("#command")).to_contain_text("furuta run --hardware virtual")
    previous = None
    for _ in range(3):
        page.click("#start")
        (client,) = [c for c in server.lab.clients.values() if c.hw_plan is not None]
        deadline = time.monotonic() + TIMEOUT / 1000
        # the server starts the run when it has read the page's message: wait for this run
        while client.hw is None or client.hw is previous:
            assert time.monotonic() < deadline, "the run did not start"
            time.sleep(0.01)
        run = previous = client.hw
        while len(run.rows) < 50 and not run.done:  # the loop is going: 0.1 s of samples
            assert time.monotonic() < deadline, run.phase
            time.sleep(0.01)
        page.click("#stop")
        expect(page.locator("#qube-state")).to_have_text(
            "QUBE: safely stopped, 0 V, amplifier off", timeout=TIMEOUT)
        # the page can show the stop before the loop's thread has handed its log over
        while not run.done:
            assert time.monotonic() < deadline + TIMEOUT / 1000, run.phase
            time.sleep(0.01)
        if run.log.stop_reason != "hil_error":
            break
        # a loaded machine starved the loop past the deadman's 100 ms before the click: a
        # safe stop as well (checked above); run again to press the button
        expect(page.locator("#start")).to_be_enabled()
    expect(page.locator("#summary")).to_contain_text("interrupted (the stop button at sample")
    q, log = run.qube, run.log
    assert (q.volts, q.enabled, q.stops) == (0.0, False, 1)
    assert log.stop_reason == "interrupted" and log.cols["voltage"][-1] == 0.0
    assert log.samples < 20 * 500


@pytest.mark.skipif(not os.environ.get("FURUTA_LAB_SCREENSHOT"),
                    reason="FURUTA_LAB_SCREENSHOT=PATH.png writes the README's screenshot")
def test_screenshot(lab):
    page = lab("?t_final=10")
    page.set_viewport_size({"width": 1400, "height": 900})
    page.click("#start")
    expect(page.locator("#mode")).to_have_text("balance", timeout=TIMEOUT)
    time.sleep(0.4)
    page.screenshot(path=os.environ["FURUTA_LAB_SCREENSHOT"])
