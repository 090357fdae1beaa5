#!/bin/sh
# A new condition tuned with no hand tuning (docs/tuning.md): the low box's leap onto a slippery
# ledge (friction 0.4 on its top) from ground at mu 0.5. The low box's own setting is measured
# first, on the same fresh seed the tuned one is confirmed on. One core (serial).
# Usage: sh campaigns/tune-slippery-ledge.sh [DB]   (default ./tune-slippery.db; the study beside it)
set -eu
DB=${1:-./tune-slippery.db}
OBJ=examples/objects/slippery_box.toml

# 1. Today's setting on the slippery ledge, 20 trials on the confirmation seed 1006.
time pedictl run leap-low-box --object-file $OBJ --set ground_friction=0.5 --trials 20 --seed 1006 --db "$DB"

# 2. The search: 16 candidates x 4 seeds (run seed 1005, trials 0-3), confirmation on run seed 1006.
time pedictl tune leap-low-box --space campaigns/tune-slippery-ledge.toml --object-file $OBJ \
    --candidates 16 --seeds 4 --seed 1005 --confirm 20 --confirm-seed 1006 --study slippery-ledge --db "$DB"

# 3. The study: history, best, importances, and its figure.
pedictl tune --show slippery-ledge --db "$DB" --figure slippery-ledge.png
