"""The lab's messages and its command line (``furuta lab``), without a browser: every message a
page may send is checked (types, ranges, size), the page's controls come from the gain
declarations, the page's settings become the ``furuta simulate`` / ``furuta run`` command line
whose checks they then pass, and ``furuta lab`` checks its own options first."""

from __future__ import annotations

import contextlib
import io
import json
import math
import socket

import pytest

from furuta.cli import check
from furuta.cli.checks import effective_gains
from furuta.cli.lab import _parsers, plan_simulation, settings_argv
from furuta.control.registry import CONTROLLERS, GAINS
from furuta.lab import DEFAULT_SETTINGS, PlanError, ProtocolError, Settings, parse
from furuta.lab.protocol import MAX_MESSAGE, POKE_MAX, SPEED_MAX, schema


def msg(obj) -> str:
    return json.dumps(obj)


def configure(**settings) -> str:
    return msg({"type": "configure", "settings": settings})


# ---- messages -------------------------------------------------------------------------------
def test_a_configure_message_gives_the_settings_and_defaults_the_rest():
    m = parse(configure(controller="astrom+lqr", gains={"af_k": 40, "catch": 0.3},
                        x0=[0, 0.2, 0, 0], seed=7, t_final=3), effective_gains)
    s = m.value
    assert m.type == "configure"
    assert s == Settings(controller="astrom+lqr", gains=(("af_k", 40.0), ("catch", 0.3)),
                         x0=(0.0, 0.2, 0.0, 0.0), seed=7, t_final=3.0)
    assert parse(configure(), effective_gains).value == DEFAULT_SETTINGS


