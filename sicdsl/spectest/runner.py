"""`sicdsl test`: run a spec's test blocks, pytest-like output, JUnit XML."""

from __future__ import annotations

import fnmatch
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from sicdsl.checked import CheckedSpec
from sicdsl.spectest.checks import CheckResult, Context, run_check


@dataclass
class TestOutcome:
    name: str
    path: str
    line: int
    results: list[CheckResult]
    seconds: float

    __test__ = False  # not a pytest test class

    @property
    def passed(self) -> bool:
        return all(r.passed or r.skipped for r in self.results)  # a skipped check does not fail its block

    @property
    def skipped(self) -> bool:
        return bool(self.results) and all(r.skipped for r in self.results)

    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if not r.passed and not r.skipped]


def select(checked: CheckedSpec, pattern: str | None) -> list:
    tests = list(checked.domain.tests.values())
    if pattern:
        tests = [t for t in tests if fnmatch.fnmatch(t.name, f"*{pattern}*") or pattern in t.name]
    return tests


def run_block(ctx: Context, block) -> TestOutcome:
    t0 = time.perf_counter()
    results: list[CheckResult] = []
    for c in block.checks:
        results += run_check(ctx, c)
    return TestOutcome(block.name, block.span.path, block.span.line, results, time.perf_counter() - t0)


def render_failure(o: TestOutcome) -> str:
    lines = []
    for r in o.failures():
        lines.append(f"{r.span.path}:{r.span.line}:{r.span.col}: {o.name}: {r.message}")
    return "\n".join(lines)


def write_junit(outcomes: list[TestOutcome], path: Path, suite: str) -> None:
    root = ET.Element("testsuite", name=suite, tests=str(len(outcomes)),
                      failures=str(sum(not o.passed and not o.skipped for o in outcomes)),
                      skipped=str(sum(o.skipped for o in outcomes)), time=f"{sum(o.seconds for o in outcomes):.3f}")
    for o in outcomes:
        case = ET.SubElement(root, "testcase", classname=Path(o.path).stem, name=o.name, file=o.path, line=str(o.line),
                             time=f"{o.seconds:.3f}")
        if o.skipped:
            ET.SubElement(case, "skipped", message=o.results[0].message)
        elif not o.passed:
            f = o.failures()[0]
            el = ET.SubElement(case, "failure", message=f.message)
            el.text = render_failure(o)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)


def run_tests(checked: CheckedSpec, pattern: str | None = None, skills_dir: Path | None = None, junit: Path | None = None,
              out=print, progress: bool = False) -> int:
    """Run the spec's test blocks (those matching `pattern`), one line per block; 1 if any failed. With
    `progress` (and stderr a terminal), a progress bar over the blocks shows which one is running."""
    import sys

    from tqdm import tqdm

    tests = select(checked, pattern)
    ctx = Context(checked, skills_dir)
    outcomes = []
    t0 = time.perf_counter()
    bar = tqdm(total=len(tests), desc="spec tests", unit="test", file=sys.stderr, leave=False,
               disable=not (progress and sys.stderr.isatty()))
    for block in tests:
        bar.set_postfix_str(block.name)
        o = run_block(ctx, block)
        bar.update(1)
        bar.clear()
        outcomes.append(o)
        status = "SKIPPED" if o.skipped else "PASSED" if o.passed else "FAILED"
        out(f"{o.path}:{o.line}::{o.name} {status} ({o.seconds:.1f} s)")
        if not o.passed and not o.skipped:
            out("    " + render_failure(o).replace("\n", "\n    "))
        elif o.skipped:
            out("    " + o.results[0].message)
    bar.close()
    n_fail = sum(not o.passed and not o.skipped for o in outcomes)
    n_skip = sum(o.skipped for o in outcomes)
    n_pass = len(outcomes) - n_fail - n_skip
    out(f"{n_pass} passed, {n_fail} failed" + (f", {n_skip} skipped" if n_skip else "") + f" in {time.perf_counter() - t0:.1f} s")
    if junit is not None:
        write_junit(outcomes, junit, Path(checked.path).stem)
    return 1 if n_fail else 0
