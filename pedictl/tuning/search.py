"""Robust parameter search over a case's declared parameters (``pedictl tune``), on Optuna.

What one search is
------------------
A *study* searches a *space* (``KEY=LO:HI[:log|:int]`` ranges of the case's parameters) with
fixed overrides beside it. Each *candidate* (an Optuna trial) is one ordinary pedictl run of
``seeds`` trials of the case with the candidate's parameters as ``--set`` overrides, recorded
like any other run: its configuration carries ``tune = {study, candidate, phase}``, so
``report``, ``show``, ``plot`` and ``export`` work on it and ``report`` shows each candidate as
its own row (their parameters differ, so do their configuration hashes).

Common random numbers: every candidate's run has the same run seed, so trial ``i`` of every
candidate has the seed ``SeedSequence([seed, i])``: the same placements, frictions and draws.
Candidates differ only in their parameters.

Objective
---------
Per trial a success s in {0, 1} and a margin m in [0, 1) from recorded metrics (how far from
failing: the front hip under its limit, the corner clearance, lift-off inside the basin, the
object's shift below its bound; :data:`MARGIN_TERMS`), recorded with the trial as the metrics
``tune_margin`` and ``tune_objective`` (= s + m). A candidate's score after n trials is

    score = sum s / n + mean m / (K + 1)      (K the trials planned per candidate),

after K trials the success fraction plus a tie-breaker worth less than one trial: one more success always
outranks any margin, and between equal success counts the larger mean margin wins. A harness error counts as a failure with margin 0 (a setting that blows up
the world is a bad setting). The score after each trial is reported to Optuna's pruner, which
may stop a candidate early (its run ends ``completed`` with fewer trials than planned and the
study marks it pruned).

Confirmation
------------
The best candidate is run again on ``confirm`` trials of a different run seed (never used by
the search), and that rate with its 95 % Wilson interval is the result: the search's own score
is biased upwards (the best of many noisy scores).

Storage
-------
Optuna's study lives beside the trial database, never inside it: Optuna's schema has its own
``trials`` and ``alembic_version`` tables. ``trials.db`` -> ``trials.optuna.db`` (SQLite); a
server URL ``postgresql+psycopg://u@h/trials`` -> the database ``trials_optuna`` on the same
server (created by the user). This process is the only writer of both: candidates' trials run
in worker processes that return records, as ``pedictl run --jobs`` does.

Resume: the same study name continues where it stopped. Finished candidates (complete or
pruned) are not run again; a candidate whose process died is marked failed in the study and
enqueued again with the same parameters (its partial trials stay in its abandoned run).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import hashlib
import json
import math
import os
import socket
import sys
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pedictl.execution.validate import MAX_SEED, BadParameterValue, bound_of, check_value

if TYPE_CHECKING:
    import optuna

    from pedictl.execution.campaign import Plan, TrialTask
    from pedictl.records import TrialRecord

SAMPLERS = ("tpe", "cmaes", "random")
PRUNERS = ("median", "halving", "none")
ATTR = "pedictl"  # the study's user attribute holding its identity and settings
MARGIN_CAP = 1.0 - 1e-9  # a margin is < 1: one success outranks any sum of margins / n
DEFAULT_SEEDS = 8
DEFAULT_CONFIRM = 20
HEARTBEAT_S = 30.0  # the writer's sign of life while a candidate's trial runs [s]
CONFIRM_SEED_OFFSET = 1  # default confirmation run seed: the search seed + this


class TuneError(ValueError):
    """A search that cannot run as asked (bad range, unknown key, a study of another case or
    space). One line; the CLI maps it to exit 2. Nothing was recorded."""


# --------------------------------------------------------------------------- the space


@dataclasses.dataclass(frozen=True)
class ParamRange:
    """One searched parameter: ``lo`` < ``hi`` in the parameter's unit; ``log`` samples
    log-uniformly (needs lo > 0); ``integer`` samples whole numbers."""

    key: str
    lo: float
    hi: float
    log: bool = False
    integer: bool = False

    def text(self) -> str:
        tail = ":log" if self.log else (":int" if self.integer else "")
        return f"{self.key}={self.lo:g}:{self.hi:g}{tail}"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def distribution(self) -> Any:
        import optuna

        if self.integer:
            return optuna.distributions.IntDistribution(int(self.lo), int(self.hi), log=self.log)
        return optuna.distributions.FloatDistribution(self.lo, self.hi, log=self.log)


def parse_param(text: str) -> ParamRange:
    """``KEY=LO:HI[:log|:int]`` -> a range (its numbers; checked against the case later)."""
    key, eq, rng = text.partition("=")
    key = key.strip()
    parts = [p.strip() for p in rng.split(":")]
    if not eq or not key or len(parts) not in (2, 3):
        raise TuneError(f"--param {text!r} is not KEY=LO:HI[:log|:int]")
    tail = parts[2].lower() if len(parts) == 3 else ""
    if tail not in ("", "log", "int"):
        raise TuneError(f"--param {text!r}: the scale must be 'log' or 'int', not {parts[2]!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise TuneError(f"--param {text!r}: LO and HI must be numbers") from None
    return ParamRange(key, lo, hi, log=tail == "log", integer=tail == "int")


@dataclasses.dataclass
class SpaceFile:
    """A search space file (TOML): ``[params]`` ranges, ``[sets]`` fixed overrides, and an
    optional ``case`` and ``randomize``."""

    params: list[ParamRange]
    sets: dict[str, str]
    case: str | None = None
    randomize: str | None = None  # a randomization profile, as --randomize PROFILE


def load_space(path: str | os.PathLike[str]) -> SpaceFile:
    """Read a space file::

        case = "mount-cart"               # optional: the case it is written for
        randomize = "lab"                 # optional: as --randomize lab (true: placement)
        [params]
        zd_target_mps = {lo = 1.3, hi = 1.9}
        hold_kp = {lo = 50, hi = 1000, log = true}
        [sets]                            # optional fixed overrides, as --set takes them
        ground_friction = 0.8

    Raises :class:`TuneError` (one line) for a file that cannot be read or is malformed."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TuneError(f"--space {p}: no such file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TuneError(f"--space {p}: cannot read: {exc}") from None
    unknown = sorted(set(data) - {"case", "randomize", "params", "sets"})
    if unknown:
        raise TuneError(f"--space {p}: unknown key(s) {', '.join(unknown)}; "
                        f"valid: case, randomize, params, sets")
    params = []
    table = data.get("params", {})
    if not isinstance(table, dict) or not table:
        raise TuneError(f"--space {p}: needs a [params] table with at least one range")
    for key, spec in table.items():
        if not isinstance(spec, dict) or not {"lo", "hi"} <= set(spec) or set(spec) - {"lo", "hi", "log", "int"}:
            raise TuneError(f"--space {p}: params.{key} must be {{lo = ..., hi = ..., log = bool, int = bool}}")
        try:
            params.append(ParamRange(key, float(spec["lo"]), float(spec["hi"]),
                                     log=bool(spec.get("log", False)), integer=bool(spec.get("int", False))))
        except (TypeError, ValueError):
            raise TuneError(f"--space {p}: params.{key}: lo and hi must be numbers") from None
    sets = data.get("sets", {})
    if not isinstance(sets, dict):
        raise TuneError(f"--space {p}: [sets] must be a table of KEY = VALUE")
    case = data.get("case")
    if case is not None and not isinstance(case, str):
        raise TuneError(f"--space {p}: case must be a string")
    randomize = data.get("randomize")
    if randomize is not None:
        from controllers.behaviors.randomization import UnknownProfile, profile_name

        if not isinstance(randomize, (bool, str)):
            raise TuneError(f"--space {p}: randomize must be a profile name or true")
        try:
            randomize = profile_name(randomize)
        except UnknownProfile as exc:
            raise TuneError(f"--space {p}: randomize: {exc}") from None
        randomize = None if randomize == "none" else randomize
    return SpaceFile(params, {k: _text(v) for k, v in sets.items()}, case, randomize)


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def check_space(case_name: str, space: Sequence[ParamRange], sets: Mapping[str, str]) -> list[ParamRange]:
    """Check every range against the case: the key is one of its numeric parameters (not a
    success criterion, not also fixed by ``sets``), LO < HI, both ends inside the parameter's
    bounds (:func:`pedictl.execution.validate.bound_of`), a log range above 0; an integer parameter is
    searched over integers. Also resolves ``sets`` (criteria keys refused, as ``run --set``).
    Returns the ranges as they will be searched. Raises :class:`TuneError`."""
    from pedictl.execution.catalog import BadOverride, UnknownCase, get_case
    from pedictl.execution.validate import check_params

    try:
        case = get_case(case_name)
    except UnknownCase as exc:
        raise TuneError(str(exc)) from None
    if not space:
        raise TuneError("nothing to search: give --param KEY=LO:HI or --space FILE")
    try:
        params = case.resolve(dict(sets))
        check_params(params, keys=[k for k in sets if k != "object"], declared=case.bounds)
    except (BadOverride, BadParameterValue) as exc:
        raise TuneError(f"--set: {exc}") from None
    out, seen = [], set()
    for r in space:
        if r.key in case.criteria:
            raise TuneError(f"--param {r.key} is part of the success criterion {case.criteria[r.key]!r} of "
                            f"{case.name}; criteria are fixed per behavior version and cannot be tuned")
        if r.key not in case.params:
            raise TuneError(f"--param: {case.name} has no parameter {r.key!r}; parameters: "
                            f"{', '.join(sorted(case.params))}")
        if r.key in seen:
            raise TuneError(f"--param {r.key} is given twice")
        if r.key in sets:
            raise TuneError(f"--param {r.key} is also fixed by --set; give it one or the other")
        seen.add(r.key)
        default = case.params[r.key]
        if isinstance(default, bool) or not (default is None or isinstance(default, (int, float))):
            raise TuneError(f"--param {r.key} is not a numeric parameter (it is {type(default).__name__})")
        if not (math.isfinite(r.lo) and math.isfinite(r.hi)):
            raise TuneError(f"--param {r.text()}: LO and HI must be finite")
        if r.lo >= r.hi:
            raise TuneError(f"--param {r.text()}: LO must be below HI")
        if r.log and r.lo <= 0:
            raise TuneError(f"--param {r.text()}: a log range must lie above 0 (it goes through or below 0)")
        integer = r.integer or (isinstance(default, int) and not isinstance(default, bool))
        if integer and (r.lo != int(r.lo) or r.hi != int(r.hi)):
            raise TuneError(f"--param {r.text()}: an integer range needs whole LO and HI")
        for v in (r.lo, r.hi):
            try:
                check_value(r.key, v, case.bounds)
            except BadParameterValue:
                b = bound_of(r.key, case.bounds)
                raise TuneError(f"--param {r.text()}: the range leaves the parameter's bounds "
                                f"{b.text() if b else 'finite'}") from None
        out.append(dataclasses.replace(r, integer=integer))
    return out


