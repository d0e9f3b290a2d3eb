"""The robustness study: the uncertainty set, the success criterion, the batch bookkeeping
(every grid run is the single run it stands for), the CLI, and the TECS mechanism the study
found (second-order pumping that loses to pendulum damping; the FL damping term that fixes it)."""

import json
import math

import numpy as np
import pytest

from furuta import get_preset
from furuta.cli import main
from furuta.plant.dynamics import plant_array, wrap
from furuta.sim.fidelity import apply_fidelity
from furuta.sim.metrics import (
    M_CAUGHT,
    M_LAST_BAD,
    M_MAX_TH,
    M_STATUS,
    M_T_END,
    N_MET,
    STATUS_ARM_LIMIT,
    STATUS_OK,
)
from furuta.sim.sensors import IDEAL
from furuta.studies.robustness import (
    ALPHA0_MAX,
    HOLD,
    LOG_UNIFORM,
    REL_SPREAD,
    SCALED,
    StudyController,
    robust_tecs,
    run_grid,
    run_study,
    sample_uncertainty,
    study_controllers,
    success_mask,
    summarize,
    wilson_interval,
    write_outputs,
)


def test_uncertainty_set_is_reproducible_and_inside_its_ranges():
    a, b = sample_uncertainty(400, seed=4), sample_uncertainty(400, seed=4)
    assert a.params == b.params and np.array_equal(a.x0, b.x0)
    assert sample_uncertainty(400, seed=5).params != a.params
    base, _ = apply_fidelity(get_preset("qube-servo-2"), "realistic")
    for name in SCALED:
        r = np.array([getattr(p, name) for p in a.params]) / getattr(base, name)
        assert r.min() >= 1 - REL_SPREAD and r.max() <= 1 + REL_SPREAD
        assert r.min() < 1 - 0.8 * REL_SPREAD and r.max() > 1 + 0.8 * REL_SPREAD
    for name, (lo, hi) in LOG_UNIFORM.items():
        v = np.log(np.array([getattr(p, name) for p in a.params]))
        assert v.min() >= math.log(lo) and v.max() <= math.log(hi)
        # log-uniform: the median sits at the geometric mean of the range
        assert abs(np.median(v) - 0.5 * math.log(lo * hi)) < 0.15 * math.log(hi / lo)
    assert np.all(np.abs(a.x0[:, 1]) <= ALPHA0_MAX) and np.all(a.x0[:, [0, 2, 3]] == 0)
    assert sorted(np.unique(a.rate)) == [500.0, 1000.0] and np.sum(a.rate == 500.0) == 200
    assert np.all(a.substeps * 1e-3 * a.rate == 1.0)  # always 1 ms RK4 steps
    assert {p.Jm for p in a.params} == {base.Jm}


def _row(changes=None):
    m = np.zeros(N_MET)
    m[M_STATUS] = STATUS_OK
    m[M_T_END] = 20.0
    m[M_CAUGHT] = 5.0
    m[M_LAST_BAD] = 6.0
    m[M_MAX_TH] = 1.0
    for k, v in (changes or {}).items():
        m[k] = v
    return m


def test_success_criterion_boundaries():
    rows = np.array([
        _row(),                                # caught at 5 s, settled after 6 s
        _row({M_CAUGHT: 17.0, M_LAST_BAD: 17.0}),  # exactly 3 s held: success
        _row({M_CAUGHT: 17.2, M_LAST_BAD: 17.2}),  # caught too late
        _row({M_LAST_BAD: 17.5}),            # caught, but out of tolerance in the last 3 s
        _row({M_STATUS: STATUS_ARM_LIMIT}),  # safety stop
        _row({M_MAX_TH: 0.75 * math.pi}),    # touched 135 deg
        _row({M_CAUGHT: np.nan}),            # never caught
    ])
    assert success_mask(rows).tolist() == [True, True, False, False, False, False, False]
    s = summarize(rows)
    assert s["modes"] == {"success": 2, "arm_limit": 2, "diverged": 0, "not_caught": 2,
                          "dropped": 1}
    assert s["swing_up_time"]["median"] == pytest.approx(11.0)
    assert HOLD == 3.0


