r"""The closed loop, one sample at a time: sample, compute, hold, integrate.

At each sample ``t_k`` the sensors read the true state (:func:`furuta.sim.sensors.sense`), the
controller computes a voltage (:func:`furuta.control.supervisor.supervise`), the command passes
the delay line and the amplifier (saturation and dead band), and the plant is integrated over
the hold interval with fixed-step RK4 (``substeps`` steps per sample).

:func:`sample_control` is the discrete part of one sample and :func:`closed_loop_sample` the
whole sample; the compiled single run (:func:`run_kernel`), the readable Python loop
(:mod:`furuta.sim.single`), the batch lanes (:mod:`furuta.sim.batch`) and the one-sample
stepper (:mod:`furuta.sim.stepper`) all call them, so their results are bit-for-bit the same.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from furuta._jit import JIT, JIT_INLINE, JIT_INLINE_NORC
from furuta.control.supervisor import C_CATCH, C_MODEL, N_CTRL, initial_cstate, supervise
from furuta.plant.dynamics import N_PLANT, amplifier, rk4_step
from furuta.sim.metrics import check_divergence, metrics_init, metrics_update
from furuta.sim.sensors import (
    FILTER0,
    N_SENS,
    N_SSTATE,
    S_DELAY,
    delay_command,
    period_next,
    sense,
)


@njit(**JIT_INLINE_NORC)
def actuate(v_cmd, k, s, ring, plant):
    """Delay line (only when configured) and amplifier: the voltage applied from sample ``k``."""
    if s[S_DELAY] > 0.0:
        v_cmd = delay_command(v_cmd, s, ring, k)
    return amplifier(v_cmd, plant)


@njit(**JIT_INLINE)
def integrate(x, v, h, substeps, plant):
    """Hold ``v`` for ``h`` seconds: ``substeps`` RK4 steps from the state tuple ``x``."""
    hs = h / substeps
    th, al, thd, ald = x
    for _ in range(substeps):
        th, al, thd, ald = rk4_step(th, al, thd, ald, v, hs, plant)
    return th, al, thd, ald


@njit(**JIT_INLINE_NORC)
def sample_act(k, n, t, x, y, cstate, state, plant, c, pm, tab, s, T, ring, met):
    """The second half of sample ``k`` of ``n`` at time ``t``, from the measurement ``y``:
    control (:func:`~furuta.control.supervisor.supervise`), hold length, delay and amplifier,
    metrics.  Returns ``(cstate, state, v, h, mode)``."""
    v_cmd, mode, cstate = supervise(c, pm, cstate, t, y, tab)
    h = 0.0
    if k < n:
        h, state = period_next(T, s, state)
    v = actuate(v_cmd, k, s, ring, plant)
    metrics_update(met, t, x, v, mode, h)
    return cstate, state, v, h, mode


@njit(**JIT_INLINE_NORC)
def sample_control(k, n, t, x, filt, cstate, state, plant, c, pm, tab, s, T, ring, met):
    """The discrete part of sample ``k`` of ``n`` at time ``t``: measure
    (:func:`~furuta.sim.sensors.sense`), then :func:`sample_act` (control, hold length, delay
    and amplifier, metrics).  ``cstate`` is the controller's state (the supervisor's and its
    law's), ``tab`` the law's read-only table.  Returns ``(filt, cstate, state, v, h, mode)``:
    the new filter, controller and generator states, the applied voltage, the hold length (0 at
    the final sample) and the mode.  A runner of a Python controller calls the two halves with
    the controller between them (:mod:`furuta.control.external`)."""
    y, filt, state = sense(x, s, filt, state, T)
    cstate, state, v, h, mode = sample_act(k, n, t, x, y, cstate, state, plant, c, pm, tab, s,
                                           T, ring, met)
    return filt, cstate, state, v, h, mode


@njit(**JIT_INLINE_NORC)
def closed_loop_sample(k, n, t, x, filt, cstate, state, plant, c, pm, tab, s, T, ring, met,
                       substeps):
    """Everything that happens at sample ``k`` of ``n`` of one run, at time ``t``.

    :func:`sample_control` (measure, control, hold length, delay, amplifier, metrics), then --
    except at the final sample ``k == n`` -- integrate the hold interval (:func:`integrate`)
    and check for divergence.  Returns the new ``(t, x, filt, cstate, state)``, the applied
    voltage and mode of this sample, and whether the run goes on.
    """
    filt, cstate, state, v, h, mode = sample_control(k, n, t, x, filt, cstate, state, plant, c,
                                                     pm, tab, s, T, ring, met)
    if k == n:
        return t, x, filt, cstate, state, v, mode, False
    x_new = integrate(x, v, h, substeps, plant)
    t += h
    return t, x_new, filt, cstate, state, v, mode, check_divergence(x_new, t, met)


@njit(**JIT)
def run_kernel(x0, plant_arr, c_arr, tab, s_arr, T, n, substeps, rng, record, out_t, out_x,
               out_v, out_mode, met):
    """The whole closed loop in compiled code: ``n`` hold intervals plus the final sample.
    ``tab`` is the controller's read-only table (:meth:`furuta.Supervisor.table`).

    With ``record`` the trajectory is written to ``out_*`` (length ``n + 1``); otherwise only the
    metrics ``met`` are kept.  Returns the number of recorded samples.

    The state travels as tuples and scalars and the read-only configuration as tuples: values
    in registers, no array reference counting in the hot loop.  The readable loop
    (:func:`_run_python`) runs the same :func:`closed_loop_sample`; the batch kernel
    (:func:`furuta.sim.batch.run_lanes`) its two parts, :func:`sample_control` and the RK4 step.
    """
    plant = to_fixed_tuple(plant_arr, N_PLANT)
    c = to_fixed_tuple(c_arr, N_CTRL)
    s = to_fixed_tuple(s_arr, N_SENS)
    pm = c[C_MODEL:]
    x = (x0[0], x0[1], x0[2], x0[3])
    filt = FILTER0
    cstate = initial_cstate(c)
    state = rng[0]
    ring = np.zeros(N_SSTATE)
    metrics_init(met, c[C_CATCH])
    t = 0.0
    for k in range(n + 1):
        if record:
            out_t[k] = t
            out_x[k, 0], out_x[k, 1], out_x[k, 2], out_x[k, 3] = x
        t, x, filt, cstate, state, v, mode, going = closed_loop_sample(
            k, n, t, x, filt, cstate, state, plant, c, pm, tab, s, T, ring, met, substeps)
        if record:
            out_v[k] = v
            out_mode[k] = mode
        if not going:
            rng[0] = state
            if k == n:
                return n + 1
            if record:  # diverged: keep the offending state
                out_t[k + 1] = t
                out_x[k + 1, 0], out_x[k + 1, 1], out_x[k + 1, 2], out_x[k + 1, 3] = x
                out_v[k + 1] = np.nan
                out_mode[k + 1] = mode
            return k + 2
    return n + 1