# --------------------------------------------------------------------------- the objective


@dataclasses.dataclass(frozen=True)
class MarginTerm:
    """A margin from one recorded metric (matched by name, or by the name after a segment's
    prefix: ``dismount.front_hip_margin_m``): ``(value - ref) * sign``, squashed into (0, 1)
    by a logistic of width ``scale`` (0.5 at the edge of failing); ``scale`` 0: the metric is
    already a fraction in [0, 1]."""

    metric: str
    ref: float = 0.0
    scale: float = 0.0
    sign: float = 1.0

    def value(self, v: float) -> float:
        if self.scale == 0.0:
            return min(max(v, 0.0), 1.0)
        x = (v - self.ref) * self.sign / self.scale
        return 1.0 / (1.0 + math.exp(-max(min(x, 50.0), -50.0)))


#: The margins the objective breaks ties with, as far as a trial recorded them.
MARGIN_TERMS: tuple[MarginTerm, ...] = (
    MarginTerm("front_hip_margin_m", 0.0, 0.02),        # dismount: the front hip under its limit [m]
    MarginTerm("corner_clearance_m", 0.0, 0.02),        # leap: the least distance to the box's corner [m]
    MarginTerm("liftoff_in_basin"),                     # take-off: lift-off inside the basin (0 / 1)
    MarginTerm("object_shift_max_m", 0.03, 0.01, -1.0),  # the object moved less than its 3 cm bound [m]
    MarginTerm("grasp_contact_frac"),                   # mount: front toes on the object in the grasp
)
GENERIC_MARGIN_SUFFIX = "_margin_m"  # any other recorded "*_margin_m" (positive = clear) [m]
GENERIC_MARGIN_SCALE_M = 0.02


