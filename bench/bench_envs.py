"""Env factories for bench/train_throughput.py --env-fn bench_envs:liftup (run with PYTHONPATH=bench)."""

from pathlib import Path

import sicdsl

SPEC = Path(__file__).resolve().parents[1] / "specs" / "blocks.sic"


def liftup():
    return sicdsl.make_env(SPEC, skill="LiftUp", fluents_in_info=False)


def stackon():
    return sicdsl.make_env(SPEC, skill="StackOn", fluents_in_info=False)
