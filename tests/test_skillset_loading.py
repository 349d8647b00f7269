"""Loading a skill set reads dimensions off the spec: it plans nothing and compiles no scene."""

from __future__ import annotations

from pathlib import Path

import pytest

import compilers.dmc.scene as scene
import compilers.dmc.tasks as tasks
import sicdsl.planning.fast_downward as fd
from compilers.dmc.encoding import GoalEncoding
from compilers.dmc.tasks import SceneRuntime, SkillView, effect_literals
from sicdsl.language.checker import check_spec
from sicdsl.learning.skillset import default_skills_dir, load_skill_set, seed_dirs, skill_dims
from sicdsl.planning import skill_starts

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.sic"))


@pytest.fixture
def counts(monkeypatch, tmp_path):
    """Calls of the planner, of the plan cache and of the starts reader, and scenes compiled, from an empty
    plan cache (a plan cached by an earlier test would otherwise hide a load that plans)."""
    import sicdsl.planning.cache as cache
    import sicdsl.planning.starts as starts

    monkeypatch.setenv("SICDSL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cache, "_MEMORY", {})
    got = {"planner": 0, "scenes": 0, "cached_plan": 0, "skill_starts": 0}
    for module, name in ((cache, "cached_plan"), (starts, "skill_starts"), (starts, "cached_plan")):
        def counted(*a, _inner=getattr(module, name), _key=name, **k):
            got[_key] += 1
            return _inner(*a, **k)

        monkeypatch.setattr(module, name, counted)

    def plan(*a, **k):
        got["planner"] += 1
        return real_plan(*a, **k)

    def build(*a, **k):
        got["scenes"] += 1
        return real_build(*a, **k)

    real_plan, real_build = fd.run_fast_downward, scene.build_scene
    monkeypatch.setattr(fd, "run_fast_downward", plan)
    monkeypatch.setattr(scene, "build_scene", build)
    monkeypatch.setattr(tasks, "build_scene", build)
    return got


def test_loading_every_seed_of_a_shipped_set_plans_nothing_and_compiles_no_scene(counts):
    spec = ROOT / "specs" / "blocks_goalframe_no_reach_retreat.sic"
    checked = check_spec(spec)
    sets = [load_skill_set(d, checked) for d in seed_dirs(default_skills_dir(spec))]
    assert len(sets) == 5 and all(set(s) == set(checked.domain.operators) for s in sets)
    assert counts == {"planner": 0, "scenes": 0, "cached_plan": 0, "skill_starts": 0}
    SceneRuntime(checked, "InTowerOfTwo")  # the counter does count a scene
    assert counts["scenes"] == 1


@pytest.mark.parametrize("spec", SPECS, ids=[p.stem for p in SPECS])
def test_dimensions_from_the_spec_equal_those_of_the_compiled_skill(spec):
    """The layout read off the spec is the goal vector the compiled scene builds, for every operator."""
    checked = check_spec(spec)
    for op_name, op in checked.domain.operators.items():
        st = skill_starts(checked, op_name)[0]
        enc = GoalEncoding(checked.domain, effect_literals(op, st.binding), SceneRuntime(checked, st.task).idx)
        dims = skill_dims(checked, op_name)
        assert dims["obs_dim"] == SkillView(op).obs_dim
        assert dims["goal_dim"] == enc.dim
        assert dims["goal_encoding"] == [{k: v for k, v in d.items() if k != "literal"} for d in enc.describe()]
