"""A Python controller in the robustness study (furuta.studies.robustness.policy): the same
supervisor, stop and metrics as the batch rows."""

from __future__ import annotations

import numpy as np
import pytest

from furuta.control.external import Held, hold_samples
from furuta.control.gains import ControllerError
from furuta.control.supervisor import C_CATCH, CSTATE0, control_step
from furuta.plant.params import get_preset
from furuta.plant.uncertainty.v1 import NOMINAL_PRESET
from furuta.sim.metrics import (
    M_CAUGHT,
    M_LAST_BAD,
    M_MAX_TH,
    M_PEAK_V,
    M_STATUS,
    M_SUM_V2,
    M_SWINGS,
    M_T_END,
    STATUS_ARM_LIMIT,
)
from furuta.studies.robustness import sample_uncertainty, study_controllers, summarize
from furuta.studies.robustness.policy import (
    policy_study,
    run_policy,
    study_sensors,
    supervised,
)
from furuta.studies.robustness.study import run_controller


class SupervisorPolicy:
    """A compiled study controller called from Python: the same voltages as the batch engine."""

    def __init__(self, packed: np.ndarray):
        self.c = packed
        self.reset()

    def reset(self) -> None:
        self.cs = np.array(CSTATE0)

    def __call__(self, t: float, y: np.ndarray) -> float:
        return control_step(self.c, self.cs, t, np.asarray(y, dtype=float))[0]


def _packed(label: str) -> np.ndarray:
    return next(s for s in study_controllers() if s.label == label).pack()


def test_python_copy_of_a_compiled_controller_gives_the_batch_metrics():
    # 4 samples (two at 500 Hz, two at 1 kHz; 3 successes, 1 not caught in 8 s), both plant
    # structures, the study's realistic sensors (quantization, filters)
    samples = sample_uncertainty(4, seed=3)
    sensors = study_sensors()
    c = _packed("TECS robust (strong)")
    for kind in ("paper", "rigid"):
        ref = run_controller(c, samples, samples.plants(kind), sensors, t_final=8.0)
        # the catch time counts from the controller's own catch region (0.4 rad here)
        got = run_policy(SupervisorPolicy(c), samples, kind, sensors, t_final=8.0,
                         catch=c[C_CATCH])
        for col in (M_CAUGHT, M_LAST_BAD, M_MAX_TH, M_PEAK_V, M_STATUS, M_T_END, M_SWINGS):
            np.testing.assert_array_equal(got[:, col], ref[:, col], err_msg=f"{kind} {col}")
        np.testing.assert_allclose(got[:, M_SUM_V2], ref[:, M_SUM_V2], rtol=1e-9)
        a, b = summarize(got), summarize(ref)
        assert a["successes"] == b["successes"] and a["modes"] == b["modes"]
        assert a["swing_up_time"] == b["swing_up_time"]
        assert a["peak_voltage"] == b["peak_voltage"]
        assert a["energy_v2"]["median"] == pytest.approx(b["energy_v2"]["median"], rel=1e-9)
        assert b["successes"] == 3  # the comparison covers successes and a failure


def test_a_policy_that_does_nothing_fails_every_sample():
    rows, met = policy_study(lambda t, y: 0.0, "zero", n_samples=2, seed=0, plants=("paper",),
                             t_final=4.0, progress=False)
    (row,) = rows
    assert row["successes"] == 0 and row["modes"]["not_caught"] == 2
    assert row["controller"] == "python" and row["plant"] == "paper"
    assert row["peak_voltage"]["median"] is None  # no successful run
    assert np.all(met["paper"][:, M_PEAK_V] == 0.0)


def test_control_rate_holds_the_action_between_calls():
    calls = []

    class Policy:
        rate = 100.0

        def step(self, t, y):
            calls.append(t)
            return float(len(calls))  # 1 V, 2 V, ... at each call

    held = Held(Policy(), 1000.0)
    v = [held(k * 1e-3, np.zeros(4)) for k in range(25)]
    assert calls == pytest.approx([0.0, 0.01, 0.02])
    assert v == [1.0] * 10 + [2.0] * 10 + [3.0] * 5
    assert hold_samples(500.0, 100.0) == 5 and hold_samples(1000.0, None) == 1


def test_the_supervisors_safety_stop_latches_and_counts_as_arm_limit():
    calls = []

    def push(t, y):
        calls.append(t)
        return 5.0

    # a constant 5 V spins the arm into the 135 deg limit: 0 V latched by the supervisor, the
    # controller no longer called, and the run an arm-limit failure
    rows, met = policy_study(push, "5 V", n_samples=1, plants=("paper",), t_final=3.0,
                             progress=False)
    assert rows[0]["modes"]["arm_limit"] == 1
    assert met["paper"][0, M_STATUS] == STATUS_ARM_LIMIT
    assert 0 < len(calls) < 3.0 * 500  # called until the stop only (500 Hz or 1 kHz loop)


def test_with_lqr_the_supervisor_hands_over_as_for_a_compiled_law():
    # a swing-up written in Python that is a compiled law's copy, with the LQR after the catch:
    # the same runs as the batch row of that law + LQR, hand-over and balance included
    samples = sample_uncertainty(3, seed=2)
    sensors = study_sensors()
    nominal = get_preset(NOMINAL_PRESET)
    sc = next(s for s in study_controllers() if s.label == "TECS energy")
    ref = run_controller(sc.pack(nominal), samples, samples.plants("paper"), sensors,
                         t_final=6.0)
    copy = SupervisorPolicy(sc.pack(nominal))
    got = run_policy(supervised(copy, nominal, lqr=True), samples, "paper", sensors,
                     t_final=6.0)
    for col in (M_CAUGHT, M_LAST_BAD, M_STATUS, M_MAX_TH):
        np.testing.assert_array_equal(got[:, col], ref[:, col])
    assert summarize(ref)["successes"] == 3


@pytest.mark.parametrize("kwargs, message", [
    ({"control_rate": 300.0}, "does not divide"),
    ({"control_rate": -1.0}, "control rate must be a positive number"),
    ({"n_samples": 0}, "n_samples must be a positive integer"),
    ({"plants": ("flat",)}, "plants must be"),
    ({"uncertainty": "v9"}, "unknown uncertainty set"),
])
def test_bad_inputs_are_one_line_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as exc:
        policy_study(lambda t, y: 0.0, "x", **{"n_samples": 2, **kwargs}, progress=False)
    assert "\n" not in str(exc.value)


def test_a_non_callable_or_a_nan_policy_is_refused():
    with pytest.raises(TypeError, match="callable"):
        policy_study(3.0, "x", n_samples=1, progress=False)
    with pytest.raises(ControllerError, match=r"returned nan V at t = 0\.0000 s"):
        policy_study(lambda t, y: float("nan"), "x", n_samples=1, plants=("paper",),
                     progress=False)
