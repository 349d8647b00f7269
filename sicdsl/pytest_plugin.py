"""pytest plugin (entry point `pytest11`): `pytest specs/` runs the `test` blocks of .sic files.

A .sic file is collected when it has at least one line starting with `test NAME {`;
each test block becomes one pytest item, and a failure reports the spec's
path:line and what was measured.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

HAS_TESTS = re.compile(r"^\s*(replace\s+|extend\s+)?test\s+\w+\s*\{", re.M)


def pytest_addoption(parser):
    group = parser.getgroup("sicdsl")
    group.addoption("--sic-skills", default=None, help="skill set (or directory of seeds) for skill checks in .sic tests")


def pytest_collect_file(file_path: Path, parent):
    if file_path.suffix == ".sic":
        try:
            text = file_path.read_text()
        except UnicodeDecodeError:  # collected, so that the checker's one-line diagnostic reports it
            return SicFile.from_parent(parent, path=file_path)
        except OSError:
            return None
        if HAS_TESTS.search(text):
            return SicFile.from_parent(parent, path=file_path)
    return None


class SicTestFailure(Exception):
    pass


class SicFile(pytest.File):
    def collect(self):
        from sicdsl.diagnostics import SpecError
        from sicdsl.language.checker import check_spec

        try:
            checked = check_spec(self.path)
        except SpecError as e:
            raise self.CollectError(e.render()) from None
        skills = self.config.getoption("--sic-skills", None)
        self._ctx_args = (checked, Path(skills) if skills else None)
        self._ctx = None
        for block in checked.domain.tests.values():
            yield SicItem.from_parent(self, name=block.name, block=block)

    def context(self):
        from sicdsl.spectest.checks import Context

        if self._ctx is None:
            self._ctx = Context(*self._ctx_args)
        return self._ctx


class SicItem(pytest.Item):
    def __init__(self, *, block, **kwargs):
        super().__init__(**kwargs)
        self.block = block

    def runtest(self):
        from sicdsl.spectest.runner import render_failure, run_block

        outcome = run_block(self.parent.context(), self.block)
        if outcome.skipped:
            pytest.skip(outcome.results[0].message)
        if not outcome.passed:
            raise SicTestFailure(render_failure(outcome))

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, SicTestFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, self.block.span.line - 1, f"test {self.block.name}"
