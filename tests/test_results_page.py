"""``pedictl report --format html -o DIR``: the results page of a small database (one real
hop-level trial on pybullet, ~2 s, and three fake-backend trials without the channels a figure
needs), checked as files and in a real headless browser: it loads, every image decodes, nothing
is logged as an error and nothing but the page's own files is fetched.

The browser test is skipped when Chromium is not installed, unless PEDICTL_TEST_BROWSER_REQUIRED=1
(as .ci/run sets): then a missing browser fails it."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

import browser
from factories import make_run_info, make_trial_record
from pedictl.cli.main import cli
from pedictl.records import Outcome, RunStatus
from pedictl.store.writer import Store
from recorded import copy_recorded

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("results_page")


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> str:
    # ``pedictl run hop-level --trials 1 --seed 3``'s database (the session's, copied), and fake trials.
    path = str(copy_recorded(tmp_path_factory, "hop-level-seed-3", tmp_path_factory.mktemp("page") / "t.db"))
    with Store.open(path) as store:
        rid = store.begin_run(make_run_info("push", "fake", seed=11, n_trials=3))
        for i, oc in enumerate([Outcome.SUCCESS, Outcome.FAILURE, Outcome.SUCCESS]):
            store.save_trial(rid, make_trial_record("push", "fake", index=i, outcome=oc))
        store.end_run(rid, RunStatus.COMPLETED, 1_700_000_100.0)
    return path


@pytest.fixture(scope="module")
def page(db: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("html") / "results"
    res = _run("report", "--db", db, "--format", "html", "-o", str(out))
    assert res.exit_code == 0, res.output
    return out


def test_the_page_holds_the_table_the_figure_and_the_strips(page: Path, db: str) -> None:
    text = (page / "index.html").read_text(encoding="utf-8")
    srcs = re.findall(r'<img src="([^"]+)"', text)
    # hop-level: Fig. 6 and a strip; push (fake trajectories): neither, said in words.
    assert sorted(srcs) == ["fig-6-hop.png", "snapshots-hop-level.png"]
    assert sorted(p.name for p in page.iterdir()) == sorted(srcs + ["index.html"])
    for s in srcs:
        assert (page / s).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Not drawn: no trial of push has the channels" in text
    assert "Not drawn: trial" in text and "has no recorded" in text
    md = _run("report", "--db", db, "--format", "md").stdout
    # The same rate rows as the md document, cell for cell.
    for line in md.splitlines():
        if line.startswith("| hop-level |") or line.startswith("| push |"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert "".join(f"<td>{c}</td>" for c in cells) in text.replace("&#x27;", "'")
    assert "run 2 (seed 11)" in text and "pedictl run push --trials 3 --seed 11" in text
    assert not re.search(r'(src|href)="(https?:)?//', text)  # nothing from the network


def test_the_page_renders_in_a_headless_browser(page: Path) -> None:
    chromium = browser.find_chromium()
    required = os.environ.get(browser.REQUIRED_ENV) == "1"
    if chromium is None:
        if required:
            pytest.fail(f"{browser.REQUIRED_ENV}=1 but no chromium on PATH (apt-get install chromium)")
        pytest.skip("no chromium on PATH")
    if not required:
        pytest.importorskip("websocket")
    seen = browser.check_page(page / "index.html", chromium)
    assert seen.title == "pedictl results"
    assert len(seen.images) == 2
    for img in seen.images:
        assert img["decoded"] and img["naturalWidth"] > 0 and img["naturalHeight"] > 0, img
    assert seen.errors == []
    assert all(r.startswith(("file://", "data:")) for r in seen.resources), seen.resources


def test_the_browser_check_sees_a_broken_image(tmp_path: Path) -> None:
    """The check can fail: a page naming a missing image is reported (not decoded, an error)."""
    chromium = browser.find_chromium()
    if chromium is None:
        pytest.skip("no chromium on PATH")  # the test above enforces the browser in CI
    pytest.importorskip("websocket")
    (tmp_path / "index.html").write_text('<!DOCTYPE html><html><head><title>x</title>'
                                         '<link rel="icon" href="data:,"></head>'
                                         '<body><img src="missing.png"></body></html>')
    seen = browser.check_page(tmp_path / "index.html", chromium)
    assert seen.images[0]["decoded"] is False and seen.images[0]["naturalWidth"] == 0
    assert any("missing.png" in e for e in seen.errors), seen.errors
