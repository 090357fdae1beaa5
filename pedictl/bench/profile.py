"""Per-phase wall times of the trial loop's ticks, for ``pedictl bench``.

:func:`pedictl.execution.runner.run_trial` takes an optional ``profile``; given one of these, it
hands over seven ``time.perf_counter`` readings per tick plus that tick's QP time, and the tick
is split into consecutive phases:

* ``read``: the backend's observation and ground truth (``backend.read``, ``backend.truth``);
* ``controller``: ``behavior.control`` minus the QP;
* ``qp``: the force-allocation QP, ``Allocator.solve`` as the driver times it (``solve_time_s``,
  the value recorded as ``qp_time``; 0 on ticks that ran no QP);
* ``apply``: the backend's motor model (``backend.apply``);
* ``record``: the recorder's row (``recorder.append``);
* ``step``: the world's step (``backend.step``);
* ``other``: the loop's own bookkeeping between the record and the step (the recorded tick
  time, the end-of-behavior check; a task's hand-over to its next behavior).

The tick runs from before the read to after the step, so per tick the phases add up to it
exactly. (The recorded ``tick_compute`` channel ends after the record: read + controller + QP
+ apply + record, no step.) A tick that ends the trial (no step) is left out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: The phases of a tick, in loop order but for ``other`` (between the record and the step).
PHASES: tuple[str, ...] = ("read", "controller", "qp", "apply", "record", "step", "other")


class TickProfile:
    """Collects the phase boundaries of every profiled tick (one tuple appended per tick,
    ~0.2 µs: the loop it measures is slowed by well under 1 %)."""

    __slots__ = ("_rows",)

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []

    def tick(self, t0: float, t_read: float, t_control: float, t_apply: float, t_record: float,
             t_step: float, t_end: float, qp_s: float) -> None:
        """One tick's ``perf_counter`` readings [s]: its start, after the read, after the
        control, after the motor model, after the record, before and after the step; and its
        QP time [s]."""
        self._rows.append((t0, t_read, t_control, t_apply, t_record, t_step, t_end, qp_s))

    def __len__(self) -> int:
        return len(self._rows)

    def phases(self) -> dict[str, np.ndarray]:
        """Per-tick durations [s] of every phase of :data:`PHASES` and of the whole ``tick``."""
        a = np.asarray(self._rows, dtype=float).reshape(-1, 8)
        t0, tr, tc, ta, trec, ts, te, qp = a.T
        control = tc - tr
        # The QP is timed inside the control call; clamp so a clock's rounding never gives
        # the controller a negative share.
        qp = np.minimum(qp, control)
        out = {
            "read": tr - t0, "controller": control - qp, "qp": qp, "apply": ta - tc,
            "record": trec - ta, "step": te - ts, "other": ts - trec,
        }
        out["tick"] = te - t0
        return out

    def summary(self) -> dict[str, Any]:
        """Median and p99 [µs] of every phase and of the tick, and each phase's share of the
        tick time (its total over the total of the ticks; the shares add up to 1)."""
        ph = self.phases()
        n = int(ph["tick"].size)
        total = float(ph["tick"].sum())
        out: dict[str, Any] = {"ticks": n, "phases": {}}
        for name in PHASES + ("tick",):
            v = ph[name]
            out["phases"][name] = {
                "p50_us": float(np.percentile(v, 50) * 1e6) if n else float("nan"),
                "p99_us": float(np.percentile(v, 99) * 1e6) if n else float("nan"),
                "share": float(v.sum() / total) if total > 0 else float("nan"),
            }
        # Ticks that ran the QP, and the QP's median over those alone (its overall median is 0
        # when fewer than half the ticks are in stance).
        qp = ph["qp"][ph["qp"] > 0]
        out["qp_ticks"] = int(qp.size)
        out["qp_p50_us_on_qp_ticks"] = float(np.percentile(qp, 50) * 1e6) if qp.size else float("nan")
        return out
