"""Issue 12: every input is answered before any work, with one line and exit 2, and nothing is
left behind.  One test (or a few) per example of the issue, in-process; the checks alone run
through :func:`furuta.cli.check`, which computes nothing."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import furuta
import furuta.cli.robustness
import furuta.cli.simulate
import furuta.studies.sweep.backends as sb
from furuta.cli import EXIT_INTERNAL, check, main
from furuta.plant.params import Params
from furuta.sim.metrics import (
    M_CAUGHT,
    M_STATUS,
    N_MET,
    STATUS_ARM_LIMIT,
    STATUS_DIVERGED,
    check_initial_state,
    metrics_dict,
)
from furuta.studies.sweep.definition import MAX_RUNS, GridDim, SweepDefinition, SweepError
from furuta.viz.animation import encoder_preexec, remove_stale_temporaries


def run(capsys, *argv, checks_only=False):
    rc = (check if checks_only else main)(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def refused(capsys, *argv, words=(), checks_only=False):
    """The command is refused with one line naming ``words``; returns that line."""
    rc, out, err = run(capsys, *argv, checks_only=checks_only)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("furuta"), err
    assert "Traceback" not in err and out == ""
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if a command gets as far as simulating."""
    def boom(*args, **kwargs):
        raise AssertionError("the command simulated before refusing its input")

    monkeypatch.setattr(furuta.cli.simulate, "simulate", boom)
    monkeypatch.setattr(furuta.cli.robustness, "run_study", boom)
    monkeypatch.setattr("furuta.cli.sweep.calibrate", boom)


# ---- tracebacks ----------------------------------------------------------------------------------
def test_a_huge_gain_is_refused_with_the_limit_and_the_limit_runs(capsys):
    """kappa = 1e308 used to end in a TypeError while printing the summary (rms V None), then
    in a run diverged at its first sample (the law's arithmetic overflowed to nan)."""
    refused(capsys, "simulate", "--controller", "tecs+lqr", "--t-final", "2", "--kappa", "1e308",
            words=("kappa", "1e+09", "1e+308"))
    refused(capsys, "sweep", "--param", "k_theta=1:1e10:2", "--out", "x",
            words=("k_theta", "1e+09"))
    rc, out, err = run(capsys, "simulate", "--controller", "tecs+lqr", "--t-final", "2",
                       "--kappa", "-1e9", "--json")
    assert rc == 0 and "Traceback" not in err
    summary = json.loads(out)
    assert summary["diverged_at"] is None and summary["peak_abs_voltage"] == pytest.approx(10.0)


def test_a_parameter_the_checks_cannot_evaluate_is_out_of_range(capsys):
    """--set Lp=1e-300 used to raise ZeroDivisionError in the thin-rod check."""
    refused(capsys, "lqr", "--set", "Lp=1e-300", words=("Lp=1e-300", "out of range"))
    refused(capsys, "simulate", "--set", "Lp=1e-300", words=("Lp=1e-300",))


def test_an_unwritable_output_folder_is_refused_before_the_study(capsys, no_simulation):
    """robustness --out /proc/x used to compute for 37 s, then raise FileNotFoundError."""
    refused(capsys, "robustness", "--samples", "2", "--out", "/proc/x", words=("/proc/x",))
    refused(capsys, "simulate", "--output", "/proc/x.csv", words=("/proc/x.csv",))
    refused(capsys, "reproduce", "--only", "fig2", "--out", "/proc/x", words=("/proc/x",))
    refused(capsys, "sweep", "--out", "/proc/x", words=("/proc/x",))


def test_an_internal_error_is_one_line(capsys, monkeypatch):
    def bug(args):
        raise TypeError("a bug")

    monkeypatch.setattr(furuta.cli.simulate, "resolve_params", bug)
    monkeypatch.delenv("FURUTA_DEBUG", raising=False)
    rc, out, err = run(capsys, "simulate")
    assert rc == EXIT_INTERNAL and len(err.strip().splitlines()) == 1
    assert "TypeError: a bug" in err and "FURUTA_DEBUG" in err


