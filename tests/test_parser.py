"""The parser: every construct of sic.lark, asserted on the IR it produces."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sicdsl import ir
from sicdsl.diagnostics import SpecError
from sicdsl.language.parser import parse_file, parse_number, parse_text

SPECS = Path(__file__).resolve().parents[1] / "specs"


def items(text: str) -> list:
    return parse_text(text, "t.sic").items


def one(text: str):
    (it,) = items(text)
    return it


def grounding(expr: str) -> ir.Node:
    p = one(f"predicate p(g: gripper, o: cube) := {expr}")
    assert isinstance(p, ir.Predicate)
    return p.grounding


def formula(text: str):
    op = one(f"operator A(g: gripper, o: cube) {{ pre: {text} eff: p(o) }}")
    (f,) = op.pre
    return f


# ---- file level ---------------------------------------------------------------


def test_domain_header_and_empty_file():
    spec = parse_text("domain blocks\n", "x.sic")
    assert spec.domain == "blocks" and spec.items == [] and spec.path == "x.sic"
    assert (spec.domain_span.line, spec.domain_span.col) == (1, 8)
    empty = parse_text("", "e.sic")
    assert empty.domain is None and empty.items == []


def test_comments_are_kept_with_their_position_and_strings_may_hold_hashes():
    spec = parse_text('# top\ndomain d  # trailing\nimport "a#b.sic"  # after import\n', "c.sic")
    assert [(c.line, c.col, c.text) for c in spec.comments] == [
        (1, 1, "# top"), (2, 11, "# trailing"), (3, 19, "# after import")]
    (imp,) = spec.items
    assert imp.path == "a#b.sic"


def test_import_and_drop_of_every_kind():
    its = items('import "blocks.sic"\ndrop type cube\ndrop predicate p\ndrop operator Reach\ndrop task T\n')
    assert isinstance(its[0], ir.Import) and its[0].path == "blocks.sic"
    assert [(d.what, d.name) for d in its[1:]] == [("type", "cube"), ("predicate", "p"), ("operator", "Reach"), ("task", "T")]
    assert all(isinstance(d, ir.Drop) for d in its[1:])
    assert its[3].span.line == 4 and its[3].span.col == 1


@pytest.mark.parametrize("mode", ["replace", "extend"])
def test_replace_and_extend_modes_on_every_definition(mode: str):
    its = items(f"{mode} type cube {{ mass = 1 kg }}\n{mode} predicate p(o: cube)\n"
                f"{mode} operator A(g: gripper) {{ eff: p(g) }}\n{mode} task T {{ goal: p(a) }}\n")
    assert [type(i) for i in its] == [ir.TypeDef, ir.Predicate, ir.Operator, ir.Task]
    assert all(i.mode == mode for i in its)


def test_plain_definitions_have_mode_define():
    assert one("type cube { half_size = 1 cm }").mode == "define"


def test_settings_block():
    s = one("settings {\n  episode_steps = 50\n  settle_steps = 10\n}")
    assert isinstance(s, ir.Settings)
    assert [(p.name, p.value.value) for p in s.props] == [("episode_steps", 50.0), ("settle_steps", 10.0)]
    assert s.props[1].span.line == 3


# ---- types ------------------------------------------------------------------


def test_type_properties_numbers_units_vectors_and_strings():
    t = one('type cube {\n  half_size = 2.5 cm\n  mass = 0.1 kg\n  friction = 1.0\n  color = (0.85, 0.25, 0.2, 1)\n  shape = "box"\n}')
    assert isinstance(t, ir.TypeDef) and t.name == "cube"
    props = {p.name: p.value for p in t.props}
    assert props["half_size"].value == pytest.approx(0.025) and props["half_size"].unit == "cm"
    assert props["half_size"].text == "2.5 cm"
    assert props["mass"].value == pytest.approx(0.1) and props["mass"].unit == "kg"
    assert props["friction"].value == 1.0 and props["friction"].unit is None
    assert isinstance(props["color"], ir.Vec) and [x.value for x in props["color"].items] == [0.85, 0.25, 0.2, 1.0]
    assert props["shape"] == "box"


@pytest.mark.parametrize("text,value,unit", [
    ("2.5 cm", 0.025, "cm"), ("7mm", 0.007, "mm"), ("1.5 m", 1.5, "m"), ("3", 3.0, None), (".5", 0.5, None),
    ("1e-2 m", 0.01, "m"), ("90 deg", math.pi / 2, "deg"), ("0.5 rad", 0.5, "rad"), ("2 kg", 2.0, "kg"),
])
def test_numbers_with_units_are_si(text: str, value: float, unit: str | None):
    n = grounding(f"height(o.pos) >= {text}").right
    assert isinstance(n, ir.Num)
    assert n.value == pytest.approx(value) and n.unit == unit
    assert parse_number(text) == (pytest.approx(value), unit)


def test_unit_names_stay_free_as_variable_names():
    p = one("predicate p(m: cube, cm: cube) := distance(m.pos, cm.pos) <= 1 cm")
    assert [x.name for x in p.params] == ["m", "cm"]
    assert p.grounding.left.args[0].base.id == "m"


# ---- predicates and expressions --------------------------------------------------


def test_grounded_predicate_params_and_spans():
    p = one("predicate close_to(g: gripper, o: cube) := distance(g.pos, o.pos) <= 7.5 cm")
    assert p.name == "close_to" and not p.symbolic
    assert [(x.name, x.type) for x in p.params] == [("g", "gripper"), ("o", "cube")]
    assert (p.params[1].type_span.line, p.params[1].type_span.col) == (1, 35)
    g = p.grounding
    assert isinstance(g, ir.Compare) and g.op == "<="
    assert isinstance(g.left, ir.Call) and g.left.func == "distance"
    assert [(a.base.id, a.attr) for a in g.left.args] == [("g", "pos"), ("o", "pos")]
    assert g.right.value == pytest.approx(0.075)
    assert (g.span.line, g.span.col) == (1, 44)


def test_symbolic_predicate_has_no_grounding():
    p = one("predicate goal_on(top: cube, base: cube)  # planner only")
    assert p.symbolic and p.grounding is None and p.encoding == []
    assert one("predicate flag()").params == []


def test_goal_encoding_fields():
    p = one('predicate in_air(o: cube) := height(o.pos) >= 5 cm with { tol = 1 cm  frame = "relative"  span = 10 cm }')
    assert [(e.name, e.value if isinstance(e.value, str) else e.value.value) for e in p.encoding] == [
        ("tol", pytest.approx(0.01)), ("frame", "relative"), ("span", pytest.approx(0.1))]


def test_attribute_chains_components_and_reference_points():
    e = grounding("o.pos.z - o.goal.z >= 0 and g.opening > 4 cm and height(o.bottom) < height(o.top)")
    left = e.left.left.left  # o.pos.z - o.goal.z
    assert isinstance(left, ir.BinOp) and left.op == "-"
    assert isinstance(left.left, ir.Attr) and left.left.attr == "z" and left.left.base.attr == "pos"
    assert left.right.base.attr == "goal"
    assert e.left.right.left.attr == "opening"
    assert e.right.left.args[0].attr == "bottom" and e.right.right.args[0].attr == "top"


def test_calls_contact_any_and_names():
    e = grounding("contact(g.left_finger, o) and not contact(g, any)")
    assert isinstance(e, ir.BoolOp) and e.op == "and"
    c1, n2 = e.left, e.right
    assert c1.func == "contact" and c1.args[0].attr == "left_finger" and c1.args[1] == ir.Name(id="o", span=c1.args[1].span)
    assert isinstance(n2, ir.Not) and n2.operand.args[1].id == "any"
    assert grounding("contact(o, table)").args[1].id == "table"


def test_arithmetic_precedence_and_associativity():
    e = grounding("1 + 2 * 3 - 4 / 2 >= -o.pos.x")
    s = e.left  # (1 + (2 * 3)) - (4 / 2)
    assert s.op == "-" and s.left.op == "+" and s.left.right.op == "*" and s.right.op == "/"
    assert isinstance(e.right, ir.Neg) and e.right.operand.attr == "x"
    assert grounding("(1 + 2) * 3 > 0").left.op == "*"


@pytest.mark.parametrize("op", ["<=", ">=", "<", ">", "==", "!="])
def test_every_comparison_operator(op: str):
    e = grounding(f"height(o.pos) {op} 5 cm")
    assert isinstance(e, ir.Compare) and e.op == op


def test_boolean_precedence_not_and_or():
    e = grounding("not height(o.pos) > 1 and height(o.pos) < 2 or g.opening > 0")
    assert isinstance(e, ir.BoolOp) and e.op == "or"
    assert e.left.op == "and" and isinstance(e.left.left, ir.Not)


def test_vectors_and_functions_of_vectors():
    e = grounding("norm(o.vel) <= 0.1 and dot(o.up, (0, 0, 1)) >= 0.9 and abs(o.pos.x) < max(1, 2) and min(o.tilt, 1) < 1")
    dot = e.left.left.right.left
    assert dot.func == "dot" and isinstance(dot.args[1], ir.Vec) and [x.value for x in dot.args[1].items] == [0, 0, 1]
    assert e.left.left.left.left.func == "norm"


# ---- formulas (planner level) -----------------------------------------------------


def test_atoms_with_argument_spans():
    a = formula("close_to(g, o)")
    assert isinstance(a, ir.Atom) and a.pred == "close_to" and a.args == ["g", "o"]
    assert [s.col for s in a.arg_spans] == [len("operator A(g: gripper, o: cube) { pre: close_to(") + 1,
                                            len("operator A(g: gripper, o: cube) { pre: close_to(g, ") + 1]
    assert str(a) == "close_to(g, o)"


def test_negation_conjunction_disjunction_implication():
    f = formula("not a(g) and b(o) or c(o) -> d(o)")
    assert isinstance(f, ir.FImplies)
    assert isinstance(f.left, ir.FOr) and isinstance(f.left.left, ir.FAnd) and isinstance(f.left.left.left, ir.FNot)
    assert f.right.pred == "d"
    # implication is right-associative
    g = formula("a(o) -> b(o) -> c(o)")
    assert isinstance(g.right, ir.FImplies) and g.left.pred == "a"


def test_quantifiers():
    f = formula("forall c: cube. (close_to(g, c) -> in_goal(c))")
    assert isinstance(f, ir.FQuant) and (f.quant, f.var, f.type) == ("forall", "c", "cube")
    assert isinstance(f.body, ir.FImplies)
    e = formula("exists c: cube. not grasped(g, c)")
    assert e.quant == "exists" and isinstance(e.body, ir.FNot)
    # the body of a quantifier is a unary formula: `and` binds outside it
    f2 = formula("forall c: cube. a(c) and b(o)")
    assert isinstance(f2, ir.FAnd) and isinstance(f2.left, ir.FQuant)


# ---- operators ---------------------------------------------------------------


BLOCKS_LIKE_OPERATOR = """\
operator StackOn(g: gripper, o: cube) {
  pre: in_air(o),
       forall c: cube. (goal_on(o, c) -> in_goal(c))
  eff: in_goal(o), not grasped(g, o)
  train_on: InTowerOfTwo, InPyramid
  context {
    near = nearest cube max 2
    below = goal_on(o, *) max 2
  }
  config { lr = 0.001  episode_steps = 80 }
  pre: released(g)
}
"""


def test_operator_clauses():
    op = one(BLOCKS_LIKE_OPERATOR)
    assert isinstance(op, ir.Operator) and op.name == "StackOn" and op.signature() == "StackOn(g: gripper, o: cube)"
    assert [type(f) for f in op.pre] == [ir.Atom, ir.FQuant, ir.Atom]  # two pre clauses are merged in order
    assert [(lit.atom.pred, lit.positive) for lit in op.eff] == [("in_goal", True), ("grasped", False)]
    assert str(op.eff[1]) == "not grasped(g, o)"
    assert op.train_on == ["InTowerOfTwo", "InPyramid"]
    near, below = op.context
    assert (near.name, near.form, near.type, near.max) == ("near", "nearest", "cube", 2)
    assert (below.name, below.form, below.pred, below.args, below.max) == ("below", "related", "goal_on", ["o", "*"], 2)
    assert [(p.name, p.value.value) for p in op.config] == [("lr", 0.001), ("episode_steps", 80.0)]
    assert {k: v.line for k, v in op.clause_spans.items()} == {"pre": 2, "eff": 4, "train_on": 5, "context": 6, "config": 10}


def test_effect_literals_cannot_be_formulas():
    with pytest.raises(SpecError) as e:
        parse_text("operator A(g: gripper) { eff: a(g) or b(g) }", "t.sic")
    (d,) = e.value.diagnostics
    assert "unexpected `or`" in d.message and (d.span.line, d.span.col) == (1, 36)


# ---- tasks ---------------------------------------------------------------------


TASK = """\
task InPyramid {
  training
  objects {
    grip: gripper
    a, b, c: cube
  }
  init {
    place a, b, c on table within (0 +- 15 cm, 0 ± 15 cm) separation 8 cm
    place grip within (0 +- 10 cm, 0 +- 10 cm, 25 cm +- 5 cm) clearance 15 cm
    place a on table within (1 cm +- 1 cm, 0 +- 1 cm)
    place grip within (0 +- 1 cm, 0 +- 1 cm, 20 cm +- 1 cm)
  }
  layout {
    a on table within (0 +- 12 cm, 0 +- 15 cm)
    b = a + (5.5 cm, 0, 0)
    c = a + (2.75 cm, 0, 5 cm)
    separation 8 cm
  }
  facts { goal_on(c, a), goal_on(c, b) }
  goal: in_goal(a), in_goal(b) and in_goal(c)
  config { episode_steps = 120 }
}
"""


def test_task_clauses():
    t = one(TASK)
    assert isinstance(t, ir.Task) and t.name == "InPyramid" and t.training
    assert [(o.name, o.type) for o in t.objects] == [("grip", "gripper"), ("a", "cube"), ("b", "cube"), ("c", "cube")]
    assert [o.span.line for o in t.objects] == [4, 5, 5, 5]
    p1, p2, p3, p4 = t.init
    assert isinstance(p1, ir.PlaceTable) and p1.objects == ["a", "b", "c"] and p1.separation.value == pytest.approx(0.08)
    assert [(r.center.value, r.half.value) for r in p1.box.ranges] == [(0, pytest.approx(0.15)), (0, pytest.approx(0.15))]
    assert isinstance(p2, ir.PlaceFree) and p2.obj == "grip" and len(p2.box.ranges) == 3
    assert p2.box.ranges[2].center.value == pytest.approx(0.25) and p2.clearance.value == pytest.approx(0.15)
    assert p3.separation is None and p4.clearance is None  # both optional
    lt, lo1, lo2, ls = t.layout
    assert isinstance(lt, ir.LayoutTable) and lt.obj == "a" and lt.box.ranges[0].half.value == pytest.approx(0.12)
    assert isinstance(lo1, ir.LayoutOffset) and (lo1.obj, lo1.base) == ("b", "a")
    assert [x.value for x in lo2.offset.items] == [pytest.approx(0.0275), 0, pytest.approx(0.05)]
    assert (lo1.base_span.line, lo1.base_span.col) == (15, 9)
    assert isinstance(ls, ir.LayoutSeparation) and ls.value.value == pytest.approx(0.08)
    assert [str(a) for a in t.facts] == ["goal_on(c, a)", "goal_on(c, b)"]
    assert isinstance(t.goal[0], ir.Atom) and isinstance(t.goal[1], ir.FAnd)
    assert [(p.name, p.value.value) for p in t.config] == [("episode_steps", 120.0)]
    assert set(t.clause_spans) == {"training", "objects", "init", "layout", "facts", "goal", "config"}


def test_empty_facts_and_minimal_task():
    t = one("task T { facts { } goal: p(a) }")
    assert t.facts == [] and "facts" in t.clause_spans and not t.training and t.objects == []


# ---- whole files ---------------------------------------------------------------


def test_blocks_spec_parses_into_the_expected_items():
    spec = parse_file(SPECS / "blocks.sic")
    assert spec.domain == "blocks"
    kinds = [type(i).__name__ for i in spec.items]
    assert kinds == ["Settings", "TypeDef"] + ["Predicate"] * 7 + ["Operator"] * 3 + ["Task"] * 4 + ["TestBlock"] * 5
    names = [getattr(i, "name", None) for i in spec.items]
    assert names[2:] == ["away_from", "close_to", "in_air", "grasped", "released", "in_goal", "goal_on",
                         "Reach", "LiftUp", "StackOn", "InTowerOfTwo", "InTowerOfThree", "InPyramid", "InTwoTower",
                         "plans", "reach_thresholds", "lift_and_stack_thresholds", "samplers", "composability"]
    assert sum("ADDITION" in c.text for c in spec.comments) >= 7
    assert all(i.span.path == str(SPECS / "blocks.sic") for i in spec.items)


def test_no_reach_spec_uses_import_drop_and_replace():
    spec = parse_file(SPECS / "blocks_no_reach.sic")
    imp, drop, rep = spec.items
    assert imp.path == "blocks.sic" and (drop.what, drop.name) == ("operator", "Reach")
    assert rep.mode == "replace" and rep.name == "LiftUp" and spec.domain is None


def test_structure_drops_spans_but_keeps_content():
    a = parse_text("predicate p(o: cube) := height(o.pos) >= 5 cm", "a.sic")
    b = parse_text("\n\npredicate   p( o : cube )   :=\n height( o.pos )>=5cm", "b.sic")
    assert ir.structure(a)["items"] == ir.structure(b)["items"]
    assert a.items[0].span != b.items[0].span


def test_parse_file_errors_are_spec_errors():
    with pytest.raises(SpecError) as e:
        parse_file("/nonexistent/dir/x.sic")
    (d,) = e.value.diagnostics
    assert d.message == "no such spec file" and d.span.line == 0
    assert e.value.render().startswith("/nonexistent/dir/x.sic: error: no such spec file")


def test_syntax_errors_of_several_items_are_all_reported():
    text = "type cube { half_size = }\npredicate p(o: cube) := height(o.pos) >= 1 cm\noperator A(g: gripper { eff: p(g) }\n"
    with pytest.raises(SpecError) as e:
        parse_text(text, "t.sic")
    assert [(d.span.line, d.span.col) for d in e.value.diagnostics] == [(1, 25), (3, 23)]
    assert all(d.severity == "error" for d in e.value.diagnostics)


def test_readme_spec_examples_parse():
    """Every spec snippet in the README's language reference is valid syntax."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("## The spec language"):readme.index("## Command line")]
    blocks = re.findall(r"```\n(.*?)```", section, re.S)
    snippets = [b for b in blocks if "..." not in b and not b.lstrip().startswith("$")]
    assert len(snippets) >= 10
    for b in snippets:
        parse_text(b, "README.md")
