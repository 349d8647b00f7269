"""Text -> `SpecFile`: the Lark LALR parser, the typed Transformer and syntax errors.

Syntax errors are collected per top-level item: the file is cut where a line
starts with an item keyword, and each piece is parsed on its own, so one bad
operator does not hide the errors of the next.

Input limits: a spec file holds at most `MAX_FILE_BYTES` bytes of UTF-8, and an
expression or formula nests at most `MAX_DEPTH` levels and has at most
`MAX_TERMS` terms. The parser itself is iterative, but the passes over the IR
(the Transformer, the checker, the formatter, hashing, the compilers) recurse
along an expression, so these limits, checked on the parse tree before any of
them runs, are what keeps a pathological spec from exhausting Python's stack;
each gets a diagnostic of its own where the limit is crossed.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from lark import Lark, Token, Transformer, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from sicdsl import ir
from sicdsl.diagnostics import Diagnostic, SpecError

GRAMMAR = Path(__file__).with_name("sic.lark")

MAX_FILE_BYTES = 1_000_000  # a spec is text a person writes; blocks.sic is about 6 kB
MAX_DEPTH = 100  # levels of nesting of one expression or formula (see `_limit_diagnostics`)
MAX_TERMS = 100  # numbers and names of one expression, atoms of one formula

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "kg": 1.0, "deg": 3.141592653589793 / 180.0, "rad": 1.0, "N": 1.0,
         "m/s": 1.0}
ITEM_START = re.compile(r"^(domain|import|drop|settings|type|predicate|operator|task|test|replace|extend)\b", re.M)

# Readable names for the terminals Lark reports in "expected ..." lists.
TERMINAL_NAMES = {
    "NAME": "a name", "NUMBER": "a number", "INT": "an integer", "STRING": "a string",
    "LPAR": "'('", "RPAR": "')'", "LBRACE": "'{'", "RBRACE": "'}'", "COMMA": "','",
    "COLON": "':'", "DOT": "'.'", "EQUAL": "'='", "PLUS": "'+'", "MINUS": "'-'",
    "STAR": "'*'", "SLASH": "'/'", "COMP": "a comparison", "PM": "'+-'",
    "$END": "end of file",
}
# Readable names for anonymous terminals (Lark numbers them `__ANON_n` in grammar order), by their text;
# other anonymous terminals are left out of "expected ..." lists.
ANONYMOUS_NAMES = {":=": "':='"}
# Keywords of deprecated spellings (`handoff A -> B`, `compose T: handoff`): they parse, with a warning from the
# checker, but "expected ..." lists offer the new spellings only.
DEPRECATED_TERMINALS = frozenset({"HANDOFF"})


@lru_cache(maxsize=1)
def lark_parser() -> Lark:
    return Lark.open(
        str(GRAMMAR),  # opened by path, so that its `%import .spectests` is found next to it
        parser="lalr",
        propagate_positions=True,
        maybe_placeholders=True,
        lexer="contextual",
        cache=True,  # LALR tables cached in the temp dir: grammar compilation is most of a cold check
    )


def _span(path: str, meta_or_tok) -> ir.Span:
    m = meta_or_tok
    if isinstance(m, Token):
        return ir.Span(path=path, line=m.line, col=m.column, end_line=m.end_line, end_col=m.end_column)
    if getattr(m, "empty", True) and not hasattr(m, "line"):
        return ir.Span(path=path)
    return ir.Span(path=path, line=m.line, col=m.column, end_line=m.end_line, end_col=m.end_column)


def parse_number(text: str) -> tuple[float, str | None]:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-zA-Z/]+)?\s*", text)
    assert m, text
    unit = m.group(2)
    return float(m.group(1)) * UNITS.get(unit or "m", 1.0), unit


class SpannedError(ValueError):
    """A value the grammar accepts but the language does not, with where it is."""

    def __init__(self, message: str, span: ir.Span):
        super().__init__(message)
        self.span = span


class ToIR(Transformer):
    """Parse tree -> IR nodes. Rule names follow sic.lark; each rule method takes (meta, children)."""

    def __init__(self, path: str):
        super().__init__()
        self.path = path

    def transform(self, tree: Tree):
        """Bottom-up, calling `rule(meta, children)` directly: Lark's `v_args(meta=True)` builds
        a wrapper on every method lookup, about a tenth of the time of a whole check."""
        return self._node(tree)

    def _node(self, t: Tree):
        kids = []
        for c in t.children:  # a loop, not a comprehension: one Python frame per tree level, not two
            kids.append(self._node(c) if isinstance(c, Tree) else c)
        f = getattr(self, t.data, None)
        if f is None:
            return Tree(t.data, kids, t.meta)
        try:
            return f(t.meta, kids)
        except Exception as e:  # reported by parse_text, as Lark's own transform would
            raise VisitError(t.data, t, e) from e

    def span_of(self, meta) -> ir.Span:
        return _span(self.path, meta)

    def token_span(self, tok: Token) -> ir.Span:
        return _span(self.path, tok)

    # -- expressions
    def number(self, meta, c):
        value, unit = parse_number(str(c[0]))
        return ir.Num(value=value, unit=unit, text=" ".join(str(c[0]).split()), span=self.span_of(meta))

    def name(self, meta, c):
        return ir.Name(id=str(c[0]), span=self.span_of(meta))

    def attr(self, meta, c):
        return ir.Attr(base=c[0], attr=str(c[1]), span=self.span_of(meta))

    def call(self, meta, c):
        args = [a for a in c[1:] if a is not None]
        return ir.Call(func=str(c[0]), args=args, span=self.span_of(meta))

    def vector(self, meta, c):
        return ir.Vec(items=list(c), span=self.span_of(meta))

    def _bin(op):  # noqa: N805 - factory for the four arithmetic rules
        def rule(self, meta, c):
            return ir.BinOp(op=op, left=c[0], right=c[1], span=self.span_of(meta))

        return rule

    add, sub, mul, div = _bin("+"), _bin("-"), _bin("*"), _bin("/")

    def neg(self, meta, c):
        return ir.Neg(operand=c[0], span=self.span_of(meta))

    def compare(self, meta, c):
        return ir.Compare(op=str(c[1]), left=c[0], right=c[2], span=self.span_of(meta))

    def e_and(self, meta, c):
        return ir.BoolOp(op="and", left=c[0], right=c[1], span=self.span_of(meta))

    def e_or(self, meta, c):
        return ir.BoolOp(op="or", left=c[0], right=c[1], span=self.span_of(meta))

    def e_not(self, meta, c):
        return ir.Not(operand=c[0], span=self.span_of(meta))

    def string_value(self, meta, c):
        return str(c[0])[1:-1]

    # -- formulas
    def atom(self, meta, c):
        args = [a for a in c[1:] if a is not None]
        return ir.Atom(
            pred=str(c[0]), args=[str(a) for a in args], arg_spans=[self.token_span(a) for a in args], span=self.span_of(meta)
        )

    def f_not(self, meta, c):
        return ir.FNot(operand=c[0], span=self.span_of(meta))

    def f_and(self, meta, c):
        return ir.FAnd(left=c[0], right=c[1], span=self.span_of(meta))

    def f_or(self, meta, c):
        return ir.FOr(left=c[0], right=c[1], span=self.span_of(meta))

    def implies(self, meta, c):
        return ir.FImplies(left=c[0], right=c[1], span=self.span_of(meta))

    def forall(self, meta, c):
        return ir.FQuant(quant="forall", var=str(c[0]), type=str(c[1]), body=c[2], type_span=self.token_span(c[1]), span=self.span_of(meta))

    def exists(self, meta, c):
        return ir.FQuant(quant="exists", var=str(c[0]), type=str(c[1]), body=c[2], type_span=self.token_span(c[1]), span=self.span_of(meta))

    def literal(self, meta, c):
        return ir.Literal(atom=c[0], positive=True, span=self.span_of(meta))

    def neg_literal(self, meta, c):
        return ir.Literal(atom=c[0], positive=False, span=self.span_of(meta))

    def each_literal(self, meta, c):
        var, typ, lit = c
        return lit.model_copy(update={"each": ir.Param(name=str(var), type=str(typ), type_span=self.token_span(typ), span=self.token_span(var)),
                                      "span": self.span_of(meta)})

    # -- definitions
    def prop(self, meta, c):
        return ir.Prop(name=str(c[0]), value=c[1], span=self.span_of(meta))

    def param(self, meta, c):
        return ir.Param(name=str(c[0]), type=str(c[1]), type_span=self.token_span(c[1]), span=self.span_of(meta))

    def params(self, meta, c):
        return list(c)

    def mode(self, meta, c):
        return str(c[0])

    def kind(self, meta, c):
        return str(c[0])

    def header(self, meta, c):
        return ("header", str(c[0]), self.token_span(c[0]))

    def import_stmt(self, meta, c):
        return ir.Import(path=str(c[0])[1:-1], span=self.span_of(meta))

    def drop_stmt(self, meta, c):
        return ir.Drop(what=c[0], name=str(c[1]), span=self.span_of(meta))

    def settings_def(self, meta, c):
        return ir.Settings(props=list(c), span=self.span_of(meta))

    def type_def(self, meta, c):
        return ir.TypeDef(mode=c[0] or "define", name=str(c[1]), props=list(c[2:]), span=self.span_of(meta))

    def encoding(self, meta, c):
        return list(c)

    def predicate_def(self, meta, c):
        mode, name, params, grounding, enc = c
        return ir.Predicate(
            mode=mode or "define", name=str(name), params=params or [], grounding=grounding,
            encoding=enc or [], span=self.span_of(meta),
        )

    def pre_clause(self, meta, c):
        return ("pre", self.span_of(meta), list(c))

    def eff_clause(self, meta, c):
        return ("eff", self.span_of(meta), list(c))

    def side_clause(self, meta, c):
        return ("side", self.span_of(meta), list(c))

    def train_clause(self, meta, c):
        return ("train_on", self.span_of(meta), [str(x) for x in c])

    def train_from_clause(self, meta, c):
        return ("train_from", self.span_of(meta), str(c[0]))

    def config_clause(self, meta, c):
        return ("config", self.span_of(meta), list(c))

    def frame_clause(self, meta, c):
        return ("frame", self.span_of(meta), f"{c[0]}.{c[1]}")

    def context_clause(self, meta, c):
        return ("context", self.span_of(meta), list(c))

    def nearest_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="nearest", type=str(c[1]), max=int(c[2]), span=self.span_of(meta))

    def related_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="related", pred=str(c[1]), args=c[2], max=int(c[3]), span=self.span_of(meta))

    def mean_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="mean", pred=str(c[1]), args=c[2], max=1, span=self.span_of(meta))

    def slot_args(self, meta, c):
        return [str(x) for x in c]

    def wildcard(self, meta, c):
        return "*"

    def operator_def(self, meta, c):
        mode, name, params, *clauses = c
        fields: dict = {"pre": [], "eff": [], "side": [], "train_on": [], "context": [], "config": []}
        spans = {}
        for key, span, value in clauses:
            if key in ("frame", "train_from"):
                fields[key] = value  # the last one counts; the checker reports a repeat
                if key in spans:
                    spans[f"{key}_repeat"] = span
            else:
                fields[key] = fields[key] + value
            spans.setdefault(key, span)
        return ir.Operator(mode=mode or "define", name=str(name), params=params or [], span=self.span_of(meta), clause_spans=spans, **fields)

    # -- tasks
    def training_flag(self, meta, c):
        return ("training", self.span_of(meta), True)

    def object_group(self, meta, c):
        typ = c[-1]
        return [ir.ObjectDecl(name=str(n), type=str(typ), type_span=self.token_span(typ), span=self.token_span(n)) for n in c[:-1]]

    def objects_clause(self, meta, c):
        return ("objects", self.span_of(meta), [o for group in c for o in group])

    def names(self, meta, c):
        return [str(x) for x in c]

    def range(self, meta, c):
        return ir.Range(center=c[0], half=c[2], span=self.span_of(meta))

    def box(self, meta, c):
        return ir.Box(ranges=list(c), span=self.span_of(meta))

    def place_table(self, meta, c):
        return ir.PlaceTable(objects=c[0], box=c[1], separation=c[2], yaw=c[3], span=self.span_of(meta))

    def place_on(self, meta, c):
        return ir.PlaceOn(objects=c[0], base=str(c[1]), base_span=self.token_span(c[1]), offset=c[2], yaw=c[3],
                          span=self.span_of(meta))

    def place_at(self, meta, c):
        return ir.PlaceAt(objects=c[0], pos=c[1], yaw=c[2], span=self.span_of(meta))

    def yaw(self, meta, c):
        return c[0]

    def place_free(self, meta, c):
        return ir.PlaceFree(obj=str(c[0]), box=c[1], clearance=c[2], span=self.span_of(meta))

    def init_clause(self, meta, c):
        return ("init", self.span_of(meta), list(c))

    def layout_table(self, meta, c):
        return ir.LayoutTable(obj=str(c[0]), box=c[1], span=self.span_of(meta))

    def layout_offset(self, meta, c):
        return ir.LayoutOffset(obj=str(c[0]), base=str(c[1]), offset=c[2], base_span=self.token_span(c[1]), span=self.span_of(meta))

    def layout_separation(self, meta, c):
        return ir.LayoutSeparation(value=c[0], span=self.span_of(meta))

    def layout_clause(self, meta, c):
        return ("layout", self.span_of(meta), list(c))

    def facts_clause(self, meta, c):
        return ("facts", self.span_of(meta), [a for a in c if a is not None])

    def goal_clause(self, meta, c):
        return ("goal", self.span_of(meta), list(c))

    def task_def(self, meta, c):
        mode, name, *clauses = c
        fields: dict = {"objects": [], "init": [], "layout": [], "facts": [], "goal": [], "config": []}
        training = False
        spans = {}
        for key, span, value in clauses:
            spans.setdefault(key, span)
            if key == "training":
                training = True
            else:
                fields[key] = fields[key] + value
        return ir.Task(mode=mode or "define", name=str(name), training=training, span=self.span_of(meta), clause_spans=spans, **fields)

    # -- spec tests
    def plan_length(self, meta, c):
        return ("length", int(c[0]))

    def plan_starts(self, meta, c):
        return ("starts", list(c))

    def plan_contains(self, meta, c):
        return ("contains", list(c))

    def plan_none(self, meta, c):
        return ("none", True)

    def plan_optimal(self, meta, c):
        return ("optimal", True)

    def plan_check(self, meta, c):
        fields: dict = {"starts": [], "contains": []}
        for k, v in c[1:]:
            fields[k] = fields[k] + v if k in ("starts", "contains") else v
        return ir.PlanCheck(task=str(c[0]), span=self.span_of(meta), **fields)

    def body_ref(self, meta, c):
        return (str(c[0]), None if c[1] is None else str(c[1]))

    def cfg_at(self, meta, c):
        return ir.Place(obj=str(c[0]), pos=c[1], span=self.span_of(meta))

    def cfg_goal(self, meta, c):
        return ir.GoalAt(obj=str(c[0]), pos=c[1], span=self.span_of(meta))

    def cfg_opening(self, meta, c):
        return ir.Opening(value=c[0], span=self.span_of(meta))

    def cfg_touching(self, meta, c):
        (a, ap), (b, bp) = c
        return ir.Touching(a=a, a_part=ap, b=b, b_part=bp, span=self.span_of(meta))

    def holds(self, meta, c):
        return ir.GroundingCheck(literal=c[0], span=self.span_of(meta))

    def scene_block(self, meta, c):
        stmts = list(c[1:])
        return ir.SceneBlock(task=str(c[0]), config=[x for x in stmts if not isinstance(x, ir.GroundingCheck)],
                             checks=[x for x in stmts if isinstance(x, ir.GroundingCheck)], span=self.span_of(meta))

    def _percent(self, comp, pct, meta):
        if str(comp) not in (">=", ">"):
            raise SpannedError(f"a threshold is written `>= N%`, not `{comp} N%`", self.token_span(comp))
        v = float(str(pct)[:-1]) / 100.0
        if v > 1.0:
            raise SpannedError(f"a rate of {pct} is more than 100%", self.token_span(pct))
        return v

    def opt_rate(self, meta, c):
        return ("rate", self._percent(c[0], c[1], meta))

    def opt_episodes(self, meta, c):
        return ("episodes", int(c[0]))

    def opt_skills(self, meta, c):
        if str(c[0]) not in ("auto", "trained", "scripted"):
            raise SpannedError(f"`skills {c[0]}`: choose trained, scripted or auto", self.token_span(c[0]))
        return ("skills", str(c[0]))

    def opt_static(self, meta, c):
        return ("measured", False)

    def opt_measured(self, meta, c):
        out = [("measured", True)]
        if c[0] is not None:
            out.append(("rate", self._percent(c[0], c[1], meta)))
        return out

    def opt_handoff(self, meta, c):
        """`compose T: handoff ...`, the deprecated spelling of `measured` (the checker warns)."""
        return self.opt_measured(meta, c[1:]) + [("old_spelling", self.token_span(c[0]))]

    def _opts(self, items, meta=None, what: str = "") -> dict:
        out: dict = {}
        for it in items:
            for k, v in (it if isinstance(it, list) else [it]):
                out[k] = v
        if what and "skills" in out:  # only compose checks choose their controllers
            raise SpannedError(f"a {what} check takes no `skills` option (compose checks do; "
                               "skill and chain checks use the skills given with --skills)", self.span_of(meta))
        return out

    def sample_check(self, meta, c):
        return ir.SamplingCheck(operator=str(c[0]), span=self.span_of(meta), **self._opts(c[1:], meta, "sample"))

    def compose_check(self, meta, c):
        return ir.ComposeCheck(task=str(c[0]), span=self.span_of(meta), **self._opts(c[1:]))

    def skill_check(self, meta, c):
        return ir.SkillCheck(operator=str(c[0]), span=self.span_of(meta), **self._opts(c[1:], meta, "skill"))

    def chain_check(self, meta, c, old_spelling: ir.Span | None = None):
        return ir.ChainCheck(first=str(c[0]), second=str(c[1]), span=self.span_of(meta), old_spelling=old_spelling,
                             **self._opts(c[2:], meta, "chain"))

    def handoff_check(self, meta, c):
        """`handoff A -> B: ...`, the deprecated spelling of `chain A -> B: ...` (the checker warns)."""
        return self.chain_check(meta, c[1:], self.token_span(c[0]))

    def test_def(self, meta, c):
        return ir.TestBlock(mode=c[0] or "define", name=str(c[1]), checks=list(c[2:]), span=self.span_of(meta))

    def start(self, meta, c):
        return list(c)


def _describe(tok: Token | None) -> str:
    if tok is None or tok.type == "$END":
        return "end of file"
    return f"`{tok.value}`"


@lru_cache(maxsize=1)
def _terminal_names() -> dict[str, str]:
    """TERMINAL_NAMES plus the names of the parser's anonymous terminals that have one."""
    names = dict(TERMINAL_NAMES)
    for t in lark_parser().terminals:
        if t.name.startswith("__ANON") and t.pattern.type == "str" and t.pattern.value in ANONYMOUS_NAMES:
            names[t.name] = ANONYMOUS_NAMES[t.pattern.value]
    return names


