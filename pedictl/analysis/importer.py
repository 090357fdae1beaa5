"""Import of physical trials logged elsewhere (motion capture + joint data + modes) from CSV.

The file format (docs/compare.md has the full table):

- UTF-8 CSV, comma-separated, one header line. Each header names a channel of
  :func:`pedictl.execution.recorder.base_channels` — optionally with its unit, ``"x [m]"`` (as
  ``pedictl export`` writes it: an exported trial imports again) — or one of three special
  columns: ``guard`` (on the first row of a new mode: the guard that fired; needed only where
  an edge has several guards, e.g. DSG -> A), ``trial`` (an integer: several trials in one file; rows of a trial in time order)
  and ``mode`` (the hybrid mode's name on that row, or its index in the case's graph as
  ``pedictl export`` writes it; a change of mode is a transition).
- Required: ``t`` [s from the trial's start, strictly increasing within a trial] and ``mode``.
  Everything else is optional: body pose ``x y z phi roll yaw`` (phi pitch, nose-up positive),
  velocities (``xd zd phid ...``; when the pose is given without them they are derived by
  central differences, recorded in ``params.import.derived``), COM ``com_*``, joints
  ``q.* qd.* tau.*``, toe tips ``toe_x.* toe_z.*``, contacts ``toe_ground.* toe_object.*``
  (0/1), ``ground_contact_links`` / ``object_contact_links`` (bitmasks), object ``obj_*``.
- Empty cells (and ``nan``) are NaN in float channels; an infinite value is refused. Bool and
  bitmask cells must be integers, 0/1 and 0..2^63-1 (qp_status 0..7, qp_iter 0..32767). A
  UTF-8 byte-order mark at the start is accepted.

Each trial is judged by the case's criteria (controllers/, the same code as a simulated trial)
on the imported ground truth. A criterion whose channels are absent is skipped and named: the
trial is then recorded ``error`` with reason ``not judged: missing <channels>`` (left out of
success rates, as harness errors are) unless a judged criterion already failed it. A transition
whose guard is neither given nor implied by the graph gets the guard ``logged``; eqs. 6-7 are evaluated on the true state at lift-off
(``R_DSG_DSS@liftoff``) where the data allows.

A malformed file raises :class:`ImportFormatError` naming the line and column; the whole file
is parsed, checked and judged before anything is written, and written in one transaction.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import math
import os
import re
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

from controllers.criteria import TrialView
from pedictl.execution.catalog import get_case
from pedictl.records import Channel, Outcome, RunInfo, RunStatus, Trajectory, TransitionRecord, TrialRecord
from pedictl.execution.recorder import base_channels

_HEADER = re.compile(r"^\s*([^\[\]]+?)\s*(?:\[([^\]]*)\])?\s*$")
_VEL = {"xd": "x", "yd": "y", "zd": "z", "phid": "phi", "roll_rate": "roll", "yaw_rate": "yaw",
        "com_xd": "com_x", "com_zd": "com_z"}


class ImportFormatError(ValueError):
    """A malformed import file: ``str(e)`` is ``FILE:LINE:COLUMN: what``."""

    def __init__(self, path: str, line: int, column: int | str, message: str) -> None:
        self.path, self.line, self.column, self.message = path, line, column, message
        col = f"column {column}" if isinstance(column, int) else f"column {column!r}"
        super().__init__(f"{path}: line {line}, {col}: {message}")


@dataclasses.dataclass
class ImportResult:
    run_id: int
    trial_ids: list[int]
    records: list[TrialRecord]


def _parse_header(path: str, header: list[str]) -> list[tuple[str, str]]:
    """[(name, dtype)] per column, checking names, units and duplicates."""
    known = {n: (u, dt) for n, u, dt in base_channels()}
    out, seen = [], {}
    for j, text in enumerate(header, start=1):
        m = _HEADER.match(text)
        if not m:
            raise ImportFormatError(path, 1, j, f"cannot read the header {text!r}")
        name, unit = m.group(1), m.group(2)
        if name in seen:
            raise ImportFormatError(path, 1, j, f"column {name!r} repeats column {seen[name]}")
        seen[name] = j
        if name in ("trial", "mode", "guard"):
            out.append((name, "special"))
            continue
        if name not in known:
            raise ImportFormatError(path, 1, j, f"unknown channel {name!r} (see docs/compare.md)")
        want, dt = known[name]
        if unit is not None and unit != want:
            raise ImportFormatError(path, 1, j, f"{name} is in [{want}], not [{unit}]")
        out.append((name, dt))
    names = [n for n, _ in out]
    for req in ("t", "mode"):
        if req not in names:
            raise ImportFormatError(path, 1, len(header) + 1, f"no {req!r} column (required)")
    return out


#: The largest value of each integer channel: bitmasks and counts are never negative, and a
#: value past its dtype would wrap silently when the column is stored.
_INT_MAX = {"i1": 127, "i2": 2**15 - 1, "i8": 2**63 - 1, "qp_status": 7}


def _cell(path: str, line: int, col: int, name: str, dt: str, text: str) -> float:
    s = text.strip()
    if dt in ("b1", "i1", "i2", "i8"):
        try:
            v = int(s)
        except ValueError:
            raise ImportFormatError(path, line, col, f"{name}: {text!r} is not an integer") from None
        if dt == "b1" and v not in (0, 1):
            raise ImportFormatError(path, line, col, f"{name}: {text!r} is not 0 or 1")
        hi = _INT_MAX.get(name, _INT_MAX.get(dt, 1))
        if not 0 <= v <= hi:
            raise ImportFormatError(path, line, col, f"{name}: {text!r} is outside 0..{hi}")
        if dt == "i8":  # float64 holds integers exactly only up to 2^53
            return v  # type: ignore[return-value]
        return float(v)
    if s == "":
        if name == "t":
            raise ImportFormatError(path, line, col, "t is empty")
        return math.nan
    try:
        v = float(s)
    except ValueError:
        raise ImportFormatError(path, line, col, f"{name}: {text!r} is not a number") from None
    if name == "t" and not math.isfinite(v):
        raise ImportFormatError(path, line, col, f"t is {text!r}")
    if math.isinf(v):  # NaN is a missing value (as export writes it); infinity is no measurement
        raise ImportFormatError(path, line, col, f"{name}: {text!r} is not finite")
    return v


@dataclasses.dataclass
class _Rows:
    lines: list[int]
    values: list[list[float]]
    modes: list[str]
    guards: list[str]


def parse_csv(path: str | os.PathLike, mode_names: list[str],
              edges: dict[tuple[str, str], list[str]] | None = None,
              ) -> list[tuple[str, Trajectory, list[TransitionRecord], list[str]]]:
    """Parse and check the file: [(trial label, trajectory, transitions, derived channels)].

    ``edges``: (src, dst) -> the guards of that edge in the case's graph. A mode change must be
    an edge; its guard is the row's ``guard`` cell, or the edge's only guard, else ``logged``
    (unknown)."""
    edges = edges or {}
    shown = str(path)
    try:
        # utf-8-sig: a byte-order mark (spreadsheets write one) is not part of the first header.
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None or not any(h.strip() for h in header):
                raise ImportFormatError(shown, 1, 1, "the file is empty (no header)")
            cols = _parse_header(shown, header)
            names = [n for n, _ in cols]
            i_t, i_mode = names.index("t"), names.index("mode")
            i_trial = names.index("trial") if "trial" in names else None
            i_guard = names.index("guard") if "guard" in names else None
            data_cols = [(j, n, dt) for j, (n, dt) in enumerate(cols) if dt != "special"]
            trials: dict[str, _Rows] = {}
            for row in reader:
                line = reader.line_num
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) != len(cols):
                    raise ImportFormatError(shown, line, min(len(row), len(cols)) + 1,
                                            f"{len(row)} fields, the header has {len(cols)}")
                label = "0"
                if i_trial is not None:
                    label = row[i_trial].strip()
                    if not re.fullmatch(r"-?\d+", label):
                        raise ImportFormatError(shown, line, i_trial + 1, f"trial {row[i_trial]!r} is not an integer")
                mode = row[i_mode].strip()
                if re.fullmatch(r"\d+", mode) and int(mode) < len(mode_names):
                    mode = mode_names[int(mode)]  # the recorder's index (an exported trial)
                if mode not in mode_names:
                    raise ImportFormatError(shown, line, i_mode + 1,
                                            f"mode {mode!r} is not a mode of the case ({', '.join(mode_names)})")
                vals = [_cell(shown, line, j + 1, n, dt, row[j]) for j, n, dt in data_cols]
                r = trials.setdefault(label, _Rows([], [], [], []))
                t_new = vals[[n for _, n, _ in data_cols].index("t")]
                if r.values and not t_new > r.values[-1][[n for _, n, _ in data_cols].index("t")]:
                    raise ImportFormatError(shown, line, i_t + 1,
                                            f"t = {t_new:g} s does not increase (trial {label})")
                guard = ""
                if r.modes and mode != r.modes[-1]:
                    key = (r.modes[-1], mode)
                    if edges and key not in edges:
                        raise ImportFormatError(shown, line, i_mode + 1,
                                                f"no edge {key[0]} -> {key[1]} in the case's mode graph")
                    guard = row[i_guard].strip() if i_guard is not None else ""
                    if guard and edges and guard not in edges[key]:
                        raise ImportFormatError(shown, line, i_guard + 1,
                                                f"guard {guard!r} is not on {key[0]} -> {key[1]} "
                                                f"({', '.join(edges[key])})")
                    if not guard:
                        guard = edges[key][0] if len(edges.get(key, [])) == 1 else "logged"
                r.lines.append(line)
                r.values.append(vals)
                r.modes.append(mode)
                r.guards.append(guard)
    except UnicodeDecodeError as exc:
        raise ImportFormatError(shown, 0, 0, f"not UTF-8 text ({exc.reason})") from None
    except csv.Error as exc:
        raise ImportFormatError(shown, reader.line_num, 0, f"CSV: {exc}") from None
    if not trials:
        raise ImportFormatError(shown, 2, 1, "no data rows")
    out = []
    for label, r in trials.items():
        if len(r.values) < 2:
            raise ImportFormatError(shown, r.lines[0], i_t + 1, f"trial {label} has only one row")
        arr = np.asarray(r.values, dtype=float)
        chans = []
        units = {n: u for n, u, _ in base_channels()}
        for k, (_, n, dt) in enumerate(data_cols):
            if dt == "i8":  # exactly, not through float64 (which rounds past 2^53)
                chans.append(Channel(n, units[n], np.asarray([v[k] for v in r.values], dtype=np.int64)))
                continue
            col = arr[:, k]
            chans.append(Channel(n, units[n], col.astype(bool) if dt == "b1" else col.astype(dt)))
        present = {c.name for c in chans}
        t = arr[:, [n for _, n, _ in data_cols].index("t")]
        derived = []
        for vel, pos in _VEL.items():  # velocities from the pose when the log has none
            if vel not in present and pos in present:
                chans.append(Channel(vel, units[vel], np.gradient(next(c.data for c in chans if c.name == pos), t)))
                derived.append(vel)
        index = {m: k for k, m in enumerate(mode_names)}
        chans.append(Channel("mode", "index", np.asarray([index[m] for m in r.modes], dtype="i1")))
        transitions = [TransitionRecord(float(t[i]), r.modes[i - 1], r.modes[i], r.guards[i], {})
                       for i in range(1, len(r.modes)) if r.modes[i] != r.modes[i - 1]]
        out.append((label, Trajectory(chans), transitions, derived))
    return out


def judge_imported(behavior: Any, traj: Trajectory, transitions: list[TransitionRecord]
                   ) -> tuple[Outcome, str, dict[str, float], list[Any], list[str]]:
    """Run each of the behavior's criteria on the imported truth; a criterion that needs an
    absent channel is skipped. Returns (outcome, reason, metrics, predictions, missing)."""
    v = TrialView(traj, transitions, [], truncated=False, engine_info={})
    # What the controller's guards would have recorded with each transition (the basin's centre),
    # under what the log itself says.
    for i, tr in enumerate(transitions):
        transitions[i] = dataclasses.replace(tr, state={**behavior.logged_transition_state(v, tr), **tr.state})
    v = TrialView(traj, transitions, [], truncated=False, engine_info={})
    reasons, missing = [], []
    unknown = {tr.src for tr in transitions if tr.guard == "logged"}
    for c in behavior.criteria():
        if getattr(c, "guard", None) and getattr(c, "mode", None) in unknown:
            missing.append(f"guard column ({c.mode} was left on an edge of several guards; {c.name})")
            continue
        try:
            reasons.extend(c.check(v))
        except KeyError as exc:
            missing.append(f"{exc.args[0]} ({c.name})")
    try:
        behavior.observe(v)
    except KeyError:
        pass  # metrics that need absent channels are simply not there
    if missing:
        note = "not judged: missing " + ", ".join(missing)
        if reasons:
            return Outcome.FAILURE, "; ".join(reasons + [note]), v.metrics, v.predictions, missing
        return Outcome.ERROR, note, v.metrics, v.predictions, missing
    return (Outcome.SUCCESS if not reasons else Outcome.FAILURE), "; ".join(reasons), v.metrics, v.predictions, missing


def _trial_seed(file_sha256: str, label: str) -> int:
    """An imported trial's seed: its identity, from the file's content and the trial's label
    (0..2^60-1; imported trials have no random stream)."""
    return int(hashlib.sha256(f"{file_sha256}:{label}".encode()).hexdigest()[:15], 16)


def check_backend_label(backend: str) -> None:
    """An imported trial's backend label: a non-empty name that is not a simulator's (imported
    trials labelled ``pybullet`` would be pooled with, and compared as, simulated ones).
    Raises ValueError."""
    from pedictl.execution.backends import BACKENDS

    if not backend.strip() or backend != backend.strip():
        raise ValueError(f"--backend {backend!r}: give a name for the imported trials' source, e.g. hardware")
    if backend in BACKENDS and backend != "hardware":
        raise ValueError(f"--backend {backend!r} is a simulator: imported trials were logged "
                         f"elsewhere (e.g. hardware, or a name of your lab's rig)")


def import_csv(store: Any, path: str | os.PathLike, case: str, backend: str = "hardware",
               command: str = "") -> ImportResult:
    """Parse, judge and save every trial of ``path`` as one new run of ``case`` (one
    transaction). :class:`ImportFormatError` for a malformed file, the catalog's UnknownCase
    for a bad case, ValueError for a bad ``backend`` label; the store's errors as they come."""
    check_backend_label(backend)
    the_case = get_case(case)
    behavior = the_case.make({})
    graph = behavior.system.describe()
    edges: dict[tuple[str, str], list[str]] = {}
    for e in graph["transitions"]:
        edges.setdefault((e["src"], e["dst"]), []).append(e["guard"])
    parsed = parse_csv(path, list(graph["modes"]), edges)
    blob = Path(path).read_bytes()
    sha = hashlib.sha256(blob).hexdigest()
    now = time.time()
    records = []
    for i, (label, traj, transitions, derived) in enumerate(parsed):
        b = the_case.make({})
        outcome, reason, metrics, predictions, missing = judge_imported(b, traj, transitions)
        t = traj.get("t")
        params = {**b.params(), "engine": {"backend": backend, "imported": True, "truth_missing": missing},
                  "import": {"file": os.path.basename(str(path)), "sha256": sha, "trial": label,
                             "derived": derived, "channels": traj.names()}}
        records.append(TrialRecord(
            case=case, backend=backend, index=i, seed=_trial_seed(sha, label), outcome=outcome, reason=reason,
            started_at=now, duration_s=float(t[-1] - t[0]), sim_time_s=float(t[-1] - t[0]),
            metrics=metrics, params=params, transitions=transitions, predictions=predictions,
            trajectory=traj))
    from pedictl.execution.campaign import config_hash, git_commit, package_versions

    # The trials' configuration is the case (its defaults) and the label of where they ran;
    # the file (name, content, trial count) is provenance, so two lab files of one case are one
    # report row. Each trial's seed names its file content and label instead: the same file
    # imported twice gives duplicates (counted once), two files distinct trials.
    trial_config = {"case": case, "backend": backend, "imported": True,
                    "behavior_params": behavior.params()}
    trial_hash = config_hash(trial_config)
    config = {"case": case, "imported_from": os.path.basename(str(path)), "sha256": sha,
              "backend": backend, "overrides": {}, "n_trials": len(records),
              "trial_config_hash": trial_hash}
    info = RunInfo(command=command or f"pedictl import {path} --case {case} --backend {backend}",
                   case=case, backend=backend, seed=0, n_trials=len(records), config=config,
                   config_hash=config_hash(config), versions=package_versions(),
                   git_commit=git_commit(), host=socket.gethostname(), started_at=now)
    run_id, ids = store.save_run_atomic(info, records, RunStatus.COMPLETED, time.time(),
                                        trial_config_hash=trial_hash)
    return ImportResult(run_id, ids, records)
