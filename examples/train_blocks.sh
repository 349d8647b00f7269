#!/usr/bin/env bash
# Train the blocks skill set for the given seeds and ship the policies under sicdsl/skills/.
#   examples/train_blocks.sh 0 1 2 3 4    (resumable: run it again after an interruption, or with larger
#                                          *_STEPS to extend finished runs)
# Stage 1 trains each skill from L⁻¹ samples of its initial set. Stage 2 (HANDOFF=1, the default) chains
# the stage-1 skills on the training task (`sicdsl handoff`, 100 closed-loop episodes, seeds 100000..),
# records where each skill is invoked, and trains Reach and LiftUp afresh and StackOn on from 250k steps,
# half of their episodes starting from the pool; stage 3 records a pool with the stage-2 skills and trains
# StackOn on to 420k from it. GOALFRAME=1 then trains specs/blocks_goalframe.sic's
# LiftUp and StackOn afresh with the same pools (its Reach is blocks' Reach: the same skill), then StackOn on
# to 300k with a pool recorded from those skills, and to 400k with one recorded from the 300k skills. RECOVERY=1
# trains specs/blocks_recovery.sic's Retreat and PutDown (the rest are blocks_goalframe's skills). NOREACH=1 and
# GOALFRAME_NOREACH=1 train the no-Reach LiftUp of specs/blocks_no_reach.sic and specs/blocks_goalframe_no_reach.sic,
# GOALFRAME_NOREACH_PUTDOWN=1 the PutDown of specs/blocks_goalframe_no_reach_putdown.sic and its StackOn on to
# 500k, GOALFRAME_NOREACH_RETREAT=1 the Retreat of specs/blocks_goalframe_no_reach_retreat.sic.
# Full runs (checkpoints + replay buffers, needed by --resume) live in $SICDSL_RUNS (default ~/sicdsl-runs);
# only policy.pt, manifest.json, progress.csv and learning_curve.png are copied into the package.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${SICDSL_RUNS:-$HOME/sicdsl-runs}
SIC=${SIC:-.venv/bin/sicdsl}
REACH_STEPS=${REACH_STEPS:-6000}
LIFT_STEPS=${LIFT_STEPS:-40000}
STACK_STEPS=${STACK_STEPS:-200000}
NOREACH_LIFT_STEPS=${NOREACH_LIFT_STEPS:-100000}
HANDOFF=${HANDOFF:-1}
REACH_FT_STEPS=${REACH_FT_STEPS:-15000}
LIFT_FT_STEPS=${LIFT_FT_STEPS:-50000}
STACK_FT_STEPS=${STACK_FT_STEPS:-320000}
ship() {  # ship SPEC_STEM SEED OPERATOR
  local src="$RUNS/$1/seed$2/$3" dst="sicdsl/skills/$1/seed$2/$3"
  mkdir -p "$dst"
  cp "$src/policy.pt" "$src/manifest.json" "$src/progress.csv" "$dst/"
  [ -f "$src/learning_curve.png" ] && cp "$src/learning_curve.png" "$dst/" || true
}
share() {  # share FROM_STEM TO_STEM SEED OPERATOR: ship FROM_STEM's shipped skill under TO_STEM too
  mkdir -p "sicdsl/skills/$2/seed$3/$4"
  cp sicdsl/skills/$1/seed$3/$4/* "sicdsl/skills/$2/seed$3/$4/"
}
manifest_steps() {  # manifest_steps MANIFEST: the env steps its run has done
  "${PY:-.venv/bin/python}" -c 'import json, sys; print(json.load(open(sys.argv[1])).get("steps") or 0)' "$1"
}
train() {  # train SPEC_STEM SEED OPERATOR STEPS [EXTRA ARGS...]
  local out="$RUNS/$1/seed$2"
  local resume=""
  [ -f "$out/$3/checkpoint.pt" ] && resume="--resume"
  if [ -f "$out/$3/manifest.json" ] && [ -z "$resume" ]; then ship "$1" "$2" "$3"; return; fi
  # a finished leg that already went as far (or further): ship it, add no empty leg to its history
  if [ -f "$out/$3/manifest.json" ] && [ "$(manifest_steps "$out/$3/manifest.json")" -ge "$4" ]; then ship "$1" "$2" "$3"; return; fi
  $SIC train "specs/$1.sic" --skills "$3" --steps "$4" --seed "$2" --out "$out" --no-progress --algorithm paper $resume "${@:5}"
  ship "$1" "$2" "$3"
}
ship_set() {  # ship_set SPEC_STEM: the set manifest (default seed, ranking) of its shipped skills
  "${PY:-.venv/bin/python}" examples/ship_skills.py "sicdsl/skills/$1"
}
pool_leg() {  # pool_leg SPEC_STEM SEED POOL_NAME STEPS: record a pool with the shipped skills, train StackOn on from it
  local pool="$RUNS/pools/$3.npz"
  [ -f "$pool" ] || $SIC handoff "specs/$1.sic" --skills "sicdsl/skills/$1/seed$2" --episodes 100 --out "$pool"
  train "$1" "$2" StackOn "$4" --handoff "$pool" --handoff-fraction 0.5
}
handoff_trained() {  # handoff_trained RUN_DIR/OPERATOR: its manifest says it trained from a hand-off pool
  [ -f "$1/manifest.json" ] && grep -q '"handoff"' "$1/manifest.json"
}
stage2() {  # stage2 SPEC_STEM SEED POOL: collect the pool from the stage-1 skills, then train from it
  local out="$RUNS/$1/seed$2" pool="$3" h="--handoff $3 --handoff-fraction 0.5"
  [ -f "$pool" ] || $SIC handoff specs/blocks.sic --skills "$RUNS/blocks/seed$2" --episodes 100 --out "$pool"
  # Reach and LiftUp are trained afresh from the pool and L⁻¹ (once: later calls resume that run);
  # StackOn (the expensive one) continues its stage-1 run
  for op_steps in "Reach:$REACH_FT_STEPS" "LiftUp:$LIFT_FT_STEPS"; do
    local op=${op_steps%%:*} steps=${op_steps##*:}
    if handoff_trained "$out/$op"; then
      train "$1" "$2" "$op" "$steps" $h
    else
      $SIC train "specs/$1.sic" --skills "$op" --steps "$steps" --seed "$2" --out "$out" --no-progress $h
      ship "$1" "$2" "$op"
    fi
  done
  train "$1" "$2" StackOn "$STACK_FT_STEPS" $h
}
for seed in "$@"; do
  [ "${NOREACH:-0}" = "1" ] && break  # only the no-Reach LiftUp below
  train blocks "$seed" Reach "$REACH_STEPS"
  train blocks "$seed" LiftUp "$LIFT_STEPS"
  train blocks "$seed" StackOn "$STACK_STEPS"
  [ "$HANDOFF" = "1" ] || continue
  stage2 blocks "$seed" "$RUNS/pools/seed$seed.npz"
  # stages 3 and 4: a pool recorded with the stage-2 (then stage-3) skills, StackOn on to 420k (then 520k)
  pool_leg blocks "$seed" "r2_seed$seed" "${STACK_FT2_STEPS:-420000}"
  pool_leg blocks "$seed" "r3_seed$seed" "${STACK_FT3_STEPS:-520000}"
done
# "SIC w/o Reach": only LiftUp changes (it starts wherever the gripper is); StackOn is the same operator,
# so the blocks StackOn skill of the same seed is shared, not retrained. From L⁻¹ starts alone (15+ cm from
# the cube) LiftUp learned nothing in 200k steps; half of its episodes start from blocks' stage-1 pool, where
# blocks' chains invoked LiftUp right after Reach (a curriculum: near the cube first).
if [ "${NOREACH:-0}" = "1" ]; then
  for seed in "$@"; do
    train blocks_no_reach "$seed" LiftUp "$NOREACH_LIFT_STEPS" --handoff "$RUNS/pools/seed$seed.npz" --handoff-fraction 0.5
    share blocks blocks_no_reach "$seed" StackOn
  done
  ship_set blocks_no_reach
fi
# specs/blocks_goalframe.sic: StackOn in its goal's frame, LiftUp to 7-17 cm; Reach is shared with blocks.
if [ "${GOALFRAME:-0}" = "1" ]; then
  for seed in "$@"; do
    h="--handoff $RUNS/pools/seed$seed.npz --handoff-fraction 0.5"
    train blocks_goalframe "$seed" LiftUp "${GF_LIFT_STEPS:-50000}" $h
    train blocks_goalframe "$seed" StackOn "${GF_STACK_STEPS:-200000}" $h
    share blocks blocks_goalframe "$seed" Reach
    # stages 2 and 3: a pool recorded with these skills themselves, StackOn continued on it, twice
    pool_leg blocks_goalframe "$seed" "gf_seed$seed" "${GF_STACK_FT_STEPS:-300000}"
    pool_leg blocks_goalframe "$seed" "gf2_seed$seed" "${GF_STACK_FT2_STEPS:-400000}"
  done
fi
# specs/blocks_recovery.sic: blocks_goalframe plus the recovery operators Retreat and PutDown, trained from
# the states along the training plans where they are applicable; the other skills are blocks_goalframe's.
if [ "${RECOVERY:-0}" = "1" ]; then
  for seed in "$@"; do
    train blocks_recovery "$seed" Retreat "${RETREAT_STEPS:-15000}"
    train blocks_recovery "$seed" PutDown "${PUTDOWN_STEPS:-40000}"
    for op in Reach LiftUp StackOn; do share blocks_goalframe blocks_recovery "$seed" "$op"; done
  done
  ship_set blocks_recovery
fi
# specs/blocks_goalframe_no_reach.sic: the no-Reach LiftUp for blocks_goalframe (lifting to 7-17 cm), half of
# its episodes from the goal-frame pool of LiftUp's hand-offs (run GOALFRAME=1 first); StackOn is blocks_goalframe's.
if [ "${GOALFRAME_NOREACH:-0}" = "1" ]; then
  for seed in "$@"; do
    train blocks_goalframe_no_reach "$seed" LiftUp "$NOREACH_LIFT_STEPS" --handoff "$RUNS/pools/gf2_seed$seed.npz" --handoff-fraction 0.5
    share blocks_goalframe blocks_goalframe_no_reach "$seed" StackOn
  done
  ship_set blocks_goalframe_no_reach
fi
# specs/blocks_goalframe_no_reach_putdown.sic: the above plus PutDown (train_from: preconditions); LiftUp and
# StackOn are blocks_goalframe_no_reach's.
# Its StackOn then trains on from blocks_goalframe's 400k run (ported whole to the mean slot) to 500k, half of
# its episodes from a pool of this spec's own chains (no Reach: LiftUp hands over from wherever it grasped),
# and is shipped to blocks_goalframe_no_reach too (the same operator; the chains hand over the same way).
if [ "${GOALFRAME_NOREACH_PUTDOWN:-0}" = "1" ]; then
  for seed in "$@"; do
    train blocks_goalframe_no_reach_putdown "$seed" PutDown "${PUTDOWN_STEPS:-40000}"
    share blocks_goalframe_no_reach blocks_goalframe_no_reach_putdown "$seed" LiftUp
    out="$RUNS/blocks_goalframe_no_reach_putdown/seed$seed/StackOn"
    if [ ! -f "$out/checkpoint.pt" ]; then
      share blocks_goalframe_no_reach blocks_goalframe_no_reach_putdown "$seed" StackOn  # the pool's chains use it
      "${PY:-.venv/bin/python}" examples/port_mean_slot.py specs/blocks_goalframe_no_reach_putdown.sic \
        "$RUNS/blocks_goalframe" StackOn below --old-max 2 --to "$RUNS/blocks_goalframe_no_reach_putdown" --seeds "$seed"
    fi
    pool_leg blocks_goalframe_no_reach_putdown "$seed" "gfp_seed$seed" "${GFP_STACK_STEPS:-500000}"
    share blocks_goalframe_no_reach_putdown blocks_goalframe_no_reach "$seed" StackOn
  done
  ship_set blocks_goalframe_no_reach_putdown
  ship_set blocks_goalframe_no_reach
fi
# specs/blocks_goalframe_no_reach_retreat.sic: the above plus Retreat before each LiftUp that follows a placed
# cube (train_from: preconditions); LiftUp, StackOn and PutDown are blocks_goalframe_no_reach_putdown's.
if [ "${GOALFRAME_NOREACH_RETREAT:-0}" = "1" ]; then
  for seed in "$@"; do
    train blocks_goalframe_no_reach_retreat "$seed" Retreat "${RETREAT_STEPS:-15000}"
    for op in LiftUp StackOn PutDown; do share blocks_goalframe_no_reach_putdown blocks_goalframe_no_reach_retreat "$seed" "$op"; done
  done
  ship_set blocks_goalframe_no_reach_retreat
fi
