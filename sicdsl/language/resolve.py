"""SpecFile(s) -> Domain: follow imports, then apply define / replace / extend / drop.

A spec extends another without editing it: `import "blocks.sic"` brings every
definition in; a plain definition of an existing name is an error (say
`replace`), `extend operator X { pre: ... }` appends conditions, effects,
context slots (a slot of an existing name replaces it) and config, and `drop operator X` removes one.
"""

from __future__ import annotations

from pathlib import Path

from sicdsl import ir
from sicdsl.diagnostics import Diagnostic, SpecError, did_you_mean
from sicdsl.language.parser import parse_text, read_source

KIND_OF = {ir.TypeDef: "type", ir.Predicate: "predicate", ir.Operator: "operator", ir.Task: "task", ir.TestBlock: "test"}
TABLE = {"type": "types", "predicate": "predicates", "operator": "operators", "task": "tasks", "test": "tests"}


def _merge_slots(old: list[ir.ContextSlot], new: list[ir.ContextSlot]) -> list[ir.ContextSlot]:
    """An extension's context slot replaces the one of that name in place (the observation keeps its order);
    other slots are appended."""
    out, at = list(old), {s.name: i for i, s in enumerate(old)}
    for s in new:
        i = at.pop(s.name, None)
        if i is None:
            out.append(s)  # new, or a second slot of one name in the extension: the checker reports that
        else:
            out[i] = s
    return out


def _extend(old: ir.Node, new: ir.Node) -> ir.Node:
    # a clause the extension adds points at the extension (e.g. an unknown task in its `train_on`)
    if isinstance(old, ir.Operator):
        return old.model_copy(update={
            "pre": old.pre + new.pre, "eff": old.eff + new.eff, "side": old.side + new.side,
            "train_on": old.train_on + new.train_on,
            "context": _merge_slots(old.context, new.context), "config": old.config + new.config,
            "frame": new.frame if new.frame is not None else old.frame,
            "train_from": new.train_from if new.train_from is not None else old.train_from,
            "clause_spans": {**old.clause_spans, **new.clause_spans},
        })
    if isinstance(old, ir.Task):
        return old.model_copy(update={
            "training": old.training or new.training, "objects": old.objects + new.objects,
            "init": old.init + new.init, "layout": old.layout + new.layout, "facts": old.facts + new.facts,
            "goal": old.goal + new.goal, "config": old.config + new.config,
            "clause_spans": {**old.clause_spans, **new.clause_spans},
        })
    if isinstance(old, ir.TestBlock):
        return old.model_copy(update={"checks": old.checks + new.checks})
    if isinstance(old, ir.TypeDef):
        names = {p.name for p in new.props}
        return old.model_copy(update={"props": [p for p in old.props if p.name not in names] + new.props})
    if isinstance(old, ir.Predicate):
        names = {p.name for p in new.encoding}
        return old.model_copy(update={"encoding": [p for p in old.encoding if p.name not in names] + new.encoding})
    raise AssertionError(type(old))


def resolve(path: str | Path, _stack: tuple[str, ...] = (), _sources: dict[str, str] | None = None) -> tuple[ir.Domain, list[Diagnostic], dict[str, str]]:
    """Load `path` with its imports. Returns the domain, the diagnostics and the source texts."""
    sources = {} if _sources is None else _sources
    path = str(path)
    diags: list[Diagnostic] = []
    text = read_source(path)  # SpecError on an unreadable file or syntax errors propagates
    spec = parse_text(text, path)
    sources[path] = text
    domain = ir.Domain(name=spec.domain or Path(path).stem, path=path, files=[path])
    tables = {k: {} for k in TABLE.values()}
    defined_here: dict[tuple[str, str], ir.Span] = {}

    for item in spec.items:
        if isinstance(item, ir.Import):
            target = (Path(path).parent / item.path).resolve()
            key = str(target)
            if key in _stack or str(Path(path).resolve()) == key:
                diags.append(Diagnostic("error", f"import cycle: `{item.path}` imports this file again", item.span))
                continue
            if not target.exists():
                diags.append(Diagnostic("error", f"cannot import `{item.path}`: no such file (looked for {target})", item.span))
                continue
            try:
                base, sub, _ = resolve(_relpath(target), _stack + (str(Path(path).resolve()),), sources)
            except SpecError as e:
                diags.extend(e.diagnostics)
                continue
            diags.extend(sub)
            domain.files = domain.files + [f for f in base.files if f not in domain.files]
            for k in TABLE.values():
                if k != "tests":  # an imported spec's tests test that spec; they are not inherited
                    tables[k].update(getattr(base, k))
            domain.settings.update(base.settings)
            if spec.domain is None:
                domain.name = base.name
        elif isinstance(item, ir.Settings):
            for p in item.props:
                domain.settings[p.name] = p
        elif isinstance(item, ir.Drop):
            table = tables[TABLE[item.what]]
            if item.name not in table:
                diags.append(Diagnostic("error", f"cannot drop {item.what} `{item.name}`: it is not defined{did_you_mean(item.name, table)}", item.span))
            else:
                del table[item.name]
        else:
            kind = KIND_OF[type(item)]
            table = tables[TABLE[kind]]
            name = item.name
            if item.mode == "define":
                if (kind, name) in defined_here:
                    first = defined_here[(kind, name)]
                    diags.append(Diagnostic("error", f"duplicate definition of {kind} `{name}` (first defined at line {first.line})", item.span))
                    continue
                if name in table:
                    diags.append(Diagnostic("error", f"{kind} `{name}` is already defined by an imported spec; write `replace {kind} {name}` or `extend {kind} {name}`", item.span))
                    continue
                table[name] = item
                defined_here[(kind, name)] = item.span
            elif name not in table:
                diags.append(Diagnostic("error", f"cannot {item.mode} {kind} `{name}`: it is not defined{did_you_mean(name, table)}", item.span))
            elif item.mode == "replace":
                table[name] = item.model_copy(update={"mode": "define"})
            else:
                problem = _extension_problem(table[name], item)
                if problem:
                    diags.append(Diagnostic("error", problem, item.span))
                    continue
                table[name] = _extend(table[name], item)
    for k, v in tables.items():
        setattr(domain, k, v)
    return domain, diags, sources


def _signature(params: list[ir.Param]) -> str:
    return ", ".join(f"{p.name}: {p.type}" for p in params)


def _extension_problem(old: ir.Node, new: ir.Node) -> str | None:
    """Why `extend` cannot apply `new` to `old`, or None."""
    if isinstance(old, (ir.Operator, ir.Predicate)):
        kind = "operator" if isinstance(old, ir.Operator) else "predicate"
        if [(p.name, p.type) for p in new.params] != [(p.name, p.type) for p in old.params]:
            return (f"`extend {kind} {old.name}` must repeat its parameters as defined: "
                    f"`{old.name}({_signature(old.params)})`, not `{old.name}({_signature(new.params)})`")
        if isinstance(old, ir.Predicate) and new.grounding is not None:
            return (f"`extend predicate {old.name}` may add goal-encoding fields only; "
                    f"to change its grounding write `replace predicate {old.name}`")
    return None


def _relpath(p: Path) -> str:
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)