def _expected(expected) -> str:
    known = _terminal_names()
    names = sorted({known.get(t, f"'{t.lower()}'" if t.isupper() and not t.startswith("_") else t)
                    for t in expected if t not in DEPRECATED_TERMINALS})
    names = [n for n in names if not n.startswith("__ANON")]
    if len(names) > 9:  # an operator body's nine clause starts and closers still fit
        names = names[:9] + ["..."]
    return ", ".join(names)


def _syntax_diagnostic(path: str, e: UnexpectedInput, text: str) -> Diagnostic:
    if isinstance(e, UnexpectedCharacters):
        ch = text[e.pos_in_stream] if e.pos_in_stream < len(text) else ""
        msg = f"unexpected character `{ch}`"
        span = ir.Span(path=path, line=e.line, col=e.column, end_line=e.line, end_col=e.column + 1)
        return Diagnostic("error", msg, span)
    if isinstance(e, UnexpectedEOF) or (isinstance(e, UnexpectedToken) and e.token.type == "$END"):
        # point just after the last code, not after a trailing comment
        code = [re.sub(r'^((?:[^#"\n]|"[^"\n]*")*)#.*$', r"\1", ln).rstrip() for ln in text.splitlines()]
        line = max((i + 1 for i, ln in enumerate(code) if ln), default=1)
        col = len(code[line - 1]) + 1 if code else 1
        # `accepts` is what the parser can really take here; LALR's `expected` lists the
        # lookaheads of merged states too (`facts` inside an operator)
        exp = getattr(e, "accepts", None) or getattr(e, "expected", None) or []
        msg = "unexpected end of file" + (f"; expected {_expected(exp)}" if exp else "")
        return Diagnostic("error", msg, ir.Span(path=path, line=line, col=col, end_line=line, end_col=col + 1))
    assert isinstance(e, UnexpectedToken)
    tok = e.token
    before = text[: tok.start_pos] if tok.start_pos is not None else ""
    if tok.type == "NUMBER" and re.search(r"\d\.$", before):  # `1.2.3`: the lexer split one bad number in two
        start = len(before) - len(re.search(r"[\d.]*$", before).group(0))
        line_start = text.rfind("\n", 0, start) + 1
        bad = text[start: tok.end_pos]
        span = ir.Span(path=path, line=tok.line, col=start - line_start + 1, end_line=tok.line, end_col=tok.end_column)
        return Diagnostic("error", f"malformed number `{bad}`", span)
    exp = e.accepts or e.expected
    msg = f"unexpected {_describe(tok)}; expected {_expected(exp)}"
    notes = []
    line_before = before[before.rfind("\n") + 1:]
    m = re.search(r"(?<![\w.])\d+(?:\.\d+)?\s*([A-Za-z]+)\s*$", line_before)
    if m and m.group(1) not in UNITS and tok.value != "=" and len(m.group(1)) <= 5:
        notes.append(f"`{m.group(1)}` after a number is not a unit; units: {', '.join(UNITS)}")
    return Diagnostic("error", msg, _span(path, tok), notes)


