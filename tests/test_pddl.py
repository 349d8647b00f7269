"""compilers/pddl: golden files, and the PDDL parses in Fast Downward and unified-planning.

Regenerate the golden files after an intended change of the output with

    SICDSL_REGEN_GOLDEN=1 .venv/bin/python -m pytest -q tests/test_pddl.py -k golden

and review the diff.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from compilers.pddl import domain_pddl, formula, problem_pddl, write_all
from sicdsl import ir
from sicdsl.language.checker import check_spec
from sicdsl.planning import driver, plan_task

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
GOLDEN = Path(__file__).parent / "golden"
TASKS = ["InTowerOfTwo", "InTowerOfThree", "InPyramid", "InTwoTower"]
REGEN = os.environ.get("SICDSL_REGEN_GOLDEN") == "1"
# unified-planning's PDDL reader calls pyparsing's old camelCase API
pytestmark = pytest.mark.filterwarnings("ignore:.*deprecated - use:DeprecationWarning")


@pytest.fixture(scope="module")
def blocks():
    return check_spec(SPECS / "blocks.sic").domain


@pytest.fixture(scope="module")
def written(blocks, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pddl")
    write_all(blocks, out)
    return out


def _golden(name: str, text: str):
    path = GOLDEN / name
    if REGEN:
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(text)
    assert path.exists(), f"missing golden file {path}; run with SICDSL_REGEN_GOLDEN=1"
    assert text == path.read_text(), f"{name} differs from its golden file; if intended, regenerate (see module docstring)"


def test_domain_golden(blocks):
    _golden("blocks_domain.pddl", domain_pddl(blocks))


@pytest.mark.parametrize("task", TASKS)
def test_problem_golden(blocks, task: str):
    _golden(f"blocks_{task}.pddl", problem_pddl(blocks, blocks.tasks[task]))


def test_domain_is_readable(blocks):
    text = domain_pddl(blocks)
    preds = [ln.strip().split()[0][1:] for ln in text.splitlines() if ln.strip().endswith(("; grounded", "; symbolic"))]
    assert preds == sorted(preds) == sorted(blocks.predicates)  # sorted, one per line
    assert text.count("(:action ") == 3
    assert "(goal_on ?top - cube ?base - cube)  ; symbolic" in text
    assert "(forall (?c - cube) (imply (close_to ?g ?c) (in_goal ?c)))" in text
    assert ":quantified-preconditions" in text and ":negative-preconditions" in text


def test_formula_translation():
    f = ir.FQuant(quant="exists", var="c", type="cube",
                  body=ir.FOr(left=ir.Atom(pred="p", args=["c", "o"]), right=ir.FNot(operand=ir.Atom(pred="q", args=["c"]))))
    assert formula(f, {"o"}) == "(exists (?c - cube) (or (p ?c ?o) (not (q ?c))))"
    assert formula(ir.Atom(pred="p", args=["a"])) == "(p a)"  # unbound names are objects


def test_problem_init_override_keeps_task_facts(blocks):
    t = blocks.tasks["InTowerOfTwo"]
    text = problem_pddl(blocks, t, init={("close_to", ("grip", "a"))}, name="Replan")
    assert "(define (problem Replan)" in text
    init = text.split("(:init")[1].split("(:goal")[0]
    assert "(close_to grip a)" in init and "(goal_on b a)" in init and "away_from" not in init


def test_write_all(written: Path):
    assert sorted(p.name for p in written.iterdir()) == sorted(["domain.pddl"] + [f"{t}.pddl" for t in TASKS])


@pytest.mark.parametrize("task", TASKS)
def test_fast_downward_translator_parses(written: Path, task: str, tmp_path: Path):
    proc = subprocess.run([sys.executable, str(driver()), "--translate", str(written / "domain.pddl"), str(written / f"{task}.pddl")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    sas = (tmp_path / "output.sas").read_text()
    assert "begin_operator\nreach grip a" in sas
    n_cubes = {"InTowerOfTwo": 2, "InTowerOfThree": 3, "InPyramid": 3, "InTwoTower": 4}[task]
    assert sas.count("begin_operator") == 3 * n_cubes  # Reach, LiftUp, StackOn per cube, nothing else


# ---- unified-planning: parse, and validate the planner's plans -----------------------


@pytest.fixture(scope="module")
def up_reader():
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import get_environment

    get_environment().credits_stream = None
    return PDDLReader()


def up_plan(problem, actions):
    from unified_planning.plans import ActionInstance, SequentialPlan

    by_name = {a.name.lower(): a for a in problem.actions}
    return SequentialPlan([ActionInstance(by_name[a[0].lower()], [problem.object(x.lower()) for x in a[1:]]) for a in actions])


def up_validate(problem, actions):
    from unified_planning.shortcuts import PlanValidator

    with PlanValidator(problem_kind=problem.kind) as v:
        return v.validate(problem, up_plan(problem, actions))


@pytest.mark.parametrize("task", TASKS)
def test_unified_planning_parses_and_validates_the_plan(up_reader, blocks, written: Path, task: str):
    from unified_planning.engines import ValidationResultStatus

    problem = up_reader.parse_problem(str(written / "domain.pddl"), str(written / f"{task}.pddl"))
    assert sorted(a.name.lower() for a in problem.actions) == ["liftup", "reach", "stackon"]
    assert len(problem.goals) == 1 and len(problem.all_objects) == 1 + {"InTwoTower": 4, "InTowerOfTwo": 2}.get(task, 3)
    for mode in ("satisficing", "optimal"):
        plan = plan_task(blocks, task, mode=mode).plan
        assert up_validate(problem, plan).status == ValidationResultStatus.VALID, (mode, plan)
    # the validator is not a rubber stamp: a plan with one step left out is rejected
    assert up_validate(problem, plan[:-1]).status == ValidationResultStatus.INVALID
    assert up_validate(problem, plan[1:]).status == ValidationResultStatus.INVALID


def test_table1_admits_the_careless_plan_that_blocks_forbids(up_reader, tmp_path: Path):
    """Reaching every cube before lifting any is valid for literal Table I and invalid for blocks.sic."""
    from unified_planning.engines import ValidationResultStatus

    careless = [("Reach", "grip", "a"), ("Reach", "grip", "b"), ("LiftUp", "grip", "a"), ("StackOn", "grip", "a"),
                ("LiftUp", "grip", "b"), ("StackOn", "grip", "b")]
    status = {}
    for name in ("blocks", "blocks_table1"):
        d = check_spec(SPECS / f"{name}.sic").domain
        (tmp_path / f"{name}_d.pddl").write_text(domain_pddl(d))
        (tmp_path / f"{name}_p.pddl").write_text(problem_pddl(d, d.tasks["InTowerOfTwo"]))
        problem = up_reader.parse_problem(str(tmp_path / f"{name}_d.pddl"), str(tmp_path / f"{name}_p.pddl"))
        status[name] = up_validate(problem, careless).status
    assert status == {"blocks": ValidationResultStatus.INVALID, "blocks_table1": ValidationResultStatus.VALID}


def test_side_effects_and_universal_side_effects_validate(up_reader, tmp_path: Path):
    """blocks_goalframe_no_reach_retreat.sic: StackOn's `side: not away_from(g, o)` makes Retreat necessary and
    Retreat's `side: forall c: cube. away_from(g, c)` (a universal effect) makes one enough; unified-planning
    reads the PDDL and agrees with the planner's plan, and rejects it without the Retreats."""
    from unified_planning.engines import ValidationResultStatus

    d = check_spec(SPECS / "blocks_goalframe_no_reach_retreat.sic").domain
    text = domain_pddl(d)
    assert ":conditional-effects" in text and "(forall (?c - cube) (away_from ?g ?c))" in text
    (tmp_path / "d.pddl").write_text(text)
    (tmp_path / "p.pddl").write_text(problem_pddl(d, d.tasks["InPyramid"]))
    problem = up_reader.parse_problem(str(tmp_path / "d.pddl"), str(tmp_path / "p.pddl"))
    plan = plan_task(d, "InPyramid").plan
    assert [a[0] for a in plan].count("Retreat") == 2
    assert up_validate(problem, plan).status == ValidationResultStatus.VALID
    assert up_validate(problem, [a for a in plan if a[0] != "Retreat"]).status == ValidationResultStatus.INVALID
