"""Benchmark: a campaign file serial and with ``--jobs N`` (``pedictl bench --campaign FILE``).

    python benchmarks/bench_campaign.py [campaigns/paper.toml] [--jobs 2] [--trials K]

Kept as a script for scripts that call it; the work is in :mod:`pedictl.bench.process`. Not a test.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pedictl.bench.process import campaign_bench

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", nargs="?", type=Path, default=REPO / "campaigns" / "paper.toml")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--max-time", type=float, default=None)
    a = ap.parse_args()
    r = campaign_bench(a.campaign, jobs=a.jobs, trials=a.trials, max_time_s=a.max_time)
    print(f"{Path(r['campaign']).name}: {r['trials']} trials; serial {r['serial_s']:.1f} s, --jobs {a.jobs} "
          f"{r['pooled_s']:.1f} s, ratio {r['ratio']:.2f}; same trials bit for bit: {r['same_trials']}")


if __name__ == "__main__":
    main()