def _chunks(text: str) -> list[tuple[int, str]]:
    """(offset line, piece) for each top-level item; the piece keeps its line numbers."""
    starts = [m.start() for m in ITEM_START.finditer(text)]
    if not starts or starts[0] != 0:
        starts = [0] + starts
    pieces = []
    for i, s in enumerate(starts):
        e = starts[i + 1] if i + 1 < len(starts) else len(text)
        line0 = text.count("\n", 0, s)
        pieces.append((line0, "\n" * line0 + text[s:e]))
    return pieces


# Parse-tree rules of grounding expressions and of formulas over fluents (rule and alias names of sic.lark).
EXPR_RULES = frozenset({"number", "name", "attr", "call", "vector", "add", "sub", "mul", "div", "neg", "compare",
                        "e_and", "e_or", "e_not"})
FORMULA_RULES = frozenset({"atom", "f_not", "f_and", "f_or", "implies", "forall", "exists"})
TERM_RULES = frozenset({"number", "name", "atom"})
# A run of one binary operator (`a + b - c`, `p and q and r`) is one level of nesting, however long.
CHAIN_OF = {"add": "+", "sub": "+", "mul": "*", "div": "*", "e_and": "and", "e_or": "or",
            "f_and": "and", "f_or": "or", "implies": "->"}


