"""Export of a trial's recorded trajectory to CSV.

One column per channel, headed ``name [unit]`` (just ``name`` when the unit is empty), one row
per control tick. Floats are written so that they read back exactly: float64 with Python's
``repr`` (shortest round-trip text), float32 with numpy's shortest float32 text; integers as
integers, bools as 0/1.
"""

from __future__ import annotations

import csv
from typing import TextIO

import numpy as np

from pedictl.records import Trajectory
from pedictl.store import Store


def column_header(name: str, unit: str) -> str:
    """``"x [m]"``, or ``"mode"`` for a dimensionless channel."""
    return f"{name} [{unit}]" if unit else name


def _column_text(data: np.ndarray) -> list[str]:
    """Exact text of every sample of one channel."""
    kind = data.dtype.kind
    if kind == "b":
        return ["1" if v else "0" for v in data.tolist()]
    if kind in "iu":
        return [str(v) for v in data.tolist()]
    if data.dtype == np.float64:
        return [repr(v) for v in data.tolist()]
    # float32/float16: numpy prints the shortest text that parses back to the same value
    # (tolist() would widen to float64 and print e.g. 0.10000000149011612 for 0.1f).
    return data.astype(str).tolist()


def write_csv(traj: Trajectory, out: TextIO) -> int:
    """Write ``traj`` as CSV to ``out``; returns the number of data rows (ticks)."""
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([column_header(c.name, c.unit) for c in traj.channels])
    columns = [_column_text(np.asarray(c.data)) for c in traj.channels]
    writer.writerows(zip(*columns))
    return len(traj)


def export_csv(store: Store, trial_id: int, out: TextIO) -> int:
    """Write trial ``trial_id``'s trajectory as CSV to ``out``; returns the number of rows.

    The trajectory is read before anything is written, so a bad id (TrialNotFound) or a
    trial without trajectory (NoTrajectory) leaves ``out`` untouched.
    """
    traj = store.get_trajectory(trial_id)
    return write_csv(traj, out)
