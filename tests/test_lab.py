"""The lab's simulation and server, without a browser: a run stepped for the page is the run
``furuta simulate`` computes, and its CSV is that command's ``--output`` file byte for byte; a
poke is an angular impulse; the client's clock runs the simulation faster or slower than real
time within its budget; the WebSocket refuses bad messages and keeps going; each page has its
own run; the QUBE's stop button (virtual QUBE and the fake Quanser card) leaves 0 V and the
amplifier off."""

from __future__ import annotations

import asyncio
import json
import math
import signal
import subprocess
import sys
import urllib.request
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from hardware_support import install_fake, left_safe
from websockets.sync.client import connect

with warnings.catch_warnings():  # starlette's test client now prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from starlette.testclient import TestClient

from furuta import simulate
from furuta.cli import main
from furuta.cli.lab import lab_config, plan_simulation
from furuta.hardware import WallClock
from furuta.lab import Client, ProtocolError, Settings, SimRun
from furuta.lab.server import CSP, create_app
from furuta.lab.session import WORK_PER_S
from furuta.lab.simrun import poke_velocity
from furuta.plant.dynamics import mass_matrix, plant_array
from furuta.plant.params import Params

BASE = "http://127.0.0.1"


def finish(run: SimRun) -> SimRun:
    while not run.done:
        run.advance(math.inf, 10**6)
    return run


# ---- the simulation -------------------------------------------------------------------------
def test_a_lab_run_is_the_simulate_run_and_its_csv_is_the_simulate_file(tmp_path):
    """Realistic sensors (noise, quantization, filters), a seed, an initial state and changed
    gains: the same command line, the same floats, the same bytes (``furuta simulate
    --output``; the browser test runs the command itself)."""
    s = Settings(fidelity="realistic", seed=5, t_final=1.5, substeps=2, x0=(0.0, 0.4, 0.0, 0.0),
                 gains=(("kappa", -1.3), ("k_theta", 40.0)))
    plan = plan_simulation(s)
    run = finish(SimRun(plan))
    out = tmp_path / "ref.csv"
    assert main([*plan.command[1:], "--output", str(out)]) == 0
    assert run.csv() == out.read_bytes()
    ref = simulate(params=plan.params, controller=plan.controller, x0=plan.x0, t_final=1.5,
                   rate=plan.rate, substeps=2, sensors=plan.sensors, seed=5)
    res = run.result()
    assert np.array_equal(res.x, ref.x) and np.array_equal(res.voltage, ref.voltage)
    assert run.metrics() == ref.metrics


def test_a_poke_is_an_angular_impulse_on_the_pendulum():
    """The generalized momentum M(alpha) q' changes by exactly (0, J); the arm's velocity
    changes too (the coupling m12 of eq. 1)."""
    p = plant_array(Params())
    for x in [(0.0, 0.0, 0.0, 0.0), (0.3, 2.0, -1.0, 4.0), (0.0, math.pi, 0.5, 0.0)]:
        y = poke_velocity(x, 2e-4, p)
        m11, m12, m22 = mass_matrix(x[1], p)
        d = (y[2] - x[2], y[3] - x[3])
        assert y[:2] == x[:2]
        assert m11 * d[0] + m12 * d[1] == pytest.approx(0.0, abs=1e-15)
        assert m12 * d[0] + m22 * d[1] == pytest.approx(2e-4, rel=1e-12)


def test_a_poked_run_differs_from_the_unpoked_one_from_the_poke_on():
    plan = plan_simulation(Settings(controller="none", x0=(0.0, 0.0, 0.0, 0.0), t_final=0.5))
    still = finish(SimRun(plan))
    run = SimRun(plan)
    run.advance(0.2, 10**6)
    run.poke(0.2)
    finish(run)
    k = round(0.2 * plan.rate)
    assert np.array_equal(run.x_log[:k], still.x_log[:k])  # exactly hanging at rest before
    assert np.all(still.x_log[:, 1] == 0.0) and run.pokes == [(run.t_log[k], 2e-4)]
    assert abs(run.x_log[k, 3]) > 1.0 and run.csv() != still.csv()


