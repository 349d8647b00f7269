"""Placed starts: `place b on a` (stacked, with an offset), `place a at (x, y)` and yaw ranges.

The sampler (L⁻¹ of the init scene) realises them, the settled scene is what L labels, and the nominal state
the planner starts from says the same as L about what the statements guarantee.
"""

from __future__ import annotations

import numpy as np
import pytest

from sicdsl import ir
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.nominal import nominal_facts
from sicdsl.language.parser import parse_text

TOWER = '''import "blocks.sic"

predicate on(o: cube, b: cube) := contact(o, b) and height(o.pos) >= 6 cm
predicate on_table(o: cube) := contact(o, table)

task FromTower {
  objects {
    grip: gripper
    a, b, c, d: cube
  }
  init {
    place a on table within (0 +- 10 cm, 0 +- 10 cm) yaw 0 +- 45 deg
    place b on a offset (0 +- 5 mm, 1 cm +- 5 mm) yaw 30 deg +- 10 deg
    place c on b
    place d at (15 cm, -10 cm)
    place grip within (0 +- 10 cm, 0 +- 10 cm, 35 cm +- 2 cm) clearance 15 cm
  }
  layout {
    c on table within (0 +- 15 cm, 0 +- 15 cm)
    b = c + (0, 0, 5 cm)
    a = b + (0, 0, 5 cm)
    d = a + (0, 0, 5 cm)
    separation 8 cm
  }
  facts { goal_on(b, c), goal_on(a, b), goal_on(d, a) }
  goal: in_goal(a), in_goal(b), in_goal(c), in_goal(d)
}
'''


@pytest.fixture(scope="module")
def tower(tmp_path_factory, blocks_path):
    d = tmp_path_factory.mktemp("tower")
    (d / "blocks.sic").write_text(blocks_path.read_text())
    (d / "tower.sic").write_text(TOWER)
    return check_spec(d / "tower.sic")


@pytest.fixture(scope="module")
def tower_rt(tower):
    from compilers.dmc.tasks import SceneRuntime

    return SceneRuntime(tower, "FromTower")


def _yaw(q: np.ndarray) -> float:
    return float(2.0 * np.arctan2(q[3], q[0]))


def test_new_placements_parse_into_the_ir():
    init = parse_text(TOWER, "t.sic").items[-1].init
    table, on_a, on_b, at, _grip = init
    assert isinstance(table, ir.PlaceTable) and table.yaw.half.value == pytest.approx(np.pi / 4)
    assert isinstance(on_a, ir.PlaceOn) and (on_a.objects, on_a.base) == (["b"], "a")
    assert [r.center.value for r in on_a.offset.ranges] == pytest.approx([0.0, 0.01])
    assert on_a.yaw.center.value == pytest.approx(np.pi / 6)
    assert isinstance(on_b, ir.PlaceOn) and on_b.offset is None and on_b.yaw is None
    assert isinstance(at, ir.PlaceAt) and [x for x in at.pos.items][0].value == pytest.approx(0.15)


def test_new_placements_round_trip_through_the_formatter():
    spec = parse_text(TOWER, "t.sic")
    text = format_spec(spec, TOWER)
    assert "place b on a offset (0 +- 5 mm, 1 cm +- 5 mm) yaw 30 deg +- 10 deg" in text
    assert "place d at (15 cm, -10 cm)" in text
    again = parse_text(text, "t.sic")
    assert ir.structure(again) == ir.structure(spec)
    assert format_spec(again, text) == text


def test_a_placement_without_yaw_or_offset_keeps_its_old_structure():
    """Spec and skill hashes are taken over `structure`: unset new fields must not appear in it."""
    init = ir.structure(parse_text(TOWER, "t.sic"))["items"][-1]["init"]
    assert "yaw" not in init[2] and "offset" not in init[2]
    assert "yaw" in init[0] and "offset" in init[1]


