"""`sicdsl fmt`: one canonical layout for a spec, comments kept.

Every output line is anchored to the source lines of the node it prints. A
comment that trails code stays at the end of the last output line printed from
that source line (several trailing comments of code joined onto one line go on
their own lines above it); a comment on a line of its own is printed before the
first output line anchored after it, with that line's indentation (a block's
body indentation before its closing brace). A `pre:`, `eff:` or `goal:` list
stays on one line if it fits, has no comments and was written on one line;
otherwise it is printed one item per line.
"""

from __future__ import annotations

from sicdsl import ir

EXPR_PREC = {"boolop_or": 1, "boolop_and": 2, "not": 3, "compare": 4, "binop_+": 5, "binop_-": 5,
             "binop_*": 6, "binop_/": 6, "neg": 7}


def _eprec(e) -> int:
    if isinstance(e, ir.BoolOp):
        return EXPR_PREC[f"boolop_{e.op}"]
    if isinstance(e, ir.BinOp):
        return EXPR_PREC[f"binop_{e.op}"]
    return EXPR_PREC.get(e.kind, 9)


def format_expr(e, parent: int = 0, right: bool = False) -> str:
    p = _eprec(e)
    if isinstance(e, ir.Num):
        s = e.text or f"{e.value:g}"
    elif isinstance(e, ir.Name):
        s = e.id
    elif isinstance(e, ir.Attr):
        s = f"{format_expr(e.base, 9)}.{e.attr}"
    elif isinstance(e, ir.Call):  # map, not a generator: no extra Python frame per level of nesting
        s = f"{e.func}({', '.join(map(format_expr, e.args))})"
    elif isinstance(e, ir.Vec):
        s = f"({', '.join(map(format_expr, e.items))})"
    elif isinstance(e, ir.Neg):
        s = f"-{format_expr(e.operand, p)}"
    elif isinstance(e, ir.Not):
        s = f"not {format_expr(e.operand, p)}"
    elif isinstance(e, ir.Compare):
        s = f"{format_expr(e.left, p + 1)} {e.op} {format_expr(e.right, p + 1)}"
    elif isinstance(e, (ir.BinOp, ir.BoolOp)):
        s = f"{format_expr(e.left, p)} {e.op} {format_expr(e.right, p, right=True)}"
    else:
        raise AssertionError(e)
    if p < parent or (right and p == parent and isinstance(e, (ir.BinOp, ir.BoolOp))):
        return f"({s})"
    return s


def _fprec(f) -> int:
    return {"fimplies": 1, "for": 2, "fand": 3}.get(f.kind, 4)


def format_formula(f, parent: int = 0) -> str:
    p = _fprec(f)
    if isinstance(f, ir.Atom):
        return str(f)
    if isinstance(f, ir.FNot):
        return f"not {format_formula(f.operand, 4)}"
    if isinstance(f, ir.FQuant):
        return f"{f.quant} {f.var}: {f.type}. {format_formula(f.body, 4)}"
    if isinstance(f, ir.FImplies):
        s = f"{format_formula(f.left, 2)} -> {format_formula(f.right, 1)}"
    elif isinstance(f, ir.FOr):
        s = f"{format_formula(f.left, 2)} or {format_formula(f.right, 3)}"
    else:
        s = f"{format_formula(f.left, 3)} and {format_formula(f.right, 4)}"
    return f"({s})" if p < parent else s


def _value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    return _box(v) if isinstance(v, ir.Box) else format_expr(v)


def _box(b: ir.Box) -> str:
    return "(" + ", ".join(f"{format_expr(r.center)} +- {format_expr(r.half)}" for r in b.ranges) + ")"


def _yaw(r: ir.Range | None) -> str:
    """` yaw C +- H` of a body placement, or nothing when it has no yaw range."""
    return "" if r is None else f" yaw {format_expr(r.center)} +- {format_expr(r.half)}"


class _Out:
    def __init__(self, comment_lines: set[int]):
        self.lines: list[tuple[int, int, int, str]] = []  # (anchor start, anchor end, indent, text)
        self.comment_lines = comment_lines

    def add(self, indent: int, text: str, span: ir.Span | None = None, end_line: int | None = None):
        a = span.line if span else 0
        e = end_line if end_line is not None else (span.end_line if span else 0)
        self.lines.append((a, max(a, e), indent, text))

    def blank(self):
        if self.lines and self.lines[-1][3] != "":
            self.lines.append((0, 0, 0, ""))