def trial_margin(metrics: Mapping[str, float]) -> float:
    """The trial's margin in [0, 1): the mean of the :data:`MARGIN_TERMS` it recorded (and any
    other ``*_margin_m``); 0 when it recorded none."""
    by_name = {t.metric: t for t in MARGIN_TERMS}
    vals = []
    for name, v in metrics.items():
        if v is None or not math.isfinite(v):
            continue
        base = name.rsplit(".", 1)[-1]
        term = by_name.get(base)
        if term is None and base.endswith(GENERIC_MARGIN_SUFFIX):
            term = MarginTerm(base, 0.0, GENERIC_MARGIN_SCALE_M)
        if term is not None:
            vals.append(term.value(float(v)))
    if not vals:
        return 0.0
    return min(max(sum(vals) / len(vals), 0.0), MARGIN_CAP)


def trial_objective(rec: TrialRecord) -> tuple[float, float]:
    """(success in {0, 1}, margin in [0, 1)) of one trial."""
    from pedictl.records import Outcome

    success = 1.0 if rec.outcome is Outcome.SUCCESS else 0.0
    margin = 0.0 if rec.outcome is Outcome.ERROR else trial_margin(rec.metrics)
    return success, margin


def score(results: Sequence[tuple[float, float]], planned: int | None = None) -> float:
    """A candidate's score from its trials' (success, margin): sum s / n + mean m / (K + 1),
    K the trials planned per candidate (default n). With K fixed, the score after each trial
    is on the same scale at every step (what the pruner compares); after K trials it is the
    success fraction plus a tie-breaker worth less than one trial."""
    if not results:
        return 0.0
    n = len(results)
    k = n if planned is None else max(planned, n)
    return sum(s for s, _ in results) / n + sum(m for _, m in results) / n / (k + 1)


# --------------------------------------------------------------------------- storage


def optuna_storage_url(db: str) -> str:
    """Where the study of the trial database ``db`` lives (module docstring, Storage)."""
    from sqlalchemy.engine import URL, make_url

    try:
        url = URL.create("sqlite", database=os.fspath(db)) if "://" not in str(db) else make_url(str(db))
    except ValueError as exc:
        raise TuneError(f"--db {db!s} is not a database URL ({exc})") from None
    if url.get_backend_name() == "sqlite":
        if not url.database or url.database == ":memory:":
            raise TuneError(f"--db {db!r} is an in-memory database; give a file path or a server URL")
        p = Path(url.database)
        stem = p.name[:-3] if p.name.endswith(".db") else p.name
        return f"sqlite:///{p.with_name(stem + '.optuna.db')}"
    if not url.database:
        raise TuneError(f"--db {db!r} names no database; the study needs DATABASE_optuna beside it")
    return make_url(str(url.set(database=url.database + "_optuna"))).render_as_string(hide_password=False)


def shown_url(url: str) -> str:
    """A storage URL as it may be recorded or printed: without its password."""
    if "://" not in url or "@" not in url:
        return url
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except ValueError:
        return url


def _storage(url: str) -> Any:
    """Optuna's storage at ``url``: an RDB URL, or a plain path for a journal file."""
    import optuna

    if "://" not in url:
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(url))
    if not url.startswith("sqlite"):
        return optuna.storages.RDBStorage(url)
    import sqlalchemy as sa

    storage = optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 30}})

    # WAL and synchronous=NORMAL: a commit survives a killed process (not a power cut) without
    # an fsync each; Optuna commits a few times per trial (13 ms each in the default mode).
    @sa.event.listens_for(storage.engine, "connect")
    def _pragmas(dbapi_conn: Any, _record: Any) -> None:
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode = WAL")
        cur.execute("PRAGMA synchronous = NORMAL")
        cur.close()

    storage.engine.dispose()  # the connection Optuna opened to set up its schema: reopened with them
    return storage


def _check_journal_file(url: str) -> None:
    """A plain path given as --storage is an Optuna journal that new studies are appended to:
    refuse a directory, or a file that is not a journal (notes, a database), which Optuna would
    write into (it reads a first line that is not a journal entry as a torn write)."""
    if "://" in url:
        return
    path = Path(url)
    if path.is_dir():
        raise TuneError(f"--storage {url} is a directory; give a journal file or a database URL")
    try:
        if not path.exists() or path.stat().st_size == 0:
            return
        with open(path, "rb") as fh:
            first = fh.readline(1 << 20)
    except OSError as exc:
        raise TuneError(f"--storage {url}: cannot read: {exc.strerror or exc}") from None
    try:
        entry = json.loads(first)
    except ValueError:
        entry = None
    if not (isinstance(entry, dict) and "op_code" in entry):
        raise TuneError(f"--storage {url} is not an Optuna journal file (its first line is not a journal "
                        f"entry); refusing to write into it")


def _study_exists(url: str, name: str) -> bool:
    """Whether study ``name`` exists, without creating a storage file that does not."""
    path = Path(url[len("sqlite:///"):]) if url.startswith("sqlite:///") else (Path(url) if "://" not in url else None)
    if path is not None and not path.exists():
        return False
    import optuna

    try:
        return name in optuna.study.get_all_study_names(_storage(url))
    except Exception as exc:  # unreachable server, a foreign file
        raise TuneError(f"study storage {url}: {type(exc).__name__}: {exc}") from None


