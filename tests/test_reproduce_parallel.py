"""``furuta reproduce`` in two processes: the same files as in one, the lanes' dependencies,
errors and early stops of the second process, and the compile lock the processes share."""

from __future__ import annotations

import os
import pickle
import re
import subprocess
import sys
import textwrap
from importlib import resources

import pytest

from furuta._compiling import compile_lock
from furuta.cli import main
from furuta.studies.reproduce import EXPERIMENTS, ReproduceError, parallel, reproduce
from furuta.studies.reproduce.parallel import LAST, SECOND_LANE, SecondLane, second_lane, split


def _reads(name: str) -> set[str]:
    """The experiments whose numbers the module of ``name`` reads (``ctx.get("...")``)."""
    module = EXPERIMENTS[name].module_name
    src = resources.files("furuta.studies.reproduce").joinpath(f"{module}.py").read_text()
    return set(re.findall(r"ctx\.get\(\"(\w+)\"\)", src)) - {name}


def test_split_keeps_every_experiment_once_and_the_readers_last():
    names = list(EXPERIMENTS)
    first, second, last = split(names)
    assert sorted(first + second + last) == sorted(names)
    assert second == list(SECOND_LANE) and last == list(LAST)
    assert first == [n for n in names if n not in SECOND_LANE and n not in LAST]
    assert split(["fig2", "report"]) == (["fig2"], [], ["report"])


def test_no_experiment_reads_one_of_the_other_lane():
    """A lane computes what its experiments read itself, so it needs nothing from the other
    (the figure modules read each other: fig4_5 reads fig3, the animation fig6_8)."""
    first, second, _ = split(list(EXPERIMENTS))
    assert _reads("fig4_5") == {"fig3"} and _reads("animation") == {"fig6_8"}
    for lane, other in ((first, second), (second, first)):
        for name in lane:
            assert not _reads(name) & set(other), name
    assert _reads("claims") >= set(first + second) - {"animation"}


def test_two_processes_write_the_files_of_one(tmp_path):
    only = ["fig3", "section3"]  # one experiment per lane
    one = reproduce(tmp_path / "one", only, quick=True, say=lambda s: None)
    lines: list[str] = []
    two = reproduce(tmp_path / "two", only, quick=True, say=lines.append, jobs=2)
    files = sorted(set(one.files))
    assert files == sorted(set(two.files)) and len(files) >= 3
    assert any(f.startswith("sec3_") for f in files)
    for f in files:
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes(), f
    assert two.rendered == one.rendered and set(two.data) == set(one.data)
    assert [fr.stem for fr in two.figures] == [fr.stem for fr in one.figures]
    assert two.data["section3"]["facts"] == one.data["section3"]["facts"]  # merged, not rerun
    assert set(two.timings) == set(one.timings)
    assert lines[0] == "a second process runs section3"
    assert any(s.startswith("[2/2] section3") for s in lines)  # the second process's progress
    assert any(s.strip().startswith("section3 done in") for s in lines)


def test_without_a_second_interpreter_one_process_runs_everything(tmp_path, monkeypatch):
    def no_process(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory")

    monkeypatch.setattr(parallel.subprocess, "Popen", no_process)
    lines: list[str] = []
    ctx = reproduce(tmp_path, ["fig3", "section3"], quick=True, say=lines.append, jobs=2)
    assert lines[:2] == ["a second process runs section3",
                         "cannot start it (No such file or directory): this process runs them"]
    assert ctx.rendered == {"fig3", "section3"}
    assert any(f.startswith("sec3_") for f in ctx.files)


def test_an_error_in_the_second_process_names_the_experiment():
    msgs: list[tuple] = []
    second_lane(msgs.append, {"out": "unused"}, ["nope"], {"nope": 1}, 1, notices=False)
    assert msgs[-1] == ("end",)
    kind, text = msgs[-2]
    assert kind == "error" and text.startswith("nope: KeyError")
    with pytest.raises(ReproduceError, match=r"^experiment nope: KeyError"):
        with SecondLane({"out": "unused"}, ["nope"], {"nope": 1}, 1, print,
                        notices=False) as lane:
            lane.wait()


def test_the_second_process_is_stopped_when_this_one_fails(tmp_path):
    settings = {"out": tmp_path, "quick": True}
    with pytest.raises(RuntimeError, match="stop"):
        with SecondLane(settings, ["section4"], {"section4": 1}, 1, lambda s: None,
                        notices=False) as lane:
            raise RuntimeError("stop")
    assert lane.proc.poll() == 1  # it stopped: its input ended (child_main)


def test_the_second_process_stops_when_its_input_ends(tmp_path):
    """The first process keeps the second's standard input open: when the first ends in any
    way (here: the input closes before any experiment is done), the second stops too."""
    r, w = os.pipe()
    proc = subprocess.Popen([sys.executable, "-c", parallel._CHILD], stdin=subprocess.PIPE,
                            pass_fds=(w,))
    os.close(w)
    settings = {"out": tmp_path, "quick": True}
    proc.stdin.write(pickle.dumps((w, settings, ["section4"], {"section4": 1}, 1, False)))
    proc.stdin.close()
    assert proc.wait(timeout=120) == 1  # a bound on a hang, not a timing assertion
    with os.fdopen(r, "rb") as pipe:
        msgs = []
        while True:
            try:
                msgs.append(pickle.load(pipe))
            except (EOFError, pickle.UnpicklingError):  # the end, or a message cut by the stop
                break
    assert not any(m[0] == "done" for m in msgs)
    assert not list(tmp_path.glob(".tmp-*"))  # interrupted cleanly: no temporary file left


def test_cli_jobs(tmp_path, capsys):
    for bad in ("0", "two", "-1"):
        assert main(["reproduce", "--only", "fig2", "--jobs", bad, "--out",
                     str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert "--jobs" in err and len(err.splitlines()) == 1
    assert main(["reproduce", "--list", "--jobs", "2"]) == 2
    assert not (tmp_path / "x").exists()
    with pytest.raises(ReproduceError, match="jobs"):
        reproduce(tmp_path / "y", ["fig2"], jobs=0)


# ---- the compile lock -------------------------------------------------------------------------
def _try_lock_elsewhere(folder) -> bool:
    code = textwrap.dedent(f"""
        from furuta._compiling import compile_lock
        with compile_lock("the test kernel", folder={str(folder)!r}, wait_s=0.2) as held:
            print(held)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    return out.strip() == "True"


def test_compile_lock_makes_another_process_wait_and_is_released(tmp_path):
    with compile_lock("the test kernel", folder=str(tmp_path)) as held:
        assert held
        assert not _try_lock_elsewhere(tmp_path)  # the other process gave up waiting
        with compile_lock("another kernel", folder=str(tmp_path)) as inner:
            assert not inner  # no second lock inside a first: no two processes wait crosswise
    assert _try_lock_elsewhere(tmp_path)
    with compile_lock("the test kernel", folder="") as none:
        assert not none  # no cache folder: nothing to lock
