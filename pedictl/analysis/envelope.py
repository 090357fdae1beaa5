"""Robustness envelopes: a case's success rate against each model-mismatch axis alone.

An envelope campaign (``campaigns/envelope-*.toml``) runs a case at several levels of one axis
with every other axis at the case's nominal value: motor strength (the torque scale, saturation
included), ground friction, control latency (whole 1 ms ticks) and robot mass. This module reads
those trials back, whatever runs or campaigns recorded them, and gives per axis and level the
success count with its 95 % Wilson interval (:func:`load_envelope`), the figure
(:func:`build_envelope_figure`: one panel per axis, the rate against the level, the 80 % line)
and the level at which success first falls below 80 % going away from nominal
(:func:`breakdown_level`).

A trial's levels are what its campaign cell changed from the case's defaults (recorded with its
run, as the run resolved them); a trial that changed anything else (``--randomize``, targets,
another mismatch setting, another object) is another experiment and is left out, never pooled.
Each trial key (case, configuration, seed, index) counts once and harness errors are not trials
of the behavior, as in ``report``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.figure import Figure

from pedictl.analysis.report import wilson_interval
from pedictl.store.reader import repeatable

#: The axes: key, label, the direction in which the condition gets harder (+1: larger is
#: harder), and the value that is nominal when a case does not record one.
AXES: tuple[tuple[str, str, int, float], ...] = (
    ("motor_strength", "motor strength [x nominal torque]", -1, 1.0),
    ("ground_friction", "ground friction μ [-]", -1, 1.0),
    ("latency_ticks", "control latency [ms]", +1, 0.0),
    ("robot_mass_scale", "robot mass [x nominal]", +1, 1.0),
)
AXIS_KEYS = tuple(a[0] for a in AXES)
#: The rate below which a level counts as broken down.
BREAKDOWN_RATE = 0.8


@dataclasses.dataclass
class Level:
    """One level of one axis: its trials' outcomes."""

    value: float
    successes: int = 0
    n: int = 0  # successes + failures + truncated (errors are not counted)

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)


@dataclasses.dataclass
class Envelope:
    """A case's envelope on one backend: per axis, its levels in increasing order (the nominal
    level included when trials ran at it); the distinct trials used; the trials left out, by
    why."""

    case: str
    backend: str
    nominal: dict[str, float]
    axes: dict[str, list[Level]]
    n_used: int = 0
    left_out: dict[str, int] = dataclasses.field(default_factory=dict)


def axis_of(key: str) -> str | None:
    """The axis an override key sets: the key itself, or a task's ``BEHAVIOR.KEY`` (a
    dismount task's ``mount.ground_friction``: the mount builds the world)."""
    last = key.rsplit(".", 1)[-1]
    return last if last in AXIS_KEYS else None


def case_nominal(params: dict[str, Any]) -> dict[str, float]:
    """The nominal value of each axis among a case's default parameters."""
    out = {key: default for key, _, _, default in AXES}
    for k, v in params.items():
        a = axis_of(k)
        if a is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
            out[a] = float(v)
    return out


def trial_overrides(run_config: dict[str, Any], cell: int) -> tuple[dict[str, Any], str | None]:
    """The parameters a trial's cell changed from its case's defaults, and where its object
    came from (a catalog name or a user's file; None without an object)."""
    cells = run_config.get("cells") or []
    c = cells[cell] if 0 <= cell < len(cells) else run_config
    obj = c.get("object") or {}
    return dict(c.get("overrides") or {}), obj.get("source")