def load_study(db: str, name: str, storage: str | None = None) -> optuna.Study:
    """An existing study of the trial database ``db`` (:class:`TuneError` if there is none)."""
    import optuna

    url = storage or optuna_storage_url(db)
    if not _study_exists(url, name):
        raise TuneError(f"no study {name!r} in {url}")
    return optuna.load_study(study_name=name, storage=_storage(url))


# --------------------------------------------------------------------------- the search


@dataclasses.dataclass
class TuneSpec:
    """What to search. ``None`` fields take the study's value when it exists (resume), else the
    default; a given field that contradicts the study is refused."""

    case: str | None = None
    space: list[ParamRange] = dataclasses.field(default_factory=list)
    sets: dict[str, str] = dataclasses.field(default_factory=dict)
    candidates: int | None = None
    seeds: int | None = None
    seed: int | None = None
    confirm: int | None = None
    confirm_seed: int | None = None
    sampler: str | None = None
    pruner: str | None = None
    backend: str | None = None
    max_time_s: float | None = None
    study: str | None = None

    def identity(self) -> dict[str, Any]:
        """What makes two searches the same study: case, space, fixed overrides, seeds per
        candidate, run seed, backend, time limit."""
        return {"case": self.case, "space": [r.to_dict() for r in self.space], "sets": dict(sorted(self.sets.items())),
                "seeds": self.seeds, "seed": self.seed, "backend": self.backend, "max_time_s": self.max_time_s}


IDENTITY_KEYS = ("case", "space", "sets", "seeds", "seed", "backend", "max_time_s")
SETTING_KEYS = ("candidates", "confirm", "confirm_seed", "sampler", "pruner")


def default_study_name(spec: TuneSpec) -> str:
    h = hashlib.sha256(json.dumps(spec.identity(), sort_keys=True).encode()).hexdigest()[:8]
    return f"{spec.case}-{h}"


def resolve_spec(spec: TuneSpec, db: str, storage: str | None = None) -> tuple[TuneSpec, bool]:
    """Validate ``spec`` completely and fill it from the study when it exists (resume) or from
    the defaults; nothing is written. Returns (the resolved spec, whether the study exists).
    Raises :class:`TuneError`."""
    from pedictl.execution.backends import BACKENDS
    from pedictl.execution.campaign import fresh_seed
    from pedictl.execution.validate import MAX_TIME_S, check_settings

    spec = dataclasses.replace(spec, space=list(spec.space), sets=dict(spec.sets))
    url = storage or optuna_storage_url(db)
    if storage is not None:
        _check_journal_file(storage)
    stored: dict[str, Any] | None = None
    if spec.study is not None:
        if not spec.study.strip() or len(spec.study) > 200:
            raise TuneError("--study: a name of 1 to 200 characters")
        if _study_exists(url, spec.study):
            import optuna

            attrs = optuna.load_study(study_name=spec.study, storage=_storage(url)).user_attrs
            stored = attrs.get(ATTR)
            if stored is None:
                raise TuneError(f"study {spec.study!r} in {url} was not made by pedictl tune")
    elif storage is not None:
        _study_exists(url, "")  # a storage that cannot be read is refused before anything is written
    if stored is not None:
        if spec.case is not None and spec.case != stored["case"]:
            raise TuneError(f"study {spec.study!r} belongs to case {stored['case']}, not {spec.case}")
        space = [ParamRange(**d) for d in stored["space"]]
        if spec.space:
            given = check_space(stored["case"], spec.space, spec.sets or stored["sets"])
            if [r.to_dict() for r in given] != stored["space"]:
                raise TuneError(f"study {spec.study!r} searches another space ("
                                f"{' '.join(r.text() for r in space)}); give a new --study name")
        if spec.sets and dict(sorted(spec.sets.items())) != stored["sets"]:
            raise TuneError(f"study {spec.study!r} has other fixed overrides ("
                            f"{', '.join(f'{k}={v}' for k, v in stored['sets'].items()) or 'none'})")
        for key in ("seeds", "seed", "backend", "max_time_s"):
            if getattr(spec, key) is not None and getattr(spec, key) != stored[key]:
                raise TuneError(f"study {spec.study!r} was run with {key} = {stored[key]!r}, "
                                f"not {getattr(spec, key)!r}; give a new --study name")
        spec.case, spec.space, spec.sets = stored["case"], space, dict(stored["sets"])
        for key in ("seeds", "seed", "backend", "max_time_s"):
            setattr(spec, key, stored[key])
        for key in SETTING_KEYS:
            if getattr(spec, key) is None:
                setattr(spec, key, stored.get(key))
    else:
        if spec.case is None:
            raise TuneError(f"no study {spec.study!r} to resume; give CASE and the ranges to start one"
                            if spec.study else "give CASE (or --study NAME of a study to resume)")
        spec.space = check_space(spec.case, spec.space, spec.sets)
        spec.seeds = DEFAULT_SEEDS if spec.seeds is None else spec.seeds
        spec.seed = fresh_seed() if spec.seed is None else spec.seed
        spec.backend = spec.backend or "pybullet"
        if spec.max_time_s is None:  # the case's own limit, as run takes it
            from pedictl.execution.catalog import default_max_time

            spec.max_time_s = default_max_time([spec.case])
    spec.candidates = 32 if spec.candidates is None else spec.candidates
    spec.confirm = DEFAULT_CONFIRM if spec.confirm is None else spec.confirm
    spec.sampler = spec.sampler or "tpe"
    spec.pruner = spec.pruner or "median"
    if spec.candidates < 1:
        raise TuneError(f"--candidates {spec.candidates}: at least 1 candidate")
    if spec.seeds < 1:
        raise TuneError(f"--seeds {spec.seeds}: at least 1 trial per candidate")
    if spec.confirm < 0:
        raise TuneError(f"--confirm {spec.confirm}: 0 (no confirmation) or more fresh trials")
    if spec.sampler not in SAMPLERS:
        raise TuneError(f"--sampler {spec.sampler!r}; valid: {', '.join(SAMPLERS)}")
    if spec.pruner not in PRUNERS:
        raise TuneError(f"--pruner {spec.pruner!r}; valid: {', '.join(PRUNERS)}")
    if spec.backend not in BACKENDS:
        raise TuneError(f"unknown backend {spec.backend!r}; valid backends: {', '.join(sorted(BACKENDS))}")
    if not 0 <= spec.seed <= MAX_SEED:
        raise TuneError(f"--seed {spec.seed} is outside 0..{MAX_SEED}")
    try:
        check_settings(spec.max_time_s, MAX_TIME_S)
    except BadParameterValue as exc:
        raise TuneError(str(exc).replace("max_time_s", "--max-time")) from None
    if spec.confirm_seed is None:
        spec.confirm_seed = (spec.seed + CONFIRM_SEED_OFFSET) % (MAX_SEED + 1)
    if spec.confirm_seed == spec.seed:
        raise TuneError(f"--confirm-seed {spec.confirm_seed} is the search's seed; the confirmation "
                        f"needs seeds the search never used")
    if not 0 <= spec.confirm_seed <= MAX_SEED:
        raise TuneError(f"--confirm-seed {spec.confirm_seed} is outside 0..{MAX_SEED}")
    if spec.study is None:
        spec.study = default_study_name(spec)
        if _study_exists(url, spec.study):  # the same search asked again: resume it
            return resolve_spec(spec, db, storage)
    return spec, stored is not None