def test_the_client_clock_runs_slow_or_fast_within_the_budget():
    now = [0.0]
    sent = []

    async def send(text):
        sent.append(json.loads(text))

    async def scenario():
        c = Client(lab_config(), send, lambda *_: True, clock=lambda: now[0])
        await c.handle(json.dumps({"type": "configure", "settings": {"t_final": 30}}))
        for speed, dt in ((0.25, 0.2), (8.0, 0.2)):
            await c.handle(json.dumps({"type": "speed", "value": speed}))
            await c.handle(json.dumps({"type": "start"}))
            t0 = c.sim.t
            now[0] += dt
            await c.tick()
            assert c.sim.t - t0 == pytest.approx(speed * dt, abs=2e-3)  # one 1 kHz sample
            await c.handle(json.dumps({"type": "pause"}))
        # 16x on 5 kHz with 20 substeps asks for more than a page may have: capped
        await c.handle(json.dumps({"type": "configure", "settings": {
            "t_final": 30, "rate": 5000, "substeps": 20}}))
        await c.handle(json.dumps({"type": "speed", "value": 16}))
        await c.handle(json.dumps({"type": "start"}))
        now[0] += 0.2
        await c.tick()
        assert c.sim.k == int(WORK_PER_S / 30 * 0.2) < 16 * 0.2 * 5000

    asyncio.run(scenario())
    frames = [m for m in sent if m["type"] == "frame"]
    assert frames and all(len(f["points"]["t"]) == len(f["points"]["E"]) for f in frames)


