"""``furuta identify`` on the command line, the preset file it writes, ``--preset-file``, and
the recorded runs of a physical QUBE-Servo 3 shipped in ``tests/data/qube``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from furuta.cli import main
from furuta.plant.params import (
    FIELDS,
    ParameterError,
    get_preset,
    load_preset_file,
    read_preset_file,
)
from furuta.sim.fidelity import apply_fidelity
from furuta.studies.identify import RecordError, identify, read_record, synthetic_record
from furuta.studies.identify.data import impacts
from furuta.studies.identify.fit import ALL_FREE

QUBE = Path(__file__).parent / "data" / "qube"
TRUE, _ = apply_fidelity(get_preset("qube-servo-3"), "realistic")


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A synthetic run written in the project's log format (columns of ``furuta run``)."""
    rec = synthetic_record(TRUE, duration=12.0, seed=2)
    path = tmp_path_factory.mktemp("log") / "run.csv"
    cols = ["t", "theta", "alpha", "theta_dot", "alpha_dot", "voltage", "mode"]
    rows = np.column_stack([rec.t, rec.theta, rec.alpha, 0 * rec.t, 0 * rec.t, rec.voltage,
                            5 + 0 * rec.t])
    path.write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(repr(float(v)) for v in r[:-1]) + ",5" for r in rows) + "\n")
    return path


def test_identify_writes_a_preset_file_that_simulate_accepts(capsys, log, tmp_path):
    out = tmp_path / "fit"
    rc, text, err = run(capsys, "identify", log, "--preset", "qube-servo-3", "--set",
                        "kt=0.046", "--out", out)
    assert rc == 0, err
    doc = json.loads((out / "identified.json").read_text())
    assert (out / "prediction.png").stat().st_size > 1000
    assert doc["format"] == "furuta-preset/1" and doc["plant"] == "paper"
    assert set(doc["params"]) == set(FIELDS)
    assert doc["params"]["kt"] == pytest.approx(TRUE.kt, rel=0.01)  # back from 0.046
    assert doc["uncertainty"]["kt"]["sd"] > 0
    assert doc["data"][0]["sha256"] and doc["data"][0]["counts_per_rev"] == 2048
    assert "held-out prediction error" in text
    params = load_preset_file(out / "identified.json")
    assert params.kt == doc["params"]["kt"] and params.tau_cr == doc["params"]["tau_cr"]
    rc, text, err = run(capsys, "simulate", "--preset-file", out / "identified.json",
                        "--t-final", "0.5", "--json")
    assert rc == 0, err
    # the file's own hardware terms survive --fidelity realistic (they win over its defaults)
    rc, text, err = run(capsys, "simulate", "--preset-file", out / "identified.json",
                        "--fidelity", "realistic", "--t-final", "0.2", "--output",
                        tmp_path / "run.npz")
    assert rc == 0, err
    with np.load(tmp_path / "run.npz") as z:
        settings = json.loads(str(z["settings"]))
    assert settings["params"]["tau_cr"] == doc["params"]["tau_cr"]
    assert settings["params"]["kt"] == doc["params"]["kt"]


def test_identify_json_and_column_mapping(capsys, tmp_path):
    rec = synthetic_record(TRUE, duration=6.0, seed=4)
    path = tmp_path / "other.csv"
    path.write_text("# a foreign log, angles in degrees\nTime,th,al,Vm\n" + "\n".join(
        f"{float(t)!r},{math.degrees(a)!r},{math.degrees(b)!r},{float(v)!r}"
        for t, a, b, v in zip(rec.t, rec.theta, rec.alpha, rec.voltage, strict=True)))
    rc, text, err = run(capsys, "identify", path, "--columns", "t=Time,theta=th,alpha=al,"
                        "voltage=Vm", "--units", "deg", "--preset", "qube-servo-3",
                        "--fit", "kt/Rm,tau_cr", "--json")
    assert rc == 0, err
    doc = json.loads(text)
    assert doc["fitted"] == ["kt", "tau_cr"]
    assert doc["params"]["kt"] == pytest.approx(TRUE.kt, rel=0.01)
    assert doc["uncertainty"]["kt/Rm"]["value"] == pytest.approx(TRUE.kt / TRUE.Rm, rel=0.01)


