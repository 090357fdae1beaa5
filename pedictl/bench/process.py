"""Whole-process benchmarks: ``pedictl bench --process`` and ``pedictl bench --campaign FILE``.

``--process``: ``pedictl run CASE --trials N`` as a whole process (interpreter start, imports,
world building, judging, commits) in control ticks per wall second, against a plain stepping
loop of pybullet_envs' own Minitaur (``pybullet_envs/minitaur/envs/minitaur.py``: its DC motor
model, position commands through ``Step``, the observation read back each step, at 1 kHz), also
run as a whole process for the same number of ticks. The two are run alternately, three
times, and the median ratio is quoted.

``--campaign FILE``: the campaign serial and with ``--jobs N``, each in a fresh database: the
wall-time ratio, and whether both recorded the same trials bit for bit (every channel but the
measured compute times).

Machines here are shared and noisy: only ratios and medians measured in one run are quoted.
"""

from __future__ import annotations

import importlib.util
import math
import re
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

WALL_CLOCK_CHANNELS = {"tick_compute", "qp_time"}  # differ run to run by nature


# --------------------------------------------------------------------------- the plain loop


def _pybullet_envs_minitaur() -> Any:
    """pybullet_envs' Minitaur class, imported without the package's ``__init__`` (which
    imports gym, not a dependency of ours: the robot class itself needs only numpy)."""
    spec = importlib.util.find_spec("pybullet_envs")
    if spec is None or spec.origin is None:
        raise RuntimeError("pybullet_envs is not installed (it ships with pybullet)")
    root = Path(spec.origin).parent
    for name, path in (("pybullet_envs", root), ("pybullet_envs.minitaur", root / "minitaur"),
                       ("pybullet_envs.minitaur.envs", root / "minitaur" / "envs")):
        if name not in sys.modules:
            mod = types.ModuleType(name)
            mod.__path__ = [str(path)]  # a bare package: its submodules import as usual
            sys.modules[name] = mod
    from pybullet_envs.minitaur.envs import minitaur  # type: ignore[import-not-found]

    return minitaur.Minitaur


def plain_loop(n_ticks: int) -> float:
    """Step pybullet_envs' Minitaur ``n_ticks`` times at 1 kHz the way its gym environment
    does (``Step``: ApplyAction, stepSimulation, ReceiveObservation; then the motor angles,
    velocities, torques and base orientation its environment reads), standing on a plane with its motors
    holding a crouch. Returns the loop's steps per wall second."""
    import pybullet as p
    import pybullet_data
    from pybullet_utils import bullet_client

    Minitaur = _pybullet_envs_minitaur()
    client = bullet_client.BulletClient(connection_mode=p.DIRECT)
    client.setPhysicsEngineParameter(numSolverIterations=50)
    client.setTimeStep(0.001)
    client.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf")
    client.setGravity(0, 0, -9.81)
    robot = Minitaur(pybullet_client=client, urdf_root=pybullet_data.getDataPath(), time_step=0.001,
                     action_repeat=1, accurate_motor_model_enabled=True, motor_kp=1.2, motor_kd=0.02)
    action = [math.pi / 2] * 8
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        robot.Step(action)  # ApplyAction, stepSimulation, ReceiveObservation
        # What the gym environment reads back each step (its _get_observation).
        robot.GetMotorAngles(), robot.GetMotorVelocities(), robot.GetMotorTorques(), robot.GetBaseOrientation()
    rate = n_ticks / (time.perf_counter() - t0)
    client.disconnect()
    return rate


def _python() -> list[str]:
    return [sys.executable]


def _timed(args: list[str]) -> float:
    """Wall time [s] of a child process."""
    return _timed_both(args)[0]


