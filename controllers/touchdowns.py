"""What the physics did after a take-off, set beside the predictions of eqs. 6-7, 14 and 17 (judge side).

The prediction recorded at guard (5) is completed with the actual hip x at each pair's first
touchdown and the touchdown time; the same formula is evaluated again on the true state at
real lift-off, so that the reset map's own error can be told from the hand-over's.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from controllers.criteria import TrialView, dismount_landing_tick, first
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


def record_eq14(v: TrialView) -> None:
    """Fill eq. 14's predictions (R_SSG_DSG, recorded at SSG's exit) with the physics: the mean x
    of the rear toe tips on the ground at the first tick after the dismount's landing at which a
    rear toe touches; errors into ``v.metrics`` (``eq14_err_m``, ``eq14_err_printed_m`` for the
    printed form: actual - predicted) [m]."""
    i_land = dismount_landing_tick(v)
    if i_land is None:
        return
    g = v.tips_ground
    i_rear = first(g[1] | g[3], i_land)
    if i_rear is None:
        return
    actual = float(np.mean([v.get(f"toe_x.{a}")[i_rear] for j, a in ((1, "RL"), (3, "RR")) if g[j][i_rear]]))
    for pr in v.predictions:
        if pr.name != "R_SSG_DSG":
            continue
        pr.actual = actual
        key = "eq14_err_printed_m" if pr.quantity == "rear_toe_landing_x_eq14" else "eq14_err_m"
        v.metrics[key] = float(actual - pr.predicted)


def record_eq17(v: TrialView) -> None:
    """Fill eq. 17's predictions (recorded at DSS's exit) with the physics: the first tick
    after lift-off at which each pair's toe tips touch the ledge; errors into ``v.metrics``
    (``eq17_err_t_rear_s``, ``eq17_err_t_front_s``: actual - predicted) [s]."""
    leave = v.transition(src="DSS")
    if leave is None or leave.dst != "A2":
        return
    i_lift = v.liftoff_after(v.tick_of(leave.t_s))
    if i_lift is None:
        return
    o = v.tips_object
    td = {"touchdown_t_rear": first(o[1] | o[3], i_lift), "touchdown_t_front": first(o[0] | o[2], i_lift)}
    for pr in v.predictions:
        if pr.name != "R_DSS_DSL" or pr.quantity not in td or td[pr.quantity] is None:
            continue
        pr.actual = float(v.t[td[pr.quantity]])
        key = "rear" if pr.quantity.endswith("rear") else "front"
        v.metrics[f"eq17_err_t_{key}_s"] = pr.actual - pr.predicted


__all__ = ["PredictionRecord", "record_eq14", "record_eq17", "record_touchdown_predictions", "state_at"]