def test_the_nominal_state_knows_the_stack(tower):
    facts = nominal_facts(tower.domain, tower.domain.tasks["FromTower"])
    assert {("on", ("b", "a")), ("on", ("c", "b")), ("in_air", ("b",)), ("in_air", ("c",))} <= facts
    assert {("on_table", ("a",)), ("on_table", ("d",))} <= facts
    assert not {("on", ("a", "b")), ("on", ("c", "a")), ("on_table", ("b",)), ("in_air", ("a",))} & facts
    assert {("away_from", ("grip", o)) for o in "abcd"} <= facts


def test_the_sampler_realises_stacked_fixed_and_yawed_starts_and_l_confirms_them(tower_rt):
    rt = tower_rt
    yaws_a = []
    for seed in range(12):
        pl = rt.sampler.sample_scene(np.random.default_rng(seed))
        rt.sampler.apply(rt.physics, pl)
        rt.set_goals(pl)
        rt.sampler.settle(rt.physics)
        assert rt.sampler.unsupported(rt.physics, pl) == []
        state = rt.state()
        assert {("on", ("b", "a")), ("on", ("c", "b")), ("on_table", ("a",)), ("on_table", ("d",))} <= state
        assert ("on_table", ("b",)) not in state and ("on", ("a", "b")) not in state
        s = rt.snap()
        pos = {n: s.points[rt.idx.entity[n]] for n in "abcd"}
        np.testing.assert_allclose(pos["d"][:2], [0.15, -0.10], atol=2e-3)
        assert pos["c"][2] == pytest.approx(0.125, abs=2e-3)  # three cubes of 5 cm
        q = {n: s.quat[rt.idx.entity[n]] for n in "ab"}
        ya, yb = _yaw(q["a"]), _yaw(q["b"])
        assert abs(ya) <= np.pi / 4 + 0.02 and np.pi / 6 - np.pi / 18 - 0.02 <= yb <= np.pi / 6 + np.pi / 18 + 0.02
        yaws_a.append(ya)
        # b's offset from a is drawn in a's frame: (0 ± 5 mm, 1 cm ± 5 mm)
        c, sn = np.cos(-ya), np.sin(-ya)
        dx, dy = pos["b"][:2] - pos["a"][:2]
        local = np.array([c * dx - sn * dy, sn * dx + c * dy])
        assert abs(local[0]) <= 0.0055 and 0.0045 <= local[1] <= 0.0155
    assert np.ptp(yaws_a) > 0.5  # the yaw is drawn, not fixed


def test_a_scene_without_yaw_places_bodies_upright(runtimes):
    rt = runtimes("InTowerOfTwo")
    pl = rt.sampler.sample_scene(np.random.default_rng(0))
    assert pl.quats == {} and pl.support == {}


def test_a_stacked_body_knocked_off_its_base_is_reported(tower_rt):
    rt = tower_rt
    pl = rt.sampler.sample_scene(np.random.default_rng(3))
    pl.positions["c"] = np.array([-0.2, 0.2, 0.025])  # on the table, far from b
    rt.sampler.apply(rt.physics, pl)
    rt.sampler.settle(rt.physics)
    assert rt.sampler.unsupported(rt.physics, pl) == ["c"]


def test_an_evaluation_episode_starts_from_the_built_tower(tower):
    from compilers.dmc.tasks import EvalTask

    task = EvalTask(tower, "FromTower", random=np.random.RandomState(0))
    for seed in range(3):
        task.reseed(seed)
        task.initialize_episode()
        assert {("on", ("b", "a")), ("on", ("c", "b"))} <= task.rt.state()


def test_moving_a_base_carries_the_bodies_resting_on_it(tower_rt):
    """When L⁻¹ moves a body (to its goal, or out of a placed body's way), the stack on it goes along instead of
    dropping to the table."""
    rt = tower_rt
    pl = rt.sampler.sample_scene(np.random.default_rng(1))
    before = {n: pl.positions[n].copy() for n in "abc"}
    moved = pl.copy()
    moved.positions["a"] = moved.positions["a"] + np.array([0.05, 0.0, 0.0])
    moved.carry("a", np.array([0.05, 0.0, 0.0]))
    for n in "bc":
        np.testing.assert_allclose(moved.positions[n], before[n] + [0.05, 0.0, 0.0])
    np.testing.assert_allclose(pl.positions["b"], before["b"])  # the copy is separate
