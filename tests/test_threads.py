"""The threads that run the compiled kernels (furuta.sim.threads) and the notice shown while a
kernel compiles (furuta._jit.first_call)."""

from __future__ import annotations

import io
import threading
import time

import numpy as np
import pytest

from furuta import Params
from furuta._compiling import first_call
from furuta.plant.dynamics import MP, plant_array, rk4_step
from furuta.sim.threads import limit_threads, num_threads, run_parts
from furuta.studies.identify.kernel import predict_all


def test_limit_threads_nests_restores_and_refuses_zero():
    default = num_threads()
    assert default >= 1
    with limit_threads(1):
        assert num_threads() == 1
        with limit_threads(5):
            assert num_threads() == 5
        assert num_threads() == 1
    assert num_threads() == default
    with pytest.raises(ValueError, match=">= 1"):
        with limit_threads(0):
            pass


def test_run_parts_keeps_the_order_and_raises_after_every_part_ended():
    assert run_parts(lambda a, b: a * b, [(i, 2) for i in range(7)]) == [2 * i for i in range(7)]
    ended = []
    release = threading.Event()

    def part(i):
        if i == 0:
            raise RuntimeError("part 0 failed")
        release.wait(10.0)  # the failing part on this thread must not leave the others behind
        ended.append(i)
        return i

    def fail_then_release(i):
        if i == 0:
            release.set()
        return part(i)

    with pytest.raises(RuntimeError, match="part 0 failed"):
        run_parts(fail_then_release, [(0,), (1,), (2,)])
    assert sorted(ended) == [1, 2]


def _windows(seed: int = 4):
    """Two parameter sets and five windows of a synthetic 300-sample record."""
    rng = np.random.default_rng(seed)
    n = 300
    volts = rng.uniform(-3.0, 3.0, n)
    hold = np.full(n, 0.002)
    p = plant_array(Params())
    plants = np.stack([p, p])[:, None, :].copy()
    plants[1, 0, MP] *= 1.05  # the second set has a heavier pendulum
    start = np.array([5, 40, 90, 150, 230], dtype=np.int64)
    length = np.array([20, 35, 50, 10, 60], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(length)[:-1]]).astype(np.int64)
    x0 = rng.uniform(-0.3, 0.3, (5, 4))
    args = (plants, np.zeros(2), np.array([1, 2], dtype=np.int64), np.zeros(5, dtype=np.int64),
            x0, start, length, np.zeros(5, dtype=np.int64), offset, volts, hold)
    return args, int(length.sum())


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_identification_predictions_are_the_rk4_steps_for_any_number_of_threads(threads):
    args, total = _windows()
    plants, _, subs, _, x0, start, length, _, offset, volts, hold = args
    out = np.zeros((2, total, 2))
    with limit_threads(threads):
        predict_all(*args, out)
    # window 2 of set 1, stepped here with the model's RK4 step (no delay: the logged voltage of
    # each sample is held over its interval)
    s, w = 1, 2
    p = tuple(plants[s, 0])
    th, al, thd, ald = x0[w]
    for j in range(length[w] - 1):
        k = start[w] + j
        for _ in range(subs[s]):
            th, al, thd, ald = rk4_step.py_func(th, al, thd, ald, volts[k], hold[k] / subs[s], p)
        assert out[s, offset[w] + j + 1, 0] == pytest.approx(th, rel=1e-12, abs=1e-12)
        assert out[s, offset[w] + j + 1, 1] == pytest.approx(al, rel=1e-12, abs=1e-12)
    ref = np.zeros_like(out)
    with limit_threads(1):
        predict_all(*args, ref)
    assert np.array_equal(out, ref)  # bit for bit, whatever the split


def test_first_call_announces_a_long_first_call_and_its_duration():
    class Stream(io.StringIO):
        def __init__(self):
            super().__init__()
            self.announced = threading.Event()

        def write(self, text):
            n = super().write(text)
            self.announced.set()
            return n

    out = Stream()
    with first_call("the batch kernel", stream=out, after_s=0.0):
        assert out.announced.wait(10.0)  # the notice arrives while the call still runs
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("furuta: compiling the batch kernel, once per machine, about ")
    assert lines[1].startswith("furuta: compiled the batch kernel in ")
    failed = Stream()
    with pytest.raises(RuntimeError):
        with first_call("the batch kernel", stream=failed, after_s=0.0):
            assert failed.announced.wait(10.0)
            raise RuntimeError("the compilation failed")
    assert len(failed.getvalue().splitlines()) == 1  # no "compiled" line after a failure


def test_first_call_is_silent_when_quick_or_when_nobody_asked():
    out = io.StringIO()
    with first_call("the batch kernel", stream=out, after_s=3600.0):
        pass
    assert out.getvalue() == ""
    with first_call("the batch kernel", after_s=0.0):  # no stream set: nothing to write to
        pass

    class Compiled:  # a dispatcher with a compiled signature in this process: no first call
        signatures = ["(float64,)"]

    with first_call("the batch kernel", kernel=Compiled(), stream=out, after_s=0.0):
        time.sleep(0.05)  # long enough for the timer, were it started
    assert out.getvalue() == ""