# ---- the size of the work ------------------------------------------------------------------------
NAMES_16 = ("k_theta", "catch", "theta0", "alpha0", "theta_dot0", "alpha_dot0", "Mp", "Lp", "Lr",
            "Jp", "Jr", "Rm", "kt", "km", "Dr", "Dp")
GRID_16 = [f"--param={n}=0.1:0.2:16" for n in NAMES_16]


def test_a_grid_too_large_for_int64_is_counted_exactly(capsys, tmp_path, no_simulation):
    """16 axes x 16 values used to wrap the run count to 0 (int64)."""
    line = refused(capsys, "sweep", *GRID_16, "--out", str(tmp_path / "s"),
                   words=(f"{16**16:,} runs", f"{MAX_RUNS:,}"))
    assert "16 x 16" in line
    d = SweepDefinition(grid=[GridDim("kappa", -2, -1, 16), GridDim("k_theta", 1, 2, 16)],
                        samples=3, chunk_size=1)
    assert d.n_grid == 256 and d.n_runs == 768 and isinstance(d.n_runs, int)
    with pytest.raises(SweepError, match="at most"):
        SweepDefinition(grid=[GridDim(n, 0.1, 0.2, 16) for n in NAMES_16])
    assert not (tmp_path / "s").exists()


def test_a_trillion_values_are_not_allocated(capsys, tmp_path):
    """--param kappa=0:1:1000000000000 used to ask for 7 TiB."""
    refused(capsys, "sweep", "--param", "kappa=0:1:1000000000000", "--out", str(tmp_path / "s"),
            words=("kappa", f"{MAX_RUNS:,}"))
    # a long grid's checked values are computed without building the grid
    long = GridDim("kappa", -2.0, -1.0, 10**8)
    ends = long.extremes()
    assert len(ends) == 101 and ends[0] == -2.0 and ends[-1] == -1.0
    short = GridDim("kappa", -2.0, -1.0, 10**6 + 1)
    assert np.array_equal(short.extremes(), short.values()[
        np.unique(np.linspace(0, 10**6, 101).round().astype(int))])


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--t-final", "2", "--substeps", "1000000"], ("2,000,000,000 RK4 steps",)),
    (["simulate", "--engine", "python", "--t-final", "20000"], ("1,300,000,000 RK4 steps",
                                                                 "python engine")),
    (["simulate", "--engine", "scipy", "--t-final", "1000"], ("3,000,000,000", "scipy engine")),
    (["robustness", "--samples", "1000000"], ("320,000,000,000 RK4 steps",)),
    (["sweep", "--rate", "1e9", "--t-final", "100"], ("100,000,000,000 RK4 steps",)),
])
def test_long_work_is_refused_with_its_size_unless_yes(capsys, tmp_path, monkeypatch,
                                                       no_simulation, argv, words):
    """Hours of work used to start without an estimate; now the exact step count and a rough
    time are stated, and --yes lets it through (checked only: nothing runs here)."""
    monkeypatch.chdir(tmp_path)
    if argv[0] == "sweep":
        argv = [*argv, "--out", str(tmp_path / "s")]
    line = refused(capsys, *argv, words=(*words, "--yes", "about"))
    assert "steps/s" in line
    rc, _, err = run(capsys, *argv, "--yes", checks_only=True)
    assert rc == 0, err
    assert os.listdir(tmp_path) == []


def test_a_trajectory_beyond_the_memory_is_refused_even_with_yes(capsys, no_simulation):
    refused(capsys, "simulate", "--rate", "1e9", "--t-final", "1e6", "--yes",
            words=("GiB", "memory"))


def test_a_sweep_estimated_too_long_is_one_line(capsys, tmp_path, monkeypatch):
    """The measured estimate's refusal (30 min unless --yes) is the only line printed."""
    monkeypatch.setattr("furuta.cli.sweep.LONG_SWEEP_S", 0.0)
    refused(capsys, "sweep", "--param", "kappa=-2:-1:3", "--t-final", "0.2", "--out",
            str(tmp_path / "s"), words=("would take", "--yes", "3 runs"))
    assert not (tmp_path / "s").exists()