def load_envelope(store: Any, case: str, nominal: dict[str, float], backend: str = "pybullet",
                  default_object: str | None = None) -> Envelope:
    """The envelope of ``case`` on ``backend`` from the trials in ``store`` (a
    :class:`pedictl.store.writer.Store`), whatever runs and campaigns recorded them.

    ``nominal``: the case's nominal value of each axis (:func:`case_nominal` of its catalog
    parameters); ``default_object``: the case's own object (its catalog name). A trial is on axis A's curve when its cell changed A alone (at its level), and
    on every curve, at the nominal level, when it changed none; a trial whose cell changed any
    other parameter (randomization, targets, another mismatch setting) or ran on another object
    is another experiment and is left out."""
    axes: dict[str, dict[float, Level]] = {k: {} for k in AXIS_KEYS}
    left_out: dict[str, int] = {}
    seen: set[tuple[Any, ...]] = set()
    used = 0
    runs: dict[int, Any] = {}

    def leave(why: str) -> None:
        left_out[why] = left_out.get(why, 0) + 1

    for t in store.list_trials(case=case, backend=backend):
        if t.outcome.value == "error":
            leave("harness error")
            continue
        if t.run_id not in runs:
            runs[t.run_id] = store.get_run(t.run_id)
        run = runs[t.run_id]
        key = t.key if repeatable(t.backend, run.command) else ("trial", t.id)
        if key in seen:
            leave("duplicate")
            continue
        seen.add(key)
        overrides, source = trial_overrides(run.config or {}, t.cell)
        other_object = source is not None and source != default_object
        set_axes = {axis_of(k): v for k, v in overrides.items() if axis_of(k) is not None}
        others = sorted(k for k in overrides if axis_of(k) is None)
        if other_object or others:
            leave("another object" if other_object else "other parameters changed")
            continue
        levels = {k: float(v) for k, v in set_axes.items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))}
        off = [k for k, v in levels.items() if abs(v - nominal[k]) > 1e-9]
        if len(off) > 1:
            leave("several axes changed")
            continue
        used += 1
        for k in (off or AXIS_KEYS):
            value = levels.get(k, nominal[k])
            lv = axes[k].setdefault(value, Level(value))
            lv.n += 1
            lv.successes += t.outcome.value == "success"
    return Envelope(case, backend, dict(nominal), {k: [axes[k][v] for v in sorted(axes[k])] for k in AXIS_KEYS},
                    used, left_out)


def breakdown_level(env: Envelope, axis: str, rate: float = BREAKDOWN_RATE) -> float | None:
    """The first level, going from nominal toward the harder side of ``axis``, whose success
    rate is below ``rate``; None when every level measured on that side holds."""
    sign = next(a[2] for a in AXES if a[0] == axis)
    nominal = env.nominal[axis]
    side = [lv for lv in env.axes[axis] if (lv.value - nominal) * sign >= -1e-12 and lv.n]
    for lv in sorted(side, key=lambda lv: (lv.value - nominal) * sign):
        if lv.rate < rate:
            return lv.value
    return None


def envelope_rows(env: Envelope) -> list[dict[str, Any]]:
    """One row per axis: levels measured, trials, and the breakdown level (None: holds)."""
    rows = []
    for key, label, sign, _ in AXES:
        lv = env.axes[key]
        rows.append({"axis": key, "levels": [x.value for x in lv], "n": [x.n for x in lv],
                     "successes": [x.successes for x in lv], "breakdown": breakdown_level(env, key),
                     "harder": "lower" if sign < 0 else "higher"})
    return rows


def build_envelope_figure(envs: Sequence[Envelope]) -> Figure:
    """One panel per axis: each case's success rate against the level with its 95 % Wilson
    interval, the nominal level dotted, the 80 % line dashed."""
    fig = Figure(figsize=(11.0, 7.5))
    axs = fig.subplots(2, 2)
    for ax, (key, label, _, _) in zip(np.ravel(axs), AXES):
        for env in envs:
            lv = [x for x in env.axes[key] if x.n]
            if not lv:
                continue
            xs = np.array([x.value for x in lv])
            rate = np.array([x.rate for x in lv])
            lo, hi = np.array([x.interval for x in lv]).T
            line = ax.errorbar(xs, rate, yerr=[rate - lo, hi - rate], marker="o", capsize=3,
                               label=f"{env.case} (n/level {min(x.n for x in lv)}-{max(x.n for x in lv)})")
            ax.axvline(env.nominal[key], color=line[0].get_color(), ls=":", lw=0.8)
        ax.axhline(BREAKDOWN_RATE, color="red", ls="--", lw=0.8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(label)
        ax.set_ylabel("success rate")
        if not any(env.axes[key] for env in envs):
            ax.text(0.5, 0.5, "no trials on this axis", ha="center", va="center", transform=ax.transAxes)
        elif ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle("Robustness envelopes: success against each mismatch axis alone (95 % Wilson; "
                 f"red: {BREAKDOWN_RATE:.0%})")
    fig.tight_layout()
    return fig


def write_envelope_figure(envs: Sequence[Envelope], out: Path, fmt: str) -> None:
    """Write :func:`build_envelope_figure` to ``out`` in ``fmt`` (png, pdf or svg)."""
    build_envelope_figure(envs).savefig(out, format=fmt, dpi=150)


__all__ = ["AXES", "AXIS_KEYS", "BREAKDOWN_RATE", "Envelope", "Level", "axis_of", "breakdown_level",
           "build_envelope_figure", "case_nominal", "envelope_rows", "load_envelope", "trial_overrides",
           "write_envelope_figure"]
