#!/bin/sh
# The low box's leap tuned under `lab` (campaigns/tune-leap-low-box-lab.toml): 32 candidates x 12
# trials on search seed 1650 (the same 12 trial seeds for every candidate), confirmation on 20 trials
# of seed 1651. Both seeds are tuning seeds from then on; a rate that decides is measured elsewhere.
# Usage: sh campaigns/tune-leap-low-box-lab.sh [DB]   (default ./tune-leap.db)
set -eu
DB=${1:-./tune-leap.db}
pedictl tune leap-low-box --space campaigns/tune-leap-low-box-lab.toml --candidates 32 --seeds 12 \
    --seed 1650 --confirm 20 --confirm-seed 1651 --study leap-low-box-lab --db "$DB"
pedictl tune --show leap-low-box-lab --db "$DB" --figure leap-low-box-lab.png
