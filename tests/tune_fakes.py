"""A fake case with a known optimum for the tuning tests (no physics), registered here and,
through ``pedictl.execution.executors.WORKER_SETUP``, in every pool worker.

Case ``aim``: parameters ``a_m`` and ``b_m`` [m]; each trial draws a noise ``noise_m`` from its
seed (uniform +-NOISE_M). The aim error is hypot(a - A_STAR, b - B_STAR) + noise; the trial
succeeds when it is below TOL_M, and records ``aim_margin_m`` = TOL_M - error (a ``*_margin_m``
the objective uses). The optimum is (A_STAR, B_STAR).
"""

from __future__ import annotations

import math
import os
import signal
from pathlib import Path

import numpy as np

from controllers.behaviors.base import Judgement
from fakes import PushBehavior
from pedictl.execution import backends, catalog
from pedictl.records import Outcome

A_STAR, B_STAR = 0.3, -0.2
TOL_M = 0.12
NOISE_M = 0.05
KILL_ENV = "PEDICTL_TUNE_KILL"  # "MARKER_PATH:CANDIDATE_TRIAL_INDEX": kill -9 this process once there


class AimBehavior(PushBehavior):
    """A push (the fake backend's point mass), judged on the aim error of its parameters."""

    name = "aim"

    def __init__(self, a_m: float = 0.0, b_m: float = 0.0, goal_m: float = 0.002, repeats: int = 1) -> None:
        super().__init__(goal_m=goal_m)
        self.a_m, self.b_m, self.repeats = a_m, b_m, repeats

    def scene(self, rng: np.random.Generator):
        scene, draws = super().scene(rng)
        noise = float(rng.uniform(-NOISE_M, NOISE_M))
        self.noise_m = noise
        return scene, {**draws, "noise_m": noise}

    def judge(self, traj, transitions, predictions, truncated) -> Judgement:
        spec = os.environ.get(KILL_ENV)
        if spec:
            marker, idx = spec.rsplit(":", 1)
            if not Path(marker).exists():
                n = len(list(Path(marker).parent.glob("judged-*")))
                Path(marker).parent.joinpath(f"judged-{n}").write_text("")
                if n == int(idx):
                    Path(marker).write_text("killed once")
                    os.kill(os.getpid(), signal.SIGKILL)
        err = math.hypot(self.a_m - A_STAR, self.b_m - B_STAR) + self.noise_m
        ok = err < TOL_M
        return Judgement(Outcome.SUCCESS if ok else Outcome.FAILURE, [] if ok else ["missed"],
                         {"aim_margin_m": TOL_M - err, "noise_m": self.noise_m})


def _aim(overrides=None):
    return AimBehavior(**(overrides or {}))


CASES = {
    "aim": catalog.Case("aim", "fake aim at (0.3, -0.2) m", _aim,
                        {"a_m": 0.0, "b_m": 0.0, "goal_m": 0.002, "repeats": 1},
                        {"max_object_shift_m": "object_undisturbed"}),
}


def register() -> None:
    """Add the fake case and the ``fake`` backend."""
    import campaign_fakes

    catalog.CASES.update(CASES)
    backends.BACKENDS["fake"] = lambda **kw: campaign_fakes.InfoBackend()
