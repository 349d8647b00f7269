"""The layers import one way: each module only from its own layer and the layers before it.

IR → language → compilers → planning → runtime → learning → chaining → spectest → CLI (README, "Architecture").
Every import counts, also one inside a function. Two named exceptions: the package's lazy facade
(`sicdsl/__init__.py`: `sicdsl.make_env`, `sicdsl.check`, ...), which sits above every layer, and the
deprecated aliases served by `sicdsl.compat` (imported by name only when an old name is used).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = ["ir", "language", "compilers", "planning", "runtime", "learning", "chaining", "spectest", "cli"]

# module prefix -> layer; the longest matching prefix decides
PREFIXES = {
    "sicdsl.ir": "ir", "sicdsl.errors": "ir", "sicdsl.diagnostics": "ir", "sicdsl.fileio": "ir", "sicdsl.checked": "ir",
    "sicdsl.compat": "ir",
    "sicdsl.language": "language",
    "compilers": "compilers",
    "sicdsl.planning": "planning",
    "sicdsl.runtime": "runtime",
    "sicdsl.learning": "learning",
    "sicdsl.chaining": "chaining",
    "sicdsl.spectest": "spectest", "sicdsl.pytest_plugin": "spectest",
    "sicdsl.cli": "cli", "sicdsl.commands": "cli",
}
FACADE = "sicdsl"


def module_files() -> dict[str, Path]:
    out = {}
    for top in ("sicdsl", "compilers"):
        for p in sorted((ROOT / top).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def layer_of(module: str) -> str | None:
    best = None
    for prefix, layer in PREFIXES.items():
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best[0])):
            best = (prefix, layer)
    return best[1] if best else None


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[int, str]]:
    """(line, imported module) for every import in the file, also inside functions; `from pkg import mod`
    counts as an import of `pkg.mod` when that is a module."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.append((node.lineno, sub if sub in modules else mod))
    return [(ln, m) for ln, m in out if m == FACADE or layer_of(m) is not None]


def test_every_module_has_a_layer():
    modules = module_files()
    assert [m for m in modules if m != FACADE and layer_of(m) is None] == []


def test_imports_follow_the_order_of_the_layers():
    modules = module_files()
    bad = []
    for name, path in modules.items():
        if name == FACADE:
            continue  # the lazy facade: above every layer, by design
        mine = LAYERS.index(layer_of(name))
        for line, target in imports_of(name, path, modules):
            if target == FACADE:
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports the package facade `sicdsl`; import the module itself")
                continue
            theirs = LAYERS.index(layer_of(target))
            if theirs > mine:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {name} ({LAYERS[mine]}) imports {target} ({LAYERS[theirs]})")
    assert not bad, "\n".join(bad)


def test_the_walker_sees_imports_inside_functions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from sicdsl.planning import plan_task\n    from sicdsl import ir\n")
    found = imports_of("sicdsl.language.m", f, module_files())
    assert (2, "sicdsl.planning") in found and (3, "sicdsl.ir") in found


def test_deprecated_aliases_resolve_with_a_warning():
    """Each name served by `compat.moved` exists where it moved to (under its new name where it was renamed,
    `"module:NewName"`), and using the old name warns, naming the new place."""
    import importlib

    from sicdsl.compat import target

    modules = module_files()
    seen = renamed = 0
    for name, path in modules.items():
        if name == "sicdsl.compat" or "moved(__name__" not in path.read_text():
            continue
        mod = importlib.import_module(name)
        for old, where in mod.__getattr__.moved.items():
            module, new = target(old, where)
            with pytest.warns(DeprecationWarning, match=rf"{name}\.{old} is deprecated .*; use {module}\.{new}$"):
                got = getattr(mod, old)
            assert got is getattr(importlib.import_module(module), new)
            seen += 1
            renamed += new != old
    assert seen >= 3 and renamed >= 1


def _loaded_after(statement: str) -> list[str]:
    code = f"import sys; {statement}; import json; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return json.loads(out)


@pytest.mark.parametrize("statement", [
    "import sicdsl",
    "from sicdsl.language.checker import check_spec; check_spec('specs/blocks_goalframe_no_reach_retreat.sic')",
    "from sicdsl.language.formatter import format_spec; from sicdsl.language.parser import parse_file",
    "import compilers.pddl",
])
def test_the_language_layer_loads_neither_mujoco_nor_torch(statement):
    loaded = _loaded_after(statement)
    heavy = [m for m in loaded if m.split(".")[0] in ("mujoco", "torch", "dm_control", "gymnasium")]
    assert heavy == []