@dataclasses.dataclass
class CandidateResult:
    """One evaluated candidate: the Optuna trial number, its pedictl run, what it scored."""

    number: int
    run_id: int | None
    params: dict[str, Any]
    state: str  # complete | pruned | fail | running | waiting
    score: float | None
    successes: int
    n: int
    trial_ids: list[int] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Confirmation:
    """The best candidate run again on fresh seeds: its rate with a 95 % Wilson interval."""

    candidate: int
    run_id: int
    seed: int
    successes: int
    n: int  # judged trials (errors excluded, as report does)
    errors: int
    rate: float | None
    lower: float
    upper: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class TuneResult:
    spec: TuneSpec
    storage: str
    resumed: bool
    candidates: list[CandidateResult]
    best: CandidateResult | None
    confirmation: Confirmation | None

    def best_sets(self) -> dict[str, str]:
        """The winner as ``--set`` overrides (the fixed ones included)."""
        if self.best is None:
            return {}
        return {**self.spec.sets, **{k: value_text(v) for k, v in self.best.params.items()}}


def value_text(v: Any) -> str:
    """A sampled value as ``--set`` text that parses back to exactly the same number."""
    return str(v) if isinstance(v, int) else repr(float(v))


def set_args(sets: Mapping[str, str]) -> str:
    """``--set K=V ...`` for a shell."""
    import shlex

    return " ".join(f"--set {shlex.quote(f'{k}={v}')}" for k, v in sets.items())


def campaign_cell(case: str, sets: Mapping[str, str], trials: int, backend: str = "pybullet") -> str:
    """The winner as a ``[[cells]]`` entry of a campaign file (TOML)."""
    inner = ", ".join(f"{k} = {json.dumps(v)}" for k, v in sets.items())
    return (f"[[cells]]\ncases = [{json.dumps(case)}]\nsets = [{{ {inner} }}]\n"
            f"backends = [{json.dumps(backend)}]\ntrials = {trials}\n")


def _sampler(name: str, seed: int) -> Any:
    import optuna

    s = seed % 2**32
    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=s, warn_independent_sampling=False)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=s)
    return optuna.samplers.TPESampler(seed=s, constant_liar=True)