@pytest.mark.parametrize("text,error", [
    ('{"type": "start"', "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('"start"', "JSON object"),
    ("[" * 5000 + "]" * 5000, "not valid JSON"),  # nesting too deep for the parser
    (msg({"type": "launch"}), "unknown message type"),
    (msg({"kind": "start"}), "unknown message type"),
    (msg({"type": "start", "now": True}), "unknown field 'now'"),
    (msg({"type": "configure"}), "needs its settings"),
    (msg({"type": "configure", "settings": [1]}), "settings must be a JSON object"),
    (configure(colour="red"), "unknown field 'colour'"),
    (configure(controller="pid"), "unknown controller"),
    (configure(preset="file:/etc/passwd"), "unknown preset"),
    (configure(fidelity=3), "unknown fidelity"),
    (configure(t_final="10"), "t_final [s] must be a number"),
    (configure(t_final=True), "t_final [s] must be a number"),
    (configure(t_final=0), "must be > 0"),
    (configure(t_final=3600), "t_final [s] must be in [0, 60]"),
    (configure(rate=1e6), "rate [Hz] must be in [50, 5000]"),
    (configure(substeps=2.5), "substeps must be a whole number"),
    (configure(substeps=0), "substeps must be in [1, 20]"),
    (configure(seed=-1), "seed must be in"),
    (configure(seed=2**64), "seed must be in"),
    (configure(x0=[0, 0.1, 0]), "x0 must be a list of 4 numbers"),
    (configure(x0=[0, 100, 0, 0]), "alpha0 must be in"),
    (configure(gains={"kapa": 1}), "unknown gain 'kapa'"),
    (configure(gains={"af_k": 1}), "gain af_k has no effect on controller tecs+lqr"),
    (configure(controller="tecs", gains={"release": 0.5}), "release has no effect"),
    (configure(gains={"k_theta": -1}), "k_theta must be >= 0, got -1"),
    (configure(gains={"catch": 4}), "catch must be in (0, 3.14159)"),
    (configure(gains={"kappa": "1.5"}), "gain kappa [1] must be a number"),
    ('{"type": "configure", "settings": {"t_final": NaN}}', "not a finite number"),
    ('{"type": "configure", "settings": {"t_final": 1e999}}', "must be finite"),
    ('{"type": "configure", "settings": {"seed": 1' + "0" * 5000 + "}}", "not valid JSON"),
    (msg({"type": "speed", "value": 0}), "speed must be in"),
    (msg({"type": "speed", "value": SPEED_MAX * 2}), "speed must be in"),
    (msg({"type": "speed"}), "speed must be a number"),
    (msg({"type": "poke", "value": POKE_MAX + 1}), "poke [mN m s] must be in"),
    (msg({"type": "start", "confirm": "yes"}), "confirm must be true or false"),
    (msg({"type": "pause", "pad": "x" * MAX_MESSAGE}), "message too long"),
    (b'{"type": "start"}', "JSON text, not binary"),
])
def test_a_bad_message_is_refused_in_one_line(text, error):
    with pytest.raises(ProtocolError) as exc:
        parse(text, effective_gains)
    assert error in str(exc.value)
    assert "\n" not in str(exc.value)


def test_the_gain_bounds_are_the_declared_ones():
    """Every bound of every gain is enforced at its edge, as the declaration says."""
    for key, (_, info) in GAINS.items():
        name = next(c for c in CONTROLLERS if key in effective_gains(c))
        for edge, is_open, outside in ((info.lo, info.lo_open, -1), (info.hi, info.hi_open, 1)):
            if edge is None:
                continue
            beyond = edge + outside * max(1e-9, abs(edge) * 1e-9)
            with pytest.raises(ProtocolError, match=key):
                parse(configure(controller=name, gains={key: beyond}), effective_gains)
            text = configure(controller=name, gains={key: edge})
            if is_open:
                with pytest.raises(ProtocolError, match=key):
                    parse(text, effective_gains)
            else:
                assert parse(text, effective_gains).value.gains == ((key, float(edge)),)


def test_the_page_is_built_from_the_gain_declarations():
    sch = schema(effective_gains, None)
    assert list(sch["controllers"]) == list(CONTROLLERS)
    for name, keys in sch["controllers"].items():
        assert set(keys) == effective_gains(name)
    for key, (owner, info) in GAINS.items():
        g = sch["gains"][key]
        assert (g["unit"], g["lo"], g["hi"], g["default"], g["doc"]) == (
            info.unit, info.lo, info.hi, info.default, info.doc)
        assert g["owner"] == owner.__name__
    assert sch["targets"] == ["sim"] and schema(effective_gains, "virtual")["targets"] == [
        "sim", "qube"]
    json.dumps(sch, allow_nan=False)  # the page can read it


# ---- the page's settings are a command line ---------------------------------------------------
def test_the_settings_become_the_simulate_command_line_they_mean():
    s = Settings(controller="tecs+lqr", fidelity="realistic", rate=500.0, substeps=2, seed=9,
                 t_final=2.5, x0=(0.0, 0.3, 0.0, -0.1),
                 gains=(("kappa", -1.2), ("arm_limit", math.radians(90.0)),
                        ("kick_voltage", 0.5)))
    argv = settings_argv(s, "simulate")
    assert argv == ["simulate", "--controller", "tecs+lqr", "--kappa", "-1.2", "--arm-limit", "90",
                    "--kick", "0.5", "0",
                    "--fidelity", "realistic", "--rate", "500", "--substeps", "2", "--seed", "9",
                    "--t-final", "2.5", "--x0", "0", "0.3", "0", "-0.1"]
    args = _parsers()[""].parse_args(argv)
    assert (args.kappa, args.arm_limit, args.kick, args.rate) == (-1.2, 90.0, [0.5, 0.0], 500.0)
    plan = plan_simulation(s)
    assert plan.controller.arm_limit == pytest.approx(math.radians(90.0), rel=1e-15)
    assert plan.n == 1250 and plan.rate == 500.0 and plan.x0 == s.x0
    assert settings_argv(Settings(gains=(("arm_limit", 0.0),)), "simulate")[3] == "--no-arm-limit"
    # the lab starts from the paper's law; simulate's own default is the energy TECS
    assert settings_argv(DEFAULT_SETTINGS, "simulate") == ["simulate", "--controller", "tecs+lqr",
                                                           "--t-final", "10"]


def test_the_simulate_checks_refuse_what_the_messages_let_through():
    with pytest.raises(PlanError, match="shorter than one sample period"):
        plan_simulation(Settings(t_final=1e-4, rate=50.0))
    plan = plan_simulation(Settings(preset="paper-as-printed", t_final=0.1))
    assert any("thin" in w or "Mp" in w for w in plan.warnings)  # the preset's own warning


# ---- furuta lab's own options ---------------------------------------------------------------
def run_check(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = check(argv)
    return rc, err.getvalue().strip().splitlines()


@pytest.mark.parametrize("argv,error", [
    (["--port", "70000"], "must be in 0 .. 65535"),
    (["--port", "x"], "not a whole number"),
    (["--host", "example.com"], "IPv4 address"),
    (["--host", "::1"], "IPv4 address"),
    (["--hardware", "qube-servo-4"], "invalid choice"),
    (["--board-id", "1"], "--board-id picks a real QUBE"),
    (["--hardware", "virtual", "--board-id", "1"], "--board-id picks a real QUBE"),
    (["--profile", "p.json"], "needs --hardware"),
    (["--hardware", "qube-servo-2", "--host", "0.0.0.0"], "loopback"),
])
def test_furuta_lab_refuses_bad_options_in_one_line(argv, error):
    rc, lines = run_check(["lab", *argv])
    assert rc == 2 and len(lines) == 1 and error in lines[0], lines


def test_furuta_lab_refuses_a_port_in_use_and_accepts_a_free_one():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc, lines = run_check(["lab", "--port", str(port), "--no-browser"])
        assert rc == 2 and len(lines) == 1 and f"port {port} on 127.0.0.1 is in use" in lines[0]
    assert run_check(["lab", "--port", "0", "--no-browser", "--hardware", "virtual"]) == (0, [])


def test_furuta_lab_on_a_real_qube_needs_the_sdk():
    rc, lines = run_check(["lab", "--hardware", "qube-servo-3", "--port", "0"])
    assert rc == 2 and len(lines) == 1 and "Quanser" in lines[0]
