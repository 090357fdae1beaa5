"""The hardware link beside its emulator: loop period, trials, a link cut (a script, not a test).

    python benchmarks/bench_hardware.py [--case hop-level] [--trials 5] [--hold-s 5]
        [--emulator-args "--loss 0.05 --jitter-ms 2"] [--no-cut] [--json]
    python benchmarks/bench_hardware.py --fault-matrix [--repeats 5] [--load 2] [--json]

Starts ``pedictl emulate-robot --port 0 EMULATOR_ARGS`` as a subprocess (the robot side and its
pybullet world: one process, as a robot would be), then in this process:

1. **loop**: the host's 1 kHz loop holding the crouch for HOLD_S seconds (no behavior, so it
   measures the driver and the link): tick period p50 / p99 / max, overruns (> 1.3 ms), held
   ticks (no new STATE at the deadline), compute, round trip;
2. **trials**: TRIALS trials of CASE through the runner (``run_trial``), their outcomes and
   per-trial link figures;
3. **cut**: hold for 0.3 s, then an outage of 1 s: how long the robot went without a command
   before it damped, and how long the host went without a STATE before it raised its error.

The emulator's own lateness (tick start minus its deadline) is reported beside: on a shared
2-core machine the physics (about 0.2-0.7 ms a step) competes with the host for the CPU.

``--fault-matrix`` measures instead the real-time figures the fault tests no longer assert (the
tests run the emulator in lockstep and assert exact tick counts): for one-way latencies of 2, 5
and 10 ms with 2 ms of jitter, 5 % loss and none, REPEATS holds of 0.5 s each against a
real-time emulator, printing the medians of the host's period p50 / p99, the round trip p50,
the STATE packets received, reordered and lost and the held ticks. ``--load N`` runs N
CPU-bound processes beside it (``python -c "while True: pass"``, ended afterwards) to see the
same figures under wall-clock load. Printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

from hw_helpers import EmulatorProcess, hold  # noqa: E402

from pedictl.execution.catalog import get_case  # noqa: E402
from pedictl.execution.runner import run_trial, trial_seed  # noqa: E402
from robots.backend import Scene  # noqa: E402
from robots.minitaur.hardware_backend import HardwareBackend  # noqa: E402


class _Emu(EmulatorProcess):
    """The benchmark's emulator: the full physics (50 solver iterations) unless told."""

    def __init__(self, args: list[str]) -> None:
        import subprocess

        cmd = [sys.executable, "-m", "pedictl", "emulate-robot", "--port", "0", *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        line = self.proc.stdout.readline()
        self.url = line.split()[-1]
        self.addr = ("127.0.0.1", int(self.url.rsplit(":", 1)[1]))


def _keep(m: dict[str, float]) -> dict[str, float]:
    keys = ("link_period_p50_us", "link_period_p99_us", "link_period_max_us", "link_overruns", "link_ticks",
            "link_held_ticks", "link_late_state_ticks", "link_compute_p50_us", "link_compute_p99_us",
            "link_rtt_p50_us", "link_rtt_p99_us", "link_state_lost", "link_reordered", "link_bad_crc",
            "link_state_loss_frac", "link_max_state_gap_ms", "link_slips", "robot_cmd_lost", "link_mocap_unmatched")
    return {k: round(m[k], 3) for k in keys if k in m}


MATRIX = [("latency 2 ms, jitter 2 ms", {"latency_ms": 2.0, "jitter_ms": 2.0}),
          ("latency 5 ms, jitter 2 ms", {"latency_ms": 5.0, "jitter_ms": 2.0}),
          ("latency 10 ms, jitter 2 ms", {"latency_ms": 10.0, "jitter_ms": 2.0}),
          ("loss 5 %", {"loss": 0.05}),
          ("no fault", {})]
MATRIX_KEYS = ("link_period_p50_us", "link_period_p99_us", "link_rtt_p50_us", "link_state_rx", "link_reordered",
               "link_state_lost", "link_held_ticks", "link_overruns")


def fault_matrix(repeats: int, load: int, as_json: bool) -> None:
    """Real-time link figures per fault, medians over ``repeats`` holds of 0.5 s."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    emu = _Emu(["--solver-iterations", "10", "--nice", "5"])
    out: dict = {"load_processes": load, "repeats": repeats, "cases": {}}
    try:
        for name, faults in MATRIX:
            emu.clear_faults()
            emu.set_faults(**faults)
            rows, errors = [], []
            for _ in range(repeats):
                b = HardwareBackend(emu.url, yes=True)
                try:
                    b.reset(Scene())
                    why = hold(b, 0.5, kp=1.0, kd=0.01)
                    if why:
                        errors.append(why)
                    rows.append(b.trial_metrics())
                finally:
                    b.close()
            med = {k: round(statistics.median(r[k] for r in rows), 1) for k in MATRIX_KEYS}
            out["cases"][name] = {"median": med, "errors": errors}
            if not as_json:
                print(f"{name:28s} period p50 {med['link_period_p50_us']:6.0f} / p99 {med['link_period_p99_us']:6.0f} µs, "
                      f"rtt p50 {med['link_rtt_p50_us']:6.0f} µs, rx {med['link_state_rx']:4.0f}, reordered "
                      f"{med['link_reordered']:3.0f}, lost {med['link_state_lost']:3.0f}, held {med['link_held_ticks']:3.0f}, "
                      f"overruns {med['link_overruns']:3.0f}; {len(errors)}/{repeats} holds ended early", flush=True)
    finally:
        emu.close()
        for p in busy:
            p.kill()
            p.wait()
    if as_json:
        print(json.dumps(out, indent=2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="hop-level")
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hold-s", type=float, default=5.0)
    ap.add_argument("--emulator-args", default="")
    ap.add_argument("--no-cut", action="store_true")
    ap.add_argument("--no-phase-lock", action="store_true", help="fixed deadlines (not slewed to the STATE stream)")
    ap.add_argument("--grace-ms", type=float, default=0.0, help="how long a tick waits for a late STATE")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fault-matrix", action="store_true", help="real-time figures per fault (medians), then exit")
    ap.add_argument("--repeats", type=int, default=5, help="--fault-matrix: holds per fault")
    ap.add_argument("--load", type=int, default=0, help="--fault-matrix: CPU-bound processes run beside it")
    a = ap.parse_args()
    if a.fault_matrix:
        fault_matrix(a.repeats, a.load, a.json)
        return
    emu = _Emu(shlex.split(a.emulator_args))
    out: dict = {"emulator_args": a.emulator_args, "case": a.case}
    try:
        b = HardwareBackend(emu.url, yes=True, phase_lock=not a.no_phase_lock, state_grace_s=a.grace_ms * 1e-3)
        if a.hold_s > 0:
            b.reset(Scene())
            why = hold(b, a.hold_s)
            out["loop"] = {"error": why, **_keep(b.trial_metrics())}
            st = emu.monitor()
            out["loop"]["emulator_late_p50_us"] = round(st["tick_late_p50_us"], 1)
            out["loop"]["emulator_late_p99_us"] = round(st["tick_late_p99_us"], 1)
        case = get_case(a.case)
        trials = []
        for i in range(a.trials):
            rec = run_trial(b, case.make({}), a.case, i, trial_seed(a.seed, i))
            trials.append({"outcome": rec.outcome.value, "reason": rec.reason, **_keep(b.trial_metrics())})
            if not a.json:
                print(f"trial {i}: {rec.outcome.value} {rec.reason[:90]}", file=sys.stderr)
        out["trials"] = trials
        out["successes"] = sum(t["outcome"] == "success" for t in trials)
        if not a.no_cut:
            emu.set_faults(loss=0.0, jitter_ms=0.0, latency_ms=0.0, corrupt=0.0)
            b.reset(Scene())
            cut = {}
            t_cut = []

            def during(tick: int) -> None:
                if tick == 300:
                    emu.set_faults(burst_now_ms=1000.0)
                    t_cut.append(time.perf_counter())

            why = hold(b, 2.0, during=during)
            t_err = time.perf_counter()
            cut["host_error"] = why
            cut["host_error_after_cut_ms"] = round((t_err - t_cut[0]) * 1e3, 1) if t_cut else None
            m = re.search(r"for (\d+) ms", why or "")
            cut["host_silent_ms_at_error"] = float(m.group(1)) if m else None
            time.sleep(1.2)
            ev = [e for e in emu.monitor()["events"] if e[1] == "damp" and "watchdog" in e[2]]
            m = re.search(r"for ([\d.]+) ms", ev[-1][2]) if ev else None
            cut["robot_no_command_ms_at_damp"] = float(m.group(1)) if m else None
            out["cut"] = cut
        b.close()
    finally:
        emu.close()
    if a.json:
        print(json.dumps(out, indent=2))
        return
    if "loop" in out:
        lp = out["loop"]
        print(f"loop ({a.hold_s:g} s hold): period p50 {lp['link_period_p50_us']:.0f} / p99 {lp['link_period_p99_us']:.0f} "
              f"/ max {lp['link_period_max_us']:.0f} µs, overruns {lp['link_overruns']:.0f} of {lp['link_ticks']:.0f}, "
              f"held ticks {lp['link_held_ticks']:.0f}, compute p99 {lp['link_compute_p99_us']:.0f} µs, "
              f"rtt p50 {lp['link_rtt_p50_us']:.0f} µs; emulator lateness p50 {lp['emulator_late_p50_us']:.0f} / "
              f"p99 {lp['emulator_late_p99_us']:.0f} µs")
    print(f"{a.case}: {out['successes']}/{a.trials} successes")
    for i, t in enumerate(out["trials"]):
        print(f"  trial {i}: {t['outcome']:8s} period p50/p99 {t['link_period_p50_us']:.0f}/{t['link_period_p99_us']:.0f} µs, "
              f"overruns {t['link_overruns']:.0f}, held {t['link_held_ticks']:.0f}, lost {t['link_state_lost']:.0f}, "
              f"reordered {t['link_reordered']:.0f}")
    if "cut" in out:
        c = out["cut"]
        print(f"cut: robot damped after {c['robot_no_command_ms_at_damp']} ms without a command; host raised after "
              f"{c['host_silent_ms_at_error']} ms without a state ({c['host_error_after_cut_ms']} ms after the cut "
              f"began): {c['host_error']}")


if __name__ == "__main__":
    main()
