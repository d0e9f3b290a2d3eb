"""``furuta identify`` on synthetic records with known parameters (issue 13).

The records come from the project's ``realistic`` fidelity (rotor inertia, Coulomb friction on
both joints, the cable spring; 2048-count encoders) driven open loop by a gated multisine with
arm centring (:mod:`furuta.studies.identify.synthetic`).  The fit starts 10-30 % away from the
truth and must come back: within a few percent where the record excites the parameter well, and
within its reported uncertainty everywhere (a coverage check over seeds).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from furuta.plant.params import get_preset
from furuta.sim.fidelity import apply_fidelity
from furuta.studies.identify import identify, synthetic_record
from furuta.studies.identify.data import Record, contact_mask, impacts
from furuta.studies.identify.windows import Data, build_windows

TRUE, _ = apply_fidelity(get_preset("qube-servo-3"), "realistic")
TRUE = TRUE.with_(Dp=1e-5, tau_cp=6e-6)
START = TRUE.with_(Dr=TRUE.Dr * 1.3, Dp=TRUE.Dp * 0.7, tau_cr=TRUE.tau_cr * 0.8,
                   tau_cp=TRUE.tau_cp * 1.3, kt=TRUE.kt * 1.1)
#: the fit sees the arm's damping only as B_arm = Dr + kt km / Rm (the back-EMF adds to it)
B_ARM = TRUE.Dr + TRUE.kt * TRUE.km / TRUE.Rm
Q_FLOOR = 2 * math.pi / 2048 / math.sqrt(12)


def truth(name: str) -> float:
    return {"B_arm": B_ARM, "delay": 0.0}.get(name) if name in ("B_arm", "delay") \
        else getattr(TRUE, name)


@pytest.fixture(scope="module")
def well_excited():
    rec = synthetic_record(TRUE, duration=30.0, seed=1)
    return identify([rec], base=START, seed=0)


def test_recovers_well_excited_parameters_within_a_few_percent(well_excited):
    res = well_excited
    assert set(res.fitted) - {"delay"} == {"B_arm", "Dp", "tau_cr", "tau_cp", "kt"}
    for name, tol in (("B_arm", 0.01), ("tau_cr", 0.01), ("kt", 0.01), ("Dp", 0.05)):
        assert res.values[name] == pytest.approx(truth(name), rel=tol), name
    # the pendulum's dry friction (6e-6 N m against a gravity torque of 1.5e-2 N m/rad) is
    # the least excited: within 15 % here, and within its uncertainty (next test)
    assert res.values["tau_cp"] == pytest.approx(TRUE.tau_cp, rel=0.15)
    # km is held (angle data cannot split B_arm), and Dr follows from B_arm
    assert res.values["km"] == START.km
    assert res.values["Dr"] == pytest.approx(res.values["B_arm"] - res.values["kt"] * START.km
                                             / TRUE.Rm)
    assert any("B_arm" in w and "km" in w for w in res.warnings)


def test_residual_and_held_out_errors_reach_the_quantization_floor(well_excited):
    res = well_excited
    assert res.fit_info["rms_residual_rad"] < 1.1 * Q_FLOOR
    before, after = res.errors["before"], res.errors["after"]
    for lead in ("40ms", "100ms", "200ms"):
        for ang in ("theta", "alpha"):
            assert after[lead][ang] < 2.0 * Q_FLOOR, (lead, ang)
    # the 10-30 % wrong start predicts 200 ms ahead an order of magnitude worse
    assert before["200ms"]["theta"] > 10 * after["200ms"]["theta"]


def test_no_input_delay_is_reported_as_none(well_excited):
    res = well_excited
    # dropped after the first round, or kept and found negligible
    assert res.values["delay"] < 1e-4
    assert any("none detected" in w or "no delay detectable" in w for w in res.warnings)


def test_coverage_of_the_reported_uncertainty_over_seeds():
    z = []
    for seed in (10, 11, 12, 13):
        res = identify([synthetic_record(TRUE, duration=15.0, seed=seed)], base=START,
                       seed=seed)
        z += [(res.values[n] - truth(n)) / res.sd[n] for n in res.fitted]
    z = np.abs(np.array(z))
    # a standard normal is within 2 sigma 95 % of the time: 20 estimates, allow 2 outside,
    # none beyond 3.5 sigma (an uncertainty 2x too small would put several there)
    assert len(z) == 20
    assert np.sum(z > 2.0) <= 2
    assert np.all(z < 3.5)


def test_input_delay_is_found():
    rec = synthetic_record(TRUE, duration=20.0, seed=6, delay=2)  # 2 samples = 4 ms
    res = identify([rec], base=START)
    assert res.values["delay"] == pytest.approx(0.004, abs=3 * res.sd["delay"] + 1e-4)
    assert any("the data show one" in w for w in res.warnings)
    assert res.values["kt"] == pytest.approx(TRUE.kt, rel=0.01)


def test_end_stop_contact_is_found_and_left_out():
    rec = synthetic_record(TRUE, duration=20.0, seed=5, stop=0.8)
    zone = 0.75
    assert np.sum(np.abs(rec.theta) > zone) > 50  # the arm did hit its stops
    assert impacts(rec, zone)
    data = Data.of([rec])
    fit, ev = build_windows(data, 0.5, zone, 5, (False,))
    bad = contact_mask(rec, zone)
    for w in (fit, ev):
        for s, n in zip(w.start, w.length, strict=True):
            assert not bad[s:s + n].any()
    good = identify([rec], base=START, stop_zone=zone)
    blind = identify([rec], base=START, stop_zone=10.0)  # nothing left out
    for name in ("B_arm", "tau_cr", "kt"):
        assert good.values[name] == pytest.approx(truth(name), rel=0.02), name
    # the impacts, which the model does not have, spoil a fit that keeps them
    assert abs(blind.values["tau_cr"] / TRUE.tau_cr - 1) > 0.2
    assert blind.fit_info["rms_residual_rad"] > 10 * good.fit_info["rms_residual_rad"]


def test_arm_held_record_fits_the_pendulum_and_knows_the_motor_is_invisible():
    held = TRUE.with_(Jr=1e3)  # a clamped arm
    swing = synthetic_record(held, duration=10.0, amplitude=0.0, center=0.0, seed=3,
                             x0=(0.0, 0.3, 0.0, 0.0))
    rec = Record(name="held", t=swing.t, theta=np.full(swing.samples, np.nan),
                 alpha=swing.alpha, voltage=np.zeros(swing.samples), arm_held=True,
                 counts=2048)
    start = START.with_(Jp=TRUE.Jp * 1.2, tau_cp=TRUE.tau_cp)
    res = identify([rec], base=start, fit=("Jp", "Dp", "tau_cr", "kt"), horizon=2.0,
                   holdout_every=0)
    assert set(res.held) == {"tau_cr", "kt"}  # the arm and the motor do not show
    assert res.values["Jp"] == pytest.approx(TRUE.Jp, rel=0.005)
    assert res.values["Dp"] == pytest.approx(TRUE.Dp, rel=0.2)


def test_evaluation_windows_start_every_stride_and_keep_out_of_the_fit():
    """Held-out predictions start every ``stride`` seconds (overlapping windows: every
    prediction point of a held-out block is used), each after ``past`` seconds of data; what
    they predict is never inside a fit window."""
    t = np.arange(0.0, 10.0, 0.002)
    rec = Record(name="sine", t=t, theta=0.3 * np.sin(2.0 * t), alpha=0.05 * np.sin(11.0 * t),
                 voltage=np.zeros(t.size))
    data = Data.of([rec])
    fit, ev = build_windows(data, 0.5, 2.0, 5, (False,), past=0.1, stride=0.04)
    _, back_to_back = build_windows(data, 0.5, 2.0, 5, (False,), past=0.1, stride=0.2)
    _, long_past = build_windows(data, 0.5, 2.0, 5, (False,), past=0.3, stride=0.04)
    point = ev.start + ev.past
    assert np.all(ev.past == 50) and np.all(long_past.past == 150)
    assert np.all(ev.length - ev.past == 101)  # 0.2 s of prediction after the past
    steps = np.diff(t[point])
    assert np.allclose(steps[steps < 0.3], 0.04)  # inside a block; blocks are 2.5 s apart
    assert len(ev) == 4 * len(back_to_back) == 32  # 8 instead of 2 per held-out 0.5 s block
    fitted = np.zeros(t.size, dtype=bool)
    for s, n in zip(fit.start, fit.length, strict=True):
        fitted[s:s + n] = True
    for p, s, n in zip(point, ev.start, ev.length, strict=True):
        assert not fitted[p + 1:s + n].any()


def test_a_replica_of_the_recorded_pendulum_swing_is_predicted_at_the_quantization_floor():
    """The QS3 free swing of ``tests/data/qube`` (arm held, 8.4 s at 250 Hz, 3.5 deg falling
    to 2.3 deg) made again by the model from its identified values: the fit recovers them, and
    held out the model predicts 100 ms ahead at the encoder's floor, under half the error of the
    ``qube-servo-2`` preset (whose thin-rod Jp is 29 % high).  On the real record the same fit
    stays above that floor (tests/test_identify_cli.py)."""
    unit = TRUE.with_(Jp=2.575e-5, Dp=1.45e-5, tau_cp=0.0)
    swing = synthetic_record(unit.with_(Jr=1e3), duration=8.356, rate=250.0, amplitude=0.0,
                             center=0.0, x0=(0.0, 0.0193, 0.0, 0.652))
    rec = Record(name="replica", t=swing.t, theta=np.full(swing.samples, np.nan),
                 alpha=swing.alpha, voltage=np.zeros(swing.samples), arm_held=True,
                 counts=2048)
    qs2, _ = apply_fidelity(get_preset("qube-servo-2"), "ideal")
    res = identify([rec], base=TRUE.with_(tau_cp=0.0), fit=("Jp", "Dp", "alpha_offset"),
                   horizon=1.0, holdout_every=2, bootstrap_draws=20, compare={"qs2": qs2})
    assert res.values["Jp"] == pytest.approx(unit.Jp, rel=0.005)
    assert res.values["Dp"] == pytest.approx(unit.Dp, rel=0.1)
    assert res.fit_info["rms_residual_rad"] < 1.02 * Q_FLOOR
    after, preset = res.errors["after"]["100ms"]["alpha"], res.errors["qs2"]["100ms"]["alpha"]
    assert after < 1.15 * Q_FLOOR
    assert after < 0.5 * preset