def _limit_diagnostics(tree: Tree, path: str) -> list[Diagnostic]:
    """One diagnostic for each expression or formula of `tree` past MAX_DEPTH or MAX_TERMS.

    An expression (a formula) is a maximal subtree of expression (formula) rules. Its depth counts one level
    for each `not`, unary `-`, call, attribute, vector, comparison, quantifier, term and change of operator, so
    a long run of one operator is shallow (it is long: its terms count against MAX_TERMS instead). The walk
    is iterative, so any input the parser accepted can be measured.
    """
    diags: list[Diagnostic] = []
    roots: list[tuple[Tree, str]] = []  # the top node of each expression or formula, and which it is
    terms: list[int] = []
    too_deep: set[int] = set()  # the expressions already reported as too deep
    # (node, its parent's rule, the expression the parent belongs to or -1, the parent's depth in it)
    stack: list[tuple[Tree, str, int, int]] = [(tree, "", -1, 0)]
    while stack:
        t, parent, root, depth = stack.pop()
        family = "expression" if t.data in EXPR_RULES else "formula" if t.data in FORMULA_RULES else ""
        if not family:
            root, depth = -1, 0
        elif root < 0 or roots[root][1] != family:  # the top of an expression or formula
            roots.append((t, family))
            terms.append(0)
            root, depth = len(roots) - 1, 1
        elif (chain := CHAIN_OF.get(t.data)) is None or chain != CHAIN_OF.get(parent):
            depth += 1  # the same operator as the parent's continues its run, at its level
        if family:
            terms[root] += t.data in TERM_RULES
            if depth > MAX_DEPTH and root not in too_deep:
                too_deep.add(root)
                split = "predicates" if family == "expression" else "conditions"
                diags.append(Diagnostic("error", f"this {family} nests more than {MAX_DEPTH} levels deep (the limit)",
                                        _span(path, t.meta), [f"write it flatter, or split it into several {split}"]))
        for c in reversed(t.children):
            if isinstance(c, Tree):
                stack.append((c, t.data, root, depth))
    for (t, family), n in zip(roots, terms):
        if n > MAX_TERMS:
            what = "numbers and names" if family == "expression" else "atoms"
            split = ("split it into several predicates" if family == "expression"
                     else "a `pre:` or `goal:` list takes any number of conditions, separated by commas")
            diags.append(Diagnostic("error", f"this {family} has {n} terms ({what}); the limit is {MAX_TERMS}",
                                    _span(path, t.meta), [split]))
    return diags


