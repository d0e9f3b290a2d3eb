"""Cases found by feeding the command line bad inputs, one class per kind of failure: wrong
results, internal errors and silent accepts (docs/cli.md).  Each test failed before its fix."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest

from furuta.cli import check, main, presets
from furuta.plant.params import FILE_PREFIX
from furuta.studies.optimal.settings import PLAYBACK_TOL_ANGLE
from furuta.studies.optimal.verify import playback_reaches
from furuta.studies.reproduce import parallel
from furuta.studies.sweep.definition import SweepDefinition, SweepError, parse_grid
from furuta.studies.sweep.prepare import check_preset_files
from furuta.studies.sweep.store import init_folder, prepare_folder
from furuta.studies.sweep.validate import make_definition
from furuta.studies.tune.optimizer import cma_search
from furuta.studies.tune.problem import TuneDefinition
from furuta.studies.tune.space import TuneError, search_space, tunable_keys
from furuta.studies.tune.store import prepare_folder as tune_folder
from furuta.studies.tune.store import write_state


# ---- internal errors ---------------------------------------------------------------------------
class TestOneGainSearch:
    """``furuta tune --param kappa=-3:-1``: a search of one gain.  ``cma`` does not support one
    dimension (its step-size limits failed with ``not yet initialized (dimension needed)``);
    the search pads a coordinate that nothing reads."""

    @staticmethod
    def _evaluate(X):
        assert X.shape[1] == 1  # the pad never reaches the objective
        return [(x[0] - 0.8) ** 2 for x in X], None

    def test_converges_in_one_dimension(self):
        gens, why = cma_search(self._evaluate, [0.2], generations=60, popsize=6, seed=3)
        best = min((f, x[0]) for g in gens for f, x in zip(g.f, g.x, strict=True))
        assert best[1] == pytest.approx(0.8, abs=1e-3)
        assert all(np.asarray(g.x).shape == (6, 1) for g in gens)

    def test_replay_in_one_dimension(self):
        gens, _ = cma_search(self._evaluate, [0.2], generations=6, popsize=4, seed=5)
        again, _ = cma_search(lambda X: pytest.fail("a stored generation was evaluated"),
                              [0.2], generations=6, popsize=4, seed=5, done=gens)
        assert [g.x for g in again] == [g.x for g in gens]


# ---- wrong results ------------------------------------------------------------------------------
def _preset_file(path, mp: float) -> str:
    path.write_text(json.dumps({"format": "furuta-preset/1", "params": {"Mp": mp}}))
    return FILE_PREFIX + str(path)


class TestPresetFileByContent:
    """``sweep --resume`` and ``tune --resume`` with a ``--preset-file`` whose values changed:
    the stored definition named the path only, so a resumed sweep mixed two plants."""

    def test_a_sweep_definition_holds_the_file_s_values(self, tmp_path):
        name = _preset_file(tmp_path / "p.json", 0.024)
        a = make_definition(preset=name, grid=[parse_grid("kappa=-3:-1:4")], t_final=1.0,
                            check=False)
        _preset_file(tmp_path / "p.json", 0.03)
        b = make_definition(preset=name, grid=[parse_grid("kappa=-3:-1:4")], t_final=1.0,
                            check=False)
        assert a.preset == b.preset and a.hash != b.hash
        assert SweepDefinition.from_json(a.to_json()) == a  # the digest travels with it
        out = tmp_path / "s"
        init_folder(str(out), a)
        with pytest.raises(SweepError, match="preset_digest"):
            prepare_folder(str(out), b, resume=True)
        with pytest.raises(SweepError, match="has changed"):  # a worker given the old one
            check_preset_files(SweepDefinition.from_json(a.to_json()))

    def test_a_built_in_preset_keeps_its_hash(self):
        d = make_definition(grid=[parse_grid("kappa=-3:-1:4")], t_final=1.0, check=False)
        assert "preset_digest" not in d.to_dict()

    def test_a_controller_preset_file_too(self, tmp_path):
        name = _preset_file(tmp_path / "c.json", 0.024)
        a = make_definition(controller_preset=name, t_final=1.0, check=False)
        _preset_file(tmp_path / "c.json", 0.03)
        assert make_definition(controller_preset=name, t_final=1.0, check=False).hash != a.hash

    def test_a_tuning_run_holds_the_file_s_values(self, tmp_path):
        name = _preset_file(tmp_path / "p.json", 0.024)
        dims = search_space("tecs+lqr", ["kappa=-3:-1"])
        a = TuneDefinition(controller="tecs+lqr", dims=dims, preset=name)
        _preset_file(tmp_path / "p.json", 0.03)
        b = TuneDefinition(controller="tecs+lqr", dims=dims, preset=name)
        assert a.hash != b.hash
        assert TuneDefinition.from_dict(a.to_dict()).hash == a.hash
        write_state(str(tmp_path / "t"), a, None, [])
        with pytest.raises(TuneError, match="preset_digest"):
            tune_folder(str(tmp_path / "t"), b, resume=True)
        tune_folder(str(tmp_path / "t"), a, resume=True)  # the same values resume
        assert "preset_digest" not in TuneDefinition(controller="tecs+lqr", dims=dims).to_dict()


class TestOptimalPlayback:
    """``furuta optimal --v-max 10000`` reported success while its own playback missed upright
    by 0.11 rad: success needs the playback to reach the solution's end state."""

    def test_the_rule(self):
        assert playback_reaches({"angle": 1e-7, "speed": 1e-6})
        assert not playback_reaches({"angle": 0.11, "speed": 1e-6})
        assert not playback_reaches({"angle": 1e-7, "speed": 76.0})
        assert not playback_reaches({"angle": float("nan"), "speed": 0.0})

    def test_a_solve_whose_playback_misses_is_not_a_success(self, tmp_path, monkeypatch,
                                                             capsys):
        monkeypatch.setenv("FURUTA_OPTIMAL_CACHE", str(tmp_path / "cache"))
        assert main(["optimal", "--v-max", "10000", "--json"]) == 1
        out, err = capsys.readouterr()
        d = json.loads(out)
        assert d["status"] == "Solve_Succeeded" and d["success"] is False
        assert d["playback_miss"]["angle"] > PLAYBACK_TOL_ANGLE
        assert "not solved" in err and len(err.strip().splitlines()) == 1


