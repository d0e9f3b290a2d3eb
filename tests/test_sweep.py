"""``furuta sweep``: parsing, run semantics (plant mismatch, common random numbers), the
region-of-attraction symmetry, chunked storage and resume, and bad input."""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest

import furuta.studies.sweep.backends as sb
from furuta import CONTROLLERS, Params, __version__, build_controller, simulate
from furuta.cli import main
from furuta.control.feedback_linearization import controller_model, fl_dp_params
from furuta.control.registry import is_python, planned
from furuta.plant.dynamics import plant_array
from furuta.sim.batch import metrics_table
from furuta.sim.sensors import Sensors
from furuta.studies.sweep.definition import (
    GridDim,
    SampleDim,
    SweepDefinition,
    SweepError,
    canonical,
    definition_hash,
    kind_of,
    parse_grid,
    parse_sample,
)
from furuta.studies.sweep.prepare import compute_chunk, prepared
from furuta.studies.sweep.store import CHUNK_DIR, definition_file
from furuta.studies.sweep.table import SweepResult
from furuta.studies.sweep.validate import make_definition

# A small sweep exercising a gain grid, a sampled initial state and a sampled plant mismatch:
# 3 grid points x 4 samples = 12 runs of 2 s, in 6 chunks of 2.
SPEC = ["--param", "kappa=-2:-1:3", "--sample", "alpha0=2.6:3.7", "--sample", "mc_Mp=-20:20",
        "--samples", "4", "--seed", "7", "--t-final", "2", "--quiet"]


def sweep(out, *extra, spec=SPEC) -> int:
    return main(["sweep", *spec, "--out", str(out), *extra])


