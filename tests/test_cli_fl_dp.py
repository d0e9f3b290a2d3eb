"""The robust TECS variant from the command line (--fl-dp, docs/robustness.md)."""

import json

from furuta.cli import main

ROBUST = ["--kappa", "-2", "--k-theta", "65", "--catch", "0.4", "--fl-dp", "1.5e-3"]


def _metrics(capsys, *args):
    assert main(["simulate", "--controller", "tecs+lqr", "--json", "--set", "Dp=5e-5",
                 *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_fl_dp_swings_up_where_the_default_stalls(capsys):
    # Quanser's heuristic pendulum damping 5e-5 stalls the paper-magnitude TECS law ...
    default = _metrics(capsys)
    assert default["caught_at"] is None and not default["balanced"]
    # ... while injecting energy through the linearization's damping term swings it up
    robust = _metrics(capsys, *ROBUST)
    assert robust["balanced"] and robust["caught_at"] < 10.0
    assert robust["max_abs_theta"] < 2.36


def test_fl_dp_rejects_negative_values(capsys):
    assert main(["simulate", "--fl-dp", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fl-dp" in err[0]


def test_sweep_honours_fl_dp_like_simulate(tmp_path, capsys):
    """A one-run sweep with --fl-dp gives the metrics of ``furuta simulate`` with the same
    options (the flag used to be accepted by the sweep and ignored)."""
    import pyarrow.parquet as pq

    base = ["--set", "Dp=5e-5", "--t-final", "10"]
    single = _metrics(capsys, *ROBUST, "--t-final", "10")
    rows = {}
    for name, extra in (("robust", ROBUST), ("default", [])):
        out = tmp_path / name
        assert main(["sweep", *base, *extra, "--param", "alpha0=0.1:0.1:1", "--quiet",
                     "--out", str(out)]) == 0
        rows[name] = pq.read_table(out / "runs.parquet").to_pylist()[0]
    capsys.readouterr()
    assert rows["robust"]["balanced"] and not rows["default"]["balanced"]
    assert rows["robust"]["caught_at"] == single["caught_at"]
    assert rows["robust"]["max_abs_theta"] == single["max_abs_theta"]
    assert main(["sweep", "--fl-dp", "-1", "--out", str(tmp_path / "bad")]) == 2
    assert "--fl-dp" in capsys.readouterr().err


def test_fl_dp_is_sweepable_and_each_value_is_the_simulate_run(tmp_path, capsys):
    import pyarrow.parquet as pq

    out = tmp_path / "dp"
    gains = [a for a in ROBUST if a not in ("--fl-dp", "1.5e-3")]
    assert main(["sweep", "--set", "Dp=5e-5", *gains, "--param", "fl_dp=0:1.5e-3:2",
                 "--quiet", "--out", str(out)]) == 0
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    capsys.readouterr()
    for row, dp in zip(rows, ("0", "1.5e-3"), strict=True):
        single = _metrics(capsys, *gains, "--fl-dp", dp, "--t-final", "10")
        assert row["fl_dp"] == float(dp)
        assert (row["caught_at"], row["max_abs_theta"], row["balanced"]) == (
            single["caught_at"], single["max_abs_theta"], single["balanced"])
    assert rows[1]["balanced"] and not rows[0]["balanced"]
    assert main(["sweep", "--param", "fl_dp=-1:0:2", "--out", str(tmp_path / "bad")]) == 2
    assert "fl_dp" in capsys.readouterr().err
