"""What lives in the IR layer: spec-test models, `CheckedSpec`, `const_value`, the error root.

The parser, checker and formatter build and read spec tests as IR nodes; the old places
(`sicdsl.spectest.model`, `sicdsl.language.checker.CheckedSpec`) still answer, with a
DeprecationWarning, and nothing in the repository itself uses them. The spec hashes of
the shipped specs are pinned: shipped skills are keyed by them.
"""

from __future__ import annotations

import ast
import typing
from pathlib import Path

import pytest

from sicdsl import checked, errors, ir
from sicdsl.diagnostics import SpecError
from sicdsl.language import groundings
from sicdsl.language.checker import check_spec
from sicdsl.language.parser import lark_parser, parse_text

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"

# The spec hash of every spec in specs/ (equal to sicdsl/specs/): moving models between modules or changing
# how `ir.structure` walks the IR must not change them.
SPEC_HASHES = {
    "blocks.sic": "da54b28ebddc4471",
    "blocks_goalframe.sic": "e356a1c6f8ba32ce",
    "blocks_goalframe_no_reach.sic": "6e723953657a97dc",
    "blocks_goalframe_no_reach_putdown.sic": "652f9de84885a88c",
    "blocks_goalframe_no_reach_retreat.sic": "38b2a85626e26afa",
    "blocks_no_reach.sic": "d554c4f035ad26b5",
    "blocks_recovery.sic": "a1039ba08aefd67d",
    "blocks_side.sic": "2e5e1dcc1781dbde",
    "blocks_table1.sic": "44f52d3b5ec93fcb",
}

TEST_MODELS = ("PlanCheck", "Place", "GoalAt", "Opening", "Touching", "GroundingCheck", "SceneBlock",
               "SamplingCheck", "ComposeCheck", "SkillCheck", "HandoffCheck", "TestBlock")
RENAMED = {"HandoffCheck": "ChainCheck"}  # the composability check of two skills: `chain A -> B`


def test_every_spec_of_specs_has_its_hash_pinned():
    assert sorted(SPEC_HASHES) == sorted(p.name for p in SPECS.glob("*.sic"))


@pytest.mark.parametrize("name", sorted(SPEC_HASHES))
def test_spec_hashes_of_the_shipped_specs_are_unchanged(name: str):
    assert check_spec(SPECS / name).spec_hash() == SPEC_HASHES[name]
    assert check_spec(ROOT / "sicdsl" / "specs" / name).spec_hash() == SPEC_HASHES[name]


def test_spec_tests_parse_into_ir_nodes():
    spec = parse_text("test t {\n  plan T: length 2\n  scene T { g at (0, 0, 0.1)  opening 5 cm  holds p(g) }\n"
                      "  sample Op: rate >= 90%\n  compose T: static\n  skill Op: success >= 50%\n"
                      "  chain A -> B: >= 80%\n}\n", "t.sic")
    (block,) = spec.items
    assert type(block) is ir.TestBlock
    assert [type(c).__name__ for c in block.checks] == ["PlanCheck", "SceneBlock", "SamplingCheck", "ComposeCheck",
                                                         "SkillCheck", "ChainCheck"]
    scene = block.checks[1]
    assert [type(s) for s in scene.config] == [ir.Place, ir.Opening] and type(scene.checks[0]) is ir.GroundingCheck


def test_spec_file_items_and_domain_tests_are_typed():
    items = typing.get_type_hints(ir.SpecFile)["items"]
    assert set(typing.get_args(typing.get_args(items)[0])) == {ir.Import, ir.Drop, ir.Settings, ir.TypeDef, ir.Predicate,
                                                              ir.Operator, ir.Task, ir.TestBlock}
    assert typing.get_type_hints(ir.Domain)["tests"] == dict[str, ir.TestBlock]
    domain = check_spec(SPECS / "blocks.sic").domain
    assert domain.tests and all(isinstance(t, ir.TestBlock) for t in domain.tests.values())


@pytest.mark.parametrize("name", TEST_MODELS)
def test_old_spectest_model_names_warn_and_are_the_ir_classes(name: str):
    from sicdsl.spectest import model

    with pytest.warns(DeprecationWarning, match=f"sicdsl.spectest.model.{name}"):
        old = getattr(model, name)
    assert old is getattr(ir, RENAMED.get(name, name))


def test_checked_spec_lives_in_the_ir_layer_and_its_old_name_warns():
    result = check_spec(SPECS / "blocks.sic")
    assert type(result) is checked.CheckedSpec and checked.__doc__
    from sicdsl.language import checker

    assert "CheckedSpec" not in vars(checker)  # else the module attribute would shadow the warning
    with pytest.warns(DeprecationWarning, match="sicdsl.language.checker.CheckedSpec"):
        assert checker.CheckedSpec is checked.CheckedSpec
    assert result.setting("episode_steps", 0.0) > 0 and result.setting("no_such_setting", 7.0) == 7.0


def test_const_value_is_one_function_in_the_ir():
    assert groundings.const_value is ir.const_value
    e = ir.BinOp(op="-", left=ir.Num(value=0.05), right=ir.Neg(operand=ir.Num(value=0.01)))
    assert ir.const_value(e) == pytest.approx(0.06)
    assert ir.const_value(ir.BinOp(op="/", left=ir.Num(value=1), right=ir.Num(value=0))) is None
    assert ir.const_value(ir.Name(id="o")) is None


def test_every_error_reported_to_users_is_a_sic_error():
    assert issubclass(SpecError, errors.SicError) and issubclass(errors.UserError, errors.SicError)
    assert errors.UserError.__doc__ and "exit 1" in errors.UserError.__doc__


def _deprecated_imports(path: Path) -> list[str]:
    """Uses of a deprecated name in one Python file: `sicdsl.spectest.model` at all, `CheckedSpec` from the
    checker."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module == "sicdsl.spectest.model":
            found.append(f"{path}:{node.lineno}")
        elif isinstance(node, ast.ImportFrom) and node.module == "sicdsl.spectest" and any(
                a.name == "model" for a in node.names):
            found.append(f"{path}:{node.lineno}")
        elif isinstance(node, ast.Import) and any(a.name == "sicdsl.spectest.model" for a in node.names):
            found.append(f"{path}:{node.lineno}")
        elif isinstance(node, ast.ImportFrom) and node.module == "sicdsl.language.checker" and any(
                a.name == "CheckedSpec" for a in node.names):
            found.append(f"{path}:{node.lineno}")
    return found


def test_nothing_in_the_repository_uses_the_deprecated_names():
    files = [p for top in ("sicdsl", "compilers", "tests", "bench", "examples") for p in (ROOT / top).rglob("*.py")
             if p.resolve() != Path(__file__).resolve() and ".venv" not in p.parts]
    assert [hit for p in files for hit in _deprecated_imports(p)] == []


def test_the_test_grammar_is_its_own_file_and_keeps_its_rule_names():
    grammar = ROOT / "sicdsl" / "language"
    assert "test_def:" not in (grammar / "sic.lark").read_text() and "%import .spectests" in (grammar / "sic.lark").read_text()
    assert "test_def:" in (grammar / "spectests.lark").read_text()
    names = {r.alias or r.origin.name for r in lark_parser().rules}
    assert not [n for n in names if "spectests__" in str(n)]  # none namespaced: they are the Transformer's methods
    assert {"test_def", "plan_check", "cfg_touching", "opt_rate"} <= {str(n) for n in names}