def _props(out: _Out, ind: int, props: list[ir.Prop]):
    for p in props:
        out.add(ind, f"{p.name} = {_value(p.value)}", p.span)


def _list_clause(out: _Out, ind: int, head: str, items: list, fmt, spans: list[ir.Span]):
    one = f"{head}: " + ", ".join(fmt(it) for it in items)
    lines = {ln for span in spans for ln in range(span.line, span.end_line + 1)}
    # one line if it fits, has no comments inside, and was not written one item per line
    written_on_one_line = len({span.line for span in spans}) <= 1
    if len(one) + 2 * ind <= 80 and not (lines & out.comment_lines) and written_on_one_line:
        out.add(ind, one, spans[0], spans[-1].end_line)
        return
    pad = " " * (len(head) + 2)
    for i, (it, span) in enumerate(zip(items, spans)):
        sep = "," if i < len(items) - 1 else ""
        out.add(ind, (f"{head}: " if i == 0 else pad) + fmt(it) + sep, span)


def _object_groups(objs: list[ir.ObjectDecl]) -> list[list[ir.ObjectDecl]]:
    groups: list[list[ir.ObjectDecl]] = []
    for o in objs:
        if groups and groups[-1][-1].type == o.type and groups[-1][-1].span.line == o.span.line:
            groups[-1].append(o)
        else:
            groups.append([o])
    return groups


def _closer(span: ir.Span) -> ir.Span:
    return ir.Span(path=span.path, line=span.end_line, end_line=span.end_line)


def _emit_item(out: _Out, it):
    mode = "" if getattr(it, "mode", "define") == "define" else f"{it.mode} "
    if isinstance(it, ir.Import):
        out.add(0, f'import "{it.path}"', it.span)
    elif isinstance(it, ir.Drop):
        out.add(0, f"drop {it.what} {it.name}", it.span)
    elif isinstance(it, ir.Settings):
        out.add(0, "settings {", ir.Span(line=it.span.line, end_line=it.span.line))
        _props(out, 1, it.props)
        out.add(0, "}", _closer(it.span))
    elif isinstance(it, ir.TypeDef):
        out.add(0, f"{mode}type {it.name} {{", ir.Span(line=it.span.line, end_line=it.span.line))
        _props(out, 1, it.props)
        out.add(0, "}", _closer(it.span))
    elif isinstance(it, ir.Predicate):
        params = ", ".join(f"{p.name}: {p.type}" for p in it.params)
        text = f"{mode}predicate {it.name}({params})"
        if it.grounding is not None:
            text += f" := {format_expr(it.grounding)}"
        if it.encoding:
            text += " with { " + "  ".join(f"{p.name} = {_value(p.value)}" for p in it.encoding) + " }"
        out.add(0, text, it.span)
    elif isinstance(it, ir.Operator):
        params = ", ".join(f"{p.name}: {p.type}" for p in it.params)
        out.add(0, f"{mode}operator {it.name}({params}) {{", ir.Span(line=it.span.line, end_line=it.span.line))
        if it.pre:
            _list_clause(out, 1, "pre", it.pre, format_formula, [f.span for f in it.pre])
        if it.eff:
            _list_clause(out, 1, "eff", it.eff, str, [lit.span for lit in it.eff])
        if it.side:
            _list_clause(out, 1, "side", it.side, str, [lit.span for lit in it.side])
        if it.train_on:
            out.add(1, "train_on: " + ", ".join(it.train_on), it.clause_spans.get("train_on"))
        if it.train_from:
            out.add(1, f"train_from: {it.train_from}", it.clause_spans.get("train_from"))
        if it.context:
            cs = it.clause_spans.get("context")
            out.add(1, "context {", ir.Span(line=cs.line, end_line=cs.line) if cs else None)
            for s in it.context:
                if s.form == "nearest":
                    out.add(2, f"{s.name} = nearest {s.type} max {s.max}", s.span)
                elif s.form == "mean":
                    out.add(2, f"{s.name} = mean {s.pred}({', '.join(s.args)})", s.span)
                else:
                    out.add(2, f"{s.name} = {s.pred}({', '.join(s.args)}) max {s.max}", s.span)
            out.add(1, "}", _closer(cs) if cs else None)
        if it.config:
            cs = it.clause_spans.get("config")
            out.add(1, "config {", ir.Span(line=cs.line, end_line=cs.line) if cs else None)
            _props(out, 2, it.config)
            out.add(1, "}", _closer(cs) if cs else None)
        if it.frame:
            out.add(1, f"frame: {it.frame}", it.clause_spans.get("frame"))
        out.add(0, "}", _closer(it.span))
    elif isinstance(it, ir.Task):
        cs = it.clause_spans
        out.add(0, f"{mode}task {it.name} {{", ir.Span(line=it.span.line, end_line=it.span.line))
        if it.training:
            out.add(1, "training", cs.get("training"))
        if it.objects:
            span = cs.get("objects")
            out.add(1, "objects {", ir.Span(line=span.line, end_line=span.line) if span else None)
            for g in _object_groups(it.objects):
                out.add(2, f"{', '.join(o.name for o in g)}: {g[0].type}", g[0].span, g[-1].type_span.end_line)
            out.add(1, "}", _closer(span) if span else None)
        if it.init:
            span = cs.get("init")
            out.add(1, "init {", ir.Span(line=span.line, end_line=span.line) if span else None)
            for s in it.init:
                if isinstance(s, ir.PlaceTable):
                    t = f"place {', '.join(s.objects)} on table within {_box(s.box)}"
                    if s.separation is not None:
                        t += f" separation {format_expr(s.separation)}"
                    t += _yaw(s.yaw)
                elif isinstance(s, ir.PlaceOn):
                    t = f"place {', '.join(s.objects)} on {s.base}"
                    if s.offset is not None:
                        t += f" offset {_box(s.offset)}"
                    t += _yaw(s.yaw)
                elif isinstance(s, ir.PlaceAt):
                    t = f"place {', '.join(s.objects)} at {format_expr(s.pos)}" + _yaw(s.yaw)
                else:
                    t = f"place {s.obj} within {_box(s.box)}"
                    if s.clearance is not None:
                        t += f" clearance {format_expr(s.clearance)}"
                out.add(2, t, s.span)
            out.add(1, "}", _closer(span) if span else None)
        if it.layout:
            span = cs.get("layout")
            out.add(1, "layout {", ir.Span(line=span.line, end_line=span.line) if span else None)
            for s in it.layout:
                if isinstance(s, ir.LayoutTable):
                    t = f"{s.obj} on table within {_box(s.box)}"
                elif isinstance(s, ir.LayoutOffset):
                    t = f"{s.obj} = {s.base} + {format_expr(s.offset)}"
                else:
                    t = f"separation {format_expr(s.value)}"
                out.add(2, t, s.span)
            out.add(1, "}", _closer(span) if span else None)
        if "facts" in cs:
            out.add(1, "facts { " + ", ".join(str(a) for a in it.facts) + " }", cs.get("facts"))
        if it.goal:
            _list_clause(out, 1, "goal", it.goal, format_formula, [f.span for f in it.goal])
        if it.config:
            span = cs.get("config")
            out.add(1, "config {", ir.Span(line=span.line, end_line=span.line) if span else None)
            _props(out, 2, it.config)
            out.add(1, "}", _closer(span) if span else None)
        out.add(0, "}", _closer(it.span))
    elif isinstance(it, ir.TestBlock):
        _emit_test(out, it, mode)
    else:
        raise AssertionError(it)


