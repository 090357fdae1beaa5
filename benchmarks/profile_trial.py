"""Where a trial's loop time goes, by function: one trial under pyinstrument's sampler.

    pip install -e '.[bench]'      # pyinstrument
    python benchmarks/profile_trial.py hop-level mount-stool-level [--interval 0.0001] [--top 12]

Per case: one warm-up trial (not profiled), then one trial (seed as ``pedictl bench``'s first
timed trial) with the profiler running around ``run_trial``. Reported from the sampled call
tree: the share of the tick loop under each phase's entry point (``read`` and ``truth`` of the
backend, ``control`` of the behavior, the backend's ``apply`` and ``step``, the recorder's
``append``), and inside ``read`` and ``control`` the functions with the most *self* time (C
calls such as pybullet's queries are counted as the frame that calls them, shown ``[C]``),
as a share of that phase and of the loop. Sampling costs time itself; shares, not times, are
what to read. Nothing here is asserted anywhere.
"""

from __future__ import annotations

import argparse
from collections import defaultdict


#: Entry points of the loop's phases: (function name, file name it lives in).
PHASE_FRAMES = {
    "read": ("read", "pybullet_backend.py"),
    "truth": ("truth", "pybullet_backend.py"),
    "control": ("control", "base.py"),
    "apply": ("apply", "pybullet_backend.py"),
    "step": ("step", "pybullet_backend.py"),
    "record": ("append", "recorder.py"),
}


def _name(frame) -> str:
    fn = frame.function or "?"
    path = frame.file_path_short or frame.file_path or ""
    if not path or frame.is_synthetic:
        return f"{fn} [C]" if not frame.is_synthetic else fn
    return f"{fn} ({path.rsplit('/', 2)[-2] + '/' + path.rsplit('/', 1)[-1] if '/' in path else path}:{frame.line_no})"


def _walk(frame):
    yield frame
    for ch in frame.children:
        yield from _walk(ch)


def _self_times(root) -> dict[str, float]:
    """Self time [s] per function under ``root`` (every frame's own time, by name)."""
    out: dict[str, float] = defaultdict(float)
    for f in _walk(root):
        own = f.time - sum(c.time for c in f.children)
        if own > 0:
            out[_name(f)] += own
    return out


def profile_case(case_name: str, interval_s: float, top: int) -> None:
    from pyinstrument import Profiler

    from pedictl.execution.catalog import get_case
    from pedictl.execution.runner import run_trial, trial_seed
    from robots.minitaur.pybullet_backend import PybulletBackend

    case = get_case(case_name)
    backend = PybulletBackend()
    try:
        run_trial(backend, case.make(), case.name, -1, trial_seed(0, 3))  # warm-up, as pedictl bench
        prof = Profiler(interval=interval_s)
        prof.start()
        rec = run_trial(backend, case.make(), case.name, 0, trial_seed(0, 0))
        prof.stop()
    finally:
        backend.close()
    root = prof.last_session.root_frame()
    loop = next((f for f in _walk(root) if f.function == "run_trial"), root)
    total = loop.time
    print(f"\n## {case_name}: {len(rec.trajectory)} ticks, outcome {rec.outcome.value}, "
          f"profiled trial {total:.2f} s (sampling every {interval_s * 1e6:.0f} µs)")
    phase_roots: dict[str, list] = defaultdict(list)
    for f in _walk(loop):
        for ph, (fn, file) in PHASE_FRAMES.items():
            if f.function == fn and (f.file_path or "").endswith(file):
                phase_roots[ph].append(f)
    # Only the outermost frame of a phase counts (a nested call of the same name is inside it).
    for ph, frames in phase_roots.items():
        ids = {id(x) for x in frames}
        phase_roots[ph] = [f for f in frames if not _has_ancestor_in(f, ids)]
    print("| phase | share of run_trial |\n|---|---|")
    for ph in PHASE_FRAMES:
        t = sum(f.time for f in phase_roots.get(ph, []))
        print(f"| {ph} | {100 * t / total:.1f} % |")
    for ph in ("read", "truth", "control"):
        st: dict[str, float] = defaultdict(float)
        for f in phase_roots.get(ph, []):
            for k, v in _self_times(f).items():
                st[k] += v
        t_ph = sum(st.values())
        if not t_ph:
            continue
        print(f"\n{ph}: top functions by self time (share of {ph} / of run_trial)")
        for k, v in sorted(st.items(), key=lambda kv: -kv[1])[:top]:
            print(f"  {100 * v / t_ph:5.1f} % / {100 * v / total:4.1f} %  {k}")


def _has_ancestor_in(frame, ids: set[int]) -> bool:
    p = frame.parent
    while p is not None:
        if id(p) in ids:
            return True
        p = p.parent
    return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", default=["hop-level", "mount-stool-level"])
    ap.add_argument("--interval", type=float, default=1e-4, help="sampling interval [s]")
    ap.add_argument("--top", type=int, default=12)
    a = ap.parse_args()
    for c in a.cases:
        profile_case(c, a.interval, a.top)


if __name__ == "__main__":
    main()
