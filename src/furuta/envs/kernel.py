r"""The one compiled kernel behind every environment: lanes of the closed loop, one env step each.

An environment step is one sample of the project's closed loop with the policy in place of the
controller.  For each lane the kernel runs, in the order of :func:`furuta.sim.loop.sample_control`
and :func:`furuta.sim.loop.closed_loop_sample`:

1. the hold length (:func:`~furuta.sim.sensors.period_next`, jitter if the chain has any), the
   delay line and the amplifier (:func:`~furuta.sim.loop.actuate`) on the action scaled to volts,
   and the run's metrics (:func:`~furuta.sim.metrics.metrics_update`);
2. the hold interval, ``substeps`` steps of :func:`~furuta.plant.dynamics.rk4_step`: lanes
   without Coulomb friction :data:`CHUNK` at a time in one loop without branches, which the
   compiler turns into SIMD instructions (as :func:`furuta.sim.batch.run_lanes` does), a single
   lane or lanes with Coulomb friction (whose ``tanh`` does not vectorize) one after the other;
3. the divergence check (:func:`~furuta.sim.metrics.check_divergence`), the sensors
   (:func:`~furuta.sim.sensors.sense`) and from the measurement the observation, the reward and
   the episode's end.

A single environment is one lane of the same kernel, so lane ``i`` of a vector environment is
bit-for-bit the single environment with the same seed, whatever the number of lanes and threads
(``tests/test_envs_vector.py``).  The kernel releases the interpreter lock, so a vector
environment runs its groups of lanes in parallel Python threads (:mod:`furuta.envs.lanes`)
without a second, parallel compiled function.

The lanes' values live in four blocks, each value in one of them: the plants, one column per
lane (``(N_PLANT, n)``, read in place by the SIMD loop); what a lane keeps for its sensors, noise,
delay line and metrics, one row per lane (:data:`LANE`, read by the per-lane code in memory
order); what the caller and the kernel exchange, one row per slot and one column per lane
(:data:`IO`), the true state included; and the observations, one ``float32`` row per lane
(``(n, 6)``), which is Gymnasium's layout: the caller returns a copy of it, with no transposing
or conversion.

Each lane has a mode: ``SKIP`` (untouched), ``STEP`` (the above), ``RESET`` (the state was
written by the caller: start the filters, the delay line and the metrics, then observe),
``DRAW`` (a reset from the five raw draws of a PCG64 generator that the caller wrote, numpy's
``random(4)`` then ``random_raw()``: the start, uniform in the configuration's box, and the
seed of the noise, made here as :func:`furuta.envs.config.draw_lanes` makes them) and
``MEASURE`` (the state holds angles measured on a QUBE: observe, reward and end only;
:mod:`furuta.envs.hardware`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from furuta._jit import JIT, JIT_INLINE, JIT_INLINE_NORC, JIT_LEAF, JIT_NORC, prefer_wide_vectors
from furuta.control.supervisor import MODE_BALANCE, MODE_STOPPED, MODE_SWING
from furuta.layout import Layout
from furuta.plant.dynamics import N_PLANT, TAU_CP, TAU_CR, rk4_step, sincos, wrap
from furuta.plant.energy import pendulum_energy
from furuta.sim._tuples import column_tuple_with
from furuta.sim.loop import actuate
from furuta.sim.metrics import M_CAUGHT, N_MET, check_divergence, metrics_init, metrics_update
from furuta.sim.sensors import N_SENS, N_SSTATE, period_next, seed_rng, sense

#: what a lane keeps for itself, one row of the lanes' array per lane (a lane's slots are
#: contiguous, so the per-lane parts of a step read memory in order): its sensor filter and
#: last measurement, its noise generator (uint64 bits), its delay line, its metrics, and the
#: five raw 64-bit draws of its last reset in ``DRAW`` mode (uint64 bits)
LANE = Layout("env-lane", [("filter", 5), ("y", 4), "rng", ("ring", N_SSTATE),
                           ("metrics", N_MET), ("draws", 5)])
N_LANE = LANE.size
_L = LANE.at
L_F, L_Y, L_RNG, L_RING, L_MET, L_DRAWS = (_L.filter, _L.y, _L.rng, _L.ring, _L.metrics,
                                           _L.draws)

#: what the caller exchanges with the kernel, one row per slot and one column per lane (each row
#: is one contiguous array for the caller): the mode and the action it asks for; the reward, the
#: lane's time, applied voltage, pendulum energy and sample count (contiguous: a step returns
#: one copy of these five rows), the ends, the hold length, whether the pendulum is within the
#: catch angle of upright (1.0) and the first time it was (NaN if not yet); and the true state
#: (theta, alpha, theta', alpha'), written by the caller at a reset (the start) and in MEASURE
#: mode (the angles), advanced by the kernel
IO = Layout("env-io", ["mode", "action", "reward", "t", "v", "energy", "k", "terminated",
                       "truncated", "h", "upright", "caught_at", "theta", "alpha",
                       "theta_dot", "alpha_dot"])
N_IO = IO.size
_IO = IO.at
IO_MODE, IO_ACT, IO_REW, IO_TERM, IO_TRUNC, IO_T, IO_K, IO_V, IO_H, IO_E = (
    _IO.mode, _IO.action, _IO.reward, _IO.terminated, _IO.truncated, _IO.t, _IO.k, _IO.v,
    _IO.h, _IO.energy)
IO_UP, IO_CAUGHT = _IO.upright, _IO.caught_at
IO_TH, IO_AL, IO_TD, IO_AD = _IO.theta, _IO.alpha, _IO.theta_dot, _IO.alpha_dot

#: the environment's configuration, shared by its lanes
CFG = Layout("env-config", [("sensors", N_SENS), "period", "substeps", "n_steps", "v_max",
                            "arm_limit", "fall_limit", "catch", "reward", ("weights", 5),
                            "theta_dot_max", "alpha_dot_max", ("init_low", 4),
                            ("init_high", 4)])
N_CFG = CFG.size
_C = CFG.at

#: lane modes (a lane reset in ``RESET`` or ``DRAW`` mode is left in ``STEP`` mode)
SKIP, STEP, RESET, MEASURE, DRAW = 0, 1, 2, 3, 4
#: ``2**-53``: a raw 64-bit draw's top 53 bits times this are numpy's double in [0, 1)
DOUBLE_UNIT = 1.0 / 9007199254740992.0
#: reward codes (:data:`furuta.envs.config.REWARDS` names them)
R_HEIGHT, R_EXP_QUADRATIC, R_GYM_BRT = 0, 1, 2
#: lanes integrated together by the SIMD loop: their states fit in the first-level cache for
#: all the substeps of a hold
CHUNK = 64
#: rows of the scratch block of :func:`integrate_lanes`: the state, the voltage and the step
N_SCRATCH = 6


def scratch() -> np.ndarray:
    """A scratch block for :func:`env_lanes` (one per thread that runs it)."""
    return np.zeros((N_SCRATCH, CHUNK))


@njit(**JIT_INLINE_NORC)
def simd_plant(P, j):
    """Plant of lane ``j`` as a tuple from the block ``P`` (one column per lane), its Coulomb
    levels the constant 0.0: the model's friction branch is removed at compile time and the lane
    loop vectorizes (the values are those of the plant, which has no Coulomb friction)."""
    return column_tuple_with(P, j, N_PLANT, TAU_CR, 0.0, TAU_CP, 0.0)


@njit(**JIT_INLINE_NORC)
def lane_plant(P, j):
    """Plant of lane ``j`` as a tuple from the block ``P``, every entry as stored."""
    return column_tuple_with(P, j, N_PLANT, TAU_CR, P[TAU_CR, j], TAU_CP, P[TAU_CP, j])


@njit(**JIT_INLINE_NORC)
def lane_state(io, j):
    return io[IO_TH, j], io[IO_AL, j], io[IO_TD, j], io[IO_AD, j]


@njit(**JIT_INLINE)
def upright_mode(alpha, catch):
    """The supervisor's name for where the pendulum is: balance within ``catch`` of upright."""
    return MODE_BALANCE if abs(wrap(alpha - np.pi)) < catch else MODE_SWING