def _pct(x: float) -> str:
    return f"{x * 100:g}%"


def _emit_test(out: _Out, t: ir.TestBlock, mode: str) -> None:
    out.add(0, f"{mode}test {t.name} {{", ir.Span(line=t.span.line, end_line=t.span.line))
    for c in t.checks:
        if isinstance(c, ir.PlanCheck):
            opts = []
            if c.none:
                opts.append("none")
            if c.optimal:
                opts.append("optimal")
            if c.length is not None:
                opts.append(f"length {c.length}")
            if c.starts:
                opts.append("starts " + " ".join(str(a) for a in c.starts))
            if c.contains:
                opts.append("contains " + " ".join(str(a) for a in c.contains))
            out.add(1, f"plan {c.task}: " + ", ".join(opts), c.span)
        elif isinstance(c, ir.SceneBlock):
            out.add(1, f"scene {c.task} {{", ir.Span(line=c.span.line, end_line=c.span.line))
            stmts = sorted(list(c.config) + list(c.checks), key=lambda x: (x.span.line, x.span.col))
            for s in stmts:
                if isinstance(s, ir.Place):
                    txt = f"{s.obj} at {format_expr(s.pos)}"
                elif isinstance(s, ir.GoalAt):
                    txt = f"goal {s.obj} at {format_expr(s.pos)}"
                elif isinstance(s, ir.Opening):
                    txt = f"opening {format_expr(s.value)}"
                elif isinstance(s, ir.Touching):
                    a = s.a + (f".{s.a_part}" if s.a_part else "")
                    b = s.b + (f".{s.b_part}" if s.b_part else "")
                    txt = f"touching {a}, {b}"
                else:
                    txt = f"holds {s.literal}"
                out.add(2, txt, s.span)
            out.add(1, "}", _closer(c.span))
        else:
            opts = []
            if isinstance(c, ir.ComposeCheck):
                opts.append(("measured >= " + _pct(c.rate)) if c.measured else "static")  # never the old `handoff`
                if c.measured or c.episodes != ir.ComposeCheck.model_fields["episodes"].default:
                    opts.append(f"episodes {c.episodes}")
                if c.skills != "auto":
                    opts.append(f"skills {c.skills}")
                head = f"compose {c.task}"
            else:
                word = "rate" if isinstance(c, ir.SamplingCheck) else "success"
                opts.append(f"{word} >= {_pct(c.rate)}")
                opts.append(f"episodes {c.episodes}")
                head = {ir.SamplingCheck: "sample", ir.SkillCheck: "skill"}.get(type(c))
                head = f"{head} {c.operator}" if head else f"chain {c.first} -> {c.second}"  # never the old `handoff`
            out.add(1, f"{head}: " + ", ".join(opts), c.span)
    out.add(0, "}", _closer(t.span))


