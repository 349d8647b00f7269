"""The shipped skills behave bit for bit as recorded (tests/trajectories.py): structure changes keep behaviour."""

from __future__ import annotations

import json

import pytest

from trajectories import GOLDEN, first_difference, record


@pytest.fixture(scope="module")
def recorded() -> dict:
    return record()


def test_every_skill_and_task_is_recorded(recorded):
    golden = json.loads(GOLDEN.read_text())
    assert sorted(recorded) == sorted(golden)
    assert any(":task:InTwoTower:" in k for k in golden) and any(":skill:Retreat:" in k for k in golden)


def test_trajectories_are_bit_identical(recorded):
    golden = json.loads(GOLDEN.read_text())
    diffs = []
    for case, fields in golden.items():
        got = recorded.get(case, {})
        for name, digests in fields.items():
            if got.get(name) != digests:
                diffs.append(f"{case} {name}: first differs at {first_difference(digests, got.get(name, ''))}")
    assert not diffs, "\n".join(diffs)