@njit(**JIT_INLINE_NORC)
def reward_of(y, cos_alpha, v, cfg):
    """The reward of a step that ended in measurement ``y`` (``cos_alpha = cos y[1]``) with
    ``v`` volts applied (docs/envs.md#reward)."""
    w = _C.weights
    err = wrap(y[1] - np.pi)
    code = cfg[_C.reward]
    if code == R_HEIGHT:
        lim = cfg[_C.arm_limit] if cfg[_C.arm_limit] > 0.0 else np.pi
        arm = min((y[0] / lim) ** 2, 1.0)
        u = min((v / cfg[_C.v_max]) ** 2, 1.0)
        return (cfg[w] * 0.5 * (1.0 - cos_alpha) + cfg[w + 1] * (1.0 - arm)
                + cfg[w + 2] * (1.0 - u))
    if code == R_EXP_QUADRATIC:
        return np.exp(-(cfg[w] * y[0] ** 2 + cfg[w + 1] * err ** 2 + cfg[w + 2] * y[2] ** 2
                        + cfg[w + 3] * y[3] ** 2 + cfg[w + 4] * v ** 2))
    return max(0.0, 1.0 - (cfg[w] * abs(err) + cfg[w + 1] * abs(y[0])) / np.pi)


@njit(**JIT_INLINE_NORC)
def integrate_lanes(lo, hi, P, io, sub, S):
    """The hold interval of the stepping lanes among ``lo .. hi - 1`` (none with Coulomb
    friction), :data:`CHUNK` lanes at a time.  A chunk's states are copied to the scratch
    block ``S`` (``(N_SCRATCH, CHUNK)``, the caller's), so the loop over its lanes has no
    branches and no calls and compiles to SIMD instructions (as many 4-wide multiplications as
    when the block was allocated here); the plants are read in place.  A lane that does not
    step integrates in the scratch block too, but its state is not written back.

    The loop uses the CPU's widest vectors (:func:`furuta._jit.prefer_wide_vectors`).  It is
    set here, not in the caller: numba optimizes (and vectorizes) each compiled function on its
    own before inlining it into its callers."""
    prefer_wide_vectors()
    TH, AL, TD, AD, V, HS = S[0], S[1], S[2], S[3], S[4], S[5]
    for c0 in range(lo, hi, CHUNK):
        c = min(CHUNK, hi - c0)
        stepping = False
        for i in range(c):
            j = c0 + i
            TH[i], AL[i], TD[i], AD[i] = lane_state(io, j)
            V[i], HS[i] = io[IO_V, j], io[IO_H, j] / sub
            stepping = stepping or io[IO_MODE, j] == STEP
        if not stepping:
            continue
        for _ in range(sub):
            for i in range(c):
                TH[i], AL[i], TD[i], AD[i] = rk4_step(TH[i], AL[i], TD[i], AD[i], V[i], HS[i],
                                                      simd_plant(P, c0 + i))
        for i in range(c):
            j = c0 + i
            if io[IO_MODE, j] == STEP:
                io[IO_TH, j], io[IO_AL, j], io[IO_TD, j], io[IO_AD, j] = TH[i], AL[i], TD[i], AD[i]


