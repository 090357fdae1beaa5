"""Per-tick recording into preallocated arrays: one row per control tick, one column per channel.

Channels come in three groups: the backend's ground truth and the controller's observation,
the controller's outputs (QP forces and status, commanded and applied torques, the mode), and
behavior extras. The row is packed from plain Python values straight into one float64
buffer; each channel gets its own dtype when the trajectory is assembled.
"""

from __future__ import annotations

import struct
from typing import Sequence

import numpy as np

from pedictl.records import Channel, Trajectory
from robots.backend import Observation, Truth
from robots.minitaur.constants import LEG_ABBREV, MOTOR_NAMES

#: Version of what the recorded channels mean, kept in each run's ``versions`` as "recorder".
#: 1 (runs without the key): in a task, the ``cmd_*``, ``f_*`` and ``qp_*`` channels of every
#: segment after the first repeat the first segment's last values (its driver was read once).
#: 2: each tick records the driver of the behavior segment that is active.
RECORDER_VERSION = 2

QP_STATUS_CODES = {None: 0, "unconstrained": 1, "optimal": 2, "clipped": 3, "flight": 4,
                   "max_iter": 5, "infeasible": 6, "failed": 7}

_MOTOR = [n.replace("motor_", "").replace("_joint", "") for n in MOTOR_NAMES]


def base_channels() -> list[tuple[str, str, str]]:
    """(name, unit, dtype) of the channels every trial records, in row order.

    Body, COM, toes, contacts and object come from the backend's ground truth (the judges read
    them); ``est.*`` is the controller's state estimate, ``toe_contact.*`` its contact sensing;
    ``toe_ground.*`` / ``toe_object.*`` are toe-*tip* contacts; ``ground_contact_links`` /
    ``object_contact_links`` are bitmasks of every other link touching (shank contacts included)."""
    ch: list[tuple[str, str, str]] = [("t", "s", "f8")]
    ch += [(n, "m", "f8") for n in ("x", "y", "z")]
    ch += [(n, "rad", "f8") for n in ("phi", "roll", "yaw")]
    ch += [(n, "m/s", "f8") for n in ("xd", "yd", "zd")]
    ch += [(n, "rad/s", "f8") for n in ("phid", "roll_rate", "yaw_rate")]
    ch += [("com_x", "m", "f8"), ("com_z", "m", "f8"), ("com_xd", "m/s", "f8"), ("com_zd", "m/s", "f8")]
    ch += [("est.x", "m", "f4"), ("est.z", "m", "f4"), ("est.phi", "rad", "f4"), ("est.xd", "m/s", "f4"),
           ("est.zd", "m/s", "f4"), ("est.phid", "rad/s", "f4")]
    ch += [(f"q.{m}", "rad", "f8") for m in _MOTOR]
    ch += [(f"qd.{m}", "rad/s", "f4") for m in _MOTOR]
    for a in LEG_ABBREV:
        ch += [(f"toe_x.{a}", "m", "f8"), (f"toe_y.{a}", "m", "f4"), (f"toe_z.{a}", "m", "f8")]
    ch += [(f"toe_contact.{a}", "bool", "b1") for a in LEG_ABBREV]
    ch += [(f"toe_ground.{a}", "bool", "b1") for a in LEG_ABBREV]
    ch += [(f"toe_fn.{a}", "N", "f4") for a in LEG_ABBREV]
    ch += [(f"toe_object.{a}", "bool", "b1") for a in LEG_ABBREV]
    ch += [(f"toe_object_fn.{a}", "N", "f4") for a in LEG_ABBREV]
    ch += [(f"toe_object_fx.{a}", "N", "f4") for a in LEG_ABBREV]
    ch += [("obj_x", "m", "f8"), ("obj_y", "m", "f8"), ("obj_z", "m", "f4"), ("obj_yaw", "rad", "f8"),
           ("obj_xd", "m/s", "f4"), ("obj_yd", "m/s", "f4"), ("obj_yaw_rate", "rad/s", "f4"),
           ("object_contact_links", "bitmask", "i8"), ("ground_contact_links", "bitmask", "i8"),
           ("object_contact_z_max", "m", "f4")]
    ch += [("cmd_fx", "N", "f4"), ("cmd_fz", "N", "f4"), ("cmd_m", "N*m", "f4")]
    ch += [(n, "N", "f4") for n in ("f_fx", "f_fz", "f_rx", "f_rz")]
    ch += [("qp_contact_front", "bool", "b1"), ("qp_contact_rear", "bool", "b1")]
    ch += [("qp_status", "code", "i1"), ("qp_iter", "", "i2"), ("qp_time", "s", "f4")]
    ch += [(f"tau_cmd.{m}", "N*m", "f4") for m in _MOTOR]
    ch += [(f"tau.{m}", "N*m", "f4") for m in _MOTOR]
    ch += [("mode", "index", "i1"), ("tick_compute", "s", "f4")]
    return ch