# ---- internal errors: the disk fills up ------------------------------------------------------
class _Disk:
    """A disk with ``room`` bytes left for the package's atomic writes (``os.fdopen`` of a
    temporary file in write mode): past it, a write fails with ENOSPC, as on a full disk."""

    def __init__(self, monkeypatch, room: int):
        self.room = room
        real = os.fdopen
        # a sweep's figures are drawn here, not by its second process, whose disk this fake
        # does not reach (on a real full disk that process fails and this one draws them)
        from furuta.studies.sweep.painter import Painter
        monkeypatch.setattr(Painter, "start", lambda painter: painter)

        def fdopen(fd, mode="r", *args, **kwargs):
            f = real(fd, mode, *args, **kwargs)
            if "w" not in mode:
                return f
            disk = self
            write = f.write

            def limited(data):
                if len(data) > disk.room:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                disk.room -= len(data)
                return write(data)

            f.write = limited
            return f

        monkeypatch.setattr(os, "fdopen", fdopen)


def _one_line(err: str, *words: str, after_plan: bool = False) -> None:
    """``err`` is one line holding ``words`` (``after_plan``: the line after a sweep's plan)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 + after_plan, err
    for w in words:
        assert w in lines[-1], err


def _leftovers(folder) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


class TestDiskFull:
    """ENOSPC while writing: one line naming the path, exit 1 (not 70 or 2), nothing
    half-written left."""

    def test_simulate_output(self, tmp_path, monkeypatch, capsys):
        _Disk(monkeypatch, 0)
        out = tmp_path / "run.csv"
        assert main(["simulate", "--t-final", "0.5", "--output", str(out)]) == 1
        _one_line(capsys.readouterr().err, str(out), "No space left")
        assert _leftovers(tmp_path) == []

    def test_simulate_second_file(self, tmp_path, monkeypatch, capsys):
        argv = ["simulate", "--t-final", "0.5", "--output", str(tmp_path / "run.csv")]
        assert main(argv) == 0
        size = (tmp_path / "run.csv").stat().st_size
        (tmp_path / "run.csv").unlink()
        capsys.readouterr()
        _Disk(monkeypatch, size + 100)  # the trajectory fits, the plot does not
        assert main([*argv, "--plot", str(tmp_path / "run.png")]) == 1
        _one_line(capsys.readouterr().err, "run.png", "No space left")
        assert _leftovers(tmp_path) == []

    def test_sweep_keeps_its_whole_chunks_for_resume(self, tmp_path, monkeypatch, capsys):
        argv = ["sweep", "--param", "kappa=-3:-1:6", "--t-final", "1", "--chunk-size", "2",
                "--out", str(tmp_path / "s"), "--quiet"]
        disk = _Disk(monkeypatch, 10_000)  # sweep.json and the chunks fit, the plots do not
        assert main(argv) == 1
        _one_line(capsys.readouterr().err, "No space left", "3 of 3 chunks", "--resume",
                  after_plan=True)
        assert _leftovers(tmp_path) == ["s", "s/chunks", "s/chunks/chunk-000000.npy",
                                        "s/chunks/chunk-000001.npy",
                                        "s/chunks/chunk-000002.npy", "s/sweep.json"]
        disk.room = 10**9
        assert main([*argv, "--resume"]) == 0
        assert (tmp_path / "s" / "runs.parquet").is_file()

    def test_sweep_without_a_chunk_leaves_nothing(self, tmp_path, monkeypatch, capsys):
        _Disk(monkeypatch, 0)
        assert main(["sweep", "--param", "kappa=-3:-1:2", "--t-final", "1", "--out",
                     str(tmp_path / "s"), "--quiet"]) == 1
        _one_line(capsys.readouterr().err, "sweep.json", "nothing was kept", after_plan=True)
        assert _leftovers(tmp_path) == []

    def test_reproduce_removes_its_folder(self, tmp_path, monkeypatch, capsys):
        _Disk(monkeypatch, 0)
        assert main(["reproduce", "--quick", "--only", "fig2", "--jobs", "1", "--out",
                     str(tmp_path / "r" / "a")]) == 1
        _one_line(capsys.readouterr().err, "No space left", str(tmp_path / "r" / "a"))
        assert _leftovers(tmp_path) == []

    def test_any_other_write_is_one_line_and_exit_1(self, capsys, monkeypatch):
        def full(*a, **k):
            raise OSError(errno.EIO, os.strerror(errno.EIO), "/somewhere/file")
        monkeypatch.setattr(presets, "cmd_presets", full)  # register() reads it
        assert main(["presets"]) == 1
        _one_line(capsys.readouterr().err, "/somewhere/file", "Input/output error")


# ---- silent accepts ------------------------------------------------------------------------------
def _refused(capsys, argv, *words):
    assert check(argv) == 2, argv
    _one_line(capsys.readouterr().err, *words)


@pytest.mark.parametrize("argv, flag", [
    (["simulate", "--controller", "quanser", "--compensate-damping"], "--compensate-damping"),
    (["simulate", "--controller", "simurlacra", "--fl-dp", "1e-3"], "--fl-dp"),
    (["sweep", "--controller", "quanser", "--fl-dp", "1e-3", "--out", "{tmp}/s"], "--fl-dp"),
])
def test_damping_options_need_a_linearization_or_an_lqr(capsys, tmp_path, argv, flag):
    _refused(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], flag, "no effect")


def test_damping_options_that_change_the_controller_are_kept(capsys, tmp_path):
    assert check(["simulate", "--controller", "tecs+lqr", "--fl-dp", "1e-3"]) == 0
    assert check(["simulate", "--controller", "astrom", "--compensate-damping"]) == 0
    assert check(["simulate", "--controller", "lqr", "--compensate-damping"]) == 0
    assert check(["simulate", "--controller", "quanser+lqr", "--fl-dp", "1e-3"]) == 0
    _refused(capsys, ["sweep", "--controller", "quanser", "--param", "fl_dp=0:1e-3:2",
                      "--out", str(tmp_path / "s")], "fl_dp", "no effect")


def test_the_damping_rule_is_what_the_options_change():
    """Every named controller: the damping options are accepted exactly where a controller
    built on the damping-compensating model runs differently (from hanging and near upright)."""
    import numpy as np

    from furuta import IDEAL, build_controller, controller_model, get_preset, plant_array, simulate
    from furuta.control.registry import CONTROLLERS, is_python, law_named, reads_damping
    from furuta.sim.fidelity import apply_fidelity

    params = get_preset("qube-servo-2")
    p = plant_array(params)
    for name in CONTROLLERS:
        # a learned policy runs only through the sensors it was trained with
        sensors = apply_fidelity(params, "realistic")[1] if is_python(name) else IDEAL
        law = law_named(name.partition("+")[0])
        if name == "traj+lqr" or (law is not None and not law.__module__.startswith("furuta.")):
            continue  # traj+lqr is planned per run; a plugin's law says it itself
        a = build_controller(name, controller_model(p))
        b = build_controller(name, controller_model(p, compensate_damping=True))
        differs = False
        for x0 in ([0.0, 0.3, 0.0, 0.0], [0.0, np.pi - 0.1, 0.0, 0.0]):
            ra, rb = (simulate(params=params, controller=c, x0=x0, t_final=0.3, sensors=sensors)
                      for c in (a, b))
            differs |= not np.array_equal(ra.x, rb.x)
        assert differs == reads_damping(name), name


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--controller", "none", "--voltage", "100"], ("--voltage 100", "v_max = 10")),
    (["simulate", "--controller", "none", "--voltage", "-7", "--v-max", "6"],
     ("--voltage -7", "v_max = 6")),
    (["simulate", "--kick", "12", "0.1"], ("--kick 12", "v_max = 10")),
    (["sweep", "--controller", "none", "--param", "voltage=0:100:3", "--out", "{tmp}/s"],
     ("voltage=100", "v_max = 10")),
])
def test_a_voltage_beyond_the_limit_is_refused(capsys, tmp_path, argv, words):
    """It used to be saturated to v_max without a word."""
    _refused(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], *words)


def test_a_voltage_within_some_limit_of_the_sweep_is_kept(tmp_path):
    assert check(["simulate", "--controller", "none", "--voltage", "-10"]) == 0
    assert check(["sweep", "--controller", "none", "--param", "voltage=0:12:3", "--param",
                  "v_max=6:12:2", "--out", str(tmp_path / "s")]) == 0


def test_a_switch_swept_beyond_on_is_refused(capsys, tmp_path):
    """``--param filter=0:2:3`` used to run filter=2 as on."""
    _refused(capsys, ["sweep", "--param", "filter=0:2:3", "--out", str(tmp_path / "s")],
             "filter=2", "0 or 1")
    assert check(["sweep", "--param", "filter=0:1:2", "--out", str(tmp_path / "s")]) == 0


def test_tune_needs_a_controller_with_feedback(capsys, tmp_path):
    _refused(capsys, ["tune", "--controller", "none", "--out", str(tmp_path / "t")],
             "--controller none", "constant voltage")
    # catch only says when a run counts as caught, unless there is a hand-over to the LQR
    _refused(capsys, ["tune", "--controller", "tecs", "--param", "catch=0.2:0.5", "--out",
                      str(tmp_path / "t")], "catch")
    assert "catch" not in [d.name for d in search_space("tecs")]
    assert "catch" in [d.name for d in search_space("tecs+lqr")]
    assert "fl_dp" not in tunable_keys("quanser") and "fl_dp" in tunable_keys("tecs")
    assert "fl_dp" in tunable_keys("quanser+lqr")  # its LQR is designed on the damped model


def test_a_gain_set_given_twice_is_refused(capsys):
    """``robustness --gains X --gains X`` used to repeat a row of the table."""
    _refused(capsys, ["robustness", "--gains", "tecs-robust", "--gains", "tecs-robust"],
             "--gains tecs-robust", "twice")
    assert check(["robustness", "--gains", "tecs-robust", "--gains",
                  "tecs-robust-strong"]) == 0


def test_a_seed_that_nothing_reads_is_warned(capsys, tmp_path):
    assert check(["simulate", "--seed", "5"]) == 0
    _one_line(capsys.readouterr().err, "warning", "--seed has no effect")
    assert check(["simulate"]) == 0 and capsys.readouterr().err == ""
    assert check(["sweep", "--seed", "5", "--param", "kappa=-3:-1:2", "--out",
                  str(tmp_path / "s")]) == 0
    _one_line(capsys.readouterr().err, "warning", "--seed has no effect", "--sample")
    for extra in (["--sample", "kappa=-3:-1", "--samples", "2"],
                  ["--param", "noise_alpha=0:1e-3:2"]):
        assert check(["sweep", "--seed", "5", *extra, "--out", str(tmp_path / "s")]) == 0
        assert capsys.readouterr().err == ""


def test_an_output_suffix_in_capitals(capsys, tmp_path):
    """``--output RUN.NPZ`` passed the checks, then was refused after the run."""
    path = tmp_path / "RUN.NPZ"
    assert main(["simulate", "--t-final", "0.1", "--output", str(path)]) == 0
    assert list(np.load(path))[:2] == ["t", "theta"]


def test_a_full_disk_in_the_second_process_of_reproduce_is_a_write_failure(monkeypatch):
    """The second lane reports a write that failed for want of room as such (exit 1 and the
    files removed by the first process), not as a failed experiment."""
    def full(ctx, name, i, total):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/out/fig3.png")

    monkeypatch.setattr(parallel, "run_one", full)
    msgs: list[tuple] = []
    parallel.second_lane(msgs.append, {"out": "unused"}, ["fig3"], {"fig3": 1}, 1,
                         notices=False)
    assert ("failed_write", (errno.ENOSPC, os.strerror(errno.ENOSPC), "/out/fig3.png")) in msgs
    assert msgs[-1] == ("end",) and msgs[-2][0] == "error"


def test_a_stored_search_that_does_not_replay_is_one_line(tmp_path, capsys):
    """A search of one gain stored before the pad (or by another cma) cannot be replayed: one
    line and exit 2, not an internal error."""
    argv = ["tune", "--param", "kappa=-3:-1", "--budget", "4", "--samples", "3", "--heldout",
            "2", "--t-final", "6", "--out", str(tmp_path / "t"), "--quiet"]
    assert main(argv) == 0
    state = tmp_path / "t" / "tune.json"
    body = json.loads(state.read_text())
    body["generations"][0]["x"] = [[0.5] for _ in body["generations"][0]["x"]]
    state.write_text(json.dumps(body))
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 2
    _one_line(capsys.readouterr().err, "--resume", "generation 1", "new --out")