@njit(**JIT_LEAF)
def box_point(low, high, u):
    """The point of the box ``[low, high)`` at fraction ``u`` of the way (``u`` uniform in
    [0, 1) gives a uniform start): scalars here, arrays in
    :func:`furuta.envs.config.draw_lanes` (through ``.py_func``, the same operations)."""
    return low + (high - low) * u


@njit(**JIT_NORC, nogil=True)
def env_lanes(lo, hi, P, L, cfg, io, O, S):
    """One environment step of lanes ``lo .. hi - 1``: ``P`` holds their plants (column ``j``
    is lane ``j``'s), ``L`` what they keep (row ``j`` is lane ``j``, :data:`LANE`), ``cfg`` the
    configuration (:data:`CFG`), ``io`` what the caller exchanges (column ``j`` is lane ``j``,
    :data:`IO`): row ``mode`` says what a lane does, row ``action`` holds its action in
    ``[-1, 1]`` (scaled to ``+-v_max``), rows ``reward``, ``terminated``, ``truncated`` and the
    others receive the results (module docstring); row ``j`` of ``O`` (``float32``, ``(n, 6)``)
    receives lane ``j``'s observation; ``S`` is a scratch block (:func:`scratch`), one per
    thread.  Returns how many stepped lanes had a non-finite action (given 0 V).

    It allocates nothing, so it is compiled without reference counting
    (:data:`furuta._jit.JIT_NORC`): its per-lane views of ``L`` cost nothing."""
    s = cfg[_C.sensors:_C.sensors + N_SENS]
    T = cfg[_C.period]
    sub = int(cfg[_C.substeps])
    v_max = cfg[_C.v_max]
    catch = cfg[_C.catch]
    U = L.view(np.uint64)  # the generators' states are uint64 bits
    bad = 0
    coulomb = False
    # 1. the discrete part of the sample: hold length, delay line and amplifier, metrics
    for j in range(lo, hi):
        coulomb = coulomb or P[TAU_CR, j] != 0.0 or P[TAU_CP, j] != 0.0
        m = io[IO_MODE, j]
        if m != STEP and m != MEASURE:
            continue
        a = io[IO_ACT, j]
        if not np.isfinite(a):
            bad += 1
            a = 0.0
        x = lane_state(io, j)
        if m == STEP:
            h, U[j, L_RNG] = period_next(T, s, U[j, L_RNG])
            v = actuate(a * v_max, int(io[IO_K, j]), s, L[j, L_RING:L_RING + N_SSTATE],
                        lane_plant(P, j))
        else:  # a QUBE's sample: the loop clamps, the real amplifier does the rest
            h = T
            v = min(max(a * v_max, -v_max), v_max)
            x = (L[j, L_Y], L[j, L_Y + 1], L[j, L_Y + 2], L[j, L_Y + 3])
        metrics_update(L[j, L_MET:L_MET + N_MET], io[IO_T, j], x, v,
                       upright_mode(L[j, L_Y + 1], catch), h)
        io[IO_H, j] = h
        io[IO_V, j] = v
    # 2. the hold interval: several lanes without Coulomb friction at once in SIMD code; one
    # lane, or a group with Coulomb friction (whose tanh calls do not vectorize), lane by lane.
    # Both perform exactly each lane's operations (no reordering, no fused steps), so a lane's
    # result does not depend on the path.
    if hi - lo > 1 and not coulomb:
        integrate_lanes(lo, hi, P, io, sub, S)
    else:
        for j in range(lo, hi):
            if io[IO_MODE, j] != STEP:
                continue
            th, al, td, ad = lane_state(io, j)
            v, hs, plant = io[IO_V, j], io[IO_H, j] / sub, lane_plant(P, j)
            for _ in range(sub):
                th, al, td, ad = rk4_step(th, al, td, ad, v, hs, plant)
            io[IO_TH, j], io[IO_AL, j], io[IO_TD, j], io[IO_AD, j] = th, al, td, ad
    # 3. divergence, sensors, observation, reward, end of the episode
    for j in range(lo, hi):
        m = io[IO_MODE, j]
        if m == SKIP:
            continue
        met = L[j, L_MET:L_MET + N_MET]
        x = lane_state(io, j)
        plant = lane_plant(P, j)
        ok = True
        t = 0.0
        k = 0.0
        if m == DRAW:  # the caller wrote five raw draws: the start's four doubles, the seed
            for q in range(4):
                u = np.float64(U[j, L_DRAWS + q] >> np.uint64(11)) * DOUBLE_UNIT
                io[IO_TH + q, j] = box_point(cfg[_C.init_low + q], cfg[_C.init_high + q], u)
            U[j, L_RNG] = U[j, L_DRAWS + 4]
            x = lane_state(io, j)
            m = RESET
        if m == RESET:  # the caller wrote the start and a 64-bit seed of the noise generator
            io[IO_MODE, j] = STEP
            io[IO_H, j] = 0.0
            seed_rng(U[j, L_RNG], U[j, L_RNG:L_RNG + 1])
            for q in range(5):
                L[j, L_F + q] = 0.0
            for q in range(N_SSTATE):
                L[j, L_RING + q] = 0.0
            metrics_init(met, catch)
            io[IO_V, j] = 0.0
        else:
            t = io[IO_T, j] + io[IO_H, j]
            k = io[IO_K, j] + 1.0
            if m == STEP:
                ok = check_divergence(x, t, met)
            else:  # MEASURE: angles from encoders, velocities from the sensor chain's filter
                ok = np.isfinite(x[0]) and np.isfinite(x[1])
        io[IO_T, j], io[IO_K, j] = t, k
        filt = (L[j, L_F], L[j, L_F + 1], L[j, L_F + 2], L[j, L_F + 3], L[j, L_F + 4])
        y, filt, U[j, L_RNG] = sense(x, s, filt, U[j, L_RNG], T)
        L[j, L_F], L[j, L_F + 1], L[j, L_F + 2], L[j, L_F + 3], L[j, L_F + 4] = filt
        L[j, L_Y], L[j, L_Y + 1], L[j, L_Y + 2], L[j, L_Y + 3] = y
        if np.isfinite(x[3]):
            io[IO_E, j] = pendulum_energy(x[1], x[3], plant)
        else:
            io[IO_E, j] = pendulum_energy(y[1], y[3], plant)
        s0, c0 = sincos(y[0])
        s1, c1 = sincos(y[1])
        if ok:
            O[j, 0], O[j, 1], O[j, 2], O[j, 3] = c0, s0, c1, s1
            O[j, 4] = min(max(y[2], -cfg[_C.theta_dot_max]), cfg[_C.theta_dot_max])
            O[j, 5] = min(max(y[3], -cfg[_C.alpha_dot_max]), cfg[_C.alpha_dot_max])
        else:
            for q in range(6):
                O[j, q] = 0.0
        io[IO_UP, j] = 1.0 if upright_mode(y[1], catch) == MODE_BALANCE else 0.0
        if m == RESET:
            io[IO_REW, j], io[IO_TERM, j], io[IO_TRUNC, j] = 0.0, 0.0, 0.0
            io[IO_CAUGHT, j] = met[M_CAUGHT]
            continue
        stopped = cfg[_C.arm_limit] > 0.0 and abs(y[0]) > cfg[_C.arm_limit]
        fell = cfg[_C.fall_limit] > 0.0 and abs(wrap(y[1] - np.pi)) > cfg[_C.fall_limit]
        done = (not ok) or stopped or fell
        cut = (not done) and k >= cfg[_C.n_steps]
        io[IO_REW, j] = reward_of(y, c1, io[IO_V, j], cfg) if ok else 0.0
        io[IO_TERM, j] = 1.0 if done else 0.0
        io[IO_TRUNC, j] = 1.0 if cut else 0.0
        if ok and (done or cut):  # the final sample holds nothing (as in simulate)
            final = x if m == STEP else y
            metrics_update(met, t, final, 0.0,
                           MODE_STOPPED if stopped else upright_mode(y[1], catch), 0.0)
        io[IO_CAUGHT, j] = met[M_CAUGHT]
    return bad


