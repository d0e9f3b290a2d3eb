"""A controller written in Python runs inside the compiled supervisor on every path that steps
the loop from Python (furuta.control.external): the same stop, hand-over, metrics and numbers.

The toy Python controller of ``tests/plugins/toy_python.py`` is registered the way another
package registers one (``FURUTA_CONTROLLER_PLUGINS``, set by ``tests/conftest.py``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import toy_python  # noqa: I001  (on sys.path through tests/conftest.py)
from hardware_support import (
    RATE,
    STOP_ORDER,
    hil_run,
    install_fake,
    left_safe,
    realistic,
    stop_tail,
)

import furuta
from furuta.cli import main
from furuta.control import CONTROLLERS, build_controller
from furuta.control.constant import Constant
from furuta.control.external import PythonLaw
from furuta.control.gains import ControllerError
from furuta.control.supervisor import MODE_BALANCE, MODE_STOPPED, Supervisor
from furuta.hardware import ControllerPolicy, FakeClock, Session, VirtualQube, host_sensors
from furuta.plant.dynamics import plant_array
from furuta.sim.batch import run_batch
from furuta.sim.result import SimulationError

PARAMS = furuta.Params()
PM = furuta.controller_model(plant_array(PARAMS))
NOISY = furuta.Sensors(counts=2048, filter=True, noise_theta=1e-3, noise_alpha=1e-3,
                       jitter=2e-5, delay=1)


def python_supervisor(fn, **kw) -> Supervisor:
    return Supervisor(swing=PythonLaw(controller=fn), balance=None, model=PM, **kw)


def test_the_plugin_is_registered_with_and_without_the_lqr():
    assert [c for c in CONTROLLERS if c.startswith("toypd")] == ["toypd", "toypd+lqr"]
    c = build_controller("toypd+lqr", PM)
    assert isinstance(c.swing, PythonLaw) and isinstance(c.swing.controller, toy_python.ToyPD)
    assert c.balance is not None and c.describe()["swing"] == {"type": "PythonLaw",
                                                               "controller": "toypd"}
    assert build_controller("toypd", PM).balance is None
    with pytest.raises(ControllerError, match="takes no options"):
        build_controller("tecs+lqr", PM, options={"path": "x"})
    with pytest.raises(ControllerError, match="unexpected keyword"):
        build_controller("toypd", PM, options={"nonsense": 1})


@pytest.mark.parametrize("sensors", [furuta.IDEAL, NOISY], ids=["ideal", "noisy"])
def test_a_python_copy_of_a_compiled_law_gives_its_run_bit_for_bit(sensors):
    """The two halves of the per-sample function around a Python call are the whole: a Python
    function returning the constant law's voltage gives the compiled run of that law, state,
    voltages, modes and metrics, with noise, jitter and a delay line drawing random numbers."""
    kw = dict(params=PARAMS, x0=(0.01, 0.3, 0.0, 0.0), t_final=1.5, rate=500.0,
              sensors=sensors, seed=7)
    ref = furuta.simulate(controller=Supervisor(swing=Constant(voltage=1.5), balance=None,
                                                model=PM), **kw)
    got = furuta.simulate(controller=python_supervisor(lambda t, y: 1.5), **kw)
    assert got.settings["engine"] == "python"  # the compiled loop cannot call Python
    for a, b in ((got.x, ref.x), (got.voltage, ref.voltage), (got.mode, ref.mode)):
        assert np.array_equal(a, b)
    assert got.metrics == ref.metrics


def test_the_controller_is_called_at_its_rate_and_its_voltage_held():
    ctrl = build_controller("toypd", PM)
    pd = ctrl.swing.controller
    loop = furuta.ClosedLoop(ctrl, params=PARAMS, rate=1000.0)
    for k in range(25):  # a 100 Hz controller in a 1 kHz loop: samples 0, 10, 20
        loop.step(k * 1e-3, (0.1 * k, 0.0, 0.0, 0.0))
    assert pd.calls == 3 and pd.resets == 1
    loop.reset()
    assert pd.resets == 2 and pd.calls == 0
    v = [loop.step(k * 1e-3, (0.5, 0.0, 0.0, 0.0)) for k in range(3)]
    assert v == [1.0 - 2.0 * 0.5] * 3
    with pytest.raises(SimulationError, match="does not divide the loop rate 250 Hz"):
        furuta.ClosedLoop(ctrl, params=PARAMS, rate=250.0)


def test_the_supervisors_stop_latches_and_the_controller_is_no_longer_called():
    calls = []

    def push(t, y):
        calls.append(t)
        return 3.0

    ctrl = python_supervisor(push, arm_limit=math.radians(20.0))
    r = furuta.simulate(controller=ctrl, x0=(0.0, 0.0, 0.0, 0.0), t_final=2.0, rate=500.0)
    stop = r.metrics["arm_limit_at"]
    assert r.metrics["status"] == "arm_limit" and stop is not None
    k = int(np.argmax(r.mode == MODE_STOPPED))
    assert np.all(r.voltage[k:] == 0.0) and np.all(r.mode[k:] == MODE_STOPPED)
    # called up to the sample before the one that latches the stop, never from it on
    assert len(calls) == k and calls[-1] == r.t[k - 1] and r.t[k] == stop


def test_near_upright_the_lqr_takes_over_from_the_python_controller():
    x0 = (0.02, math.pi - 0.05, 0.0, 0.0)
    kw = dict(params=PARAMS, x0=x0, t_final=2.0, rate=500.0)
    got = furuta.simulate(controller=build_controller("toypd+lqr", PM), **kw)
    ref = furuta.simulate(controller=build_controller("lqr", PM), **kw)
    assert np.all(got.mode == MODE_BALANCE)
    assert np.array_equal(got.voltage, ref.voltage) and got.metrics["balanced"]


def test_a_failing_or_nan_controller_is_one_line():
    with pytest.raises(ControllerError, match=r"returned nan V at t = 0\.0000 s"):
        furuta.simulate(controller=lambda t, y: math.nan, t_final=0.1)
    with pytest.raises(ControllerError, match="a Python controller must be"):
        PythonLaw(controller=3.0)

    class Refuses:
        name = "refuses"

        def step(self, t, y):
            return 0.0

        def check_run(self, rate, sensors):
            return f"trained at 100 Hz, not {rate:g} Hz" if rate != 100.0 else None

    with pytest.raises(SimulationError, match="trained at 100 Hz, not 500 Hz"):
        furuta.ClosedLoop(python_supervisor(Refuses()), rate=500.0)


def test_the_batch_engine_refuses_a_python_controller():
    with pytest.raises(ValueError, match="cannot run in the compiled batch engine"):
        run_batch(np.array([[0.0, 0.1, 0.0, 0.0]]), plant_array(PARAMS),
                  build_controller("toypd", PM).pack(), furuta.IDEAL.pack(), t_final=0.01)


def _cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(argv))
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def test_the_command_line_simulates_it_and_refuses_what_cannot_run_it(tmp_path):
    rc, out, _ = _cli("simulate", "--controller", "toypd+lqr", "--t-final", "1", "--json")
    assert rc == 0 and json.loads(out)["controller"] == "toypd+lqr"
    for argv, words in (
        (("sweep", "--controller", "toypd", "--out", str(tmp_path / "s")), "cannot call Python"),
        (("tune", "--controller", "toypd", "--out", str(tmp_path / "t")), "cannot call Python"),
        (("simulate", "--controller", "toypd", "--policy", "p.npz"), "--policy has no effect"),
    ):
        rc, _, err = _cli(*argv)
        assert rc == 2 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "s").exists() and not (tmp_path / "t").exists()


def test_the_robustness_study_runs_it_as_a_row(tmp_path):
    rc, _, err = _cli("robustness", "--controller", "toypd+lqr", "--samples", "2",
                      "--plant", "paper", "--out", str(tmp_path))
    assert rc == 0, err
    rows = json.loads((tmp_path / "robustness.json").read_text())["results"]
    assert [r["label"] for r in rows] == ["toypd+lqr"] and rows[0]["n"] == 2
    assert "stepped from Python" in err


def test_the_real_time_loop_runs_it_as_simulate_does():
    params, sensors = realistic()
    ctrl = build_controller("toypd+lqr", furuta.controller_model(plant_array(params)))
    t_final, x0 = 1.0, (0.02, 0.1, 0.0, 0.0)
    n = int(round(t_final * RATE))
    ref = furuta.simulate(params=params, controller=ctrl, x0=x0, t_final=t_final, rate=RATE,
                          sensors=sensors)
    q = VirtualQube(params, sensors=sensors, x0=x0,
                                    clock=FakeClock(), record=True)
    cl = furuta.ClosedLoop(ctrl, params=params, sensors=host_sensors(sensors), rate=RATE,
                           n_samples=n)
    with Session(q, RATE) as s:
        s.start()
        log = s.run(ControllerPolicy(cl), n)
    assert log.stop_reason == "t_final" and np.array_equal(log.cols["voltage"], ref.voltage)


@pytest.fixture
def qh(monkeypatch):
    yield from install_fake(monkeypatch)


def test_a_python_controller_that_raises_on_a_qube_leaves_it_safe(qh):
    """An exception inside the Python controller, mid-run on a (fake) QUBE: the one safe stop
    (0 V, amplifier off, card closed) and the exception raised with the log."""
    def boom(t, y):
        if t > 0.05:
            raise ZeroDivisionError("boom")
        return 1.0

    params, sensors = realistic()
    n = 100
    cl = furuta.ClosedLoop(python_supervisor(boom), params=params, sensors=host_sensors(sensors),
                           rate=RATE, n_samples=n)
    out, q, card = hil_run(qh, ControllerPolicy(cl), n)
    assert out.stop_reason == "error" and "ZeroDivisionError: boom" in out.stop_detail
    assert "the Python controller boom failed at t = 0.05" in out.stop_detail
    assert left_safe(card) and stop_tail(card) == STOP_ORDER and q.stops == 1
    assert out.cols["voltage"][-1] == 1.0  # the last voltage it gave; the stop wrote 0 V after


def test_it_is_called_only_where_the_supervisor_uses_its_voltage():
    """Not while the loop warms up, not during the kick, not in balance (release 0) and not
    at the sample that latches the stop: its own state sees only the samples it acts at."""
    calls = []

    def law(t, y):
        calls.append(t)
        return 0.5

    sup = Supervisor(swing=PythonLaw(controller=law), balance=furuta.LQR.design(PM), model=PM,
                     kick_voltage=1.0, kick_time=0.01)
    loop = furuta.ClosedLoop(sup, params=PARAMS, rate=500.0)
    loop.warm_up()
    assert calls == [] and loop.k == 0
    for k in range(10):  # the kick lasts 5 samples, then the law acts
        loop.step(k * 0.002, (0.0, 0.3, 0.0, 0.0))
    assert calls == pytest.approx([k * 0.002 for k in range(5, 10)])
    loop.step(0.02, (0.0, math.pi - 0.01, 0.0, 0.0))  # caught: the LQR's sample
    loop.step(0.022, (0.0, math.pi - 0.5, 0.0, 0.0))  # still balance: release is 0
    assert len(calls) == 5 and loop.mode == "balance"


def test_a_plugin_cannot_take_a_name_or_pass_a_law_for_a_controller(tmp_path):
    (tmp_path / "clash.py").write_text(
        "class Tecs:\n    name = 'tecs'\n    def step(self, t, y):\n        return 0.0\n"
        "from furuta.control.law import SwingLaw\n"
        "class Broken(SwingLaw):\n    name = 'broken'\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    for spec, words in (("clash:Tecs", "named 'tecs' takes the name of a compiled law"),
                        ("clash:Broken", "is neither a swing-up law")):
        env["FURUTA_CONTROLLER_PLUGINS"] = spec
        r = subprocess.run([sys.executable, "-c", "import furuta.control.registry"], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode != 0 and words in r.stderr, r.stderr


def test_the_lab_runs_it_as_the_command_line_does(tmp_path):
    from furuta.cli.lab import plan_simulation  # the lab's planner, as furuta lab builds it
    from furuta.lab import Settings, SimRun

    plan = plan_simulation(Settings(controller="toypd+lqr", fidelity="realistic", seed=3,
                                    t_final=1.0))
    run = SimRun(plan)
    while not run.done:
        run.advance(math.inf, 10**6)
    out = tmp_path / "ref.csv"
    assert main([*plan.command[1:], "--output", str(out)]) == 0
    assert run.csv() == out.read_bytes()


# ---- the shipped learned policy, a Python controller of the package ---------------------------
def test_the_shipped_policies_are_registered_and_run_with_their_sensors():
    from furuta.control.policy import SHIPPED, SHIPPED_LQR  # the files, for their names

    assert {"policy", "policy+lqr"} <= set(CONTROLLERS)
    assert build_controller("policy", PM).swing.controller.path == SHIPPED
    assert build_controller("policy+lqr", PM).swing.controller.path == SHIPPED_LQR
    # without --fidelity it runs through the sensors it was trained with (realistic)
    rc, out, err = _cli("simulate", "--controller", "policy+lqr", "--t-final", "3", "--json")
    assert rc == 0, err
    m = json.loads(out)
    assert m["balanced"] and m["caught_at"] < 1.5
    for argv, words in (
        (("--controller", "policy+lqr", "--fidelity", "ideal"), "trained with sensors counts=2048"),
        (("--controller", "policy", "--policy", str(SHIPPED_LQR)), "run it as policy+lqr"),
        (("--controller", "policy", "--rate", "250"), "not a whole multiple of it"),
        (("--controller", "policy", "--policy", "/nonexistent.npz"), "no such file"),
    ):
        rc, _, err = _cli("simulate", *argv, "--t-final", "1")
        assert rc == 2 and words in err and err.count("\n") == 1, err