def table(out):
    return pq.read_table(os.path.join(out, "runs.parquet"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted local run of SPEC in chunks of 2."""
    out = tmp_path_factory.mktemp("ref") / "sweep"
    assert sweep(out, "--chunk-size", "2") == 0
    return out


# ---- parsing -----------------------------------------------------------------------------------
def test_parse_grid_and_sample():
    g = parse_grid("alpha_dot0=-6:6:41")
    assert (g.name, g.start, g.stop, g.n) == ("alpha_dot0", -6.0, 6.0, 41)
    assert g.values()[20] == 0.0 and len(g.values()) == 41
    assert parse_grid("kappa=-1.5:-1.5:1").values().tolist() == [-1.5]
    assert parse_grid(" Dr = 0 : 1e-3 : 3 ").values().tolist() == [0.0, 5e-4, 1e-3]
    assert parse_sample("mc_Mp=-10:10") == SampleDim("mc_Mp", -10.0, 10.0)
    bad = ["kappa", "kappa=1:2", "kappa=1:2:3:4", "kappa=a:2:3", "kappa=1:2:0", "kappa=1:2:-3",
           "kappa=1:2:2.5", "kappa=1:inf:3", "=1:2:3", "kapa=1:2:3", "kappa=1::3"]
    for spec in bad:
        with pytest.raises(SweepError):
            parse_grid(spec)
    for spec in ["kappa=2:1", "kappa=1:1", "kappa=1", "kappa=nan:1", "Mpp=1:2"]:
        with pytest.raises(SweepError):
            parse_sample(spec)
    with pytest.raises(SweepError, match="did you mean kappa"):
        parse_grid("kapa=1:2:3")


def test_names_cover_gains_states_plant_parameters_and_rate():
    assert {kind_of(n) for n in ("kappa", "k_theta", "catch", "release", "af_k", "q_ke",
                                 "lqr_r", "kick_voltage", "kick_time")} == {"gain"}
    assert {kind_of(n) for n in ("alpha0", "theta0", "alpha_dot0", "theta_dot0")} == {"x0"}
    assert {kind_of(n) for n in ("Mp", "Lp", "Dr", "Dp", "v_max", "tau_cp")} == {"plant"}
    assert kind_of("rate") == "rate" and kind_of("mc_Rm") == "mc"
    assert {kind_of(n) for n in ("counts", "filter", "wc_alpha", "delay", "noise_alpha",
                                 "jitter")} == {"sensor"}
    with pytest.raises(SweepError):
        kind_of("mc_kappa")


def test_grid_is_the_cartesian_product_last_fastest():
    grid = [GridDim("kappa", -2, -1, 3), GridDim("Dr", 0, 1e-4, 2), GridDim("alpha0", 0, 1, 4)]
    d = make_definition(grid=grid, t_final=1.0)
    got = prepared(d).inputs(0, d.n_runs)
    want = list(itertools.product(*(g.values() for g in grid)))
    assert d.n_runs == 24
    assert np.array_equal(np.column_stack([got[g.name] for g in grid]), np.array(want))


def test_random_samples_uniform_seeded_per_run_and_common_to_grid_points():
    d = make_definition(grid=[GridDim("kappa", -2, -1, 2)], samples=4000, seed=3,
                        sample=[SampleDim("alpha0", 2.0, 4.0), SampleDim("mc_Rm", -5, 5)],
                        t_final=1.0)
    prep = prepared(d)
    v = prep.inputs(0, 8000)
    a = v["alpha0"]
    assert a.min() >= 2.0 and a.max() < 4.0
    # common random numbers: grid point 1 sees exactly the draws of grid point 0
    assert np.array_equal(a[:4000], a[4000:]) and np.array_equal(v["kappa"][:4000], [-2] * 4000)
    x = np.sort((a[:4000] - 2.0) / 2.0)
    n = len(x)
    assert abs(x.mean() - 0.5) < 4 / np.sqrt(12 * n)  # 4 standard errors
    ks = max(np.max(np.arange(1, n + 1) / n - x), np.max(x - np.arange(n) / n))
    assert ks < 1.63 / np.sqrt(n)  # Kolmogorov-Smirnov, 1 % level
    assert abs(np.corrcoef(a[:4000], v["mc_Rm"][:4000])[0, 1]) < 4 / np.sqrt(n)  # independent
    # a run's values do not depend on how the runs are split into chunks
    parts = [prep.inputs(a0, b0) for a0, b0 in ((0, 13), (13, 4100), (4100, 8000))]
    assert np.array_equal(np.concatenate([p["alpha0"] for p in parts]), a)
    other = prepared(dataclasses.replace(d, seed=4)).inputs(0, 10)["alpha0"]
    assert not np.any(other == a[:10])


def test_mc_option_perturbs_the_main_plant_parameters():
    d = make_definition(mc=5.0, samples=10, t_final=1.0)
    assert [s.name for s in d.sample] == ["mc_" + p for p in
                                          ("Mp", "Lp", "Lr", "Jp", "Jr", "Rm", "kt", "km",
                                           "Dr", "Dp")]
    assert all((s.low, s.high) == (-5.0, 5.0) for s in d.sample)


# ---- the definition: file format and hash -------------------------------------------------------
# DIR/sweep.json of `furuta sweep --param kappa=-3:-0.5:3 --t-final 0.5 --out DIR`, written by the
# code before the sweep became a package (furuta 0.1.0): the format that old folders resume from.
GOLDEN_VERSION = "0.1.0"
GOLDEN_SWEEP_JSON = """{
 "definition": {
  "format": 1,
  "furuta_version": "0.1.0",
  "controller": "tecs+lqr",
  "plant": "paper",
  "preset": "qube-servo-2",
  "sets": [],
  "fidelity": "ideal",
  "rate": 1000.0,
  "substeps": 1,
  "controller_plant": "paper",
  "compensate_damping": false,
  "gains": {},
  "x0": [
   0.0,
   0.1,
   0.0,
   0.0
  ],
  "t_final": 0.5,
  "grid": [
   {
    "name": "kappa",
    "start": -3.0,
    "stop": -0.5,
    "n": 3
   }
  ],
  "sample": [],
  "samples": 1,
  "seed": 0,
  "mc": null,
  "chunk_size": 16,
  "n_runs": 3
 },
 "hash": "a958b779e949270e"
}
"""
# make_definition(**RICH) of the original code, in sweep.json's key order, and its hash
RICH = dict(controller="astrom+lqr", plant="rigid", sets=[("Dp", 5e-4), ("v_max", 8.0)],
            fidelity="realistic", rate=500.0, substeps=2, compensate_damping=True, fl_dp=1.5e-3,
            gains={"af_k": 40.0, "catch": 0.4, "lqr_q": (1.0, 2.0, 0.5, 0.25), "arm_limit": 0.0},
            x0=(0.0, 2.9, 0.0, 0.5), t_final=3.0,
            grid=[parse_grid("af_k=20:60:3"), parse_grid("delay=0:2:3")],
            sample=[parse_sample("noise_alpha=0:0.002"), parse_sample("mc_Mp=-5:5")],
            samples=7, seed=42, mc=10.0, chunk_size=5)
RICH_JSON = (
    '{"format":1,"furuta_version":"0.1.0","controller":"astrom+lqr","plant":"rigid","preset":'
    '"qube-servo-2","sets":[["Dp",0.0005],["v_max",8.0]],"fidelity":"realistic","rate":500.0,'
    '"substeps":2,"controller_plant":"paper","compensate_damping":true,"gains":{"af_k":40.0,"'
    'catch":0.4,"lqr_q":[1.0,2.0,0.5,0.25],"arm_limit":0.0},"x0":[0.0,2.9,0.0,0.5],"t_final":'
    '3.0,"grid":[{"name":"af_k","start":20.0,"stop":60.0,"n":3},{"name":"delay","start":0.0,"'
    'stop":2.0,"n":3}],"sample":[{"name":"noise_alpha","low":0.0,"high":0.002},{"name":"mc_Mp'
    '","low":-5.0,"high":5.0},{"name":"mc_Lp","low":-10.0,"high":10.0},{"name":"mc_Lr","low":'
    '-10.0,"high":10.0},{"name":"mc_Jp","low":-10.0,"high":10.0},{"name":"mc_Jr","low":-10.0,'
    '"high":10.0},{"name":"mc_Rm","low":-10.0,"high":10.0},{"name":"mc_kt","low":-10.0,"high"'
    ':10.0},{"name":"mc_km","low":-10.0,"high":10.0},{"name":"mc_Dr","low":-10.0,"high":10.0}'
    ',{"name":"mc_Dp","low":-10.0,"high":10.0}],"samples":7,"seed":42,"mc":10.0,"fl_dp":0.001'
    '5,"chunk_size":5,"n_runs":63}')
RICH_HASH = "ce772ada247ad8f3"


def _at_version(text: str) -> str:
    return text.replace(f'"furuta_version": "{GOLDEN_VERSION}"',
                        f'"furuta_version": "{__version__}"')


def test_definition_file_and_hash_are_byte_for_byte_the_original_ones():
    golden = json.loads(GOLDEN_SWEEP_JSON)
    old = SweepDefinition.from_dict(golden["definition"])
    assert old.hash == golden["hash"] == definition_hash(golden["definition"])
    assert definition_file(old) == GOLDEN_SWEEP_JSON.encode()
    made = make_definition(grid=[parse_grid("kappa=-3:-0.5:3")], t_final=0.5)
    assert dataclasses.replace(made, furuta_version=GOLDEN_VERSION) == old
    assert definition_file(made) == _at_version(GOLDEN_SWEEP_JSON).encode()
    # every kind of field, the gains in the order given (sweep.json keeps it, the hash not)
    rich = dataclasses.replace(make_definition(**RICH), furuta_version=GOLDEN_VERSION)
    assert rich.hash == RICH_HASH and rich.to_json() == canonical(json.loads(RICH_JSON))
    want = {"definition": json.loads(RICH_JSON), "hash": RICH_HASH}
    assert definition_file(rich) == (json.dumps(want, indent=1) + "\n").encode()
    for d in (old, made, rich):
        back = SweepDefinition.from_json(d.to_json())
        assert back == d and back.hash == d.hash and back.to_json() == d.to_json()
        assert SweepDefinition.from_dict(d.to_dict()).to_dict() == d.to_dict()
    with pytest.raises(SweepError):
        SweepDefinition.from_dict({**golden["definition"], "n_runs": 4})
    with pytest.raises(SweepError):
        SweepDefinition.from_dict({**golden["definition"], "colour": "red"})


def test_a_folder_of_the_original_code_resumes(tmp_path):
    """sweep.json as the original code wrote it (at this version): ``--resume`` accepts it,
    leaves it as it is and computes the missing chunk; the table is that of a fresh run."""
    args = ["--param", "kappa=-3:-0.5:3", "--t-final", "0.5", "--quiet"]
    old = tmp_path / "old"
    old.mkdir()
    (old / "sweep.json").write_text(_at_version(GOLDEN_SWEEP_JSON))
    assert main(["sweep", *args, "--out", str(old), "--resume"]) == 0
    assert (old / "sweep.json").read_text() == _at_version(GOLDEN_SWEEP_JSON)
    assert main(["sweep", *args, "--out", str(tmp_path / "new")]) == 0
    assert table(old).equals(table(tmp_path / "new"))
    if __version__ == GOLDEN_VERSION:
        assert json.loads((old / "summary.json").read_text())["hash"] == "a958b779e949270e"


def test_a_sweep_of_a_planned_controller_refuses_its_gains():
    with pytest.raises(SweepError, match=r"kappa has no effect on --controller traj\+lqr"):
        make_definition(controller="traj+lqr", gains={"kappa": -2.0}, t_final=1.0, check=False)

def test_controllers_are_the_registry_controllers():
    """One registry build per model and LQR weight, the other gains replaced: every packed
    row is the registry's own ``build_controller(...).pack()``."""
    base = {"kappa": -2.0, "arm_limit": 0.0, "lqr_q": (2.0, 1.0, 0.5, 0.5)}
    for name in CONTROLLERS:
        if planned(name) or is_python(name):  # planned ones: tests/test_sweep_tracking.py;
            continue                              # Python ones cannot run in the batch engine
        d = make_definition(controller=name, gains=base, t_final=1.0)
        prep = prepared(d)
        for changes in ({}, {"catch": 0.3}, {"lqr_r": 3.0, "kappa": -1.0}, {"af_k": 33.0},
                        {"release": 0.6, "k_theta": 55.0, "q_ke": 40.0}, {"fl_dp": 1e-3},
                        {"lqr_r": 0.5, "fl_dp": 2e-3, "catch": 0.25}):
            g = {**base, **changes}
            fl_dp = g.pop("fl_dp", None)
            params, compensate = fl_dp_params(Params(), fl_dp, False)
            pm = controller_model(plant_array(params), compensate)
            want = build_controller(name, pm, lqr_q=g.pop("lqr_q"), **g).pack()
            assert np.array_equal(prep.controller_row(changes), want), (name, changes)
    with pytest.raises(SweepError, match="unknown controller gain"):
        make_definition(gains={"kapa": 1.0}, t_final=1.0)


def test_sweep_result_reads_the_folder(reference):
    res = SweepResult.load(reference)
    summary = json.loads((reference / "summary.json").read_text())
    assert res.summary == summary and res.definition.hash == summary["hash"] == res.hash
    assert (res.runs, res.success_rate, res.files) == (12, summary["success_rate"],
                                                       summary["files"])
    assert res.best_grid_point == summary["best_grid_point"]
    df = res.to_pandas()
    assert df.equals(table(reference).to_pandas()) and len(df) == res.runs
    ax = res.plot()
    assert ax.get_xlabel() == "kappa" and len(ax.lines) >= 1
    from matplotlib.figure import Figure

    ax2 = Figure().subplots()
    assert res.plot(ax=ax2) is ax2


def test_the_command_line_does_not_load_heavy_modules():
    code = ("import sys; from furuta.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('pandas', 'pyarrow', 'matplotlib', 'dask', "
            "'distributed') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


# ---- run semantics -----------------------------------------------------------------------------
def test_swept_plant_changes_the_plant_only_and_runs_equal_single_simulations():
    """Mp and kappa swept: each run is bit for bit ``simulate`` with the perturbed plant and the
    controller designed on the nominal model (the mismatch is the point of the study)."""
    d = make_definition(grid=[GridDim("Mp", 0.020, 0.030, 3), GridDim("kappa", -2.0, -1.5, 2),
                              GridDim("rate", 500.0, 1000.0, 2)],
                        sample=[SampleDim("mc_Dr", -50, 50)], samples=2, t_final=2.0,
                        x0=(0.0, 2.9, 0.0, 0.5), chunk_size=5)
    js = d.to_json()
    met = np.concatenate([compute_chunk(js, k) for k in range(d.n_chunks)])
    inputs = prepared(d).inputs(0, d.n_runs)
    nominal = Params()
    pm = controller_model(plant_array(nominal))
    rows = metrics_table(met)
    for i in (0, 5, 11, 22):
        plant = nominal.with_(Mp=inputs["Mp"][i], Dr=nominal.Dr * (1 + inputs["mc_Dr"][i] / 100))
        c = build_controller("tecs+lqr", pm, kappa=inputs["kappa"][i])
        r = simulate(params=plant, controller=c, controller_params=nominal,
                     x0=(0.0, 2.9, 0.0, 0.5), t_final=2.0, rate=inputs["rate"][i])
        assert rows[i] == r.metrics
        matched = simulate(params=plant, controller=build_controller(
            "tecs+lqr", controller_model(plant_array(plant)), kappa=inputs["kappa"][i]),
            controller_params=plant, x0=(0.0, 2.9, 0.0, 0.5), t_final=2.0,
            rate=inputs["rate"][i])
        if inputs["Mp"][i] != nominal.Mp:
            assert rows[i] != matched.metrics  # the controller really kept the nominal model


def test_swept_sensors_change_the_sensors_only_and_runs_equal_single_simulations(tmp_path):
    """Command delay on a grid and pendulum angle noise sampled: each row is bit for bit
    ``simulate`` with those sensors and the run's seed."""
    out = tmp_path / "sens"
    assert main(["sweep", "--param", "delay=0:3:2", "--sample",
                 "noise_alpha=0:0.002", "--samples", "2", "--t-final", "9", "--x0",
                 "0", "0.1", "0", "0", "--quiet", "--out", str(out)]) == 0
    t = table(out).to_pandas()
    assert t["delay"].tolist() == [0.0, 0.0, 3.0, 3.0]
    for i in (0, 3):
        r = simulate(sensors=Sensors(delay=int(t["delay"][i]),
                                     noise_alpha=float(t["noise_alpha"][i])),
                     seed=int(t["seed"][i]), x0=(0.0, 0.1, 0.0, 0.0), t_final=9.0)
        assert r.metrics["caught_at"] == (None if np.isnan(t["caught_at"][i])
                                          else t["caught_at"][i])
        assert r.metrics["max_abs_theta"] == t["max_abs_theta"][i]
        assert r.metrics["final_state"] == [t[c][i] for c in ("final_theta", "final_alpha",
                                                              "final_theta_dot",
                                                              "final_alpha_dot")]
    assert len(set(t["max_abs_theta"])) == 4  # every run differs: the inputs were used


def test_lqr_region_of_attraction_is_point_symmetric_about_upright(tmp_path):
    """Eq. (1) with the odd motor, damping and LQR laws is invariant under x -> -x about the
    upright equilibrium, so the ROA map over (alpha0, alpha_dot0) is point-symmetric about
    (pi, 0); upright at rest is caught at t = 0 and balanced."""
    out = tmp_path / "roa"
    a = f"{np.pi - 0.6!r}:{np.pi + 0.6!r}:9"
    assert main(["sweep", "--controller", "lqr", "--param", f"alpha0={a}", "--param",
                 "alpha_dot0=-6:6:9", "--t-final", "3", "--quiet", "--out", str(out)]) == 0
    t = table(out).to_pandas()
    b = t["balanced"].to_numpy().reshape(9, 9)
    th = t["max_abs_theta"].to_numpy().reshape(9, 9)
    assert np.array_equal(b, b[::-1, ::-1])
    assert np.allclose(th, th[::-1, ::-1], rtol=1e-9)
    assert b[4, 4] and t["caught_at"][40] == 0.0
    assert 0 < b.mean() < 1  # the map has a boundary inside the window
    assert (out / "heatmap_success.png").stat().st_size > 1000
    assert (out / "heatmap_caught_at.png").stat().st_size > 1000


# ---- outputs, chunks and resume ----------------------------------------------------------------
def test_outputs_table_summary_and_plots(reference):
    t = table(reference)
    df = t.to_pandas()
    assert t.num_rows == 12 and df["run"].tolist() == list(range(12))
    for col in ("kappa", "alpha0", "mc_Mp", "Mp", "theta0", "rate", "seed", "status",
                "caught_at", "balanced", "final_theta", "final_alpha_dot", "catches", "falls"):
        assert col in df.columns
    assert np.allclose(df["Mp"], 0.024 * (1 + df["mc_Mp"] / 100), rtol=1e-15)
    stored = json.loads((reference / "sweep.json").read_text())
    summary = json.loads((reference / "summary.json").read_text())
    assert summary["hash"] == stored["hash"] == definition_hash(stored["definition"])
    assert json.loads(t.schema.metadata[b"furuta_sweep"]) == stored["definition"]
    assert summary["runs"] == 12 and summary["balanced"] == int(df["balanced"].sum())
    assert summary["success_rate"] == df["balanced"].mean()
    assert summary["caught"] == int(df["caught_at"].notna().sum())
    if summary["caught"]:
        assert summary["caught_at"]["median"] == df["caught_at"].median()
    assert sum(summary["status_counts"].values()) == 12
    for f in summary["files"]:
        assert (reference / f).stat().st_size > 0
    assert {"success_vs_kappa.png", "hist_samples.png", "hist_caught_at.png"} <= set(
        summary["files"])
    assert len(os.listdir(reference / CHUNK_DIR)) == 6


def test_table_does_not_depend_on_the_chunk_size(reference, tmp_path):
    assert sweep(tmp_path / "s", "--chunk-size", "5") == 0
    assert table(tmp_path / "s").equals(table(reference))


def test_interrupted_sweep_resumes_computing_only_missing_chunks(reference, tmp_path,
                                                                 monkeypatch):
    out = tmp_path / "s"
    real = sb.LocalBackend.run

    def two_then_interrupt(self, defn_json, chunks):
        for i, item in enumerate(real(self, defn_json, chunks)):
            if i == 2:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(sb.LocalBackend, "run", two_then_interrupt)
    assert sweep(out, "--chunk-size", "2") == 130
    assert len(os.listdir(out / CHUNK_DIR)) == 2 and not (out / "runs.parquet").exists()
    monkeypatch.setattr(sb.LocalBackend, "run", real)
    calls = []
    compute = sb.compute_chunk
    monkeypatch.setattr(sb, "compute_chunk", lambda js, k: calls.append(k) or compute(js, k))
    assert sweep(out, "--chunk-size", "2", "--resume") == 0
    assert sorted(calls) == [2, 3, 4, 5]
    assert table(out).equals(table(reference))
    calls.clear()
    assert sweep(out, "--chunk-size", "2", "--resume") == 0  # complete: nothing recomputed
    assert calls == [] and table(out).equals(table(reference))


# ``furuta ARGS`` in a subprocess whose local backend sleeps 0.4 s after each stored chunk
SLOW_FURUTA = """
import sys, time
import furuta.studies.sweep.backends as sb
from furuta.cli import main
real = sb.LocalBackend.run
def slow(self, defn_json, chunks):
    for item in real(self, defn_json, chunks):
        yield item  # the caller stores the chunk before asking for the next one
        time.sleep(0.4)
sb.LocalBackend.run = slow
sys.exit(main(sys.argv[1:]))
"""


def test_killed_subprocess_resumes_to_the_same_table(reference, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_FURUTA, "sweep", *SPEC, "--chunk-size",
                             "2", "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300  # the subprocess may have to compile the kernels
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            d = out / CHUNK_DIR
            if d.is_dir() and any(n.startswith("chunk-") for n in os.listdir(d)):
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    done = [n for n in os.listdir(out / CHUNK_DIR) if n.startswith("chunk-")]
    assert 1 <= len(done) < 6, done
    assert not (out / "runs.parquet").exists()
    assert sweep(out, "--chunk-size", "2", "--resume") == 0
    assert table(out).equals(table(reference))
    leftovers = [n for d in (out, out / CHUNK_DIR) for n in os.listdir(d) if n.startswith(".")]
    assert leftovers == []


def test_resume_refuses_a_changed_definition(reference, capsys):
    before = {n: os.path.getmtime(reference / n) for n in os.listdir(reference)}
    capsys.readouterr()
    assert sweep(reference, "--chunk-size", "2", "--resume", "--t-final", "3",
                 spec=SPEC[:-3]) == 2
    err = capsys.readouterr().err.strip()
    assert "different definition" in err and "t_final" in err and "\n" not in err
    assert sweep(reference, "--chunk-size", "2") == 2  # no --resume: a non-empty folder
    assert "not empty" in capsys.readouterr().err
    assert before == {n: os.path.getmtime(reference / n) for n in os.listdir(reference)}


# ---- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--param", "kappa=-2:-1"], "NAME=START:STOP:N"),
    (["--param", "kappa=-2:-1:0"], "N must be >= 1"),
    (["--param", "kappa=x:-1:3"], "not a number"),
    (["--param", "kapa=-2:-1:3"], "unknown sweep parameter"),
    (["--param", "kappa=-2:-1:3", "--param", "kappa=1:2:2"], "swept twice"),
    (["--param", "Mp=0.02:0.03:2", "--sample", "mc_Mp=-5:5", "--samples", "2"], "swept twice"),
    (["--sample", "kappa=-2:-1"], "--samples"),
    (["--sample", "kappa=-1:-2", "--samples", "3"], "LOW must be < HIGH"),
    (["--samples", "0"], "must be >= 1"),
    (["--param", "Mp=-0.01:0.03:3"], "must be > 0"),
    (["--param", "catch=0.1:4:3"], "gain catch must be in (0, 3.14159)"),
    (["--param", "rate=0:100:3"], "rate"),
    (["--mc", "150", "--samples", "3"], "--mc"),
    (["--controller", "pid"], "unknown controller"),
    (["--preset", "nope"], "unknown preset"),
    (["--scheduler", "localhost:8786"], "tcp://HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
    # (was "--t-final 100" on top of the "--t-final 1" below: one option given twice with
    # different values is refused now, issue 12)
    (["--param", "kappa=-2:-1:50000000"], "--yes"),
    (["--param", "delay=0:1:3"], "whole numbers"),
    (["--sample", "counts=0:2048", "--samples", "2"], "not --sample"),
    (["--param", "jitter=0:0.6:3"], "jitter must be < 0.5"),
    (["--param", "delay=0:40:2"], "delay must be 0..32"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, monkeypatch, args,
                                                        message):
    monkeypatch.setattr(sb, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "out"
    assert main(["sweep", "--t-final", "1", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and message in err[-1] and err[-1].startswith("furuta")
    assert all("Traceback" not in line for line in err)
    assert not out.exists()


def test_dry_run_estimates_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", "--param", "kappa=-2:-1:100000", "--t-final", "100", "--dry-run",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "100000 runs" in err and "estimated" in err and not out.exists()


def test_a_preset_file_keeps_its_own_realism_values_under_a_fidelity_as_simulate_does(tmp_path):
    """``--preset-file F --fidelity realistic``: the file's identified dry friction, cable and
    rotor values stay (the fidelity adds its sensors only: the file describes the unit), in
    ``furuta sweep`` exactly as in ``furuta simulate``; a ``--set`` value wins over both.  A
    sweep run is then bit for bit the simulate run."""
    from furuta.cli.build import resolve_params
    from furuta.plant.params import FILE_PREFIX, get_preset
    from furuta.sim.fidelity import QS2_EFFECTS

    f = tmp_path / "unit.json"
    f.write_text(json.dumps({"format": "furuta-preset/1", "base_preset": "qube-servo-3",
                             "params": {"tau_cr": 5.5e-4, "k_cable": 1.0e-3, "Dr": 3e-4}}))
    key = FILE_PREFIX + str(f)
    d = make_definition(grid=[GridDim("kappa", -1.5, -1.5, 1)], preset=key,
                        fidelity="realistic", sets=[("Jm", 2e-6)], t_final=1.0,
                        x0=(0.0, 0.1, 0.0, 0.0))
    p = prepared(d).params
    assert (p.tau_cr, p.k_cable, p.Dr, p.Jm) == (5.5e-4, 1.0e-3, 3e-4, 2e-6)
    assert p.tau_cp == get_preset(key).tau_cp != QS2_EFFECTS["tau_cp"]  # the file's base
    assert prepared(d).sensors != prepared(dataclasses.replace(d, fidelity="ideal")).sensors
    args = SimpleNamespace(preset=key, preset_file=None, fidelity="realistic",
                           sets=[("Jm", 2e-6)], v_max=None)
    assert resolve_params(args)[0] == p
    met = compute_chunk(d.to_json(), 0)
    ctrl = build_controller("tecs+lqr", controller_model(plant_array(prepared(d).nominal)),
                            kappa=-1.5)
    r = simulate(params=p, controller=ctrl, controller_params=prepared(d).nominal,
                 sensors=prepared(d).sensors, x0=(0.0, 0.1, 0.0, 0.0), t_final=1.0)
    assert metrics_table(met)[0] == r.metrics
