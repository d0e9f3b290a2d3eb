"""``furuta robustness --bound``: each sample's time-optimal swing-up as the yardstick of the
swing-up times (furuta.studies.robustness.bound, docs/optimal.md)."""

import json

import numpy as np
import pytest

from furuta.cli import main
from furuta.sim.metrics import M_LAST_BAD, M_PEAK_V, M_SUM_V2
from furuta.studies.optimal import time_optimal
from furuta.studies.robustness import run_study, study_controllers
from furuta.studies.robustness.bound import ratio_to_bound
from furuta.studies.robustness.study import success_mask

MESH = (20,)  # coarse: the test checks the bookkeeping, docs/optimal.md the accuracy


@pytest.fixture(scope="module")
def study():
    energy = [sc for sc in study_controllers() if sc.label == "TECS energy"]
    return run_study(3, 5, ("paper",), progress=False, controllers=energy, bound=True,
                     bound_mesh=MESH)


def test_each_bound_is_the_optimizer_s_for_that_sample_and_its_start(study):
    b = study.bounds["paper"]
    assert b.shape == (3,) and np.all(np.isfinite(b))
    for i in (0, 2):
        ref = time_optimal(study.samples.params[i], x0=tuple(study.samples.x0[i]), mesh=MESH,
                           use_cache=False)
        # a cold solve from the pump guess: IPOPT finds local optima, and the warm start from
        # the nominal's solution may end in a neighbouring one (0.5 % apart here)
        assert ref.success and ref.t_min == pytest.approx(b[i], rel=0.02)
    # the bounds are those of this QUBE: about a quarter of a second (docs/optimal.md)
    assert np.all((0.15 < b) & (b < 0.6))
    assert study.settings["bounds"]["paper"] == pytest.approx(b.tolist())


def test_the_ratio_is_each_successful_run_s_settle_time_over_its_own_bound(study):
    row = study.results[0]
    met = study.metrics[(row["label"], "paper")]
    ok = success_mask(met)
    assert ok.any()
    ratios = met[ok, M_LAST_BAD] / study.bounds["paper"][ok]
    assert row["bound_ratio"]["median"] == pytest.approx(float(np.median(ratios)))
    # a feedback law is slower than the time-optimal open-loop swing-up (here several times)
    assert np.all(ratios > 1.0) and row["unbounded"] == 0
    assert row["peak_voltage"]["median"] == float(np.median(met[ok, M_PEAK_V]))
    assert row["energy_v2"]["median"] == float(np.median(met[ok, M_SUM_V2]))


def test_ratio_to_bound_skips_runs_without_a_time_or_a_bound():
    r = ratio_to_bound([1.0, np.nan, 2.0, 3.0], [0.5, 0.5, np.nan, 1.5])
    assert r.tolist() == [2.0, 2.0]


def test_the_table_gets_the_ratio_column_and_the_flag_is_checked(study, capsys):
    from furuta.studies.robustness.report import bound_note, markdown_table

    text = markdown_table(study.results)
    assert "settled / bound median (p90)" in text.splitlines()[0]
    assert bound_note(study.settings).startswith("Time-optimal bound of each sample")
    assert "settled / bound" not in markdown_table(
        [{k: v for k, v in r.items() if not k.startswith("bound")} for r in study.results])
    assert main(["robustness", "--bound", "--samples", "1001", "--plants", "paper", "rigid",
                 "--uncertainty", "v1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bound solves 2,002" in err[0] and "--yes" in err[0]


def test_without_the_flag_nothing_is_solved(capsys):
    assert main(["robustness", "--samples", "1", "--plants", "paper", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "bounds" not in out["settings"] and all("bound_ratio" not in r
                                                   for r in out["results"])
