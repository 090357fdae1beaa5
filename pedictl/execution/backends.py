"""Backend selection by name (the ``--backend`` option)."""

from __future__ import annotations

from typing import Any, Callable

from robots.backend import Backend


def _pybullet(**kw: Any) -> Backend:
    from robots.minitaur.pybullet_backend import PybulletBackend

    return PybulletBackend(**kw)


def _hardware(**kw: Any) -> Backend:
    from robots.minitaur.hardware_backend import HardwareBackend

    return HardwareBackend(**kw)


BACKENDS: dict[str, Callable[..., Backend]] = {"pybullet": _pybullet, "hardware": _hardware}
#: The backends that simulate their world, so that a case's model mismatch (robots.mismatch) can be
#: applied; a real robot is what it is (the emulator has its own mismatch options).
SIMULATED = frozenset({"pybullet"})


class UnknownBackend(KeyError):
    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name

    def __str__(self) -> str:
        return f"unknown backend {self.name!r}; valid backends: {', '.join(sorted(BACKENDS))}"


def make_backend(name: str, **kw: Any) -> Backend:
    """Construct the backend called ``name`` with its keyword options."""
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise UnknownBackend(name) from None
    return factory(**kw)
