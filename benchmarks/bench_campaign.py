"""Benchmark: a campaign file serial and with ``--jobs N``: wall time ratio, and the same
trials bit for bit (every channel but the measured compute times).

    python benchmarks/bench_campaign.py [campaigns/paper.toml] [--jobs 2] [--trials K] [--max-time S]

``--trials K`` replaces every cell's trial count (a quick look instead of the whole paper).
Both runs use the file's seed (or 1), each in its own fresh database. Not a test.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WALL_CLOCK_CHANNELS = {"tick_compute", "qp_time"}


def _run(campaign: Path, db: Path, jobs: int, extra: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pedictl", "run", "--campaign", str(campaign), "--db", str(db),
                    "--jobs", str(jobs), *extra], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _trials(db: Path) -> list[tuple]:
    from pedictl.store import Store

    with Store.open(db, create=False) as s:
        out = []
        for t in sorted(s.list_trials(), key=lambda t: t.idx):
            traj = s.get_trajectory(t.id)
            out.append((t.idx, t.case, t.seed, t.outcome, t.config_hash,
                        tuple((c.name, c.data.tobytes()) for c in traj.channels
                              if c.name not in WALL_CLOCK_CHANNELS)))
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", nargs="?", type=Path, default=REPO / "campaigns" / "paper.toml")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--max-time", type=float, default=None)
    a = ap.parse_args()
    campaign = a.campaign
    tmp = Path(tempfile.mkdtemp(prefix="pedictl-bench-"))
    if a.trials is not None:  # rewrite the file with K trials per cell
        import re

        text = re.sub(r"^trials\s*=.*$", "", a.campaign.read_text(), flags=re.M)
        text = text.replace("[[cells]]", f"[[cells]]\ntrials = {a.trials}")
        campaign = tmp / a.campaign.name
        campaign.write_text(text)
    extra = ["--max-time", str(a.max_time)] if a.max_time else []
    serial = _run(campaign, tmp / "serial.db", 1, extra)
    pooled = _run(campaign, tmp / "pooled.db", a.jobs, extra)
    same = _trials(tmp / "serial.db") == _trials(tmp / "pooled.db")
    n = len(_trials(tmp / "serial.db"))
    print(f"{campaign.name}: {n} trials; serial {serial:.1f} s, --jobs {a.jobs} {pooled:.1f} s, "
          f"ratio {pooled / serial:.2f}; same trials bit for bit: {same}")


if __name__ == "__main__":
    main()
