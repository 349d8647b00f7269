"""The language subcommands of the `sicdsl` CLI, run as a user runs them (subprocess)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from cli_runner import both_entry_points, one_error_line, sicdsl  # noqa: F401 - the fixture runs every test both ways

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
MALFORMED = Path(__file__).parent / "malformed"
LOCATION = re.compile(r"^(?P<path>\S+\.sic):(?P<line>\d+):(?P<col>\d+): (?P<sev>error|warning): ", re.M)


@pytest.mark.parametrize("spec", ["blocks.sic", "blocks_no_reach.sic", "blocks_table1.sic"])
def test_check_good_specs(spec: str):
    r = sicdsl("check", f"specs/{spec}")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"specs/{spec}: ok: 1 type, 7 predicates, ")
    if spec == "blocks_table1.sic":  # warnings go to stderr with location and caret, exit code stays 0
        assert len(LOCATION.findall(r.stderr)) == 4 and "4 warnings generated." in r.stderr
    else:
        assert r.stderr == ""


def test_check_bad_spec_reports_every_error_with_a_caret():
    r = sicdsl("check", "tests/malformed/many_errors.sic")
    assert r.returncode == 1 and r.stdout == ""
    locs = [m.groupdict() for m in LOCATION.finditer(r.stderr)]
    assert [(int(m["line"]), int(m["col"])) for m in locs] == [(8, 32), (9, 17), (10, 43), (10, 65), (13, 78)]
    assert all(m["path"] == "tests/malformed/many_errors.sic" and m["sev"] == "error" for m in locs)
    lines = r.stderr.splitlines()
    i = lines.index(next(ln for ln in lines if ln.startswith("tests/malformed/many_errors.sic:9:17: error: unknown type `cub`")))
    assert lines[i + 1] == "    predicate on(o: cub) := height(o.pos) >= 5 cm"
    assert lines[i + 2] == "    " + " " * 16 + "^~~"
    assert lines[-1] == "5 errors generated."
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("name", ["syntax_missing_brace.sic", "import_cycle_a.sic", "syntax_bad_token.sic"])
def test_check_syntax_and_import_errors(name: str):
    r = sicdsl("check", f"tests/malformed/{name}")
    assert r.returncode == 1 and LOCATION.search(r.stderr) and "^" in r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_check_missing_file_is_one_clean_error():
    r = sicdsl("check", "specs/nope.sic")
    assert r.returncode == 1 and r.stderr.startswith("specs/nope.sic: error: no such spec file")
    assert "Traceback" not in r.stderr


def test_plan_json_schema():
    r = sicdsl("plan", "specs/blocks.sic", "--task", "InTowerOfThree", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) == {"task", "plan", "planner", "seconds"}
    assert out["task"] == "InTowerOfThree" and out["planner"].startswith("fast-downward")
    assert isinstance(out["seconds"], float) and out["seconds"] > 0
    assert out["plan"][:3] == [["Reach", "grip", "a"], ["LiftUp", "grip", "a"], ["StackOn", "grip", "a"]]
    assert len(out["plan"]) == 9 and all(isinstance(s, str) for step in out["plan"] for s in step)


def test_plan_text_output_and_unknown_task():
    r = sicdsl("plan", "specs/blocks_no_reach.sic", "--task", "InTowerOfTwo", "--optimal")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[:2] == ["  1. LiftUp(grip, a)", "  2. StackOn(grip, a)"]
    assert re.search(r"^4 actions, fast-downward astar\(blind\(\)\), [\d.]+ s$", r.stdout, re.M)
    bad = sicdsl("plan", "specs/blocks.sic", "--task", "InTowerOfTwoo")
    assert bad.returncode == 1 and "unknown task `InTowerOfTwoo`" in bad.stderr and "did you mean `InTowerOfTwo`" in bad.stderr


def test_plan_unreachable_goal_is_an_error_not_a_traceback(tmp_path: Path):
    shutil.copy(SPECS / "blocks.sic", tmp_path / "blocks.sic")
    text = (SPECS / "blocks.sic").read_text()
    task = text[text.index("task InTowerOfTwo {"):text.index("task InTowerOfThree")]
    stuck = task.replace("task InTowerOfTwo", "task Stuck").replace("  training  # skills are trained on the states along this task's plans\n", "")
    stuck = stuck.replace("goal: in_goal(a), in_goal(b)", "goal: in_goal(a), in_goal(b), grasped(grip, b)")
    (tmp_path / "stuck.sic").write_text('import "blocks.sic"\n\n' + stuck)
    r = sicdsl("plan", "stuck.sic", "--task", "Stuck", cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "error: task `Stuck` has no plan" in r.stderr and "grasped(grip, b)" in r.stderr
    assert "Traceback" not in r.stderr


def test_compile_writes_domain_and_problems(tmp_path: Path):
    r = sicdsl("compile", "specs/blocks.sic", "--out", str(tmp_path / "build"), "--no-mjcf")
    assert r.returncode == 0, r.stderr
    pddl = tmp_path / "build" / "pddl"
    names = sorted(p.name for p in pddl.iterdir())
    assert names == sorted(["domain.pddl", "InTowerOfTwo.pddl", "InTowerOfThree.pddl", "InPyramid.pddl", "InTwoTower.pddl"])
    assert sorted(Path(ln).name for ln in r.stdout.split()) == names
    assert (pddl / "domain.pddl").read_text() == (Path(__file__).parent / "golden" / "blocks_domain.pddl").read_text()


def test_compile_with_its_defaults_writes_scenes_that_load_on_their_own(tmp_path: Path):
    import mujoco

    r = sicdsl("compile", str(ROOT / "specs" / "blocks.sic"), cwd=tmp_path)  # --out build, MJCF on
    assert r.returncode == 0, r.stderr
    listed = [Path(ln) for ln in r.stdout.split()]
    scenes = [p for p in listed if p.parent.name == "mjcf"]
    assert [p.stem for p in scenes] == ["InTowerOfTwo", "InTowerOfThree", "InPyramid", "InTwoTower"]
    assert all(p.parts[0] == "build" for p in listed) and all((tmp_path / p).exists() for p in listed)
    for p in scenes:
        model = mujoco.MjModel.from_xml_path(str(tmp_path / p))  # self-contained: no assets beside it
        names = {model.body(i).name for i in range(model.nbody)}
        assert {"grip", "a", "b"} <= names


def test_user_mistakes_are_one_line_errors(tmp_path: Path):
    assert "NoSuchTask" in one_error_line(sicdsl("plan", "specs/blocks.sic", "--task", "NoSuchTask"))
    assert "NoSuchTask" in one_error_line(sicdsl("run", "specs/blocks.sic", "--task", "NoSuchTask"))
    assert "--check and --write" in one_error_line(sicdsl("fmt", "--check", "--write", "specs/blocks.sic"))
    assert "--steps" in one_error_line(sicdsl("train", "specs/blocks.sic", "--steps", "-5", "--out", str(tmp_path / "r")))
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("args, says", [
    (["plan", "specs/blocks.sic", "--task", "InTowerOfTwo", "--bogus"], "unknown option --bogus for `sicdsl plan`"),
    (["nosuch"], "unknown subcommand `nosuch`"),
    (["plan", "specs/blocks.sic"], "`sicdsl plan` needs --task"),
    (["eval", "specs/blocks.sic", "--task", "InTowerOfTwo", "--episodes", "abc"], "--episodes expects a whole number, not 'abc'"),
    (["train", "specs/blocks.sic", "--handoff-fraction", "x"], "--handoff-fraction expects a number, not 'x'"),
    (["eval", "specs/blocks.sic", "--task", "InTowerOfTwo", "--stop", "often"], "--stop must be one of goal, effects"),
])
def test_a_command_line_that_does_not_parse_is_one_line_and_exit_1(args, says):
    err = one_error_line(sicdsl(*args))
    assert says in err and "--help" in err
    assert "invalid literal" not in err and "╭" not in err


def test_help_still_goes_through():
    r = sicdsl("eval", "--help")
    assert r.returncode == 0 and "--episodes" in r.stdout and r.stderr == ""


def test_compile_bad_spec_writes_nothing(tmp_path: Path):
    r = sicdsl("compile", "tests/malformed/unknown_type.sic", "--out", str(tmp_path / "b"), "--no-mjcf")
    assert r.returncode == 1 and "unknown type `cub`" in r.stderr and not (tmp_path / "b").exists()


def test_fmt_check_on_specs():
    shipped = sorted(SPECS.glob("*.sic")) + sorted((ROOT / "examples").rglob("*.sic"))
    assert any("examples" in p.parts for p in shipped)
    r = sicdsl("fmt", "--check", *[str(p.relative_to(ROOT)) for p in shipped])
    assert r.returncode == 0, r.stderr


def test_help_lists_the_language_subcommands():
    r = sicdsl("--help")
    assert r.returncode == 0
    for sub in ("check", "compile", "plan", "fmt"):
        assert sub in r.stdout
    h = sicdsl("plan", "--help")
    assert h.returncode == 0 and "--task" in h.stdout and "--json" in h.stdout and "--optimal" in h.stdout