def _pruner(name: str, seeds: int) -> Any:
    import optuna

    if name == "none" or seeds < 2:
        return optuna.pruners.NopPruner()
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=max(1, seeds // 4), reduction_factor=2)
    return optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=max(1, seeds // 4))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


@dataclasses.dataclass
class _InFlight:
    trial: Any  # optuna.Trial
    plan: Plan
    run_id: int
    next: int = 0  # index into plan.tasks of the next trial to run
    results: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    trial_ids: list[int] = dataclasses.field(default_factory=list)
    successes: int = 0


class _Serial:
    """An executor that runs each task when it is submitted (one process, no pool)."""

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed back through the future
            if isinstance(exc, KeyboardInterrupt):
                raise
            fut.set_exception(exc)
        return fut

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


def _open_executor(jobs: int, executor: str, scheduler: str | None) -> tuple[Any, Any]:
    """(a concurrent.futures-like executor, a Dask client to close or None)."""
    from pedictl.execution import executors

    if executor == "dask":
        client = executors.open_dask(scheduler)
        return client.get_executor(pure=False, retries=2), client
    if jobs <= 1:
        return _Serial(), None
    return executors.worker_pool(jobs), None


def _close_executor(ex: Any, client: Any) -> None:
    """Stop the executor: queued trials cancelled, running ones finished (a worker killed
    mid-send could leave the pool's manager thread blocked at exit)."""
    try:
        ex.shutdown(wait=True, cancel_futures=True)
    except TypeError:  # an executor without cancel_futures
        ex.shutdown(wait=True)
    finally:
        if client is not None:
            client.close()


def _run_task(task: TrialTask) -> tuple[TrialTask, TrialRecord]:
    from pedictl.execution.campaign import execute_task

    return task, execute_task(task)


def _plan_candidate(spec: TuneSpec, overrides: dict[str, str], n: int, seed: int, phase: str,
                    number: int, storage: str, parallel: bool) -> Plan:
    from pedictl.execution import campaign as camp
    from pedictl.execution.runner import TrialSettings

    try:
        plan = camp.prepare([camp.Cell(spec.case, n, overrides, spec.backend)], seed,
                            settings=TrialSettings(max_time_s=spec.max_time_s),
                            name=f"tune {spec.study} #{number}" + (" confirm" if phase == "confirm" else ""),
                            parallel=parallel)
    except camp.CampaignError as exc:
        raise TuneError(str(exc)) from None
    plan.config["tune"] = {"study": spec.study, "candidate": number, "phase": phase, "storage": shown_url(storage),
                           "space": [r.text() for r in spec.space]}
    return plan


def check_runnable(spec: TuneSpec, parallel: bool = False) -> None:
    """Plan one trial of the fixed overrides as a candidate would be (object files read and
    hashed, the backend built once): :class:`TuneError` if a candidate could not run."""
    _plan_candidate(spec, dict(spec.sets), 1, spec.seed, "search", -1, "", parallel)


@functools.lru_cache(maxsize=1)
def _provenance() -> tuple[dict[str, str], str | None]:
    """(package versions, git commit): the same for every candidate of this process (two
    subprocesses and a metadata scan each, otherwise)."""
    from pedictl.execution import campaign as camp

    return camp.package_versions(), camp.git_commit()


def _begin(store: Any, plan: Plan, command: str) -> int:
    from pedictl.execution import campaign as camp
    from pedictl.records import RunInfo

    versions, commit = _provenance()
    info = RunInfo(command=command, case=plan.planned[0].cell.case, backend=plan.planned[0].cell.backend,
                   seed=plan.seed, n_trials=plan.n_trials, config=plan.config,
                   config_hash=camp.config_hash(plan.config), versions=dict(versions),
                   git_commit=commit, host=socket.gethostname(), started_at=time.time())
    return store.begin_run(info)


def _command(spec: TuneSpec, db: str, number: int) -> str:
    import shlex

    parts = ["pedictl", "tune", spec.case, "--study", spec.study, "--db", db, "--seed", str(spec.seed),
             "--seeds", str(spec.seeds), "--backend", spec.backend, "--max-time", repr(spec.max_time_s)]
    for r in spec.space:
        parts += ["--param", r.text()]
    for k, v in spec.sets.items():
        parts += ["--set", f"{k}={v}"]
    return " ".join(shlex.quote(a) for a in parts) + f"  # candidate {number}"


def _recover_stale(study: Any, store: Any, seeds: int) -> None:
    """Candidates left running by a process that is gone: failed in the study, their parameters
    enqueued again (the partial run stays, abandoned); a live writer is refused. A candidate
    whose run had ended (the process died between ending it and telling Optuna) is told from
    its recorded trials instead: complete after all ``seeds`` trials, else pruned."""
    import optuna

    from pedictl.records import Outcome, RunStatus
    from pedictl.store.reader import RunNotFound

    S = optuna.trial.TrialState
    for t in study.get_trials(deepcopy=False, states=(S.RUNNING,)):
        host, pid = t.user_attrs.get("host"), t.user_attrs.get("pid")
        if host == socket.gethostname() and pid is not None and _pid_alive(int(pid)) and int(pid) != os.getpid():
            raise TuneError(f"study {study.study_name} is being run by pid {pid} on {host}; "
                            f"stop it first, or wait for it to end")
        run = None
        if t.user_attrs.get("run_id") is not None:
            try:
                run = store.get_run(int(t.user_attrs["run_id"]))
            except RunNotFound:
                run = None
        if run is not None and RunStatus(run.status) is RunStatus.COMPLETED and run.n_saved:
            rows = store.list_trials(run_id=run.id, metrics=["tune_margin"])
            results = [(1.0 if r.outcome is Outcome.SUCCESS else 0.0, float(r.metrics.get("tune_margin", 0.0)))
                       for r in sorted(rows, key=lambda r: r.idx)]
            live = optuna.trial.Trial(study, t._trial_id)  # the running trial, to set its attributes
            live.set_user_attr("successes", int(sum(s for s, _ in results)))
            live.set_user_attr("n", len(results))
            live.set_user_attr("trial_ids", [r.id for r in rows])
            if len(results) >= seeds:
                study.tell(t.number, score(results, seeds))
            else:
                study.tell(t.number, state=S.PRUNED)
            continue
        study.tell(t.number, state=S.FAIL)
        study.enqueue_trial(dict(t.params), user_attrs={"rerun_of": t.number}, skip_if_exists=False)


def _finished(study: Any) -> int:
    import optuna

    S = optuna.trial.TrialState
    return len(study.get_trials(deepcopy=False, states=(S.COMPLETE, S.PRUNED)))


def tune(
    store: Any,
    spec: TuneSpec,
    db: str,
    *,
    storage: str | None = None,
    jobs: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    on_candidate: Callable[[CandidateResult, list[CandidateResult]], None] | None = None,
    on_trial: Callable[[int, TrialRecord], None] | None = None,
) -> TuneResult:
    """Run (or resume) the search of ``spec`` on ``store`` (the open trial database at ``db``),
    then confirm its best candidate. ``spec`` should come from :func:`resolve_spec`.

    ``jobs``: candidates evaluated at once (each candidate's trials run one after another, so
    its pruner sees each one). KeyboardInterrupt marks the runs in flight interrupted and their
    candidates failed (enqueued again for a resume), then propagates."""
    from concurrent.futures.process import BrokenProcessPool

    import optuna

    from pedictl.execution import executors
    from pedictl.execution.campaign import close_worker_backends, interrupt_signals, shielded
    from pedictl.records import RunStatus

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    url = storage or optuna_storage_url(db)
    # Reach the cluster before recording anything: an unreachable scheduler leaves no study.
    ex, client = _open_executor(jobs, executor, scheduler)
    try:
        existed = _study_exists(url, spec.study)
        study = optuna.create_study(study_name=spec.study, storage=_storage(url), direction="maximize",
                                    sampler=_sampler(spec.sampler, spec.seed),
                                    pruner=_pruner(spec.pruner, spec.seeds), load_if_exists=True)
        # A resumed study's sampler draws on from where it stopped, not from its first draws
        # again (a fresh seeded sampler would repeat the first random candidates).
        study.sampler = _sampler(spec.sampler, spec.seed + len(study.get_trials(deepcopy=False)))
    except BaseException:
        _close_executor(ex, client)
        raise
    if not existed:
        study.set_user_attr(ATTR, {**spec.identity(), **{k: getattr(spec, k) for k in SETTING_KEYS},
                                   "db": shown_url(db), "created_at": time.time()})
    else:
        attrs = dict(study.user_attrs[ATTR])
        attrs.update({k: getattr(spec, k) for k in SETTING_KEYS})
        study.set_user_attr(ATTR, attrs)
    _recover_stale(study, store, spec.seeds)
    dists = {r.key: r.distribution() for r in spec.space}
    parallel = jobs > 1 or executor != "local"
    restarts = 0
    width = max(1, jobs)
    inflight: dict[cf.Future, _InFlight] = {}  # one trial in flight per candidate
    active: dict[int, _InFlight] = {}  # candidates whose run is open, by trial number
    results: list[CandidateResult] = []
    pruned_state = optuna.trial.TrialState.PRUNED

    def start() -> None:
        trial = study.ask(dists)
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", os.getpid())
        overrides = {**spec.sets, **{k: value_text(v) for k, v in trial.params.items()}}
        # The world prepare() builds for the engine info stays open for the next candidate's
        # plan (workers build their own); it is closed when the search ends.
        plan = _plan_candidate(spec, overrides, spec.seeds, spec.seed, "search", trial.number, url, parallel)
        with shielded():
            run_id = _begin(store, plan, _command(spec, db, trial.number))
            trial.set_user_attr("run_id", run_id)
        c = active[trial.number] = _InFlight(trial, plan, run_id)
        submit(c)

    lost: list[_InFlight] = []  # candidates whose trial a dead worker took with it

    def submit(c: _InFlight) -> None:
        task = c.plan.tasks[c.next]
        c.next += 1
        try:
            inflight[ex.submit(_run_task, task)] = c
        except BrokenProcessPool:
            lost.append(c)

    def finish(c: _InFlight, state: Any) -> None:
        active.pop(c.trial.number, None)
        with shielded():
            store.end_run(c.run_id, RunStatus.COMPLETED, time.time())
            c.trial.set_user_attr("successes", c.successes)
            c.trial.set_user_attr("n", len(c.results))
            c.trial.set_user_attr("trial_ids", c.trial_ids)
            value = score(c.results, spec.seeds)
            if state is pruned_state:
                study.tell(c.trial, state=pruned_state)
            else:
                study.tell(c.trial, value)
        res = CandidateResult(c.trial.number, c.run_id, dict(c.trial.params),
                              "pruned" if state is pruned_state else "complete", value,
                              c.successes, len(c.results), list(c.trial_ids))
        results.append(res)
        if on_candidate:
            on_candidate(res, study_candidates(study))

    def commit(c: _InFlight, task: TrialTask, rec: TrialRecord) -> None:
        s, m = trial_objective(rec)
        rec.metrics["tune_margin"] = m
        rec.metrics["tune_objective"] = s + m
        with shielded():
            tid = store.save_trial(c.run_id, rec, cell=task.cell, config_hash=task.config_hash)
        c.results.append((s, m))
        c.successes += int(s)
        c.trial_ids.append(tid)
        c.trial.report(score(c.results, spec.seeds), step=len(c.results) - 1)
        if on_trial:
            on_trial(tid, rec)

    try:
        with interrupt_signals():
            while True:
                while len(active) < width and _finished(study) + len(active) < spec.candidates:
                    start()
                if not inflight and not lost:
                    break
                done, _ = cf.wait(list(inflight), timeout=HEARTBEAT_S, return_when=cf.FIRST_COMPLETED)
                if not done:  # long trials: tell the store the writer is alive
                    for c in active.values():
                        store.heartbeat(c.run_id)
                for fut in done:
                    c = inflight.pop(fut)
                    if isinstance(fut.exception(), BrokenProcessPool):
                        lost.append(c)  # its worker died: the trial runs again in a new pool
                        continue
                    task, rec = fut.result()
                    commit(c, task, rec)
                    if c.next >= len(c.plan.tasks):
                        finish(c, optuna.trial.TrialState.COMPLETE)
                    elif c.trial.should_prune():
                        finish(c, pruned_state)
                    else:
                        submit(c)
                if lost:
                    restarts += 1
                    if restarts > executors.MAX_POOL_RESTARTS:
                        raise executors.ExecutorError(f"worker processes died {restarts} times; "
                                                      f"resume the study to retry")
                    retry = lost + list(inflight.values())  # the rest of a broken pool fails too
                    lost.clear()
                    inflight.clear()
                    ex.shutdown(wait=False, cancel_futures=True)
                    ex, client = _open_executor(jobs, executor, scheduler)
                    for c in retry:
                        c.next -= 1
                        submit(c)
    except BaseException as exc:
        status = RunStatus.INTERRUPTED if isinstance(exc, KeyboardInterrupt) else RunStatus.FAILED
        with interrupt_signals(), shielded():
            for c in list(active.values()):
                try:
                    store.end_run(c.run_id, status, time.time())
                    study.tell(c.trial, state=optuna.trial.TrialState.FAIL)
                    study.enqueue_trial(dict(c.trial.params), user_attrs={"rerun_of": c.trial.number})
                except Exception:
                    pass  # the run shows abandoned; a resume re-runs the candidate
        raise
    finally:
        _close_executor(ex, client)
        close_worker_backends()

    best = best_candidate(study)
    confirmation = None
    if best is not None and spec.confirm > 0:
        confirmation = confirm(store, study, spec, db, best, url, jobs=jobs, executor=executor,
                               scheduler=scheduler, on_trial=on_trial)
    return TuneResult(spec, shown_url(url), existed, study_candidates(study), best, confirmation)


def study_candidates(study: Any) -> list[CandidateResult]:
    """Every candidate of the study, in order (the states as Optuna records them)."""
    out = []
    for t in study.get_trials(deepcopy=False):
        a = t.user_attrs
        out.append(CandidateResult(t.number, a.get("run_id"), dict(t.params), t.state.name.lower(),
                                   t.value, int(a.get("successes", 0)), int(a.get("n", 0)),
                                   list(a.get("trial_ids", []))))
    return out


def best_candidate(study: Any) -> CandidateResult | None:
    """The complete candidate with the highest score (pruned ones never win), or None."""
    done = [c for c in study_candidates(study) if c.state == "complete" and c.score is not None]
    if not done:
        return None
    return max(done, key=lambda c: (c.score, -c.number))


def confirm(store: Any, study: Any, spec: TuneSpec, db: str, best: CandidateResult, storage: str, *,
            jobs: int = 1, executor: str = "local", scheduler: str | None = None,
            on_trial: Callable[[int, TrialRecord], None] | None = None) -> Confirmation:
    """Run ``best`` on ``spec.confirm`` trials of the confirmation seed (one ordinary run, in
    parallel with ``jobs``) and record the rate in the study. A confirmation already recorded
    for the same candidate, seed and size is returned as it is."""
    from pedictl.execution import campaign as camp
    from pedictl.records import Outcome
    from pedictl.analysis.report import wilson_interval

    done = study.user_attrs.get("confirmation")
    if done and done["candidate"] == best.number and done["seed"] == spec.confirm_seed \
            and done["n"] + done["errors"] == spec.confirm:
        return Confirmation(**done)
    overrides = {**spec.sets, **{k: value_text(v) for k, v in best.params.items()}}
    parallel = jobs > 1 or executor != "local"
    plan = _plan_candidate(spec, overrides, spec.confirm, spec.confirm_seed, "confirm", best.number,
                           storage, parallel)
    cmd = _command(spec, db, best.number).replace("  # candidate", "  # confirmation of candidate")

    def trial_done(rec: TrialRecord, tid: int) -> None:
        if on_trial:
            on_trial(tid, rec)

    res = camp.execute(store, plan, command=cmd, on_trial=trial_done, jobs=jobs, executor=executor,
                       scheduler=scheduler)
    k = sum(r.outcome is Outcome.SUCCESS for r in res.trials)
    errors = sum(r.outcome is Outcome.ERROR for r in res.trials)
    n = len(res.trials) - errors
    lo, hi = wilson_interval(k, n)
    c = Confirmation(best.number, res.run_id, spec.confirm_seed, k, n, errors, k / n if n else None, lo, hi)
    study.set_user_attr("confirmation", c.to_dict())
    return c


# --------------------------------------------------------------------------- reading a study


@dataclasses.dataclass
class StudyReport:
    """What ``tune --show`` prints: the study's settings, candidates, best, confirmation and
    Optuna's parameter importances (None when they cannot be computed yet)."""

    name: str
    storage: str
    settings: dict[str, Any]
    candidates: list[CandidateResult]
    best: CandidateResult | None
    confirmation: Confirmation | None
    importances: dict[str, float] | None


def show(db: str, name: str, storage: str | None = None) -> StudyReport:
    """Read study ``name`` of the trial database ``db`` (nothing is written)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = load_study(db, name, storage)
    imp = None
    complete = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))]
    if len(complete) >= 2 and len({t.value for t in complete}) > 1:
        try:
            # PED-ANOVA: Optuna's own evaluator that needs no scikit-learn (fANOVA does).
            imp = dict(optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()))
        except (RuntimeError, ValueError, ImportError):
            imp = None
    conf = study.user_attrs.get("confirmation")
    return StudyReport(name, shown_url(storage or optuna_storage_url(db)), dict(study.user_attrs.get(ATTR, {})),
                       study_candidates(study), best_candidate(study),
                       Confirmation(**conf) if conf else None, imp)


def figure(rep: StudyReport, path: str | os.PathLike[str], top: int = 3) -> Path:
    """History (each candidate's score, the best so far) and slices (score against each of the
    ``top`` most important parameters) of a study, written to ``path`` (format by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [c for c in rep.candidates if c.score is not None and c.state == "complete"]
    keys = [r["key"] for r in rep.settings.get("space", [])]
    if rep.importances:
        keys = sorted(keys, key=lambda k: -rep.importances.get(k, 0.0))
    keys = keys[:top]
    fig, axes = plt.subplots(1, 1 + len(keys), figsize=(4.2 * (1 + len(keys)), 3.6), squeeze=False)
    ax = axes[0][0]
    xs = [c.number for c in done]
    ys = [c.score for c in done]
    ax.plot(xs, ys, "o", ms=4, color="tab:blue", label="candidate")
    pruned = [c for c in rep.candidates if c.state == "pruned"]
    if pruned:
        ax.plot([c.number for c in pruned], [-0.02] * len(pruned), "x", color="tab:gray", label="pruned")
    best, run = [], -math.inf
    for y in ys:
        run = max(run, y)
        best.append(run)
    ax.step(xs, best, where="post", color="tab:red", label="best so far")
    ax.set_xlabel("candidate")
    ax.set_ylabel("score = success fraction + margin / (K + 1)")
    ax.set_title(f"study {rep.name}")
    ax.legend(fontsize=7)
    for a, key in zip(axes[0][1:], keys):
        a.scatter([c.params[key] for c in done if key in c.params],
                  [c.score for c in done if key in c.params], s=12, c=[c.number for c in done if key in c.params],
                  cmap="viridis")
        if rep.best is not None and key in rep.best.params:
            a.axvline(rep.best.params[key], color="tab:red", lw=1)
        space = {r["key"]: r for r in rep.settings.get("space", [])}
        if space.get(key, {}).get("log"):
            a.set_xscale("log")
        imp = f" (importance {rep.importances[key]:.2f})" if rep.importances and key in rep.importances else ""
        a.set_xlabel(key + imp)
        a.set_ylabel("score")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
