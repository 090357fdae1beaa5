"""Export of stored trials to MCAP (https://mcap.dev), for Foxglove, PlotJuggler and friends.

Layout of one trial (topic prefix ``P``, empty for a single trial per file):

- ``P/body``, ``P/joints``, ``P/toes``, ``P/object``, ``P/qp``, ``P/mode`` (and ``P/other``
  for behavior extras): one JSON message per control tick each, log time = the trial's time
  ``t`` [ns]. A channel name's dots nest (``q.front_leftL`` -> ``{"q": {"front_leftL": ..}}``)
  so that viewers' message paths read ``/joints.q.front_leftL``. Every message carries ``t``
  [s] and ``tick`` (the row index). NaN (e.g. the COM on a real robot) is written as null.
- ``P/transitions``: one message per mode switch (src, dst, guard, the controller's state).
- ``P/predictions``: one message per reset-map prediction (predicted, actual, error).
- Schemas are JSON Schema (encoding ``jsonschema``); each property's description is its unit.
- Metadata records ``P/run`` and ``P/trial``: the run's provenance (command, config hash, git
  commit, versions, host, ...) and the trial's (id, seed, outcome, reason, metrics, params);
  MCAP metadata values are strings, nested values are JSON text.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from pedictl.records import Trajectory
from pedictl.store.writer import NoTrajectory, Store, TrialDetail

GROUPS = ("body", "joints", "toes", "object", "qp", "mode", "other")
_BODY = {"x", "y", "z", "phi", "roll", "yaw", "xd", "yd", "zd", "phid", "roll_rate", "yaw_rate"}


def channel_group(name: str) -> str:
    """The topic group of a recorded channel (see :func:`pedictl.execution.recorder.base_channels`)."""
    if name in _BODY or name.startswith(("com_", "est.")):
        return "body"
    if name.startswith(("q.", "qd.", "tau.", "tau_cmd.")):
        return "joints"
    if name.startswith("toe_") or name == "ground_contact_links":
        return "toes"
    if name.startswith("obj_") or name == "object_contact_links":
        return "object"
    if name.startswith(("cmd_", "f_", "qp_")):
        return "qp"
    if name in ("mode", "tick_compute"):
        return "mode"
    return "other"


def _json_type(dtype: np.dtype) -> Any:
    if dtype.kind == "b":
        return "boolean"
    if dtype.kind in "iu":
        return "integer"
    return ["number", "null"]


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in flat.items():
        head, _, tail = key.partition(".")
        if tail:
            out.setdefault(head, {})[tail] = v
        else:
            out[key] = v
    return out


def _schema(title: str, columns: Sequence[tuple[str, str, np.dtype]]) -> dict[str, Any]:
    props: dict[str, Any] = {"t": {"type": "number", "description": "s"},
                             "tick": {"type": "integer", "description": "row index"}}
    for name, unit, dtype in columns:
        head, _, tail = name.partition(".")
        leaf = {"type": _json_type(dtype), "description": unit}
        if tail:
            props.setdefault(head, {"type": "object", "properties": {}})["properties"][tail] = leaf
        else:
            props[name] = leaf
    return {"title": title, "type": "object", "properties": props}


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _dumps(obj: Any) -> bytes:
    return json.dumps(_clean(obj), separators=(",", ":"), allow_nan=False).encode()


def _jsontext(obj: Any) -> str:
    return json.dumps(_clean(obj), sort_keys=True, allow_nan=False, default=str)


def provenance(d: TrialDetail) -> tuple[dict[str, str], dict[str, str]]:
    """(run, trial) metadata records as MCAP wants them: str -> str."""
    r = d.run
    run = {} if r is None else {
        "id": str(r.id), "command": r.command, "case": r.case, "backend": r.backend,
        "seed": str(r.seed), "n_trials": str(r.n_trials), "config_hash": r.config_hash,
        "config": _jsontext(r.config), "versions": _jsontext(r.versions),
        "git_commit": r.git_commit or "", "host": r.host, "started_at": repr(r.started_at),
        "ended_at": "" if r.ended_at is None else repr(r.ended_at), "status": r.status.value,
    }
    trial = {
        "id": str(d.id), "run_id": str(d.run_id), "case": d.case, "backend": d.backend,
        "idx": str(d.idx), "seed": str(d.seed), "outcome": d.outcome.value, "reason": d.reason,
        "started_at": repr(d.started_at), "duration_s": repr(d.duration_s),
        "sim_time_s": repr(d.sim_time_s), "n_ticks": str(d.n_ticks),
        "metrics": _jsontext(d.metrics), "params": _jsontext(d.params),
    }
    return run, trial


def write_trial(writer: Any, detail: TrialDetail, traj: Trajectory, prefix: str = "") -> int:
    """Add one trial's topics, messages and metadata to an open ``mcap.writer.Writer``;
    returns the number of messages written."""
    names = traj.names()
    t = np.asarray(traj.get("t"), dtype=float) if "t" in names else np.arange(len(traj)) * 1e-3
    log_ns = np.round(t * 1e9).astype(np.int64)
    groups: dict[str, list[tuple[str, str, np.ndarray]]] = {}
    for c in traj.channels:
        if c.name != "t":
            groups.setdefault(channel_group(c.name), []).append((c.name, c.unit, np.asarray(c.data)))
    n_msgs = 0
    for g in GROUPS:
        cols = groups.get(g)
        if not cols:
            continue
        sid = writer.register_schema(
            name=f"pedictl.{g}", encoding="jsonschema",
            data=_dumps(_schema(f"pedictl {g}", [(n, u, d.dtype) for n, u, d in cols])))
        cid = writer.register_channel(topic=f"{prefix}/{g}", message_encoding="json", schema_id=sid)
        lists = [(n, d.tolist()) for n, _, d in cols]  # python scalars: json-serialisable
        tl = t.tolist()
        for i in range(len(traj)):
            msg = _nest({n: v[i] for n, v in lists})
            msg["t"], msg["tick"] = tl[i], i
            ns = int(log_ns[i])
            writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=i, data=_dumps(msg))
            n_msgs += 1
    tr_schema = {"title": "pedictl transition", "type": "object", "properties": {
        "t": {"type": "number", "description": "s"}, "src": {"type": "string"},
        "dst": {"type": "string"}, "guard": {"type": "string"},
        "state": {"type": "object", "description": "the controller's state at the crossing (SI)"}}}
    sid = writer.register_schema(name="pedictl.transition", encoding="jsonschema", data=_dumps(tr_schema))
    cid = writer.register_channel(topic=f"{prefix}/transitions", message_encoding="json", schema_id=sid)
    for i, tr in enumerate(detail.transitions):
        ns = int(round(tr.t_s * 1e9))
        writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=i, data=_dumps(
            {"t": tr.t_s, "src": tr.src, "dst": tr.dst, "guard": tr.guard, "state": tr.state}))
        n_msgs += 1
    pr_schema = {"title": "pedictl prediction", "type": "object", "properties": {
        "t": {"type": "number", "description": "s"}, "name": {"type": "string"},
        "quantity": {"type": "string"}, "unit": {"type": "string"},
        "predicted": {"type": ["number", "null"]}, "actual": {"type": ["number", "null"]},
        "error": {"type": ["number", "null"], "description": "actual - predicted"}}}
    sid = writer.register_schema(name="pedictl.prediction", encoding="jsonschema", data=_dumps(pr_schema))
    cid = writer.register_channel(topic=f"{prefix}/predictions", message_encoding="json", schema_id=sid)
    for i, p in enumerate(detail.predictions):
        ns = int(round(p.t_s * 1e9))
        err = None if p.actual is None else p.actual - p.predicted
        writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, sequence=i, data=_dumps(
            {"t": p.t_s, "name": p.name, "quantity": p.quantity, "unit": p.unit,
             "predicted": p.predicted, "actual": p.actual, "error": err}))
        n_msgs += 1
    run, trial = provenance(detail)
    writer.add_metadata(name=f"{prefix}/run" if prefix else "run", data=run)
    writer.add_metadata(name=f"{prefix}/trial" if prefix else "trial", data=trial)
    return n_msgs


def export_mcap(store: Store, trial_ids: Iterable[int], out: str | os.PathLike | IO[bytes],
                prefix_topics: bool | None = None) -> int:
    """Write the trials to ONE MCAP file ``out`` (a path or a binary stream); returns the
    number of messages. Topics get the prefix ``/trial_<id>`` when several trials share the
    file (``prefix_topics`` None) or when asked. Everything is read before the file is opened,
    so a bad id leaves no file behind."""
    from mcap.writer import Writer

    ids = list(trial_ids)
    loaded = [(store.get_trial(i), store.get_trajectory(i)) for i in ids]
    prefix = len(ids) > 1 if prefix_topics is None else prefix_topics
    own = not hasattr(out, "write")
    # The writer seeks (tell()) as it closes chunks: a pipe cannot, so streams get a buffer.
    f: Any = open(out, "wb") if own else io.BytesIO()
    try:
        w = Writer(f)
        w.start(profile="", library="pedictl")
        n = sum(write_trial(w, d, tr, f"/trial_{d.id}" if prefix else "") for d, tr in loaded)
        w.finish()
    except BaseException:
        if own:
            f.close()
            Path(out).unlink(missing_ok=True)  # type: ignore[arg-type]
        raise
    if own:
        f.close()
    else:
        out.write(f.getvalue())  # type: ignore[union-attr]
    return n


def check_trials(store: Store, trial_ids: Iterable[int]) -> None:
    """Raise the store's TrialNotFound / NoTrajectory for the first id that cannot be exported
    (reads no trajectory)."""
    for tid in trial_ids:
        if not store.get_trial(tid).channels:
            raise NoTrajectory(f"trial {tid} was saved without a trajectory")


def export_mcap_per_trial(store: Store, trial_ids: Iterable[int], directory: str | os.PathLike) -> list[Path]:
    """One MCAP file per trial, ``DIR/trial_<id>.mcap`` (no topic prefix); returns the paths.
    Every id is checked first (:func:`check_trials`), so a bad one writes no file."""
    d = Path(directory)
    ids = list(trial_ids)
    check_trials(store, ids)
    paths = []
    for tid in ids:
        p = d / f"trial_{tid}.mcap"
        export_mcap(store, [tid], p, prefix_topics=False)
        paths.append(p)
    return paths


def read_mcap(path: str | os.PathLike) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    """Read an MCAP file written here back: ({topic: [message dicts]}, {metadata name: record})."""
    from mcap.reader import make_reader

    topics: dict[str, list[dict[str, Any]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
        f.seek(0)
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    return topics, meta
