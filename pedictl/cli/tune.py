"""``pedictl tune``: search a case's parameters with Optuna, every trial recorded; confirm the
winner on fresh seeds. ``pedictl tune --show STUDY``: a study's history, best and importances.

The command validates everything (ranges against the case's bounds, the study's identity)
before it opens the trial database or the study's storage, calls :func:`pedictl.tuning.search.tune`
and formats what comes back. Exit codes as ``run``: 0 done, 2 bad input (nothing recorded),
3 harness or database error, 130 interrupted (finished trials and candidates are kept).
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

import click

from pedictl.cli.common import DEFAULT_DB, BadInput, FiniteFloat, HarnessError, stderr_console, store_errors
from pedictl.execution.validate import MAX_SEED, MAX_TIME_S

if TYPE_CHECKING:
    from pedictl.tuning.search import CandidateResult, StudyReport, TuneResult

EXIT_INTERRUPTED = 130
TOP = 8  # rows of the best-candidates table


def _given(ctx: click.Context, name: str) -> bool:
    from click.core import ParameterSource

    return ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)


def _table(cands: list[CandidateResult], keys: list[str], title: str) -> Any:
    from rich.table import Table

    t = Table(title=title, title_justify="left")
    for col in ("#", "state", "score", "succ/n", "run"):
        t.add_column(col, justify="right")
    for k in keys:
        t.add_column(k, justify="right")
    for c in cands:
        t.add_row(str(c.number), c.state, "-" if c.score is None else f"{c.score:.3f}", f"{c.successes}/{c.n}",
                  "-" if c.run_id is None else str(c.run_id),
                  *[f"{c.params[k]:.4g}" if k in c.params else "-" for k in keys])
    return t


def _best(cands: list[CandidateResult], n: int = TOP) -> list[CandidateResult]:
    scored = [c for c in cands if c.score is not None and c.state in ("complete", "pruned")]
    return sorted(scored, key=lambda c: (c.state != "complete", -(c.score or 0.0), c.number))[:n]


@click.command("tune")
@click.argument("case", required=False, metavar="[CASE]")
@click.option("--param", "params", multiple=True, metavar="KEY=LO:HI[:log|:int]",
              help="A parameter range to search (repeatable); :log samples log-uniformly, :int whole numbers.")
@click.option("--space", "space_file", type=click.Path(dir_okay=False), default=None, metavar="FILE",
              help="A TOML space file: [params] ranges, [sets] fixed overrides (see docs/tuning.md).")
@click.option("--candidates", type=int, default=None, help="Candidates to evaluate in the study (default 32).")
@click.option("--seeds", type=int, default=None,
              help="Trials per candidate, on the same seeds for every candidate (default 8).")
@click.option("--confirm", "confirm_n", type=int, default=None,
              help="Fresh trials for the best candidate's confirmation (default 20; 0: none).")
@click.option("--confirm-seed", type=click.IntRange(0, MAX_SEED), default=None,
              help="Run seed of the confirmation (default: the search seed + 1).")
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=None,
              help="Run seed of every candidate (common random numbers) and of the sampler. Default: fresh.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="A fixed override (repeatable).")
@click.option("--object-file", type=click.Path(dir_okay=False), default=None, help="As run --object-file.")
@click.option("--randomize", "randomize", is_flag=False, flag_value="placement", default=None, metavar="[PROFILE]",
              help="Per-trial draws: a randomization profile, as run --randomize (alone: placement).")
@click.option("--sampler", type=click.Choice(["tpe", "cmaes", "random"]), default=None,
              help="Optuna's sampler (default tpe).")
@click.option("--pruner", type=click.Choice(["median", "halving", "none"]), default=None,
              help="Early stopping of a candidate over its seeds (default median).")
@click.option("--study", default=None, metavar="NAME", help="Study name: a new one, or one to resume.")
@click.option("--db", default=DEFAULT_DB, show_default=True, metavar="PATH|URL", help="The trial database.")
@click.option("--storage", default=None, metavar="URL",
              help="Optuna storage URL (default: beside --db, e.g. trials.optuna.db).")
@click.option("--backend", default=None, help="Where trials run (default pybullet).")
@click.option("--max-time", "max_time_s", type=FiniteFloat(0.1, MAX_TIME_S), default=None,
              help="Per-trial limit of simulated time [s] (default: the case's, as run; 6 s, a rearrangement's 30 s).")
@click.option("--jobs", "-j", type=click.IntRange(min=1, max=256), default=1, show_default=True,
              help="Candidates evaluated at once, in worker processes.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT", help="The Dask scheduler of --executor dask.")
@click.option("--show", "show_study", default=None, metavar="STUDY",
              help="Instead: print study STUDY (history, best, importances) and write its figure.")
@click.option("--figure", "figure_path", type=click.Path(dir_okay=False), default=None,
              help="With --show: the figure's file (default STUDY.png).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@click.pass_context
def tune_command(ctx: click.Context, case: str | None, params: tuple[str, ...], space_file: str | None,
                 candidates: int | None, seeds: int | None, confirm_n: int | None, confirm_seed: int | None,
                 seed: int | None, overrides: tuple[str, ...], object_file: str | None, randomize: str | None,
                 sampler: str | None, pruner: str | None, study: str | None, db: str, storage: str | None,
                 backend: str | None, max_time_s: float | None, jobs: int, executor: str, scheduler: str | None,
                 show_study: str | None, figure_path: str | None, as_json: bool) -> None:
    """Search CASE's parameters for the highest success rate; confirm the best on fresh seeds.

    Each candidate is one ordinary run of --seeds trials (report, show, plot and export read
    it); all candidates share the same trial seeds. Resume a study with --study NAME."""
    from pedictl.tuning import search as lib

    for flag, value in (("--backend", backend), ("--storage", storage), ("--space", space_file),
                        ("--study", study), ("--object-file", object_file), ("--show", show_study)):
        if value is not None and not value.strip():
            raise BadInput(f"{flag} '': empty (leave the option out for its default)")
    if show_study is not None:
        others = [n for n in ctx.params if n not in ("db", "storage", "figure_path", "as_json", "show_study")
                  and (_given(ctx, n) or (n == "case" and case))]
        if others:
            raise click.UsageError("--show STUDY reads a study; give only --db, --storage, --figure, --json")
        _show(db, show_study, storage, figure_path, as_json)
        return
    if figure_path is not None:
        raise click.UsageError("--figure goes with --show STUDY")
    if executor == "dask" and not scheduler:
        raise click.BadParameter("--executor dask needs --scheduler tcp://HOST:PORT", param_hint="'--scheduler'")
    if scheduler is not None and executor != "dask":
        raise click.UsageError("--scheduler goes with --executor dask (candidates run on this machine otherwise)")
    err = stderr_console()
    try:
        spec = _spec(ctx, lib, case, params, space_file, candidates, seeds, confirm_n, confirm_seed, seed,
                     overrides, object_file, randomize, sampler, pruner, study, backend, max_time_s)
        with store_errors():
            from pedictl.store.writer import check_location, is_in_memory

            if is_in_memory(db):
                raise BadInput(f"--db {db!r} is an in-memory database: every trial would be lost")
            check_location(db)
        spec, resumed = lib.resolve_spec(spec, db, storage)
        # The case's parameters are checked by a dry plan of one candidate (objects, backend).
        lib.check_runnable(spec, parallel=jobs > 1 or executor != "local")
    except lib.TuneError as exc:
        raise BadInput(str(exc)) from None
    from pedictl.store.writer import Store, StoreError

    with store_errors():
        store = Store.open(db, create=True)
    keys = [r.key for r in spec.space]
    verb = "resuming" if resumed else "starting"
    err.print(f"{verb} study {spec.study}: {spec.case}, {spec.candidates} candidates x {spec.seeds} seeds "
              f"(seed {spec.seed}), {spec.sampler}; confirm on {spec.confirm} trials of seed {spec.confirm_seed}",
              markup=False)
    live = None
    if err.is_terminal and not as_json:
        from rich.live import Live

        live = Live(console=err, refresh_per_second=2, transient=False)
        live.start()

    def on_candidate(c: CandidateResult, every: list[CandidateResult]) -> None:
        line = (f"candidate {c.number}: {c.state}, score {c.score:.3f} ({c.successes}/{c.n}); run {c.run_id}; "
                + ", ".join(f"{k}={c.params[k]:.4g}" for k in keys))
        if live is not None:
            live.console.print(line, markup=False)
            live.update(_table(_best(every), keys, f"best candidates of {spec.study}"))
        elif not as_json:
            err.print(line, markup=False)

    try:
        result = lib.tune(store, spec, db, storage=storage, jobs=jobs, executor=executor, scheduler=scheduler,
                          on_candidate=on_candidate)
    except KeyboardInterrupt:
        if live is not None:
            live.stop()
        err.print(f"interrupted: finished candidates are kept; resume with pedictl tune --study {spec.study} "
                  f"--db {db}", markup=False)
        store.close()
        sys.exit(EXIT_INTERRUPTED)
    except lib.TuneError as exc:
        store.close()
        raise BadInput(str(exc)) from None
    except StoreError as exc:
        store.close()
        raise HarnessError(str(exc)) from exc
    except click.ClickException:
        store.close()
        raise
    except Exception as exc:
        store.close()
        raise HarnessError(f"{type(exc).__name__}: {exc}") from exc
    finally:
        if live is not None:
            live.stop()
    store.close()
    _print_result(result, keys, as_json, err)


def _spec(ctx: click.Context, lib: Any, case: str | None, params: tuple[str, ...], space_file: str | None,
          candidates: int | None, seeds: int | None, confirm_n: int | None, confirm_seed: int | None,
          seed: int | None, overrides: tuple[str, ...], object_file: str | None, randomize: str | None,
          sampler: str | None, pruner: str | None, study: str | None, backend: str | None,
          max_time_s: float | None) -> Any:
    space = [lib.parse_param(p) for p in params]
    sets: dict[str, str] = {}
    if space_file:
        sf = lib.load_space(space_file)
        if params:
            raise lib.TuneError("give the ranges with --param or with --space FILE, not both")
        if sf.case and case and sf.case != case:
            raise lib.TuneError(f"--space {space_file} is written for {sf.case}, not {case}")
        case = case or sf.case
        space, sets = sf.params, dict(sf.sets)
        randomize = randomize or sf.randomize
    for item in overrides:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise lib.TuneError(f"--set {item!r} is not KEY=VALUE")
        sets[key.strip()] = value.strip()
    if case is not None:
        from pedictl.execution.catalog import UnknownCase, get_case

        try:
            the_case = get_case(case)
        except UnknownCase as exc:
            raise lib.TuneError(str(exc)) from None
        for flag, key, value in (("--object-file", "object", object_file),
                                 ("--randomize", "randomize", randomize)):
            if value is None:
                continue
            if key not in the_case.params:
                raise lib.TuneError(f"{case} takes no {flag}")
            sets[key] = value
        if randomize is not None:
            from pedictl.execution.catalog import BadOverride

            try:  # a bad profile name, or one the case cannot draw
                sets["randomize"] = the_case.resolve({"randomize": randomize})["randomize"]
            except BadOverride as exc:
                raise lib.TuneError(str(exc)) from None
    elif object_file or randomize:
        sets.update({"object": object_file} if object_file else {})
        sets.update({"randomize": randomize} if randomize else {})
    return lib.TuneSpec(case=case, space=space, sets=sets, candidates=candidates, seeds=seeds, seed=seed,
                        confirm=confirm_n, confirm_seed=confirm_seed, sampler=sampler, pruner=pruner,
                        backend=backend, max_time_s=max_time_s, study=study)


def _print_result(result: TuneResult, keys: list[str], as_json: bool, err: Any) -> None:
    from pedictl.tuning import search as lib

    spec = result.spec
    sets = result.best_sets()
    conf = result.confirmation
    if as_json:
        import json

        click.echo(json.dumps({
            "study": spec.study, "case": spec.case, "storage": result.storage, "resumed": result.resumed,
            "candidates": [c.__dict__ for c in result.candidates],
            "best": None if result.best is None else result.best.__dict__, "sets": sets,
            "confirmation": None if conf is None else conf.to_dict(),
        }, indent=2, default=str))
        return
    from rich.console import Console

    out = Console(highlight=False)
    out.print(_table(_best(result.candidates), keys, f"best candidates of {spec.study}"))
    if result.best is None:
        err.print("no candidate completed; nothing to confirm", markup=False)
        return
    b = result.best
    out.print(f"best: candidate {b.number} (run {b.run_id}), search score {b.score:.3f} "
              f"({b.successes}/{b.n} on the search seeds; biased upwards, not the result)", markup=False)
    if conf is not None:
        rate = "-" if conf.rate is None else f"{conf.rate:.2f}"
        out.print(f"confirmed: {conf.successes}/{conf.n} = {rate}, 95 % Wilson [{conf.lower:.2f}, {conf.upper:.2f}] "
                  f"on fresh seeds (run {conf.run_id}, seed {conf.seed}"
                  + (f", {conf.errors} errors excluded" if conf.errors else "") + ")", markup=False)
    out.print(f"as --set: {lib.set_args(sets)}", markup=False, soft_wrap=True)
    out.print("as a campaign cell:", markup=False)
    out.print(lib.campaign_cell(spec.case, sets, max(spec.confirm, 1), spec.backend), markup=False, soft_wrap=True)


def _show(db: str, name: str, storage: str | None, figure_path: str | None, as_json: bool) -> None:
    from pedictl.tuning import search as lib

    try:
        rep: StudyReport = lib.show(db, name, storage)
    except lib.TuneError as exc:
        raise BadInput(str(exc)) from None
    path = figure_path or "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) + ".png"
    try:
        lib.figure(rep, path)
    except OSError as exc:
        raise HarnessError(f"cannot write the figure {path}: {exc.strerror or exc}") from None
    keys = [r["key"] for r in rep.settings.get("space", [])]
    if as_json:
        import json

        click.echo(json.dumps({"study": rep.name, "storage": rep.storage, "settings": rep.settings,
                               "candidates": [c.__dict__ for c in rep.candidates],
                               "best": None if rep.best is None else rep.best.__dict__,
                               "confirmation": None if rep.confirmation is None else rep.confirmation.to_dict(),
                               "importances": rep.importances, "figure": path}, indent=2, default=str))
        return
    from rich.console import Console

    out = Console(highlight=False)
    s = rep.settings
    out.print(f"study {rep.name} in {rep.storage}: {s.get('case')}, {s.get('seeds')} seeds per candidate "
              f"(seed {s.get('seed')}), sampler {s.get('sampler')}, pruner {s.get('pruner')}", markup=False)
    out.print(_table(rep.candidates, keys, "history"))
    if rep.best is not None:
        out.print(f"best: candidate {rep.best.number} (run {rep.best.run_id}), score {rep.best.score:.3f} "
                  f"({rep.best.successes}/{rep.best.n}); " + lib.set_args(
                      {k: lib.value_text(v) for k, v in rep.best.params.items()}), markup=False, soft_wrap=True)
    if rep.confirmation is not None:
        c = rep.confirmation
        out.print(f"confirmed: candidate {c.candidate}, {c.successes}/{c.n}, 95 % Wilson "
                  f"[{c.lower:.2f}, {c.upper:.2f}] (run {c.run_id}, seed {c.seed})", markup=False)
    if rep.importances:
        out.print("parameter importances (Optuna's PED-ANOVA): " + ", ".join(
            f"{k} {v:.2f}" for k, v in rep.importances.items()), markup=False)
    else:
        out.print("parameter importances: not enough complete candidates yet", markup=False)
    out.print(f"figure: {path}", markup=False)