def test_a_page_may_send_a_burst_of_messages_then_only_its_rate():
    from furuta.lab.session import MESSAGES_PER_S

    now = [0.0]
    sent = []

    async def send(text):
        sent.append(json.loads(text))

    async def scenario():
        c = Client(lab_config(), send, lambda *_: True, clock=lambda: now[0])
        for _ in range(2 * MESSAGES_PER_S + 1):
            await c.handle(json.dumps({"type": "speed", "value": 2}))
        now[0] += 0.1  # refills 0.1 s worth
        for _ in range(MESSAGES_PER_S // 10 + 1):
            await c.handle(json.dumps({"type": "speed", "value": 2}))

    asyncio.run(scenario())
    kinds = [m["type"] for m in sent]
    assert kinds == ["state"] * (2 * MESSAGES_PER_S) + ["error"] + ["state"] * (
        MESSAGES_PER_S // 10) + ["error"]
    assert "too many messages" in sent[-1]["message"]


def test_the_vendored_files_are_the_packages_files():
    """The page's libraries are the files VENDORED.md lists (name, sha256), with their
    licences, and the lab's own files load nothing from elsewhere."""
    import hashlib
    import re
    from importlib.resources import files

    static = files("furuta.lab") / "static"
    table = (static / "vendor" / "VENDORED.md").read_text()
    rows = re.findall(r"\| `([^`]+)` \|[^\n]*\| `([0-9a-f]{64})` \|", table)
    names = {p.name for p in (static / "vendor").iterdir()} - {"VENDORED.md"}
    assert {name for name, _ in rows} == names
    for name, digest in rows:
        assert hashlib.sha256((static / "vendor" / name).read_bytes()).hexdigest() == digest
    for name in ("index.html", "lab.js", "lab.css"):
        assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}/", (static / name).read_text())


# ---- the server -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def app():
    return create_app(lab_config(hardware="virtual"))


def receive_until(ws, kind, limit=2000):
    seen = []
    for _ in range(limit):
        m = ws.receive_json()
        seen.append(m)
        if m["type"] == kind:
            return m, seen
    raise AssertionError(f"no {kind} message in {[m['type'] for m in seen]}")


def test_the_page_comes_with_its_assets_and_forbids_anything_else(app):
    with TestClient(app, base_url=BASE) as tc:
        r = tc.get("/")
        assert r.status_code == 200 and "lab.js" in r.text
        assert r.headers["content-security-policy"] == CSP
        for path in ("/static/lab.js", "/static/vendor/three.module.min.js",
                     "/static/vendor/three.core.min.js", "/static/vendor/uPlot.iife.min.js"):
            assert tc.get(path).status_code == 200, path
        assert tc.get("/", headers={"host": "evil.example"}).status_code == 400
        assert tc.get("/run/nope.csv").status_code == 404


def test_a_websocket_from_another_site_is_refused(app):
    with TestClient(app, base_url=BASE) as tc, pytest.raises(Exception):  # noqa: B017
        with tc.websocket_connect("ws://127.0.0.1/ws",
                                  headers={"origin": "http://evil.example"}) as ws:
            ws.receive_json()


def test_bad_messages_get_an_error_and_the_page_goes_on(app):
    with TestClient(app, base_url=BASE) as tc, tc.websocket_connect("ws://127.0.0.1/ws") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and "kappa" in hello["schema"]["gains"]
        for text, error in [('{"type": "configure", "settings": ', "not valid JSON"),
                            (json.dumps({"type": "start"}), "configure the experiment"),
                            (json.dumps({"type": "configure", "settings": {
                                "gains": {"k_theta": -3}}}), "k_theta must be >= 0"),
                            ("x" * 20000, "message too long"),
                            (json.dumps({"type": "configure", "settings": {
                                "t_final": 1e-4, "rate": 50}}), "shorter than one sample")]:
            ws.send_text(text)
            m = ws.receive_json()
            assert m["type"] == "error" and error in m["message"], (text[:40], m)
        ws.send_bytes(b"\x00\x01")
        assert "not binary" in ws.receive_json()["message"]
        ws.send_text(json.dumps({"type": "configure", "settings": {"t_final": 0.2}}))
        m, _ = receive_until(ws, "configured")
        # the lab starts from the paper's law, simulate's default is the energy TECS
        assert m["command"] == ["furuta", "simulate", "--controller", "tecs+lqr", "--t-final",
                                "0.2"]


def test_each_page_has_its_own_run_and_csv(app):
    """Three pages at once, three experiments; each CSV is its own command's."""
    kappas = (-1.5, 1.5, -1.0)
    with TestClient(app, base_url=BASE) as tc:
        with (tc.websocket_connect("ws://127.0.0.1/ws") as a,
              tc.websocket_connect("ws://127.0.0.1/ws") as b,
              tc.websocket_connect("ws://127.0.0.1/ws") as c):
            pages = (a, b, c)
            tokens = [ws.receive_json()["token"] for ws in pages]
            assert len(set(tokens)) == 3
            for ws, kappa in zip(pages, kappas, strict=True):
                ws.send_text(json.dumps({"type": "configure", "settings": {
                    "t_final": 0.4, "gains": {"kappa": kappa}}}))
                receive_until(ws, "configured")
                assert tc.get(f"/run/{tokens[0]}.csv").status_code == 409  # not run yet
            for ws in pages:
                ws.send_text(json.dumps({"type": "speed", "value": 16}))
                ws.send_text(json.dumps({"type": "start"}))
            ends = [receive_until(ws, "ended")[0] for ws in pages]
            csvs = [tc.get(e["csv"]).content for e in ends]
        for kappa, data in zip(kappas, csvs, strict=True):
            plan = plan_simulation(Settings(t_final=0.4, gains=(("kappa", kappa),)))
            assert data == finish(SimRun(plan)).csv()


def test_the_lab_takes_at_most_max_clients_pages():
    small = create_app(lab_config(max_clients=2))
    with (TestClient(small, base_url=BASE) as tc, tc.websocket_connect("ws://127.0.0.1/ws") as a,
          tc.websocket_connect("ws://127.0.0.1/ws") as b):
        assert a.receive_json()["type"] == b.receive_json()["type"] == "hello"
        with tc.websocket_connect("ws://127.0.0.1/ws") as c:
            m = c.receive_json()
            assert m["type"] == "error" and "the lab is full (2 pages at once)" in m["message"]


#: how a starved loop ends (the deadman's or the watchdog's 100 ms passed without a sample)
STARVED = "hil_error"


def _qube_run(ws, stop_after: int = 3, attempts: int = 3):
    """A QUBE run started, and stopped with the stop button once it is going: its
    ``configured`` and ``ended`` messages.  On a loaded machine the loop can be starved past
    the deadman's or the watchdog's 100 ms before the button is pressed (a safe stop as well,
    reason hil_error); then the run is started again, to press the button."""
    ws.send_text(json.dumps({"type": "configure", "settings": {"target": "qube", "t_final": 20}}))
    conf, _ = receive_until(ws, "configured")
    for _ in range(attempts):
        ws.send_text(json.dumps({"type": "start", "confirm": True}))
        frames, end = 0, None
        while frames < stop_after:  # the run is going: frames with samples in them
            m = ws.receive_json()
            if m["type"] == "ended":
                end = m
                break
            frames += m["type"] == "frame" and m["k"] > 0
        if end is None:
            ws.send_text(json.dumps({"type": "stop"}))
            end, _ = receive_until(ws, "ended")
        if end["reason"] != STARVED:
            break
    return conf, end


def test_the_stop_button_leaves_the_virtual_qube_at_0_v_with_the_amplifier_off(app):
    with TestClient(app, base_url=BASE) as tc, tc.websocket_connect("ws://127.0.0.1/ws") as ws:
        receive_until(ws, "hello")
        conf, end = _qube_run(ws)
        (client,) = app.state.lab.clients.values()
        run = client.hw
    assert conf["command"][:4] == ["furuta", "run", "--hardware", "virtual"]
    assert end["reason"] == "interrupted" and "the stop button" in end["detail"]
    assert end["qube"] == {"stopped": True, "stop_problems": [], "volts": 0.0,
                           "amplifier": False}
    assert run.qube.stops == 1 and run.log.cols["voltage"][-1] == 0.0


@pytest.fixture
def qh(monkeypatch):
    yield from install_fake(monkeypatch)


def test_the_stop_button_leaves_the_fake_quanser_card_safe(qh):
    """The real adapter (Quanser's HIL API, here its test double paced by the wall clock):
    0 V, amplifier off, LED red, task deleted, card closed once."""
    qh.FAKE.reset(clock=WallClock())
    lab = create_app(lab_config(hardware="qube-servo-2"))
    with TestClient(lab, base_url=BASE) as tc, tc.websocket_connect("ws://127.0.0.1/ws") as ws:
        receive_until(ws, "hello")
        ws.send_text(json.dumps({"type": "configure", "settings": {"target": "qube"}}))
        receive_until(ws, "configured")
        ws.send_text(json.dumps({"type": "start"}))
        assert "confirmed" in receive_until(ws, "error")[0]["message"]
        conf, end = _qube_run(ws)
    card = qh.FAKE.cards[-1]
    assert end["reason"] == "interrupted" and left_safe(card)
    assert conf["command"][:4] == ["furuta", "run", "--hardware", "qube-servo-2"]


def test_a_page_that_goes_away_stops_its_qube_run(app):
    with TestClient(app, base_url=BASE) as tc:
        with tc.websocket_connect("ws://127.0.0.1/ws") as ws:
            receive_until(ws, "hello")
            ws.send_text(json.dumps({"type": "configure", "settings": {
                "target": "qube", "t_final": 20}}))
            receive_until(ws, "configured")
            ws.send_text(json.dumps({"type": "start"}))
            receive_until(ws, "frame")
            run = next(iter(app.state.lab.clients.values())).hw
        assert run.join(5.0)
    assert run.log.stop_reason == "interrupted" and run.qube.volts == 0.0
    assert not run.qube.enabled and run.log.samples < 20 * 500


def test_furuta_lab_serves_the_page_and_stops_on_ctrl_c():
    """The command itself: it prints its address, serves the page and its WebSocket on
    127.0.0.1, and Ctrl-C (SIGINT) stops it with the one line and exit code of an
    interruption."""
    proc = subprocess.Popen([sys.executable, "-m", "furuta", "lab", "--no-browser", "--port",
                             "0", "--hardware", "virtual"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("furuta lab: http://127.0.0.1:"), line
        url = line.split()[2].rstrip(";")
        with urllib.request.urlopen(url, timeout=30) as r:
            assert r.status == 200 and b"lab.js" in r.read()
        with connect(url.replace("http", "ws") + "ws", open_timeout=30) as ws:
            assert json.loads(ws.recv(timeout=30))["schema"]["hardware"] == "virtual"
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "furuta: interrupted"


def test_a_preset_file_is_one_more_preset_and_the_lab_starts_with_it(tmp_path, capsys):
    """``furuta lab --preset-file F``: the page may pick the file (and every built-in preset),
    starts with it, and its runs are ``furuta simulate --preset-file F`` runs, with the file's
    parameters; a missing file is one line and exit 2."""
    from furuta.cli.lab import file_preset, validate_lab
    from furuta.lab.protocol import parse_settings, schema
    from furuta.plant.params import FILE_PREFIX, PRESETS, get_preset

    f = tmp_path / "mine.json"
    f.write_text(json.dumps({"format": "furuta-preset/1", "name": "my unit",
                             "base_preset": "qube-servo-2", "params": {"Mp": 0.03}}))
    key = FILE_PREFIX + str(f)
    config = lab_config(**file_preset(key))
    sch = schema(config.reads, None, config.presets, config.defaults)
    assert set(sch["presets"]) == {*PRESETS, key} and sch["defaults"]["preset"] == key
    assert "my unit" in sch["presets"][key]
    s = parse_settings({"t_final": 0.5}, config.reads, config.presets, config.defaults)
    assert s.preset == key
    plan = plan_simulation(s)
    i = plan.command.index("--preset-file")
    assert plan.command[i + 1] == str(f) and "--preset" not in plan.command
    assert plan.params.Mp == 0.03 and plan.params == get_preset(key)
    # a built-in preset is still a choice; an unknown one is refused as before
    assert parse_settings({"preset": "qube-servo-3"}, config.reads, config.presets).preset == \
        "qube-servo-3"
    with pytest.raises(ProtocolError, match="preset"):
        parse_settings({"preset": key}, config.reads)  # a lab without the file
    # on the command line
    args = SimpleNamespace(host="127.0.0.1", port=0, hardware=None, board_id="0", profile=None,
                           preset=key)
    assert validate_lab(args).config.defaults.preset == key
    assert main(["lab", "--preset-file", str(tmp_path / "none.json"), "--no-browser"]) == 2
    err = capsys.readouterr().err.strip()
    assert "none.json" in err and len(err.splitlines()) == 1
