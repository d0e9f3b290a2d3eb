"""Gains declared once, as documented data, and the named packed layouts generated from
declarations."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from furuta.cli import build_parser
from furuta.control import (
    CONTROLLERS,
    CTRL,
    DEFAULT_GAINS,
    GAINS,
    TECS,
    AstromFuruta,
    ControllerError,
    QuanserEnergy,
    Supervisor,
    build_controller,
    controller_model,
)
from furuta.control.registry import gains_markdown, gains_used_by
from furuta.layout import Layout
from furuta.plant import FIELDS, PLANT, Params, plant_array
from furuta.sim.metrics import MET, METRIC_KEYS

DOCS = Path(__file__).resolve().parents[1] / "docs" / "controllers.md"


def test_the_flat_gain_names_are_the_published_contract():
    """The command line and the sweeps have always used these keys and defaults (plugins, like
    the toy law this suite registers, add theirs)."""
    builtin = [k for k in DEFAULT_GAINS if GAINS[k][0].__module__.startswith("furuta.")]
    # the energy-targeted TECS and SimuRLacra's energy law were appended: their keys are
    # additions, the others unchanged
    added = ["te_kappa", "te_k_theta", "te_ke", "te_wmax", "te_er", "te_dp", "te_lam", "te_tau",
             "sr_eref", "sr_ke", "sr_kth", "sr_amax"]
    assert [k for k in builtin if k not in added] == [
        "voltage", "kappa", "k_theta", "af_k", "af_n", "af_kp", "af_kd", "q_ke", "q_umax",
        "q_er", "q_kp", "q_kd", "catch", "release", "arm_limit", "kick_voltage", "kick_time",
        "lqr_r"]
    assert [k for k in builtin if k in added] == added
    assert DEFAULT_GAINS["kappa"] == -1.5 and DEFAULT_GAINS["k_theta"] == 49.5
    assert DEFAULT_GAINS["arm_limit"] == math.radians(135.0)
    assert [c for c in CONTROLLERS if not c.startswith("toy")] == [
        "none", "tecs", "tecs+lqr", "astrom", "astrom+lqr", "quanser", "quanser+lqr",
        "tecs-energy", "tecs-energy+lqr", "simurlacra", "simurlacra+lqr", "traj+lqr", "policy",
        "policy+lqr", "lqr"]


def test_every_gain_is_documented_and_its_default_is_inside_its_bounds():
    for key, (owner, info) in GAINS.items():
        assert info.unit and info.doc and info.source, key
        assert info.check(info.default, owner.__name__) == info.default


def test_bounds_are_enforced_with_the_bound_in_the_message():
    with pytest.raises(ControllerError, match=r"k_theta must be >= 0, got -1"):
        TECS(k_theta=-1.0)
    with pytest.raises(ControllerError, match=r"af_n must be > 0, got 0"):
        AstromFuruta(n=0.0)
    with pytest.raises(ControllerError, match=r"q_umax must be > 0"):
        QuanserEnergy(u_max=-2.0)
    with pytest.raises(ControllerError, match=r"catch must be in \(0, 3.14159\)"):
        Supervisor(swing=TECS(), balance=None, catch=4.0)
    with pytest.raises(ControllerError, match="kappa must be finite"):
        TECS(kappa=math.inf)


def test_command_line_flags_are_generated_from_the_declarations():
    parser = build_parser()
    sim = parser._subparsers._group_actions[0].choices["simulate"]
    flags = {opt for a in sim._actions for opt in a.option_strings}
    for _, info in GAINS.values():
        if info.cli:
            assert info.flag in flags, info.flag
            helptext = next(a.help for a in sim._actions if info.flag in a.option_strings)
            assert info.unit in helptext and f"{info.default:g}" in helptext


def test_gains_used_by_each_controller():
    assert set(gains_used_by("tecs+lqr")) == {"kappa", "k_theta", "catch", "release",
                                             "arm_limit", "kick_voltage", "kick_time", "lqr_r"}
    assert "lqr_r" not in gains_used_by("astrom")
    assert set(gains_used_by("lqr")) >= {"lqr_r", "catch"}


def test_the_docs_gain_table_is_generated_from_the_declarations():
    text = DOCS.read_text()
    m = re.search(r"<!-- gains table:.*?-->\n(.*?)\n<!-- end of gains table -->", text, re.S)
    assert m, "docs/controllers.md lost its generated gains table"
    assert m.group(1).strip() == gains_markdown().strip(), (
        "regenerate with furuta.control.registry.gains_markdown()")


def test_packing_follows_the_declarations():
    pm = controller_model(plant_array(Params()))
    sup = build_controller("astrom+lqr", pm, af_k=33.0, af_kd=0.7, catch=0.3)
    c = sup.pack()
    v = CTRL.view(c)
    assert v.catch == 0.3 and v.arm_limit == math.radians(135.0)
    assert list(v.gains[:4]) == [33.0, 0.2, 2.5, 0.7]  # k, n, k_p, k_d in declaration order
    assert np.array_equal(v.model, pm) and list(v.K) == list(sup.balance.K)
    assert c.shape == (CTRL.size,)


def test_layout_round_trip_and_declaration_errors():
    lay = Layout("demo", ["a", ("blk", 3), "b"])
    assert lay.at.a == 0 and lay.at.blk == 1 and lay.at.b == 4 and lay.size == 5
    arr = lay.pack(a=1.0, blk=[2.0, 3.0, 4.0], b=5.0)
    assert arr.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    u = lay.unpack(arr)
    assert u["a"] == 1.0 and u["blk"].tolist() == [2.0, 3.0, 4.0]
    with pytest.raises(ValueError, match="declared twice"):
        Layout("bad", ["a", "a"])
    with pytest.raises(ValueError, match="at most 3"):
        lay.pack(blk=[1, 2, 3, 4])
    with pytest.raises(AttributeError):
        _ = lay.view(arr).nope


def test_the_plant_and_metric_layouts_mirror_their_declarations():
    assert PLANT.names == (*FIELDS, "rigid")
    p = plant_array(Params(Dp=1.25e-4), "rigid")
    assert PLANT.view(p).Dp == 1.25e-4 and PLANT.view(p).rigid == 1.0
    assert MET.size == 20 and len(METRIC_KEYS) == 14
