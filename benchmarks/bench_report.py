"""Benchmark: ``pedictl report`` (and ``runs``, ``trials --limit``) over a store of 10,000 trials.

Builds the store once (through the library: 100 runs of 100 trials, no trajectories, every
tenth run a same-seed rerun so that duplicates are counted too), then times each read
command as a whole process, best and median of 5. Not a test: nothing is asserted.

    python benchmarks/bench_report.py [--trials 10000] [--db /tmp/bench-report.db]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def build(db: Path, n_trials: int, per_run: int = 100) -> None:
    from factories import make_run_info, make_trial_record
    from pedictl.records import Outcome, RunStatus
    from pedictl.store.writer import Store

    outcomes = [Outcome.SUCCESS] * 7 + [Outcome.FAILURE, Outcome.TRUNCATED, Outcome.ERROR]
    with Store.open(db) as s:
        for r in range(n_trials // per_run):
            seed = r - 1 if r % 10 == 9 else r  # every tenth run repeats the one before
            case = ("hop-level", "hop-pitch", "mount-cart", "mount-stool-level")[r % 4 if r % 10 != 9 else (r - 1) % 4]
            rid = s.begin_run(make_run_info(case=case, seed=seed, n_trials=per_run))
            for i in range(per_run):
                rec = make_trial_record(case=case, index=i, outcome=outcomes[(i * 7 + seed) % 10],
                                        seed=seed * 1000 + i, with_trajectory=False)
                s.save_trial(rid, rec, config_hash=f"cfg-{case}")
            s.end_run(rid, RunStatus.COMPLETED, time.time())


def timed(args: list[str], repeat: int = 5) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pedictl", *args], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10_000)
    ap.add_argument("--db", type=Path, default=Path("/tmp/bench-report.db"))
    a = ap.parse_args()
    if not a.db.exists():
        t0 = time.perf_counter()
        build(a.db, a.trials)
        print(f"built {a.trials} trials in {a.db} in {time.perf_counter() - t0:.1f} s")
    for args in (["--help"], ["report"], ["report", "--json"], ["runs"], ["trials", "--limit", "20"]):
        ts = timed(args + ([] if args == ["--help"] else ["--db", str(a.db)]))
        print(f"pedictl {' '.join(args):<22} best {min(ts):.3f} s, median {statistics.median(ts):.3f} s")


if __name__ == "__main__":
    main()
