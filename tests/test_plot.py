"""Fig. 6 plot: library (figure contents, files) and the ``plot`` command, on fake trials
written through the store's API (no physics)."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from factories import DT_S, make_run_info  # noqa: E402
from pedictl.cli.plot import plot_command  # noqa: E402
from pedictl.analysis.plot import (  # noqa: E402
    NoTrialsForCase,
    build_figure,
    load_cases,
    plot_case,
)
from pedictl.records import (  # noqa: E402
    Channel,
    Outcome,
    RunStatus,
    Trajectory,
    TransitionRecord,
    TrialRecord,
)
from pedictl.store.writer import Store  # noqa: E402

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("plot")

T_SETTLE = 0.4  # CROUCH -> DSG [s]
HOP_PARAMS = {"behavior": "hop", "eps_phi_rad": 0.05, "eps_x_mps": 0.1, "eps_z_mps": 0.1}


def hop_like(case: str, index: int, phi_t: float, stance_s: float, *, guard: str = "G_DSG_A",
             outcome: Outcome = Outcome.SUCCESS, with_trajectory: bool = True,
             mode: str = "DSG", params: dict[str, Any] | None = None) -> TrialRecord:
    """A take-off: still crouch, DSG ramps phi/xd/zd to the targets in ``stance_s``, then a
    ballistic flight; transitions settled -> ``mode`` and ``guard`` ``mode`` -> A."""
    n = 1000
    t = np.arange(n) * DT_S
    t_exit = T_SETTLE + stance_s
    ramp = np.clip((t - T_SETTLE) / stance_s, 0.0, 1.0)
    fly = np.clip(t - t_exit, 0.0, None)
    phi = phi_t * ramp
    xd = 0.65 * ramp
    zd = 1.45 * ramp - 9.81 * fly
    code = np.where(t < T_SETTLE, 0, np.where(t < t_exit, 1, 2)).astype(np.int8)
    traj = Trajectory([Channel("t", "s", t), Channel("phi", "rad", phi),
                       Channel("xd", "m/s", xd), Channel("zd", "m/s", zd),
                       Channel("mode", "", code)])
    p = params if params is not None else {**HOP_PARAMS, "xd_target_mps": 0.65,
                                           "zd_target_mps": 1.5, "phi_target_rad": phi_t}
    return TrialRecord(
        case=case, backend="pybullet", index=index, seed=index, outcome=outcome,
        reason="" if outcome is Outcome.SUCCESS else "guard (5) not reached",
        started_at=1.7e9 + index, duration_s=1.0, sim_time_s=n * DT_S,
        metrics={}, params=p,
        transitions=[
            TransitionRecord(T_SETTLE, "CROUCH", mode, "settled", {}),
            TransitionRecord(t_exit, mode, "A", guard, {}),
            TransitionRecord(t_exit + 0.25, "A", "LAND", "touchdown", {}),
        ],
        predictions=[], trajectory=traj if with_trajectory else None,
    )


def save_run(store: Store, case: str, records: list[TrialRecord]) -> tuple[int, list[int]]:
    rid = store.begin_run(make_run_info(case, n_trials=len(records)))
    ids = [store.save_trial(rid, r) for r in records]
    store.end_run(rid, RunStatus.COMPLETED, 1.7e9 + 100)
    return rid, ids


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = tmp_path_factory.mktemp("plot") / "trials.db"
    with Store.open(path) as store:
        level_run, level_ids = save_run(store, "hop-level", [
            hop_like("hop-level", 0, 0.0, 0.090),
            hop_like("hop-level", 1, 0.0, 0.092),
            hop_like("hop-level", 2, 0.0, 0.095, guard="stroke_end", outcome=Outcome.FAILURE),
            hop_like("hop-level", 3, 0.0, 0.09, with_trajectory=False),
        ])
        pitch_run, pitch_ids = save_run(store, "hop-pitch", [
            hop_like("hop-pitch", i, 0.2, 0.1) for i in range(3)])
        # A later behavior: its own take-off mode name and basin keys, nested in params.
        leap_params = {"takeoff_mode": "DSS", "basin_keys": {
            "phi": ["dss.phi_rad", "dss.eps_phi"], "xd": ["dss.xd", "dss.eps_x"],
            "zd": ["dss.zd", "dss.eps_z"]},
            "dss": {"phi_rad": 0.3, "eps_phi": 0.04, "xd": 0.65, "eps_x": 0.08,
                    "zd": 1.5, "eps_z": 0.12}}
        save_run(store, "leap-box", [
            hop_like("leap-box", i, 0.3, 0.08, guard="G_DSS_A2", mode="DSS",
                     params=leap_params) for i in range(2)])
    return {"path": path, "level_run": level_run, "pitch_run": pitch_run,
            "level_ids": level_ids, "pitch_ids": pitch_ids}


def gids(artists: Any, prefix: str) -> list[str]:
    return [a.get_gid() for a in artists if (a.get_gid() or "").startswith(prefix)]


# --------------------------------------------------------------------------- library


def test_figure_contents(db: dict[str, Any]) -> None:
    with Store.open(db["path"], create=False) as store:
        cases = load_cases(store, ["hop-level", "hop-pitch"])
    level, pitch = cases
    assert [len(c.traces) for c in cases] == [3, 3]
    assert [(s.trial_id, s.reason) for s in level.skipped] == [(db["level_ids"][3],
                                                                 "no trajectory")]
    assert level.successes == 2 and pitch.successes == 3
    assert level.basin == {"phi": (0.0, 0.05), "xd": (0.65, 0.1), "zd": (1.5, 0.1)}
    assert pitch.basin["phi"] == (0.2, 0.05)
    # Time from the DSG entry: the exits are the stance durations.
    assert level.exit_span() == pytest.approx((0.090, 0.095))
    assert [tr.basin_exit for tr in level.traces] == [True, True, False]

    fig = build_figure(cases, window_s=(-0.05, 0.35))
    axes = fig.get_axes()
    assert len(axes) == 3
    assert [ax.get_ylabel() for ax in axes] == ["pitch φ [rad]", "ẋ [m/s]", "ż [m/s]"]
    assert axes[2].get_xlabel() == "time since DSG entry [s]"
    assert all(ax.get_xlim() == pytest.approx((-0.05, 0.35)) for ax in axes)
    assert "hop-level" in fig.get_suptitle() and "hop-pitch" in fig.get_suptitle()
    for ax, ch in zip(axes, ["phi", "xd", "zd"]):
        # one line per drawn trial per axis, the trials overlaid from the mode entry
        traces = gids(ax.lines, "trace:")
        assert sorted(traces) == sorted(
            [f"trace:hop-level:{i}" for i in db["level_ids"][:3]]
            + [f"trace:hop-pitch:{i}" for i in db["pitch_ids"]])
        for line in ax.lines:
            if (line.get_gid() or "").startswith("trace:"):
                x = np.asarray(line.get_xdata())
                assert x[0] == pytest.approx(-0.05) and x[-1] == pytest.approx(0.35)
        # one basin band per case, at target +- eps
        for ct in cases:
            (band,) = [p for p in ax.patches if p.get_gid() == f"basin:{ct.case}"]
            tg, eps = ct.basin[ch]
            y0, y1 = band.get_bbox().y0, band.get_bbox().y1
            assert (y0, y1) == pytest.approx((tg - eps, tg + eps))
        # one cyan termination band per case spanning its exits
        (term,) = [p for p in ax.patches if p.get_gid() == "termination:hop-level"]
        assert term.get_facecolor()[:3] == pytest.approx(matplotlib.colors.to_rgb("cyan"))
        assert term.get_bbox().x0 == pytest.approx(0.090)
        assert term.get_bbox().x1 == pytest.approx(0.095)
        assert len(gids(ax.patches, "termination:hop-pitch")) == 1
        # a dot on each trace at its exit
        assert len(gids(ax.lines, "exit:")) == 6
    dot = next(ln for ln in axes[1].lines if ln.get_gid() == f"exit:hop-pitch:{db['pitch_ids'][0]}")
    assert dot.get_xdata()[0] == pytest.approx(0.1)
    assert dot.get_ydata()[0] == pytest.approx(0.65)
    legend = fig.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    assert any("hop-level" in t and "3 trials, 2 successes, 1 skipped" in t for t in texts)
    assert any("hop-pitch" in t and "φ* = 0.2" in t and "3 successes" in t for t in texts)
    assert any("termination" in t for t in texts)
    assert "DSG exit on another guard (stroke_end)" in texts


def test_png_written(db: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "fig6.png"
    with Store.open(db["path"], create=False) as store:
        summary = plot_case(store, ["hop-level", "hop-pitch"], out)
    assert summary.cases == ["hop-level", "hop-pitch"]
    assert (summary.trials_drawn, summary.trials_skipped) == (6, 1)
    assert summary.path == out
    img = mpimg.imread(out)
    assert img.ndim == 3 and img.shape[0] > 600 and img.shape[1] > 600
    rgb = img[..., :3].reshape(-1, 3)
    assert rgb.std() > 0.05  # not blank
    # the cyan band and the case colours are present
    assert np.any(np.all(np.abs(rgb - [0.65, 1.0, 1.0]) < 0.15, axis=1))
    # Distinct colours: each 8-bit RGB triple packed into one integer (np.unique over rows,
    # axis=0, counts the same but sorts the image's pixels as records, seconds slower).
    rgb8 = (rgb * 255).astype(np.uint8).astype(np.uint32)
    assert len(np.unique((rgb8[:, 0] << 16) | (rgb8[:, 1] << 8) | rgb8[:, 2])) > 50


@pytest.mark.parametrize("suffix, magic", [(".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_vector_formats(db: dict[str, Any], tmp_path: Path, suffix: str, magic: bytes) -> None:
    out = tmp_path / f"fig6{suffix}"
    with Store.open(db["path"], create=False) as store:
        plot_case(store, "hop-pitch", out)
    assert out.read_bytes().startswith(magic)


def test_other_takeoff_mode_from_params(db: dict[str, Any]) -> None:
    with Store.open(db["path"], create=False) as store:
        (leap,) = load_cases(store, "leap-box")
    assert leap.takeoff_mode == "DSS"
    assert leap.basin == {"phi": (0.3, 0.04), "xd": (0.65, 0.08), "zd": (1.5, 0.12)}
    assert leap.exit_span() == pytest.approx((0.08, 0.08))
    assert all(tr.basin_exit for tr in leap.traces)  # G_DSS_A2 is a guard set of DSS
    fig = build_figure([leap])
    assert fig.get_axes()[2].get_xlabel() == "time since DSS entry [s]"
    # coinciding exits still give a visible band
    (term,) = [p for p in fig.get_axes()[0].patches if p.get_gid() == "termination:leap-box"]
    assert term.get_bbox().width > 0.001


def test_run_filter_and_errors(db: dict[str, Any], tmp_path: Path) -> None:
    with Store.open(db["path"], create=False) as store:
        (ct,) = load_cases(store, "hop-pitch", run_id=db["pitch_run"])
        assert len(ct.traces) == 3
        with pytest.raises(NoTrialsForCase) as e:
            load_cases(store, ["hop-pitch", "hop-level"], run_id=db["pitch_run"])
        assert str(e.value) == (f"no trials of case 'hop-level' in run {db['pitch_run']}; "
                                f"cases present in run {db['pitch_run']}: hop-pitch")
        with pytest.raises(ValueError, match="window"):
            load_cases(store, "hop-pitch", window_s=(0.3, 0.1))
        with pytest.raises(ValueError, match="unsupported output format"):
            plot_case(store, "hop-pitch", tmp_path / "fig.jpg")
        with pytest.raises(FileNotFoundError):
            plot_case(store, "hop-pitch", tmp_path / "missing" / "fig.png")
    assert not (tmp_path / "fig.jpg").exists()


# --------------------------------------------------------------------------- CLI


def invoke(*args: str) -> Any:
    return CliRunner().invoke(plot_command, list(args), catch_exceptions=False)


def one_line_error(result: Any) -> str:
    err = result.stderr.strip()
    assert err.startswith("Error: ") and "\n" not in err, result.stderr
    assert "Traceback" not in result.output
    return err


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_cli_success_read_only(db: dict[str, Any], tmp_path: Path) -> None:
    before = _digest(db["path"])
    out = tmp_path / "fig6.png"
    r = invoke("hop-level", "hop-pitch", "-o", str(out), "--db", str(db["path"]),
               "--window", "-0.02", "0.2")
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == (f"wrote {out}: hop-level, hop-pitch; 6 trial(s) drawn, "
                                "1 skipped")
    assert f"skipped trial {db['level_ids'][3]} (hop-level): no trajectory" in r.stderr
    assert mpimg.imread(out).shape[2] in (3, 4)
    assert _digest(db["path"]) == before
    assert not Path(str(db["path"]) + "-wal").exists()


def test_cli_run_option(db: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "fig6.svg"
    r = invoke("hop-level", "--run", str(db["level_run"]), "-o", str(out), "--db",
               str(db["path"]))
    assert r.exit_code == 0 and out.exists()
    r = invoke("hop-level", "--run", "999", "-o", str(out), "--db", str(db["path"]))
    assert r.exit_code == 2
    assert "no run with id 999" in one_line_error(r)


def test_cli_unknown_case(db: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "fig6.png"
    r = invoke("hop-level", "hop-nope", "-o", str(out), "--db", str(db["path"]))
    assert r.exit_code == 2
    err = one_line_error(r)
    assert "'hop-nope'" in err and "hop-level, hop-pitch, leap-box" in err
    assert not out.exists()


def test_cli_missing_output_dir(db: dict[str, Any], tmp_path: Path) -> None:
    r = invoke("hop-level", "-o", str(tmp_path / "nope" / "fig6.png"), "--db", str(db["path"]))
    assert r.exit_code == 3  # an output that cannot be written, as for every -o
    assert "cannot write" in one_line_error(r) and "does not exist" in one_line_error(r)


def test_cli_bad_suffix_window_and_db(db: dict[str, Any], tmp_path: Path) -> None:
    r = invoke("hop-level", "-o", str(tmp_path / "fig6.gif"), "--db", str(db["path"]))
    assert r.exit_code == 2 and ".gif" in one_line_error(r)
    r = invoke("hop-level", "-o", str(tmp_path / "f.png"), "--db", str(db["path"]),
               "--window", "0.3", "0.1")
    assert r.exit_code == 2 and "T0 < T1" in one_line_error(r)
    missing = tmp_path / "missing.db"
    r = invoke("hop-level", "-o", str(tmp_path / "f.png"), "--db", str(missing))
    assert r.exit_code == 3 and not missing.exists()
    one_line_error(r)


def test_cli_needs_a_case(tmp_path: Path) -> None:
    r = invoke("-o", str(tmp_path / "f.png"))
    assert r.exit_code == 2

