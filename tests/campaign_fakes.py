"""Fake cases and backends for campaign tests, registered in this process and, through
``pedictl.execution.executors.WORKER_SETUP``, in every pool worker (spawned workers start clean)."""

from __future__ import annotations

import pytest

import hashlib
import os
from pathlib import Path

from fakes import FakeBackend, PushBehavior
from pedictl.execution import backends
from pedictl.execution import catalog

KILL_ENV = "PEDICTL_TEST_KILL"  # "MARKER_PATH:START_X": the worker dies once at that trial


class InfoBackend(FakeBackend):
    def engine_info(self) -> dict:
        return {"backend": "fake"}


class DyingBackend(InfoBackend):
    """Kills its worker process the first time the trial starting at START_X runs."""

    def reset(self, scene):
        obs = super().reset(scene)
        spec = os.environ.get(KILL_ENV)
        if spec:
            marker, x = spec.rsplit(":", 1)
            if abs(scene.start_x_m - float(x)) < 1e-12 and not Path(marker).exists():
                Path(marker).write_text("killed once")
                os._exit(9)
        return obs


class ObjectPush(PushBehavior):
    """A push that reads the object file it is given, as a mount would."""

    def __init__(self, object: str = "stool", goal_m: float = 0.01) -> None:  # noqa: A002
        super().__init__(goal_m=goal_m)
        text = Path(object).read_bytes() if os.path.sep in str(object) else object.encode()
        self.seen_sha = hashlib.sha256(text).hexdigest()

    def params(self) -> dict:
        return {"seen_object_sha256": self.seen_sha}


def _push(goal_m: float = 0.01):
    return lambda overrides=None: PushBehavior(**{"goal_m": goal_m, **(overrides or {})})


CASES = {
    "push": catalog.Case("push", "fake push", _push(), {"goal_m": 0.01, "force": 1.0}),
    "push-far": catalog.Case("push-far", "fake push, farther", _push(0.02), {"goal_m": 0.02}),
    "push-object": catalog.Case("push-object", "fake push with an object file",
                                lambda overrides=None: ObjectPush(**(overrides or {})),
                                {"object": "stool", "goal_m": 0.01}),
}


def register() -> None:
    """Add the fake cases and the ``fake`` backend (``dying`` if KILL_ENV is set)."""
    catalog.CASES.update(CASES)
    backends.BACKENDS["fake"] = lambda **kw: (DyingBackend() if os.environ.get(KILL_ENV) else InfoBackend())


@pytest.fixture
def fake_world(monkeypatch):
    """Fake cases and backend here and in every pool worker (campaign tests import it)."""
    from pedictl.execution import backends, catalog, executors

    for name, case in CASES.items():
        monkeypatch.setitem(catalog.CASES, name, case)
    monkeypatch.setitem(backends.BACKENDS, "fake", lambda **kw: InfoBackend())
    monkeypatch.setattr(executors, "WORKER_SETUP", ["campaign_fakes:register"])