def _limit_text() -> str:
    return f"{MAX_FILE_BYTES} bytes ({MAX_FILE_BYTES / 1e6:g} MB)"


def read_source(path: str | Path) -> str:
    """The text of a spec file, or SpecError naming the file: missing, unreadable, too large or not UTF-8.

    Every reader of a spec file goes through here, so that a bad file is one diagnostic and the diagnostics of
    a good one never have to read it again.
    """
    p = Path(path)
    where = ir.Span(path=str(p))
    try:
        if p.is_dir():
            raise IsADirectoryError(str(p))
        size = p.stat().st_size  # refused before it is read, however large
        data = p.read_bytes() if size <= MAX_FILE_BYTES else b""
    except FileNotFoundError:
        raise SpecError([Diagnostic("error", "no such spec file", where)]) from None
    except IsADirectoryError:
        raise SpecError([Diagnostic("error", "is a directory, not a spec file", where)]) from None
    except OSError as e:
        raise SpecError([Diagnostic("error", f"cannot read spec file: {e.strerror or e}", where)]) from None
    if size > MAX_FILE_BYTES:
        raise SpecError([Diagnostic("error", f"spec file is too large: {size} bytes; the limit is {_limit_text()}", where)])
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line_start = data.rfind(b"\n", 0, e.start) + 1
        line = data.count(b"\n", 0, e.start) + 1
        col = len(data[line_start:e.start].decode("utf-8")) + 1  # everything before the bad byte decoded
        span = ir.Span(path=str(p), line=line, col=col, end_line=line, end_col=col + 1)
        raise SpecError([Diagnostic(
            "error", f"spec file is not UTF-8: byte 0x{data[e.start]:02x} at byte offset {e.start} "
                     "cannot be decoded; save the file as UTF-8", span)], {str(p): ""}) from None
    return text[1:] if text.startswith("\ufeff") else text  # a byte-order mark is not part of the spec