def test_the_sweep_calibration_is_short_at_any_rate():
    """sweep --rate 1e9 used to calibrate its 64 probe runs at 1 GHz for a second each."""
    from furuta.cli.sweep import PROBE_STEPS, _probe
    from furuta.studies.sweep.validate import make_definition

    d = make_definition(rate=1e9, t_final=10.0, grid=[GridDim("kappa", -2, -1, 100)],
                        check=False)
    p = _probe(d)
    assert 64 * min(p.t_final, 1.0) * p.rate * p.substeps <= PROBE_STEPS * (1 + 1e-12)
    ordinary = make_definition(t_final=10.0, grid=[GridDim("kappa", -2, -1, 100)], check=False)
    assert _probe(ordinary) is ordinary


def test_real_time_runs_are_bounded(capsys):
    refused(capsys, "run", "--hardware", "virtual", "--t-final", "1e9", words=("at most",),
            checks_only=True)


# ---- conflicts -----------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, words", [
    (["simulate", "--arm-limit", "90", "--no-arm-limit"], ("--arm-limit", "--no-arm-limit")),
    (["simulate", "--set", "v_max=5", "--v-max", "7"], ("--set v_max", "--v-max")),
    (["simulate", "--set", "Dp=1e-5", "--set", "Dp=2e-5"], ("Dp", "twice")),
    (["simulate", "--kappa", "1", "--kappa", "2"], ("--kappa", "twice")),
    (["simulate", "--x0", "0", "0.1", "0", "0", "--alpha0", "0.2"], ("--x0", "--alpha0")),
    (["simulate", "--controller", "none", "--kappa", "2"], ("--kappa", "none")),
    (["simulate", "--controller", "astrom", "--lqr-r", "2"], ("--lqr-r", "astrom")),
    (["simulate", "--controller", "lqr", "--kick", "1", "0.1"], ("--kick", "lqr")),
    (["simulate", "--controller", "tecs", "--release", "0.5"], ("--release", "tecs")),
    (["simulate", "--controller", "none", "--fl-dp", "1e-3"], ("--fl-dp", "none")),
    (["simulate", "--engine", "scipy", "--substeps", "2"], ("--substeps", "scipy")),
    (["lqr", "--rate", "500"], ("--rate", "lqr")),
    (["lqr", "--set", "v_max=5"], ("v_max", "lqr")),
    (["reproduce", "--list", "--only", "fig2"], ("--only", "--list")),
    (["run", "--hardware", "virtual", "--board-id", "1"], ("--board-id", "virtual")),
    (["hw", "check", "--hardware", "qube-servo-3", "--fidelity", "ideal"], ("--fidelity",)),
    (["sweep", "--kappa", "2", "--param", "kappa=-2:-1:3"], ("--param kappa", "--kappa")),
    (["sweep", "--set", "Dp=1e-5", "--param", "Dp=0:1e-4:3"], ("--param Dp", "--set Dp")),
    (["sweep", "--rate", "500", "--param", "rate=500:1000:2"], ("--param rate", "--rate")),
    (["sweep", "--alpha0", "0.2", "--sample", "alpha0=0:0.3", "--samples", "2"],
     ("--sample alpha0", "--alpha0")),
    (["sweep", "--no-arm-limit", "--param", "arm_limit=1:2:2"], ("arm_limit", "--no-arm-limit")),
    (["sweep", "--mc", "10", "--sample", "mc_Mp=-5:5", "--samples", "2"], ("mc_Mp", "--mc")),
    (["sweep", "--mc", "10", "--param", "Mp=0.02:0.03:2", "--samples", "2"], ("--mc", "Mp")),
    (["sweep", "--controller", "none", "--param", "kappa=-2:-1:3"], ("kappa", "none")),
    (["sweep", "--controller", "astrom", "--param", "kappa=-2:-1:1"], ("kappa", "astrom")),
])
def test_conflicting_options_are_one_line_naming_both(capsys, tmp_path, no_simulation, argv,
                                                      words):
    """One of two options used to win silently; a flag without effect was ignored."""
    if argv[0] == "sweep":
        argv = [*argv, "--out", str(tmp_path / "s")]
    refused(capsys, *argv, words=words)
    assert os.listdir(tmp_path) == []


def test_the_same_value_twice_is_not_a_conflict(capsys):
    assert check(["simulate", "--t-final", "1", "--t-final", "1.0"]) == 0
    assert check(["simulate", "--set", "Dp=1e-5", "--set", "Dp=1e-5"]) == 0