@pytest.mark.parametrize("argv, message", [
    (["identify", "missing.csv"], "cannot read"),
    (["identify", "{log}", "--fit", "Dr,nonsense"], "unknown parameter 'nonsense'"),
    (["identify", "{log}", "--columns", "t=Time"], "no column 'Time'"),
    (["identify", "{log}", "--columns", "speed=w"], "unknown key 'speed'"),
    (["identify", "{log}", "--fit", "g"], "a setting"),
    (["identify", "{log}", "--plant", "flexible"], "unknown plant"),
    (["identify", "{log}", "--horizon", "-1"], "must be > 0"),
    (["identify", "{log}", "--time", "5:1"], "T0 < T1"),
    (["simulate", "--preset-file", "{log}"], "not JSON"),
])
def test_errors_are_one_line_and_exit_2(capsys, log, argv, message):
    rc, out, err = run(capsys, *[a.replace("{log}", str(log)) for a in argv])
    assert rc == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_preset_file_loader(tmp_path):
    good = tmp_path / "p.json"
    good.write_text(json.dumps({"format": "furuta-preset/1", "base_preset": "qube-servo-3",
                                "params": {"Dr": 1e-4, "Jr": 1.4e-4}}))
    p = load_preset_file(good)
    assert (p.Dr, p.Jr, p.Rm) == (1e-4, 1.4e-4, get_preset("qube-servo-3").Rm)
    assert get_preset(f"file:{good}") == p  # travels by name, e.g. in a sweep definition
    assert read_preset_file(good)["base_preset"] == "qube-servo-3"
    for doc, message in [({"params": {}}, "not a preset file"),
                         ({"format": "furuta-preset/1", "params": {"Jx": 1}}, "unknown"),
                         ({"format": "furuta-preset/1", "params": {"Jr": -1}}, "> 0"),
                         ({"format": "furuta-preset/1", "params": {"Jr": "a"}}, "number"),
                         ({"format": "furuta-preset/1", "base_preset": "x", "params": {}},
                          "base_preset")]:
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(doc))
        with pytest.raises(ParameterError, match=message):
            load_preset_file(bad)


# ---- the recorded runs of a physical QUBE-Servo 3 ------------------------------------------------
def test_shipped_records_read_as_documented():
    free = read_record(QUBE / "qube3_pendulum_free_oscillation.csv")
    assert free.arm_held and free.has_alpha and free.counts == 2048
    assert free.rate == pytest.approx(250.0)
    step = read_record(QUBE / "qube3_step_m1V_both_angles.csv")
    assert step.has_theta and step.has_alpha and step.counts == 2048
    assert step.rate == pytest.approx(500.0) and np.all(step.voltage == -1.0)
    # the arm meets its stop at -2.3347 rad (133.8 deg) at t = 0.91 s and rebounds
    assert impacts_near(step, 0.912)
    pulse = read_record(QUBE / "qube3_pulse_endstop.csv")
    assert pulse.has_theta and not pulse.has_alpha
    assert impacts_near(pulse, 0.28)
    speed = read_record(QUBE / "qube3_step_m2V.csv", {"theta_dot": "omega"})
    assert speed.has_theta and speed.counts == 0  # an integrated speed is not a reading
    with pytest.raises(RecordError, match="no column .nothing_here."):
        read_record(QUBE / "qube3_pulse_endstop.csv", {"voltage": "nothing_here"})


def impacts_near(rec, t):
    return any(abs(x - t) < 0.02 for x in impacts(rec))


def test_free_oscillation_gives_the_pendulum_inertia(capsys):
    """The 250 Hz free swing of the QS3 pendulum (arm clamped): its period fixes
    ``Jp + Mp Lp^2 / 4`` against ``Mp Lp g / 2``.  The thin-rod value of the presets
    (3.33e-5) is 28 % high; the fit finds about 2.59e-5 kg m^2 at the encoder's noise floor
    once the pendulum encoder's zero (one count off) is fitted too."""
    rc, text, err = run(capsys, "identify", QUBE / "qube3_pendulum_free_oscillation.csv",
                        "--preset", "qube-servo-3", "--fit", "Jp,Dp,alpha_offset",
                        "--horizon", "2", "--holdout-every", "0", "--json")
    assert rc == 0, err
    doc = json.loads(text)
    assert doc["params"]["Jp"] == pytest.approx(2.59e-5, rel=0.02)
    assert doc["estimates"]["alpha_offset"] == pytest.approx(-2 * math.pi / 2048, rel=0.25)
    assert doc["fit"]["rms_residual_rad"] < 1.5 * doc["fit"]["quantization_floor_rad"]
    assert "kt" not in doc["fitted"]


