"""``furuta sweep --controller traj+lqr``: one plan per distinct rate, margin and sensor chain
of the sweep's runs, made before the batch (docs/sweeps.md, docs/tracking.md), each run the run
``furuta simulate`` gives; the bound on the number of plans and the one-line refusals.

The plans are the command's own (full meshes), loaded from the design cache after their first
solve, as in tests/test_tracking_cli.py."""

import json

import numpy as np
import pandas as pd
import pytest

import furuta.studies.optimal.tracking as tracking
from furuta.cli import check, main
from furuta.studies.sweep import SweepDefinition, make_definition, parse_grid
from furuta.studies.sweep.planned import MAX_PLANS
from furuta.studies.sweep.prepare import compute_chunk, prepared


@pytest.fixture
def plans(monkeypatch):
    """The settings of every plan made, in order (a wrapper of the planner)."""
    made = []
    plan = tracking.traj_lqr_controller

    def counted(model, **options):
        made.append((options["rate"], options["margin"]))
        return plan(model, **options)

    monkeypatch.setattr(tracking, "traj_lqr_controller", counted)
    return made


def _metrics(row: pd.Series) -> dict:
    final = [row[f"final_{k}"] for k in ("theta", "alpha", "theta_dot", "alpha_dot")]
    out = {k: row[k] for k in ("status", "caught_at", "balanced", "max_abs_theta",
                               "peak_abs_voltage", "rms_voltage", "energy_v2", "swings",
                               "t_end", "catches", "falls")}
    return {**out, "final_state": final}


def test_each_run_is_the_simulate_run_and_the_plant_shares_one_plan(tmp_path, plans, capsys):
    out = tmp_path / "sweep"
    argv = ["--controller", "traj+lqr", "--fidelity", "realistic", "--t-final", "1.5"]
    assert main(["sweep", *argv, "--param", "Mp=0.022:0.026:3", "--out", str(out),
                 "--quiet"]) == 0
    err = capsys.readouterr().err
    # the plant's parameter changes the plant only: one plan for the three runs, announced
    assert plans == [(1000.0, 0.85)]
    assert "plan 1/1 at 1000 Hz, margin 0.85" in err
    df = pd.read_parquet(out / "runs.parquet")
    assert len(df) == 3 and df["balanced"].all()
    for _, row in df.iterrows():
        capsys.readouterr()
        assert main(["simulate", *argv, "--set", f"Mp={row['Mp']!r}", "--controller-preset",
                     "qube-servo-2", "--json"]) == 0
        ref = json.loads(capsys.readouterr().out)
        assert _metrics(row) == {k: ref[k] for k in _metrics(row)}  # to the bit
    # the stored definition does not name a margin it was not given (so the hashes of the
    # other sweeps are unchanged): the default is the controller's
    assert "margin" not in json.loads((out / "sweep.json").read_text())["definition"]


def test_a_swept_margin_is_a_plan_per_value(plans):
    defn = make_definition(controller="traj+lqr", t_final=1.0,
                           grid=[parse_grid("margin=0.8:0.85:2"), parse_grid("Jr=4e-5:5e-5:2")])
    assert SweepDefinition.from_json(defn.to_json()) == defn
    prep = prepared(defn)
    assert prep.plan_all() == 2 and sorted(plans) == [(1000.0, 0.8), (1000.0, 0.85)]
    met = compute_chunk(defn.to_json(), 0)
    tables = prep.tables(0, 4)  # margin is the slower axis: runs 0, 1 at 0.8, runs 2, 3 at 0.85
    assert tables[0] is tables[1] and tables[2] is tables[3]
    assert not np.array_equal(tables[0][:64], tables[2][:64])
    assert len(plans) == 2  # the chunk used the plans made before it
    # a lower margin plans a slower swing-up (docs/tracking.md): caught later on each plant
    caught = met[:, 0]
    assert caught[0] > caught[2] and caught[1] > caught[3]


def test_the_sensor_chain_counts_only_what_the_observer_reads(plans):
    """The observer reads the velocity filter (on: the angles only), the encoder and the angle
    noise; the command delay and the filter's cut-off change the run, not the plan."""
    defn = make_definition(controller="traj+lqr", t_final=1.0, check=False,
                           grid=[parse_grid("filter=0:1:2"), parse_grid("delay=0:2:3"),
                                 parse_grid("wc_alpha=50:100:2")])
    assert [v["filter"] for v in prepared(defn).plan_settings()] == [0.0, 1.0]
    assert plans == []  # counted without planning


def test_too_many_plans_are_refused_in_one_line(tmp_path, plans, capsys):
    n = MAX_PLANS + 1
    assert check(["sweep", "--controller", "traj+lqr", "--param", f"rate=500:1000:{n}",
                  "--t-final", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"needs {n} plans" in err[0] and "fewer values of rate" in err[0]
    assert plans == [] and not (tmp_path / "o").exists()


def test_a_plan_ipopt_cannot_solve_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    from furuta.studies.optimal.tracking.design import PlanError

    def unsolved(*_a, **_k):
        raise PlanError("the plan at 8.5 V was not solved (IPOPT Maximum_Iterations_Exceeded)")

    monkeypatch.setattr(tracking, "traj_lqr_controller", unsolved)
    rc = main(["sweep", "--controller", "traj+lqr", "--param", "Mp=0.024:0.025:2",
               "--t-final", "1", "--out", str(tmp_path / "o"), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "Maximum_Iterations_Exceeded" in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, words", [
    (["--margin", "0.8"], ("--margin is an option of --controller traj+lqr",)),
    (["--param", "margin=0.8:0.9:2"], ("margin", "--controller traj+lqr")),
    (["--controller", "traj+lqr", "--kappa", "-2"], ("--kappa", "traj+lqr")),
    (["--controller", "traj+lqr", "--param", "kappa=-3:-1:2"], ("kappa", "traj+lqr")),
    (["--controller", "traj+lqr", "--param", "fl_dp=0:1e-3:2"], ("fl_dp", "traj+lqr")),
    (["--controller", "traj+lqr", "--margin", "1.5"], ("--margin", "(0, 1]")),
    (["--controller", "traj+lqr", "--param", "margin=0.5:1.2:2"], ("margin", "(0, 1]")),
    (["--controller", "traj+lqr", "--margin", "0.8", "--param", "margin=0.8:0.9:2"],
     ("--margin also sets",)),
])
def test_bad_options_are_one_line(argv, words, tmp_path, plans, capsys):
    assert check(["sweep", *argv, "--t-final", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert plans == []


def test_tune_refuses_traj_lqr_and_names_the_sweep_to_run(tmp_path, capsys):
    assert check(["tune", "--controller", "traj+lqr", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no gains to tune" in err[0] and "--margin" in err[0], err
    assert "furuta sweep --controller traj+lqr --param margin=" in err[0]