def _multiline(it) -> bool:
    return isinstance(it, (ir.Settings, ir.TypeDef, ir.Operator, ir.Task, ir.TestBlock))


def format_spec(spec: ir.SpecFile, source: str) -> str:
    """The canonical text of `spec`; `source` is the text it was parsed from (for comments)."""
    out = _Out({c.line for c in spec.comments})
    if spec.domain:
        out.add(0, f"domain {spec.domain}", spec.domain_span)
    prev = None
    src_lines = source.splitlines()
    for it in spec.items:
        if prev is not None or spec.domain:
            gap = prev is None or _multiline(it) or _multiline(prev) or type(it) is not type(prev)
            if not gap and 0 < prev.span.end_line < it.span.line - 1:
                between = src_lines[prev.span.end_line: it.span.line - 1]
                gap = any(not ln.strip() for ln in between)
            if gap:
                out.blank()
        _emit_item(out, it)
        prev = it

    # attach comments
    trailing: dict[int, ir.Comment] = {}
    standalone: list[ir.Comment] = []
    for c in spec.comments:
        line = src_lines[c.line - 1] if 0 < c.line <= len(src_lines) else ""
        if line[: c.col - 1].strip():
            trailing[c.line] = c
        else:
            standalone.append(c)
    claimed: dict[int, list[str]] = {}
    # a trailing comment goes to the last output line printed from its source line:
    # in `init { place a ...  # why`, it explains the place statement, not the `init {`
    for i, (a, e, _, _) in reversed(list(enumerate(out.lines))):
        if a:
            for ln in range(a, e + 1):
                if ln in trailing:
                    claimed.setdefault(i, []).append(trailing.pop(ln).text)
    standalone = sorted(standalone + list(trailing.values()), key=lambda c: c.line)
    result: list[str] = []
    k = 0
    TRAIL = "\0"  # marks where a trailing comment starts, for alignment
    for i, (a, _, ind, text) in enumerate(out.lines):
        if a:
            while k < len(standalone) and standalone[k].line < a:
                # a comment before a closing brace belongs to the block's body
                result.append("  " * (ind + (text == "}")) + standalone[k].text)
                k += 1
        line = "  " * ind + text if text else ""
        if i in claimed and len(claimed[i]) == 1:
            line += TRAIL + claimed[i][0]
        elif i in claimed:  # code from several commented lines printed as one: the comments go above it
            result.extend("  " * ind + c for c in claimed[i])
        result.append(line)
    result.extend(c.text for c in standalone[k:])
    cleaned: list[str] = []
    for ln in result:
        if ln == "" and cleaned and cleaned[-1] == "":
            continue
        cleaned.append(ln)
    _align_trailing(cleaned)
    return "\n".join(cleaned).strip("\n") + "\n"



def _align_trailing(lines: list[str]) -> None:
    """Trailing comments of consecutive lines start in one column (as gofmt does)."""
    i = 0
    while i < len(lines):
        if "\0" not in lines[i]:
            i += 1
            continue
        j = i
        while j < len(lines) and "\0" in lines[j]:
            j += 1
        width = max(len(lines[k].split("\0")[0]) for k in range(i, j))
        for k in range(i, j):
            code, comment = lines[k].split("\0", 1)
            lines[k] = code.ljust(width) + "  " + comment
        i = j
