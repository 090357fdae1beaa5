"""Per-tick recording into preallocated arrays: one row per control tick, one column per channel.

Channels come in three groups: the backend's observation (ground truth on pybullet), the
controller's outputs (QP forces and status, commanded and applied torques, the mode), and
behavior extras. The row is built from plain Python lists and written into one float64
buffer; each channel gets its own dtype when the trajectory is assembled.
"""

from __future__ import annotations

import numpy as np

from pedictl.records import Channel, Trajectory
from robots.backend import Observation
from robots.minitaur.constants import LEG_ABBREV, MOTOR_NAMES

QP_STATUS_CODES = {None: 0, "unconstrained": 1, "optimal": 2, "clipped": 3, "flight": 4,
                   "max_iter": 5, "infeasible": 6, "failed": 7}

_MOTOR = [n.replace("motor_", "").replace("_joint", "") for n in MOTOR_NAMES]


def base_channels() -> list[tuple[str, str, str]]:
    """(name, unit, dtype) of the channels every trial records, in row order."""
    ch: list[tuple[str, str, str]] = [("t", "s", "f8")]
    ch += [(n, "m", "f8") for n in ("x", "y", "z")]
    ch += [(n, "rad", "f8") for n in ("phi", "roll", "yaw")]
    ch += [(n, "m/s", "f8") for n in ("xd", "yd", "zd")]
    ch += [(n, "rad/s", "f8") for n in ("phid", "roll_rate", "yaw_rate")]
    ch += [(f"q.{m}", "rad", "f8") for m in _MOTOR]
    ch += [(f"qd.{m}", "rad/s", "f4") for m in _MOTOR]
    for a in LEG_ABBREV:
        ch += [(f"toe_x.{a}", "m", "f8"), (f"toe_y.{a}", "m", "f4"), (f"toe_z.{a}", "m", "f8")]
    ch += [(f"toe_ground.{a}", "bool", "b1") for a in LEG_ABBREV]
    ch += [(f"toe_fn.{a}", "N", "f4") for a in LEG_ABBREV]
    ch += [(f"toe_object.{a}", "bool", "b1") for a in LEG_ABBREV]
    ch += [(f"toe_object_fn.{a}", "N", "f4") for a in LEG_ABBREV]
    ch += [("other_ground_contact", "bool", "b1"), ("other_object_contact", "bool", "b1")]
    ch += [("obj_x", "m", "f8"), ("obj_y", "m", "f8"), ("obj_z", "m", "f4"), ("obj_yaw", "rad", "f8"),
           ("obj_xd", "m/s", "f4"), ("obj_yd", "m/s", "f4"), ("obj_yaw_rate", "rad/s", "f4"),
           ("object_contact_links", "bitmask", "i8"), ("ground_contact_links", "bitmask", "i8")]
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

    def append(self, o: Observation, f: list[float], qp_contact: tuple[bool, bool], qp_status: str | None, qp_iter: int,
               qp_time_s: float, tau_cmd: list[float], tau: list[float], mode: int,
               tick_s: float, extra: list[float]) -> None:
        tp = o.toe_pos
        row = [o.t_s, o.x, o.y, o.z, o.phi, o.roll, o.yaw, o.xd, o.yd, o.zd, o.phid, o.roll_rate, o.yaw_rate]
        row += o.q
        row += o.qd
        row += tp[0]
        row += tp[1]
        row += tp[2]
        row += tp[3]
        row += o.toe_ground
        row += o.toe_ground_fn
        row += o.toe_object
        row += o.toe_object_fn
        row += (o.other_ground_contact, o.other_object_contact, o.obj_x, o.obj_y, o.obj_z, o.obj_yaw,
                o.obj_xd, o.obj_yd, o.obj_yaw_rate, o.object_contact_links, o.ground_contact_links)
        row += f
        row += qp_contact
        row += (QP_STATUS_CODES.get(qp_status, 7), qp_iter, qp_time_s)
        row += tau_cmd
        row += tau
        row += (mode, tick_s)
        row += extra
        self.buf[self.n] = row
        self.n += 1

    def set_last_tick_time(self, tick_s: float) -> None:
        """Overwrite the last row's compute time (known only after the row was written)."""
        self.buf[self.n - 1, self._tick_col] = tick_s

    def trajectory(self) -> Trajectory:
        data = self.buf[: self.n]
        return Trajectory([Channel(name, unit, data[:, j].astype(dt))
                           for j, (name, unit, dt) in enumerate(self.channels)])