def test_free_oscillation_fit_is_at_the_floor_of_the_record():
    """Held out, the pendulum model identified from the real free swing predicts as well as the
    fit with every parameter the record informs free (the floor), and better than the
    ``qube-servo-2`` preset; no model of the family reaches half the preset's error on this
    record: a part of the swing (its envelope flattens and steepens by turns) is not in the
    model, and it is common to all of them (docs/identification.md)."""
    rec = read_record(QUBE / "qube3_pendulum_free_oscillation.csv")
    base, _ = apply_fidelity(get_preset("qube-servo-3"), "realistic", tau_cp=0.0)
    qs2, _ = apply_fidelity(get_preset("qube-servo-2"), "ideal")
    err = {}
    for label, names in (("identified", ("Jp", "Dp", "alpha_offset")),
                         ("floor", (*ALL_FREE, "alpha_offset"))):
        res = identify([rec], base=base, fit=names, horizon=1.0, holdout_every=2,
                       bootstrap_draws=20, compare={"qs2": qs2})
        err[label] = res.errors["after"]["100ms"]["alpha"]
        err[f"qs2 vs {label}"] = res.errors["qs2"]["100ms"]["alpha"]
    q = 2 * math.pi / 2048 / math.sqrt(12)
    assert err["identified"] <= 1.1 * err["floor"]
    assert err["identified"] < 0.65 * err["qs2 vs identified"]
    assert 0.5 * err["qs2 vs floor"] < err["floor"]
    assert err["floor"] > 1.3 * q  # above the encoder's floor, unlike the replica's


def test_every_study_command_takes_a_preset_file(capsys, tmp_path):
    """simulate, sweep, run, robustness and reproduce share one --preset-file option: a bad
    file is refused while the command line is read (one line, exit 2)."""
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    for cmd in (["simulate"], ["sweep", "--out", str(tmp_path / "s")], ["run"],
                ["robustness"], ["reproduce"]):
        rc, out, err = run(capsys, *cmd, "--preset-file", bad)
        assert rc == 2 and "is not a preset file" in err and err.count("\n") == 1, cmd


def test_reproduction_runs_its_hardware_like_runs_on_a_preset_file(tmp_path):
    from furuta.studies.reproduce.common import HARDWARE, Context, Run

    unit = get_preset("qube-servo-3-identified").with_(tau_cp=0.0, Jr=1.3e-4)
    ctx = Context(out=tmp_path, fidelity="realistic", hardware_params=unit)
    hw = Run(controller="tecs+lqr", preset=HARDWARE, hardware=True)
    plain = Run(controller="tecs+lqr", preset="paper-undamped", hardware=False)
    params, nominal, _ = ctx.params(hw)
    assert nominal == unit
    # the file's own hardware terms survive the realistic fidelity (tau_cp would become 6.1e-6)
    assert (params.tau_cp, params.Jr) == (0.0, 1.3e-4)
    assert ctx.params(plain)[1] == get_preset("paper-undamped")  # the paper's runs unchanged


def test_past_is_the_observer_s_past_and_is_bounded(capsys, log):
    """``--past S``: the held-out predictions' state estimate uses S seconds of data (it is
    recorded in the output); below four samples or above the longest record is one line."""
    rc, text, err = run(capsys, "identify", log, "--fit", "Dp", "--bootstrap", "3",
                        "--past", "0.2", "--json")
    assert rc == 0, err
    assert json.loads(text)["fit"]["observer_past_s"] == 0.2
    for bad, words in (("1e-4", "shorter than four samples"), ("1e4", "longer than the longest")):
        rc, _, err = run(capsys, "identify", log, "--past", bad)
        assert rc == 2 and "--past" in err and words in err and len(err.splitlines()) == 1