def _timed_both(args: list[str]) -> tuple[float, float]:
    """(wall, CPU) time [s] of a child process: CPU time (user + system) is the steadier
    measure on a shared machine, since time other jobs take is not counted."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def process_bench(case: str = "hop-level", n_trials: int = 5, repeats: int = 3) -> dict[str, Any]:
    """``pedictl run CASE --trials N`` and the plain loop, each as a whole process, alternately
    ``repeats`` times. Returns ticks per wall second of each and their ratios (median)."""
    from pedictl.store.writer import Store

    tmp = Path(tempfile.mkdtemp(prefix="pedictl-bench-"))
    ours, plain, ratios, cpu_ratios, ticks = [], [], [], [], 0
    for k in range(repeats):
        db = tmp / f"run{k}.db"
        wall, cpu = _timed_both(_python() + ["-m", "pedictl", "run", case, "--trials", str(n_trials),
                                             "--seed", "1", "--db", str(db)])
        with Store.open(db, create=False) as s:
            ticks = sum(t.n_ticks for t in s.list_trials())
        plain_wall, plain_cpu = _timed_both(_python() + ["-m", "pedictl.bench.process", "plain", str(ticks)])
        ours.append(ticks / wall)
        plain.append(ticks / plain_wall)
        ratios.append(ours[-1] / plain[-1])
        cpu_ratios.append(plain_cpu / cpu)
    return {"case": case, "trials": n_trials, "ticks": ticks, "repeats": repeats,
            "pedictl_ticks_per_s": statistics.median(ours), "plain_ticks_per_s": statistics.median(plain),
            "ratio_median": statistics.median(ratios), "ratios": ratios,
            "cpu_ratio_median": statistics.median(cpu_ratios), "cpu_ratios": cpu_ratios}


# --------------------------------------------------------------------------- campaigns


def _campaign_trials(db: Path) -> list[tuple[Any, ...]]:
    from pedictl.store.writer import Store

    with Store.open(db, create=False) as s:
        out = []
        for t in sorted(s.list_trials(), key=lambda t: t.idx):
            try:
                traj = s.get_trajectory(t.id)
                data = tuple((c.name, c.data.tobytes()) for c in traj.channels if c.name not in WALL_CLOCK_CHANNELS)
            except LookupError:
                data = ()
            out.append((t.idx, t.case, t.seed, t.outcome, t.config_hash, data))
        return out


def campaign_bench(campaign: Path, jobs: int = 2, trials: int | None = None,
                   max_time_s: float | None = None) -> dict[str, Any]:
    """The campaign serial, then with ``--jobs``: wall times [s], their ratio, same trials?

    ``trials``: replace every cell's trial count (a quick look instead of the whole file)."""
    tmp = Path(tempfile.mkdtemp(prefix="pedictl-bench-"))
    if trials is not None:
        text = re.sub(r"^trials\s*=.*$", "", campaign.read_text(), flags=re.M)
        text = text.replace("[[cells]]", f"[[cells]]\ntrials = {trials}")
        campaign = tmp / campaign.name
        campaign.write_text(text)
    extra = ["--max-time", str(max_time_s)] if max_time_s else []
    walls = {}
    for j in (1, jobs):
        walls[j] = _timed(_python() + ["-m", "pedictl", "run", "--campaign", str(campaign), "--db",
                                       str(tmp / f"jobs{j}.db"), "--jobs", str(j), *extra])
    serial, pooled = _campaign_trials(tmp / "jobs1.db"), _campaign_trials(tmp / f"jobs{jobs}.db")
    return {"campaign": str(campaign), "trials": len(serial), "jobs": jobs, "serial_s": walls[1],
            "pooled_s": walls[jobs], "ratio": walls[jobs] / walls[1], "same_trials": serial == pooled}


if __name__ == "__main__":  # python -m pedictl.bench.process plain N: the plain loop's process
    if len(sys.argv) == 3 and sys.argv[1] == "plain":
        print(f"{plain_loop(int(sys.argv[2])):.0f} steps/s")
    else:
        sys.exit("usage: python -m pedictl.bench.process plain N_TICKS")
