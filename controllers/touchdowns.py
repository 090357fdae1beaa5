"""What the physics did after a take-off, set beside eqs. 6-7's prediction (judge side).

The prediction recorded at guard (5) is completed with the actual hip x at each pair's first
touchdown and the touchdown time; the same formula is evaluated again on the true state at
real lift-off, so that the reset map's own error can be told from the hand-over's.
"""

from __future__ import annotations

import math
from typing import Callable

from controllers.criteria import TrialView, first
from controllers.hybrid import Tick
from controllers.predictions import TouchdownEq67
from controllers.records import PredictionRecord
from robots.minitaur import constants as C
from robots.sagittal import SagittalState


_METRIC = {"touchdown_x_rear_hip": "touchdown_rear_pred_err{}_m",
           "touchdown_x_front_hip": "touchdown_front_pred_err{}_m",
           "touchdown_t": "touchdown_t_pred_err{}_s"}


def state_at(v: TrialView, i: int) -> SagittalState:
    """The true sagittal state at tick ``i`` (base pose and twist, COM velocity)."""
    s = SagittalState()
    for name in ("x", "z", "phi", "xd", "zd", "phid", "com_x", "com_z", "com_xd", "com_zd"):
        setattr(s, name, float(v.get(name)[i]))
    return s


def record_touchdown_predictions(v: TrialView, postures: Callable[[Tick], tuple[float, float, float, float]],
                                 l1_m: float, front_surface: str = "ground", takeoff_mode: str = "DSG") -> None:
    """Fill the R_DSG_DSS predictions' actuals and their errors into ``v.metrics``; add the same
    prediction evaluated at lift-off (``R_DSG_DSS@liftoff``) to ``v.predictions``."""
    leave = v.transition(src=takeoff_mode)
    if leave is None:
        return
    i_lift = v.liftoff_after(v.tick_of(leave.t_s))
    i_clear = v.clear_after(i_lift)
    if i_lift is None or i_clear is None:
        return
    g, o = v.tips_ground, v.tips_object
    front = (g[0] | g[2] | o[0] | o[2]) if front_surface != "ground" else (g[0] | g[2])
    i_rear = first(g[1] | g[3], i_clear)
    i_front = first(front, i_clear)
    i_td = first(v.anything_touches, i_clear)
    x, phi, t = v.get("x"), v.get("phi"), v.t
    d = C.HIP_X_M
    actual = {}
    if i_rear is not None:
        actual["touchdown_x_rear_hip"] = float(x[i_rear] - d * math.cos(phi[i_rear]))
    if i_front is not None:
        actual["touchdown_x_front_hip"] = float(x[i_front] + d * math.cos(phi[i_front]))
    if i_td is not None:
        actual["touchdown_t"] = float(t[i_td])
    k = Tick(s=state_at(v, i_lift), t=float(t[i_lift]))
    at_liftoff = TouchdownEq67(postures, l1_m).predict(k)
    for pr in at_liftoff:
        pr.name = "R_DSG_DSS@liftoff"
    v.predictions.extend(at_liftoff)
    first_is_rear = i_rear is not None and (i_front is None or i_rear <= i_front)
    for pr in v.predictions:
        if pr.name not in ("R_DSG_DSS", "R_DSG_DSS@liftoff") or pr.quantity not in actual:
            continue
        pr.actual = actual[pr.quantity]
        suffix = "" if pr.name == "R_DSG_DSS" else "_liftoff"
        err = pr.actual - pr.predicted
        v.metrics[_METRIC[pr.quantity].format(suffix)] = float(err)
        if pr.quantity == ("touchdown_x_rear_hip" if first_is_rear else "touchdown_x_front_hip"):
            v.metrics[f"touchdown_pred_err{suffix}_m"] = float(err)


__all__ = ["PredictionRecord", "record_touchdown_predictions", "state_at"]
