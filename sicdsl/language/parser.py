"""Text -> `SpecFile`: the Lark LALR parser, the typed Transformer and syntax errors.

Syntax errors are collected per top-level item: the file is cut where a line
starts with an item keyword, and each piece is parsed on its own, so one bad
operator does not hide the errors of the next.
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

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "kg": 1.0, "deg": 3.141592653589793 / 180.0, "rad": 1.0}
ITEM_START = re.compile(r"^(domain|import|drop|settings|type|predicate|operator|task|test|replace|extend)\b", re.M)

# Readable names for the terminals Lark reports in "expected ..." lists.
TERMINAL_NAMES = {
    "NAME": "a name", "NUMBER": "a number", "INT": "an integer", "STRING": "a string",
    "LPAR": "'('", "RPAR": "')'", "LBRACE": "'{'", "RBRACE": "'}'", "COMMA": "','",
    "COLON": "':'", "DOT": "'.'", "EQUAL": "'='", "PLUS": "'+'", "MINUS": "'-'",
    "STAR": "'*'", "SLASH": "'/'", "COMP": "a comparison", "PM": "'+-'", "__ANON_0": "':='",
    "$END": "end of file",
}


@lru_cache(maxsize=1)
def lark_parser() -> Lark:
    return Lark(
        GRAMMAR.read_text(),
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
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([a-z]+)?\s*", text)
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
        kids = [self._node(c) if isinstance(c, Tree) else c for c in t.children]
        f = getattr(self, t.data, None)
        if f is None:
            return Tree(t.data, kids, t.meta)
        try:
            return f(t.meta, kids)
        except Exception as e:  # reported by parse_text, as Lark's own transform would
            raise VisitError(t.data, t, e) from e

    def sp(self, meta) -> ir.Span:
        return _span(self.path, meta)

    def tsp(self, tok: Token) -> ir.Span:
        return _span(self.path, tok)

    # -- expressions
    def number(self, meta, c):
        value, unit = parse_number(str(c[0]))
        return ir.Num(value=value, unit=unit, text=" ".join(str(c[0]).split()), span=self.sp(meta))

    def name(self, meta, c):
        return ir.Name(id=str(c[0]), span=self.sp(meta))

    def attr(self, meta, c):
        return ir.Attr(base=c[0], attr=str(c[1]), span=self.sp(meta))

    def call(self, meta, c):
        args = [a for a in c[1:] if a is not None]
        return ir.Call(func=str(c[0]), args=args, span=self.sp(meta))

    def vector(self, meta, c):
        return ir.Vec(items=list(c), span=self.sp(meta))

    def _bin(op):  # noqa: N805 - factory for the four arithmetic rules
        def rule(self, meta, c):
            return ir.BinOp(op=op, left=c[0], right=c[1], span=self.sp(meta))

        return rule

    add, sub, mul, div = _bin("+"), _bin("-"), _bin("*"), _bin("/")

    def neg(self, meta, c):
        return ir.Neg(operand=c[0], span=self.sp(meta))

    def compare(self, meta, c):
        return ir.Compare(op=str(c[1]), left=c[0], right=c[2], span=self.sp(meta))

    def e_and(self, meta, c):
        return ir.BoolOp(op="and", left=c[0], right=c[1], span=self.sp(meta))

    def e_or(self, meta, c):
        return ir.BoolOp(op="or", left=c[0], right=c[1], span=self.sp(meta))

    def e_not(self, meta, c):
        return ir.Not(operand=c[0], span=self.sp(meta))

    def string_value(self, meta, c):
        return str(c[0])[1:-1]

    # -- formulas
    def atom(self, meta, c):
        args = [a for a in c[1:] if a is not None]
        return ir.Atom(
            pred=str(c[0]), args=[str(a) for a in args], arg_spans=[self.tsp(a) for a in args], span=self.sp(meta)
        )

    def f_not(self, meta, c):
        return ir.FNot(operand=c[0], span=self.sp(meta))

    def f_and(self, meta, c):
        return ir.FAnd(left=c[0], right=c[1], span=self.sp(meta))

    def f_or(self, meta, c):
        return ir.FOr(left=c[0], right=c[1], span=self.sp(meta))

    def implies(self, meta, c):
        return ir.FImplies(left=c[0], right=c[1], span=self.sp(meta))

    def forall(self, meta, c):
        return ir.FQuant(quant="forall", var=str(c[0]), type=str(c[1]), body=c[2], type_span=self.tsp(c[1]), span=self.sp(meta))

    def exists(self, meta, c):
        return ir.FQuant(quant="exists", var=str(c[0]), type=str(c[1]), body=c[2], type_span=self.tsp(c[1]), span=self.sp(meta))

    def literal(self, meta, c):
        return ir.Literal(atom=c[0], positive=True, span=self.sp(meta))

    def neg_literal(self, meta, c):
        return ir.Literal(atom=c[0], positive=False, span=self.sp(meta))

    def each_literal(self, meta, c):
        var, typ, lit = c
        return lit.model_copy(update={"each": ir.Param(name=str(var), type=str(typ), type_span=self.tsp(typ), span=self.tsp(var)),
                                      "span": self.sp(meta)})

    # -- definitions
    def prop(self, meta, c):
        return ir.Prop(name=str(c[0]), value=c[1], span=self.sp(meta))

    def param(self, meta, c):
        return ir.Param(name=str(c[0]), type=str(c[1]), type_span=self.tsp(c[1]), span=self.sp(meta))

    def params(self, meta, c):
        return list(c)

    def mode(self, meta, c):
        return str(c[0])

    def kind(self, meta, c):
        return str(c[0])

    def header(self, meta, c):
        return ("header", str(c[0]), self.tsp(c[0]))

    def import_stmt(self, meta, c):
        return ir.Import(path=str(c[0])[1:-1], span=self.sp(meta))

    def drop_stmt(self, meta, c):
        return ir.Drop(what=c[0], name=str(c[1]), span=self.sp(meta))

    def settings_def(self, meta, c):
        return ir.Settings(props=list(c), span=self.sp(meta))

    def type_def(self, meta, c):
        return ir.TypeDef(mode=c[0] or "define", name=str(c[1]), props=list(c[2:]), span=self.sp(meta))

    def encoding(self, meta, c):
        return list(c)

    def predicate_def(self, meta, c):
        mode, name, params, grounding, enc = c
        return ir.Predicate(
            mode=mode or "define", name=str(name), params=params or [], grounding=grounding,
            encoding=enc or [], span=self.sp(meta),
        )

    def pre_clause(self, meta, c):
        return ("pre", self.sp(meta), list(c))

    def eff_clause(self, meta, c):
        return ("eff", self.sp(meta), list(c))

    def side_clause(self, meta, c):
        return ("side", self.sp(meta), list(c))

    def train_clause(self, meta, c):
        return ("train_on", self.sp(meta), [str(x) for x in c])

    def train_from_clause(self, meta, c):
        return ("train_from", self.sp(meta), str(c[0]))

    def config_clause(self, meta, c):
        return ("config", self.sp(meta), list(c))

    def frame_clause(self, meta, c):
        return ("frame", self.sp(meta), f"{c[0]}.{c[1]}")

    def context_clause(self, meta, c):
        return ("context", self.sp(meta), list(c))

    def nearest_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="nearest", type=str(c[1]), max=int(c[2]), span=self.sp(meta))

    def related_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="related", pred=str(c[1]), args=c[2], max=int(c[3]), span=self.sp(meta))

    def mean_slot(self, meta, c):
        return ir.ContextSlot(name=str(c[0]), form="mean", pred=str(c[1]), args=c[2], max=1, span=self.sp(meta))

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
        return ir.Operator(mode=mode or "define", name=str(name), params=params or [], span=self.sp(meta), clause_spans=spans, **fields)

    # -- tasks
    def training_flag(self, meta, c):
        return ("training", self.sp(meta), True)

    def object_group(self, meta, c):
        typ = c[-1]
        return [ir.ObjectDecl(name=str(n), type=str(typ), type_span=self.tsp(typ), span=self.tsp(n)) for n in c[:-1]]

    def objects_clause(self, meta, c):
        return ("objects", self.sp(meta), [o for group in c for o in group])

    def names(self, meta, c):
        return [str(x) for x in c]

    def range(self, meta, c):
        return ir.Range(center=c[0], half=c[2], span=self.sp(meta))

    def box(self, meta, c):
        return ir.Box(ranges=list(c), span=self.sp(meta))

    def place_table(self, meta, c):
        return ir.PlaceTable(objects=c[0], box=c[1], separation=c[2], span=self.sp(meta))

    def place_free(self, meta, c):
        return ir.PlaceFree(obj=str(c[0]), box=c[1], clearance=c[2], span=self.sp(meta))

    def init_clause(self, meta, c):
        return ("init", self.sp(meta), list(c))

    def layout_table(self, meta, c):
        return ir.LayoutTable(obj=str(c[0]), box=c[1], span=self.sp(meta))

    def layout_offset(self, meta, c):
        return ir.LayoutOffset(obj=str(c[0]), base=str(c[1]), offset=c[2], base_span=self.tsp(c[1]), span=self.sp(meta))

    def layout_separation(self, meta, c):
        return ir.LayoutSeparation(value=c[0], span=self.sp(meta))

    def layout_clause(self, meta, c):
        return ("layout", self.sp(meta), list(c))

    def facts_clause(self, meta, c):
        return ("facts", self.sp(meta), [a for a in c if a is not None])

    def goal_clause(self, meta, c):
        return ("goal", self.sp(meta), list(c))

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
        return ir.Task(mode=mode or "define", name=str(name), training=training, span=self.sp(meta), clause_spans=spans, **fields)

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
        from sicdsl.spectest import model as M

        fields: dict = {"starts": [], "contains": []}
        for k, v in c[1:]:
            fields[k] = fields[k] + v if k in ("starts", "contains") else v
        return M.PlanCheck(task=str(c[0]), span=self.sp(meta), **fields)

    def body_ref(self, meta, c):
        return (str(c[0]), None if c[1] is None else str(c[1]))

    def cfg_at(self, meta, c):
        from sicdsl.spectest import model as M

        return M.Place(obj=str(c[0]), pos=c[1], span=self.sp(meta))

    def cfg_goal(self, meta, c):
        from sicdsl.spectest import model as M

        return M.GoalAt(obj=str(c[0]), pos=c[1], span=self.sp(meta))

    def cfg_opening(self, meta, c):
        from sicdsl.spectest import model as M

        return M.Opening(value=c[0], span=self.sp(meta))

    def cfg_touching(self, meta, c):
        from sicdsl.spectest import model as M

        (a, ap), (b, bp) = c
        return M.Touching(a=a, a_part=ap, b=b, b_part=bp, span=self.sp(meta))

    def holds(self, meta, c):
        from sicdsl.spectest import model as M

        return M.GroundingCheck(literal=c[0], span=self.sp(meta))

    def scene_block(self, meta, c):
        from sicdsl.spectest import model as M

        stmts = list(c[1:])
        return M.SceneBlock(task=str(c[0]), config=[x for x in stmts if not isinstance(x, M.GroundingCheck)],
                            checks=[x for x in stmts if isinstance(x, M.GroundingCheck)], span=self.sp(meta))

    def _percent(self, comp, pct, meta):
        if str(comp) not in (">=", ">"):
            raise SpannedError(f"a threshold is written `>= N%`, not `{comp} N%`", self.tsp(comp))
        v = float(str(pct)[:-1]) / 100.0
        if v > 1.0:
            raise SpannedError(f"a rate of {pct} is more than 100%", self.tsp(pct))
        return v

    def opt_rate(self, meta, c):
        return ("rate", self._percent(c[0], c[1], meta))

    def opt_episodes(self, meta, c):
        return ("episodes", int(c[0]))

    def opt_skills(self, meta, c):
        if str(c[0]) not in ("auto", "trained", "scripted"):
            raise SpannedError(f"`skills {c[0]}`: choose trained, scripted or auto", self.tsp(c[0]))
        return ("skills", str(c[0]))

    def opt_static(self, meta, c):
        return ("handoff", False)

    def opt_handoff(self, meta, c):
        out = [("handoff", True)]
        if c[0] is not None:
            out.append(("rate", self._percent(c[0], c[1], meta)))
        return out

    def _opts(self, items, meta=None, what: str = "") -> dict:
        out: dict = {}
        for it in items:
            for k, v in (it if isinstance(it, list) else [it]):
                out[k] = v
        if what and "skills" in out:  # only compose checks choose their controllers
            raise SpannedError(f"a {what} check takes no `skills` option (compose checks do; "
                               "skill and hand-off checks use the skills given with --skills)", self.sp(meta))
        return out

    def sample_check(self, meta, c):
        from sicdsl.spectest import model as M

        return M.SamplingCheck(operator=str(c[0]), span=self.sp(meta), **self._opts(c[1:], meta, "sample"))

    def compose_check(self, meta, c):
        from sicdsl.spectest import model as M

        return M.ComposeCheck(task=str(c[0]), span=self.sp(meta), **self._opts(c[1:]))

    def skill_check(self, meta, c):
        from sicdsl.spectest import model as M

        return M.SkillCheck(operator=str(c[0]), span=self.sp(meta), **self._opts(c[1:], meta, "skill"))

    def handoff_check(self, meta, c):
        from sicdsl.spectest import model as M

        return M.HandoffCheck(first=str(c[0]), second=str(c[1]), span=self.sp(meta), **self._opts(c[2:], meta, "handoff"))

    def test_def(self, meta, c):
        from sicdsl.spectest import model as M

        return M.TestBlock(mode=c[0] or "define", name=str(c[1]), checks=list(c[2:]), span=self.sp(meta))

    def start(self, meta, c):
        return list(c)


def _describe(tok: Token | None) -> str:
    if tok is None or tok.type == "$END":
        return "end of file"
    return f"`{tok.value}`"


def _expected(expected) -> str:
    names = sorted({TERMINAL_NAMES.get(t, f"'{t.lower()}'" if t.isupper() and not t.startswith("_") else t) for t in expected})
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


def parse_text(text: str, path: str = "<spec>") -> ir.SpecFile:
    """Parse one file. Raises SpecError with every syntax error found."""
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
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SpecError([Diagnostic("error", "no such spec file", ir.Span(path=str(p)))]) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError([Diagnostic("error", f"cannot read spec file: {e}", ir.Span(path=str(p)))]) from None
    return parse_text(text, str(p))