def test_wilson_interval():
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == 1.0
    # every n: an observed rate of 0 or 1 lies inside its interval exactly (6/6 used to give an
    # upper end of 1 - 1e-16, below the rate)
    for n in range(1, 400):
        assert wilson_interval(n, n)[1] == 1.0 and wilson_interval(0, n)[0] == 0.0
        for k in (0, n // 3, n):
            lo, hi = wilson_interval(k, n)
            assert lo <= k / n <= hi


def test_every_grid_run_is_the_single_run_it_stands_for():
    samples = sample_uncertainty(3, seed=1)
    scs = [study_controllers()[1], robust_tecs("strong")]  # paper TECS, FL-damping variant
    _, sens = apply_fidelity(get_preset("qube-servo-2"), "realistic")
    grid = run_grid(samples, [sc.pack() for sc in scs], ("paper", "rigid"), sens, t_final=2.0)
    assert grid.shape == (2, 2, 3, N_MET)
    for i, kind in enumerate(("paper", "rigid")):
        for j, sc in enumerate(scs):
            for k in (0, 2):
                r = sc.simulate(samples.params[k], plant=kind, x0=samples.x0[k], t_final=2.0,
                                rate=float(samples.rate[k]), substeps=int(samples.substeps[k]),
                                sensors=sens, seed=int(samples.seeds[k]))
                assert r.metrics["max_abs_theta"] == grid[i, j, k, M_MAX_TH]
                assert np.array_equal(r.metrics["final_state"], grid[i, j, k, 14:18])
    assert not np.array_equal(grid[0, 0], grid[0, 1])


def test_study_outputs_and_consistency(tmp_path):
    study = run_study(4, seed=2, plants=("paper",), progress=False, t_final=9.0)
    write_outputs(study, tmp_path)
    df = study.to_pandas()
    assert list(df["label"]) == [r["label"] for r in study.results]
    assert df["success_rate"].tolist() == [r["success_rate"] for r in study.results]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["robustness.json", "robustness.md", "robustness_damping.png",
                     "robustness_max_theta.png", "robustness_success.png",
                     "robustness_swingup_time.png"]
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert len(data["results"]) == len(study_controllers())
    for row in study["results"]:
        met = study["metrics"][(row["label"], "paper")]
        assert row["successes"] == int(success_mask(met).sum())
        assert sum(row["modes"].values()) == row["n"] == 4
    printed = {r["label"]: r for r in study["results"]}["TECS printed (kappa=+1.5)"]
    assert printed["successes"] == 0  # the printed sign removes energy (docs/sign-of-kappa)
    assert "| TECS robust (gentle) | paper |" in (tmp_path / "robustness.md").read_text()


def test_cli_robustness(tmp_path, capsys):
    out = tmp_path / "rob"
    assert main(["robustness", "--samples", "2", "--plants", "paper", "--out", str(out),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["settings"]["n_samples"] == 2 and (out / "robustness.md").exists()
    assert main(["robustness", "--plants", "bogus"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown plant" in err[0]
    assert main(["robustness", "--out", str(tmp_path / "no" / "such")]) == 2
    assert main(["robustness", "--samples", "0"]) == 2
    assert not (tmp_path / "no").exists()


# ---- the mechanism -------------------------------------------------------------------------
def _tecs_run(sc: StudyController, **changes):
    nominal = get_preset("qube-servo-2")
    return sc.simulate(nominal.with_(**changes), x0=(0.0, 0.1, 0.0, 0.0), t_final=20.0,
                       sensors=IDEAL)


def test_pendulum_damping_stalls_the_paper_tecs_and_the_fl_damping_term_restores_it():
    stalled = _tecs_run(study_controllers()[1], Dp=1e-4)
    assert stalled.metrics["caught_at"] is None
    err = np.abs(wrap(stalled.x[-4000:, 1] - np.pi))
    assert err.min() > 0.5  # a limit cycle well short of the catch region
    for kind in ("gentle", "strong"):
        fixed = _tecs_run(robust_tecs(kind), Dp=1e-4)
        assert fixed.metrics["balanced"] and fixed.metrics["max_abs_theta"] < 0.75 * math.pi


def test_fl_damping_term_pumps_energy_through_the_unactuated_joint():
    """With kappa = 0 the law (25) is pure arm-rate damping: the pendulum energy decays, unless
    the FL 'compensates' a pendulum damping D_p_hat > Dp, which then injects energy."""
    from furuta.plant.energy import pendulum_energy

    p = plant_array(get_preset("qube-servo-2"))
    ends = {}
    for dp_hat in (0.0, 3e-3):
        sc = StudyController("x", "tecs", {"kappa": 0.0, "k_theta": 80.0},
                             model_changes={"Dp": dp_hat}, compensate_damping=True)
        r = _tecs_run(sc, Dp=2.5e-6)
        e = pendulum_energy(r.x[:, 1], r.x[:, 3], p)
        ends[dp_hat] = e[np.searchsorted(r.t, 5.0)] / e[0]
    assert ends[0.0] < 1.0 and ends[3e-3] > 10.0
