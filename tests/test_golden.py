"""Published numbers do not move: command outputs recorded before the layout refactor of
issue 10 (``tests/data/golden.json``, made by the code of commit d3e6fe6) are reproduced bit
for bit: simulate metrics for every controller, fidelity and plant, LQR designs, presets,
sweep tables (grid, Monte Carlo, sensor and initial-state axes) and a small robustness study.

A change that moves one of these numbers on purpose must say why in the docs and re-record the
file with ``python tests/test_golden.py --record`` (which runs the current code).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from pathlib import Path

import pandas as pd
import pytest

from furuta.cli import main

GOLDEN = Path(__file__).parent / "data" / "golden.json"


def _run(argv: list[str]) -> str:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    assert rc == 0, (argv, err.getvalue())
    return out.getvalue()


def _plain(v):
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    return v


def _sweep_rows(argv: list[str], folder: Path) -> tuple[list[str], list[list]]:
    _run([*argv, "--out", str(folder)])
    df = pd.read_parquet(folder / "runs.parquet")
    return list(df.columns), [[_plain(v) for v in row] for row in df.itertuples(index=False)]


def _golden() -> dict:
    return json.loads(GOLDEN.read_text())


CASES = _golden()


@pytest.mark.parametrize("case", CASES["simulate"], ids=lambda c: " ".join(c["argv"][:7]))
def test_command_output_is_unchanged(case):
    out = json.loads(_run(case["argv"]))
    if case["argv"][0] == "presets":
        # the identification issue added a preset and each preset's sources: additions only,
        # every recorded preset and value stays exactly as it was
        assert all(out[name][k] == v for name, rec in case["output"].items()
                   for k, v in rec.items())
        return
    assert out == case["output"]


@pytest.mark.parametrize("case", CASES["sweep"], ids=lambda c: " ".join(c["argv"][1:5]))
def test_sweep_table_is_unchanged(case, tmp_path):
    columns, rows = _sweep_rows(case["argv"], tmp_path / "s")
    assert columns == case["columns"]
    assert rows == case["rows"]


def test_robustness_results_are_unchanged():
    case = CASES["robustness"]
    results = json.loads(_run(case["argv"]))["results"]
    # issue 14 added controllers to the study (the energy-targeted TECS) and columns to its rows
    # (peak voltage, integral of V^2): additions only, every recorded row and value stays
    # exactly as it was, in the same order
    rows = {(r["label"], r["plant"]): r for r in results}
    got = [rows.get((r["label"], r["plant"])) for r in case["results"]]
    assert [None if g is None else {k: g.get(k) for k in r}
            for g, r in zip(got, case["results"], strict=True)] == case["results"]
    recorded = [(r["label"], r["plant"]) for r in case["results"]]
    assert [k for k in rows if k in set(recorded)] == recorded


def _record(path: Path) -> None:  # pragma: no cover - maintenance
    import tempfile

    out = {"simulate": [], "sweep": [], "robustness": None}
    for case in CASES["simulate"]:
        out["simulate"].append({"argv": case["argv"], "output": json.loads(_run(case["argv"]))})
    for case in CASES["sweep"]:
        with tempfile.TemporaryDirectory() as d:
            cols, rows = _sweep_rows(case["argv"], Path(d) / "s")
        out["sweep"].append({"argv": case["argv"], "columns": cols, "rows": rows})
    argv = CASES["robustness"]["argv"]
    out["robustness"] = {"argv": argv, "results": json.loads(_run(argv))["results"]}
    path.write_text(json.dumps(out, indent=0))


if __name__ == "__main__" and "--record" in sys.argv:  # pragma: no cover
    _record(GOLDEN)