@njit(**JIT)
def step_results(io, O):
    """What a step of the vector environment returns, as new arrays made in one call (on the
    development machine each numpy call costs several microseconds inside the step loop): the
    observations (a copy of ``O``), the rows reward, t, v, energy of ``io`` (a copy,
    ``(4, n)``), the sample counts as int64, the bool arrays terminated, truncated and their
    or, the indices of the lanes that ended, and a ``(4, n)`` block of True (the info's masks).
    """
    n = O.shape[0]
    obs = O.copy()
    out = io[IO_REW:IO_E + 1].copy()
    k = np.empty(n, dtype=np.int64)
    term = np.empty(n, dtype=np.bool_)
    trunc = np.empty(n, dtype=np.bool_)
    done = np.empty(n, dtype=np.bool_)
    m = 0
    for j in range(n):
        k[j] = np.int64(io[IO_K, j])
        te = io[IO_TERM, j] != 0.0
        tr = io[IO_TRUNC, j] != 0.0
        term[j], trunc[j], done[j] = te, tr, te or tr
        if te or tr:
            m += 1
    ended = np.empty(m, dtype=np.int64)
    m = 0
    for j in range(n):
        if done[j]:
            ended[m] = j
            m += 1
    return obs, out, k, term, trunc, done, ended, np.ones((4, n), dtype=np.bool_)
