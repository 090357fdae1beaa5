#!/bin/sh
# The tuning demonstration of docs/tuning.md: mount-cart detuned on three parameters, measured
# with --randomize on 20 seeds, then tuned back by pedictl tune (48 candidates x 8 seeds, the
# same 8 seeds for every candidate) and confirmed on 20 fresh seeds. One core (serial).
# Usage: sh campaigns/tune-mount-cart.sh [DB]   (default ./tune-demo.db; the study beside it)
set -eu
DB=${1:-./tune-demo.db}
DETUNED="--set zd_target_mps=1.45 --set xd_target_mps=0.58 --set hold_kp=60"

# 1. The detuned case, 20 randomized trials (run seed 1000).
time pedictl run mount-cart --randomize --trials 20 --seed 1000 --db "$DB" $DETUNED

# 2. The search: candidates on the run seed 1000 (trials 0-7), confirmation on run seed 1001.
time pedictl tune mount-cart --space campaigns/tune-mount-cart.toml --candidates 48 --seeds 8 \
    --seed 1000 --confirm 20 --confirm-seed 1001 --study mount-cart-demo --db "$DB"

# 3. The study: history, best, importances, and its figure.
pedictl tune --show mount-cart-demo --db "$DB" --figure mount-cart-demo.png
pedictl report --db "$DB" --case mount-cart --min-success 0 > /dev/null