class Recorder:
    """Collects rows for up to ``max_ticks`` ticks."""

    def __init__(self, max_ticks: int, extra: list[tuple[str, str]] | None = None) -> None:
        base = base_channels()
        self._tick_col = len(base) - 1  # "tick_compute" closes the base channels
        self.channels = base + [(n, u, "f8") for n, u in (extra or [])]
        self.buf = np.zeros((max_ticks, len(self.channels)), dtype=np.float64)
        self.n = 0
        self._max = max_ticks
        # The buffer's bytes, row-major: row i starts at byte i * _row_bytes.
        self._mem = memoryview(self.buf).cast("B")
        self._row = struct.Struct(f"={len(self.channels)}d")
        self._row_bytes = self._row.size

    def append(self, o: Observation, tr: Truth, wrench: tuple[float, float, float] | list[float], f: list[float],
               qp_contact: tuple[bool, bool], qp_status: str | None, qp_iter: int, qp_time_s: float,
               tau_cmd: Sequence[float], tau: Sequence[float], mode: int, tick_s: float, extra: Sequence[float]) -> None:
        """One row: the observation ``o``, the truth ``tr``, the commanded body wrench (F_x, F_z,
        M) and what the QP made of it, the torques, the mode. Every value is copied into the
        row at once (the caller may reuse its lists next tick)."""
        tp = tr.toe_pos
        t0, t1, t2, t3 = tp
        n = self.n
        if n >= self._max:
            raise IndexError(f"recorder full ({self._max} ticks)")
        vals = (tr.t_s, tr.x, tr.y, tr.z, tr.phi, tr.roll, tr.yaw, tr.xd, tr.yd, tr.zd, tr.phid, tr.roll_rate,
                tr.yaw_rate, tr.com_x, tr.com_z, tr.com_xd, tr.com_zd, o.x, o.z, o.phi, o.xd, o.zd, o.phid,
                *o.q, *o.qd, *t0, *t1, *t2, *t3, *o.toe_contact, *tr.tip_ground, *tr.tip_ground_fn,
                *tr.tip_object, *tr.tip_object_fn, *tr.tip_object_fx,
                tr.obj_x, tr.obj_y, tr.obj_z, tr.obj_yaw, tr.obj_xd, tr.obj_yd, tr.obj_yaw_rate,
                tr.object_links, tr.ground_links, tr.object_contact_z_max, *wrench, *f, *qp_contact,
                QP_STATUS_CODES.get(qp_status, 7), qp_iter, qp_time_s, *tau_cmd, *tau, mode, tick_s, *extra)
        try:
            # One struct.pack_into of the whole row into the buffer's bytes (~1 us for 130
            # doubles) instead of a list handed to numpy (~2.5-4 us: numpy inspects every element).
            self._row.pack_into(self._mem, n * self._row_bytes, *vals)
        except (TypeError, struct.error):
            # Something struct cannot pack (a None, a wrong count): numpy's own conversion
            # (None -> NaN) and its error for a wrong row length, as before.
            self.buf[n] = vals
        self.n = n + 1

    def set_last_tick_time(self, tick_s: float) -> None:
        """Overwrite the last row's compute time (known only after the row was written)."""
        self.buf[self.n - 1, self._tick_col] = tick_s

    def trajectory(self) -> Trajectory:
        data = self.buf[: self.n]
        return Trajectory([Channel(name, unit, data[:, j].astype(dt))
                           for j, (name, unit, dt) in enumerate(self.channels)])