def parse_text(text: str, path: str = "<spec>") -> ir.SpecFile:
    """Parse one file. Raises SpecError with every syntax error found, or with the input limits it exceeds."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_FILE_BYTES:
        raise SpecError([Diagnostic("error", f"spec is too large: {size} bytes; the limit is {_limit_text()}",
                                    ir.Span(path=path))], {path: text})
    comments: list[ir.Comment] = []
    parser = lark_parser()
    try:
        tree = parser.parse(text)
    except UnexpectedInput:
        diags: list[Diagnostic] = []
        for _, piece in _chunks(text):
            if not piece.strip():
                continue
            try:
                parser.parse(piece)
            except UnexpectedInput as e:
                diags.append(_syntax_diagnostic(path, e, piece))
        if not diags:  # the pieces parse alone but not together; report the whole-file error
            try:
                parser.parse(text)
            except UnexpectedInput as e:
                diags.append(_syntax_diagnostic(path, e, text))
        raise SpecError(diags, {path: text}) from None
    for m in re.finditer(r'"[^"\n]*"|#[^\n]*', text):
        if m.group(0).startswith('"'):  # a '#' inside a string literal is not a comment
            continue
        line_start = text.rfind("\n", 0, m.start()) + 1
        comments.append(ir.Comment(line=text.count("\n", 0, m.start()) + 1, col=m.start() - line_start + 1, text=m.group(0)))
    limits = _limit_diagnostics(tree, path)
    if limits:
        raise SpecError(limits, {path: text})
    try:
        items = ToIR(path).transform(tree)
    except VisitError as e:  # a malformed literal the grammar let through
        span = getattr(e.orig_exc, "span", None) or ir.Span(path=path)
        raise SpecError([Diagnostic("error", f"cannot read this spec: {e.orig_exc}" if not hasattr(e.orig_exc, "span")
                                    else str(e.orig_exc), span)], {path: text}) from None
    spec = ir.SpecFile(path=path, comments=comments)
    out = []
    for it in items:
        if isinstance(it, tuple) and it[0] == "header":
            spec.domain, spec.domain_span = it[1], it[2]
        else:
            out.append(it)
    spec.items = out
    return spec


def parse_file(path: str | Path) -> ir.SpecFile:
    """Read (see `read_source`) and parse one spec file; SpecError on any problem."""
    return parse_text(read_source(path), str(path))
