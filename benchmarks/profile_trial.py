"""Where a trial's loop time goes, by function and line: one trial per case under py-spy.

    pip install -e '.[bench]'      # py-spy
    python benchmarks/profile_trial.py hop-level mount-stool-level [--trials 3] [--rate 1000] [--top 12]

Per case, a child process runs one warm-up trial and then ``--trials`` trials (the seeds of
``pedictl bench``'s timed trials), and py-spy samples it from outside (no tracing inside the
process, so Python code is not slowed relative to C calls). Only the timed trials' loops are
counted. Reported: each loop phase's share of the loop (``read``, ``control``, ``apply``,
``step``, the recorder's ``append``; ``run_trial itself``: the loop's own lines); inside
``read`` and ``control`` the lines with the most samples of their own (a C call such as a
pybullet query counts as the line that makes it) and, for ``control``, the functions with the
most samples under them. Shares of samples, not times,
are what to read; nothing here is asserted anywhere.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

#: The frame directly under the loop that starts each phase (py-spy's class-qualified name).
PHASE_FRAMES = {
    "read": "PybulletBackend.read",
    "truth": "PybulletBackend.truth",
    "control": ".control",
    "apply": "PybulletBackend.apply",
    "step": "PybulletBackend.step",
    "record": "Recorder.append",
}
_FRAME = re.compile(r"^(?P<fn>.*) \((?P<file>[^()]*):(?P<line>\d+)\)$")


def _child(case_name: str, n_trials: int) -> None:
    """The profiled process: a warm-up trial, then the profiled ones (``_measured``)."""
    from pedictl.execution.catalog import get_case
    from pedictl.execution.runner import run_trial, trial_seed
    from robots.minitaur.pybullet_backend import PybulletBackend

    case = get_case(case_name)
    backend = PybulletBackend()
    run_trial(backend, case.make(), case.name, -1, trial_seed(0, 3))  # warm-up, as pedictl bench
    for i in range(n_trials):
        _measured(backend, case, i)
    backend.close()


def _measured(backend, case, i: int) -> None:
    from pedictl.execution.runner import run_trial, trial_seed

    rec = run_trial(backend, case.make(), case.name, i, trial_seed(0, i))
    print(f"{case.name} trial {i}: {len(rec.trajectory)} ticks, outcome {rec.outcome.value}", file=sys.stderr)


def _frames(stack: str) -> list[tuple[str, str, int]]:
    out = []
    for f in stack.split(";"):
        m = _FRAME.match(f)
        out.append((m["fn"], m["file"], int(m["line"])) if m else (f, "", 0))
    return out


def _label(fr: tuple[str, str, int], source: dict[str, list[str]]) -> str:
    """A frame as ``function (dir/file:line)  code``: the line's source, to name the C call."""
    fn, file, line = fr
    code = ""
    if file and not file.startswith("<"):
        lines = source.get(file)
        if lines is None:
            p = Path(file)
            try:
                lines = source[file] = (p if p.is_absolute() else Path.cwd() / p).read_text().splitlines()
            except OSError:
                lines = source[file] = []
        if 0 < line <= len(lines):
            code = lines[line - 1].strip()[:70]
    return f"{fn} ({file}:{line})  `{code}`"


def analyse(raw: Path, top: int) -> str:
    """Markdown: phase shares of the measured loop, and the top lines inside read and control."""
    loop: Counter[str] = Counter()
    own: dict[str, Counter[tuple]] = {"read": Counter(), "control": Counter()}
    incl: Counter[str] = Counter()
    total = 0
    for row in raw.read_text().splitlines():
        stack, _, n = row.rpartition(" ")
        fr = _frames(stack)
        names = [f[0] for f in fr]
        if "_measured" not in names:
            continue
        i = next((k for k, f in enumerate(fr) if f[0] == "run_trial"), None)
        if i is None:
            continue
        total += int(n)
        if i + 1 == len(fr):
            loop["run_trial itself"] += int(n)
            continue
        head = fr[i + 1][0]
        ph = next((p for p, s in PHASE_FRAMES.items() if head.endswith(s)), f"other: {head}")
        loop[ph] += int(n)
        if ph in own:
            own[ph][fr[-1]] += int(n)
            if ph == "control":
                for f in dict.fromkeys(f[0] for f in fr[i + 2:]):  # each function once per sample
                    incl[f] += int(n)
    src: dict[str, list[str]] = {}
    out = [f"{total} samples in the timed trials' run_trial\n", "| phase | share of run_trial |", "|---|---|"]
    out += [f"| {p} | {100 * c / total:.1f} % |" for p, c in loop.most_common(12)]
    for ph, cnt in own.items():
        t = sum(cnt.values())
        if not t:
            continue
        out += [f"\n{ph}: lines with the most own samples (share of {ph} / of run_trial)"]
        out += [f"  {100 * c / t:5.1f} % / {100 * c / total:4.1f} %  {_label(f, src)}" for f, c in cnt.most_common(top)]
    t = loop["control"]
    if t:
        out += ["\ncontrol: functions by samples under them (share of control / of run_trial)"]
        out += [f"  {100 * c / t:5.1f} % / {100 * c / total:4.1f} %  {f}" for f, c in incl.most_common(top)]
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cases", nargs="*", default=["hop-level", "mount-stool-level"])
    ap.add_argument("--trials", type=int, default=3, help="timed trials per case")
    ap.add_argument("--rate", type=int, default=1000, help="samples per second")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        _child(a.child, a.trials)
        return
    for c in a.cases:
        with tempfile.TemporaryDirectory() as d:
            raw = Path(d) / "raw.txt"
            subprocess.run(["py-spy", "record", "--rate", str(a.rate), "-f", "raw", "-o", str(raw), "--",
                            sys.executable, __file__, "--child", c, "--trials", str(a.trials)],
                           check=True)
            print(f"\n## {c}\n")
            print(analyse(raw, a.top))


if __name__ == "__main__":
    main()
