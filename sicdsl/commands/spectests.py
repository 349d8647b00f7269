"""`sicdsl test`: run a spec's own `test` blocks."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import tyro

from sicdsl.commands.common import load_checked


def test(spec: Path, /, k: Annotated[str | None, tyro.conf.arg(aliases=("-k",))] = None, skills: Path | None = None,
         junit: Path | None = None, progress: bool = True) -> int:
    """Run the spec's `test` blocks: plans, grounding thresholds, samplers, composability, skills.

    Args:
        spec: The .sic file.
        k: Run only tests whose name contains this pattern (shell wildcards allowed).
        skills: Trained skills for `skill`/`handoff` checks (default: the spec's shipped skills, if any).
        junit: Also write a JUnit XML report here.
        progress: Show a progress bar over the test blocks (only on a terminal).
    """
    from sicdsl.spectest.runner import run_tests

    checked = load_checked(spec, quiet=True)
    return run_tests(checked, pattern=k, skills_dir=skills, junit=junit, progress=progress)