# ---- values and ranges ---------------------------------------------------------------------------
@pytest.mark.parametrize("option", ["--output", "--plot", "--animate"])
def test_an_empty_output_path_is_refused(capsys, option, no_simulation):
    """--output "" used to write nothing and exit 0."""
    refused(capsys, "simulate", option, "", words=(option, "needs a path"))


@pytest.mark.parametrize("argv", [
    ["simulate"], ["sweep", "--out", "{tmp}/s"], ["robustness"],
    ["run", "--hardware", "virtual"]])
def test_seeds_beyond_64_bits_are_refused(capsys, tmp_path, argv):
    """--seed 2**64 used to alias --seed 0."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    refused(capsys, *argv, "--seed", str(2**64), words=("--seed", "2**64 - 1"))
    refused(capsys, *argv, "--seed", "-1", words=("--seed",))
    assert check([*argv, "--seed", str(2**64 - 1)]) == 0


@pytest.mark.parametrize("argv", [
    ["--t-final", "0.0004"],
    ["--rate", "2", "--t-final", "0.2"],
    ["--param", "rate=1:100:3", "--t-final", "0.4"],
])
def test_a_sweep_whose_runs_have_no_step_is_refused(capsys, tmp_path, argv):
    """Sweeps with t_final x rate < 1 used to store zero-step runs as ok."""
    refused(capsys, "sweep", *argv, "--out", str(tmp_path / "s"), words=("sample period",))


def test_a_start_beyond_its_bounds_is_refused_with_the_bound(capsys, tmp_path):
    refused(capsys, "simulate", "--x0", "0", "1e300", "0", "0", "--json",
            words=("alpha0", "1000", "1e+300"))
    refused(capsys, "simulate", "--x0", "0", "0.1", "0", "2000", words=("alpha_dot0",
                                                                          "runaway"))
    refused(capsys, "sweep", "--param", "alpha0=0:5000:3", "--out", str(tmp_path / "s"),
            words=("alpha0=2500", "1000"))
    check_initial_state([0.0, math.pi, 0.0, 999.0])
    with pytest.raises(ValueError, match="theta0"):
        check_initial_state([1001.0, 0.0, 0.0, 0.0])


def test_the_library_refuses_the_same_starts():
    """furuta.simulate checks x0 against the command line's bounds before it compiles or
    allocates anything."""
    for x0, name in (((0.0, 1e300, 0.0, 0.0), "alpha0"), ((0.0, 0.1, 0.0, 2e3), "alpha_dot0"),
                     ((-1e4, 0.0, 0.0, 0.0), "theta0")):
        with pytest.raises(furuta.SimulationError, match=name):
            furuta.simulate(x0=x0, t_final=0.01)


RECORD = os.path.join(os.path.dirname(__file__), "data", "qube", "qube3_step_m1V_both_angles.csv")


@pytest.mark.parametrize("argv,words", [
    (["--bootstrap", "1000000"], ("--bootstrap", "100,000")),
    (["--horizon", "100"], ("--horizon", "longest record")),
    (["--horizon", "1e-5"], ("--horizon", "four samples")),
    (["--validate", RECORD], ("given twice", "--validate")),
    (["--name", " "], ("--name",)),
    (["--stop-zone", "181"], ("--stop-zone", "180")),
    (["--preset", "qube-servo-3", "--preset-file", RECORD], ("preset file",)),
    (["--fit", "Dq"], ("--fit", "Dq")),
    (["--set", "Lp=1e-300"], ("out of range",)),
    (["--out", "/proc/identified"], ("--out",)),
])
def test_identify_checks_every_input_before_fitting(capsys, argv, words, monkeypatch):
    monkeypatch.setattr("furuta.cli.identify.identify", _no_fit)
    refused(capsys, "identify", RECORD, *argv, words=words)


def _no_fit(*a, **k):
    raise AssertionError("the checks let the fit start")


def test_identify_refuses_a_fit_too_long_unless_yes(capsys, monkeypatch):
    monkeypatch.setattr("furuta.cli.identify.IDENTIFY_LIMIT", 100)
    refused(capsys, "identify", RECORD, words=("samples", "--yes"))
    assert check(["identify", RECORD, "--yes"]) == 0


def test_a_negative_value_in_exponent_form_is_a_value(capsys):
    """argparse took -1.5e-3 for an option ("expected one argument")."""
    refused(capsys, "simulate", "--fl-dp", "-1.5e-3", words=("--fl-dp", ">= 0"))
    assert check(["simulate", "--controller", "tecs+lqr", "--kappa", "-1.5e0"]) == 0


def test_a_bare_hw_is_one_line(capsys):
    refused(capsys, "hw", words=("check", "excite"))


def test_the_checks_compute_and_write_nothing(capsys, tmp_path, monkeypatch, no_simulation):
    monkeypatch.chdir(tmp_path)
    assert check(["simulate", "--output", "r.csv", "--plot", "r.png"]) == 0
    assert check(["robustness", "--samples", "2", "--out", "study"]) == 0
    assert check(["reproduce", "--only", "fig2"]) == 0  # default --out results/
    assert check(["sweep", "--param", "kappa=-2:-1:3", "--out", "s"]) == 0
    assert os.listdir(tmp_path) == []


# ---- metrics -------------------------------------------------------------------------------------
def test_a_diverged_run_claims_no_catch():
    """--x0 0 1e300 0 0 used to report "diverged" and caught_at 0.0."""
    met = np.zeros(N_MET)
    met[M_CAUGHT] = 0.0
    met[M_STATUS] = STATUS_DIVERGED
    m = metrics_dict(met)
    assert m["status"] == "diverged" and m["caught_at"] is None and not m["balanced"]
    met[M_STATUS] = STATUS_ARM_LIMIT  # a catch before a safety stop is a real catch
    assert metrics_dict(met)["caught_at"] == 0.0


def test_a_run_that_starts_upright_and_diverges_is_not_caught():
    from furuta.control.constant import Constant
    from furuta.control.supervisor import Supervisor
    from furuta.sim.single import simulate

    push = Supervisor(swing=Constant(voltage=1e9), balance=None)
    r = simulate(params=Params(v_max=1e9), controller=push, x0=(0.0, math.pi, 0.0, 0.0),
                 t_final=0.1)
    assert r.metrics["status"] == "diverged" and r.metrics["caught_at"] is None


# ---- interruptions and leftovers -----------------------------------------------------------------
def test_ctrl_c_on_a_sweep_says_how_to_resume(capsys, tmp_path, monkeypatch):
    real = sb.LocalBackend.run

    def one_then_interrupt(self, defn_json, chunks):
        for i, item in enumerate(real(self, defn_json, chunks)):
            if i == 1:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(sb.LocalBackend, "run", one_then_interrupt)
    out = tmp_path / "s"
    argv = ["sweep", "--param", "kappa=-2:-1:3", "--t-final", "0.2", "--chunk-size", "1",
            "--quiet", "--out", str(out)]
    rc, _, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 130 and "interrupted" in lines[-1] and "1 of 3 chunks" in lines[-1]
    assert lines[-1].endswith(" ".join([*argv, "--resume"]))


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_animation_temporaries_are_removed(tmp_path):
    dead = tmp_path / f".tmp-anim-{_dead_pid()}-abc.mp4"
    mine = tmp_path / f".tmp-anim-{os.getpid()}-abc.mp4"
    other = tmp_path / ".tmp-xyz.csv"
    for f in (dead, mine, other):
        f.write_bytes(b"x")
    assert remove_stale_temporaries(tmp_path) == [dead.name]
    assert not dead.exists() and mine.exists() and other.exists()


def test_an_animation_removes_the_temporaries_of_a_killed_one(tmp_path):
    from furuta.sim.single import simulate
    from furuta.viz.animation import animate

    stale = tmp_path / f".tmp-anim-{_dead_pid()}-x.gif"
    stale.write_bytes(b"GIF89a")
    animate(simulate(t_final=0.2), tmp_path / "a.gif", progress=False, max_frames=2, dpi=20)
    assert sorted(os.listdir(tmp_path)) == ["a.gif"]


def test_an_mp4_without_ffmpeg_is_refused_before_the_run(capsys, tmp_path, monkeypatch,
                                                         no_simulation):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")

    def missing():
        raise RuntimeError("no ffmpeg binary for this platform")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    refused(capsys, "simulate", "--animate", str(tmp_path / "a.mp4"), words=("--animate",
                                                                             "ffmpeg"))
    assert os.listdir(tmp_path) == []


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.split()[:2] == ["State:", "Z"] for line in f)  # a zombie
    except FileNotFoundError:
        return True


@pytest.mark.skipif(encoder_preexec() is None, reason="no parent death signal here")
def test_the_encoder_dies_with_its_parent():
    """A killed render left ffmpeg writing a growing .tmp-*.mp4: the encoder is started with
    the parent death signal (here a stand-in child, started the same way)."""
    code = ("import subprocess, sys, time; from furuta.viz.animation import encoder_preexec; "
            "p = subprocess.Popen(['sleep', '300'], preexec_fn=encoder_preexec()); "
            "print(p.pid, flush=True); time.sleep(300)")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert not _gone(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait(30)
        deadline = time.monotonic() + 30  # a bound on the wait, not a timing assertion
        while not _gone(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _gone(child)
    finally:
        if parent.poll() is None:
            parent.kill()


# ---- Dask ----------------------------------------------------------------------------------------
RELEASE = threading.Event()


def stuck_chunk(defn_json, k):
    """A chunk that waits until the test lets it go (the worker runs in this process)."""
    RELEASE.wait(60)


@pytest.mark.parametrize("lose", ["workers", "scheduler"])
def test_losing_the_cluster_is_an_error_not_a_hang(monkeypatch, lose):
    distributed = pytest.importorskip("distributed")
    from furuta.studies.sweep.validate import make_definition

    monkeypatch.setattr(sb, "WORKER_LOST_S", 1.0)
    monkeypatch.setattr(sb, "POLL_S", 0.2)
    monkeypatch.setattr(sb, "compute_chunk", stuck_chunk)
    RELEASE.clear()
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                       protocol="tcp://", dashboard_address=None,
                                       silence_logs=50)
    backend = sb.DaskBackend(cluster.scheduler_address)
    try:
        d = make_definition(grid=[GridDim("kappa", -2, -1, 2)], t_final=0.1, chunk_size=1,
                            check=False)
        chunks = backend.run(d.to_json(), [0, 1])
        if lose == "workers":
            threading.Timer(0.5, lambda: cluster.scale(0)).start()
        else:
            threading.Timer(0.5, lambda: cluster.sync(cluster.scheduler.close)).start()
        outcome = []

        def consume():
            try:
                outcome.append(list(chunks))
            except sb.BackendError as exc:
                outcome.append(exc)

        waiter = threading.Thread(target=consume, daemon=True)
        waiter.start()
        waiter.join(120)  # a bound on the wait (a hang fails the test), not a timing assertion
        assert outcome, "the client is still waiting for a cluster that is gone"
        err = outcome[0]
        assert isinstance(err, sb.BackendError) and "--resume" in str(err)
        if lose == "workers":
            assert "no worker is connected" in str(err)
        else:  # the client sees its tasks cancelled, or the scheduler not answering
            assert "cancelled" in str(err) or "does not answer" in str(err)
    finally:
        RELEASE.set()
        backend.close()
        try:
            cluster.close(timeout=5)
        except Exception:  # the scheduler is gone already
            pass
        # a cluster that lost its scheduler or workers under it may not close cleanly, and then
        # warns "unclosed cluster" whenever it is collected, in whichever later test that is:
        # there is nothing left to close, so it is marked closed
        from distributed.core import Status  # distributed is optional (importorskip above)

        if cluster.status != Status.closed:
            cluster.status = Status.closed


def test_the_dry_run_plan_as_json(capsys, tmp_path):
    rc, out, _ = run(capsys, "sweep", "--param", "kappa=-2:-1:3", "--t-final", "0.2",
                     "--dry-run", "--json", "--out", str(tmp_path / "s"))
    plan = json.loads(out)
    assert rc == 0 and plan["runs"] == 3 and plan["rk4_steps_at_most"] == 600
    assert not (tmp_path / "s").exists()
