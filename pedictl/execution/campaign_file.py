"""Campaign files: a whole experiment in one TOML file, run with ``pedictl run --campaign FILE``.

A campaign is a list of cells; each ``[[cells]]`` table is a matrix that expands, in file
order, to every combination of its cases x override sets x backends, each with ``trials``
trials::

    name = "paper"                 # optional; default: the file's stem
    description = "..."            # optional
    seed = 2024                    # optional; default: a fresh seed, recorded with the run
    max_time_s = 6.0               # optional per-trial simulated-time limit [s]
    trials = 5                     # optional default for every cell
    paired = true                  # optional: trial j of every cell draws the same seed (default false)

    [[cells]]
    cases = ["mount-stool-level", "mount-stool-pitch", "mount-cart"]   # or case = "..."
    trials = 5
    sets = [{}, {ground_friction = 0.8}]   # or set = {...}; values as TOML numbers/strings
    backends = ["pybullet"]                # or backend = "..."; default pybullet

The whole campaign is one run; each trial records its cell. Everything is validated before
the run starts (cases, parameters and their ranges, objects, backends) and a bad file is
refused with one line naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from pathlib import Path
from typing import Any

from pedictl.execution.campaign import Cell
from pedictl.execution.validate import MAX_TIME_S

TOP_KEYS = {"name", "description", "seed", "max_time_s", "trials", "cells", "paired"}
CELL_KEYS = {"case", "cases", "trials", "set", "sets", "backend", "backends", "note"}
MAX_CELL_TRIALS = 100_000


class CampaignFileError(ValueError):
    """A campaign file that cannot be read or is malformed; one line naming file and key."""


@dataclasses.dataclass
class CampaignSpec:
    """A campaign file, parsed: its cells (expanded), name, and optional seed and limit."""

    name: str
    description: str
    cells: list[Cell]
    seed: int | None
    max_time_s: float
    source: Path
    #: Whether the file gives ``max_time_s`` (else the limit is the default, and a run takes its
    #: cases' own: :func:`pedictl.execution.catalog.default_max_time`).
    max_time_given: bool = True
    #: Trial j of every cell draws the same seed (:func:`pedictl.execution.campaign.prepare`).
    paired: bool = False

    @property
    def n_trials(self) -> int:
        return sum(c.n_trials for c in self.cells)


def _text(v: Any) -> str:
    """A TOML value as the text ``--set`` would take (Case.resolve parses it by type)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _as_list(table: dict[str, Any], one: str, many: str, where: str, default: list[Any]) -> list[Any]:
    if one in table and many in table:
        raise CampaignFileError(f"{where}: give {one} or {many}, not both")
    if one in table:
        return [table[one]]
    if many in table:
        v = table[many]
        if not isinstance(v, list) or not v:
            raise CampaignFileError(f"{where}: {many} must be a non-empty list")
        return v
    return default


def load_campaign(path: str | Path, default_max_time_s: float = 6.0) -> CampaignSpec:
    """Parse and expand a campaign file. Raises :class:`CampaignFileError` (one line).

    Checks the file's shape here; cases, parameter values and backends are checked by
    :func:`pedictl.execution.campaign.prepare` before anything runs."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CampaignFileError(f"{p}: no such campaign file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignFileError(f"{p}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignFileError(f"{p}: TOML syntax error: {' '.join(str(exc).split())}") from None
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise CampaignFileError(f"{p}: unknown key {unknown[0]} (allowed: {', '.join(sorted(TOP_KEYS))})")
    name = raw.get("name", p.stem)
    if not isinstance(name, str) or not name.strip():
        raise CampaignFileError(f"{p}: name must be a non-empty string")
    seed = raw.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63):
        raise CampaignFileError(f"{p}: seed = {seed!r} must be an integer in 0..2^63-1")
    max_time = raw.get("max_time_s", default_max_time_s)
    if (isinstance(max_time, bool) or not isinstance(max_time, (int, float)) or not math.isfinite(max_time)
            or not 0.0 < max_time <= MAX_TIME_S):
        raise CampaignFileError(f"{p}: max_time_s = {max_time!r} must be a number of seconds "
                                f"in (0, {MAX_TIME_S:g}]")
    default_trials = raw.get("trials", 5)
    if isinstance(default_trials, bool) or not isinstance(default_trials, int) or not 1 <= default_trials <= MAX_CELL_TRIALS:
        # Checked here, where it is written: not blamed on the first cell that inherits it.
        raise CampaignFileError(f"{p}: trials = {default_trials!r} must be an integer in 1..{MAX_CELL_TRIALS}")
    tables = raw.get("cells")
    if not isinstance(tables, list) or not tables:
        raise CampaignFileError(f"{p}: no [[cells]]: a campaign needs at least one")

    cells: list[Cell] = []
    seen: dict[tuple[str, tuple[tuple[str, str], ...], str], str] = {}
    for k, t in enumerate(tables):
        where = f"{p}: cells[{k}]"
        if not isinstance(t, dict):
            raise CampaignFileError(f"{where} must be a table")
        bad = sorted(set(t) - CELL_KEYS)
        if bad:
            raise CampaignFileError(f"{where}: unknown key {bad[0]} (allowed: {', '.join(sorted(CELL_KEYS))})")
        cases = _as_list(t, "case", "cases", where, [])
        if not cases:
            raise CampaignFileError(f"{where}: missing case or cases")
        if not all(isinstance(c, str) for c in cases):
            raise CampaignFileError(f"{where}: cases must be strings (catalog names)")
        sets = _as_list(t, "set", "sets", where, [{}])
        if not all(isinstance(s, dict) for s in sets):
            raise CampaignFileError(f"{where}: each set must be a table of KEY = VALUE")
        for s in sets:
            for key, v in s.items():
                if isinstance(v, (dict, list)):
                    raise CampaignFileError(f"{where}: set.{key} must be a number, bool or string")
        backends = _as_list(t, "backend", "backends", where, ["pybullet"])
        if not all(isinstance(b, str) for b in backends):
            raise CampaignFileError(f"{where}: backends must be strings")
        n = t.get("trials", default_trials)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_CELL_TRIALS:
            raise CampaignFileError(f"{where}: trials = {n!r} must be an integer in 1..{MAX_CELL_TRIALS}")
        for case, s, backend in itertools.product(cases, sets, backends):
            overrides = {str(key): _text(v) for key, v in s.items()}
            ident = (case, tuple(sorted(overrides.items())), backend)
            if ident in seen:
                raise CampaignFileError(f"{where}: {case} with {overrides or 'no overrides'} on "
                                        f"{backend} is already {seen[ident]}")
            seen[ident] = f"in cells[{k}]"
            cells.append(Cell(case, n, overrides, backend))
    paired = raw.get("paired", False)
    if not isinstance(paired, bool):
        raise CampaignFileError(f"{p}: paired = {paired!r} must be true or false")
    if paired and len({c.n_trials for c in cells}) > 1:
        raise CampaignFileError(f"{p}: paired = true needs the same number of trials in every cell "
                                f"(they have {', '.join(str(n) for n in sorted({c.n_trials for c in cells}))})")
    return CampaignSpec(name.strip(), str(raw.get("description", "")), cells, seed,
                        float(max_time), p, "max_time_s" in raw, paired)
