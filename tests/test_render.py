"""``pedictl render``: a real short mount trial (one pybullet trial, ~3 s) drawn off-screen back
from its record: the strip's size and frame count, frames that differ, the knees closing the
five-bar where the recorded toes were, the GIF and PDF outputs, and the one-line errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from pedictl.cli import render as cli_render
from pedictl.analysis import render as R
from pedictl.cli.main import cli
from pedictl.store.writer import Store
from recorded import copy_recorded

# One xdist worker runs the module (pyproject.toml: --dist loadgroup): its module-scoped world once.
pytestmark = pytest.mark.xdist_group("render")

W, H = 160, 120


def _run(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def mount_db(tmp_path_factory: pytest.TempPathFactory) -> str:
    """``pedictl run mount-stool-level --trials 1``'s database (the session's, copied)."""
    return str(copy_recorded(tmp_path_factory, "mount-stool-level", tmp_path_factory.mktemp("render") / "m.db"))


def _tiles(path: Path, n: int, columns: int) -> list[np.ndarray]:
    img = np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)
    out = []
    for k in range(n):
        r, c = divmod(k, columns)
        x, y = c * (W + R.GAP_PX), r * (H + R.CAPTION_PX + R.GAP_PX)
        out.append(img[y:y + H, x:x + W])
    return out


def test_strip_has_a_frame_at_each_transition_and_the_frames_differ(mount_db: str, tmp_path: Path) -> None:
    out = tmp_path / "strip.png"
    before = hashlib.sha256(Path(mount_db).read_bytes()).hexdigest()
    res = _run("render", "1", "-o", str(out), "--size", f"{W}x{H}", "--db", mount_db)
    assert res.exit_code == 0, res.output
    with Store.open(mount_db, create=False) as store:
        d, t = store.get_trial(1), store.get_trajectory(1).get("t")
    # The start, every transition, and the end unless the last transition is the last tick.
    expected = [0.0] + [tr.t_s for tr in d.transitions]
    if abs(expected[-1] - t[-1]) > 5e-4:
        expected.append(float(t[-1]))
    n = len(expected)
    assert n >= 6  # CROUCH, DSG, LIFTOFF, A, a touchdown, DSS, HELD
    assert f"{n} frame(s) of {W}x{H} px" in res.stdout
    img = Image.open(out)
    assert img.size == (n * W + (n - 1) * R.GAP_PX, H + R.CAPTION_PX)  # one row up to 8 frames
    tiles = _tiles(out, n, n)
    for a in range(n):
        assert tiles[a].std() > 10  # not blank
        for b in range(a + 1, n):
            changed = (np.abs(tiles[a] - tiles[b]).sum(axis=2) > 30).sum()
            assert changed > 0.005 * W * H, (a, b, changed)
    # The captions sit in white bands under the frames: dark text pixels in each.
    band = np.asarray(img.convert("L"))[H:, :]
    for k in range(n):
        assert (band[:, k * (W + R.GAP_PX):k * (W + R.GAP_PX) + W] < 100).sum() > 20
    assert hashlib.sha256(Path(mount_db).read_bytes()).hexdigest() == before  # read-only


def test_the_library_captions_time_and_mode(mount_db: str, tmp_path: Path) -> None:
    with Store.open(mount_db, create=False) as store:
        d = store.get_trial(1)
        s = R.render_trial(store, 1, tmp_path / "s.png", size=(W, H), at=[0.0, 0.7], columns=1)
    a_entry = next(tr.t_s for tr in d.transitions if tr.dst == "A")
    assert a_entry < 0.7
    assert s.captions == ["t = 0.000 s   CROUCH", "t = 0.700 s   " + R.mode_at(d, 0.7)]
    assert R.mode_at(d, 0.7) in ("A", "TD_FRONT", "TD_REAR")
    assert s.with_object and s.columns == 1
    assert Image.open(tmp_path / "s.png").size == (W, 2 * (H + R.CAPTION_PX) + R.GAP_PX)


def test_knees_close_the_five_bar_at_the_recorded_toes(mount_db: str) -> None:
    """Posing the replayed world from q.* (knees from the motor mean) puts both lower links'
    tips where the simulator recorded the toe (within 2 mm), in stance and in flight."""
    import pybullet as p

    from robots.minitaur import constants as C

    with Store.open(mount_db, create=False) as store:
        d, traj = store.get_trial(1), store.get_trajectory(1)
    world = R.ReplayWorld(d.params, traj)
    try:
        n = p.getNumJoints(world.robot, physicsClientId=world.cid)
        links = {p.getJointInfo(world.robot, i, physicsClientId=world.cid)[12].decode(): i for i in range(n)}
        worst = 0.0
        for i in np.linspace(0, len(traj) - 1, 12).astype(int):
            world.pose(int(i))
            for leg, ab in zip(C.LEG_NAMES, C.LEG_ABBREV):
                for side in "LR":
                    ls = p.getLinkState(world.robot, links[f"lower_leg_{leg}{side}_link"],
                                        computeForwardKinematics=1, physicsClientId=world.cid)
                    tip, _ = p.multiplyTransforms(ls[4], ls[5], C.TOE_IN_LOWER_LEG, [0, 0, 0, 1])
                    worst = max(worst, abs(tip[0] - traj.get(f"toe_x.{ab}")[i]),
                                abs(tip[2] - traj.get(f"toe_z.{ab}")[i]))
        assert worst < 0.002, worst
    finally:
        world.close()


def test_gif_and_pdf(mount_db: str, tmp_path: Path) -> None:
    gif = tmp_path / "a.gif"
    res = _run("render", "1", "-o", str(gif), "--frames", "5", "--size", f"{W}x{H}", "--db", mount_db)
    assert res.exit_code == 0, res.output
    im = Image.open(gif)
    assert im.format == "GIF" and im.n_frames == 5 and im.size == (W, H + R.CAPTION_PX)
    frames = []
    for k in range(im.n_frames):
        im.seek(k)
        frames.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    assert all(np.abs(frames[k] - frames[k + 1]).sum() > 0 for k in range(4))
    pdf = tmp_path / "s.pdf"
    res = _run("render", "1", "-o", str(pdf), "--at", "0.3,0.6", "--at", "1.0", "--db", mount_db)
    assert res.exit_code == 0, res.output
    assert pdf.read_bytes().startswith(b"%PDF") and "3 frame(s)" in res.stdout


def _one_line_error(res) -> str:
    err = res.stderr.strip().splitlines()
    err = [ln for ln in err if not ln.startswith("pybullet build time")]
    assert len(err) == 1 and err[0].startswith("Error: "), res.stderr
    return err[0]


def test_errors_are_one_line_and_leave_no_file(mount_db: str, tmp_path: Path) -> None:
    out = tmp_path / "x.png"
    cases = [
        (["render", "99", "-o", str(out)], 2, "no trial with id 99"),
        (["render", "1", "-o", str(tmp_path / "x.jpg")], 2, "unsupported output format '.jpg'"),
        (["render", "1", "-o", str(tmp_path / "nope" / "x.png")], 3, "does not exist"),
        (["render", "1", "-o", str(out), "--frames", "3", "--at", "0.1"], 2, "exclude each other"),
        (["render", "1", "-o", str(out), "--at", "99"], 2, "outside the trial"),
        (["render", "1", "-o", str(out), "--at", "soon"], 2, "not a time"),
        (["render", "1", "-o", str(out), "--frames", "0"], 2, "at least 1"),
        (["render", "1", "-o", str(out), "--size", "8x8"], 2, "outside 32..4096"),
        (["render", "1", "-o", "/proc/pedictl-render.png"], 3, "cannot write"),
    ]
    for args, code, text in cases:
        res = _run(*args, "--db", mount_db)
        assert res.exit_code == code, (args, res.output)
        assert text in _one_line_error(res), (args, res.stderr)
    assert not out.exists() and not (tmp_path / "x.jpg").exists()
    assert not list(tmp_path.glob(".x.*"))  # no temporary file left behind


def test_constants_spelled_twice_agree() -> None:
    assert cli_render.FORMATS == R.FORMATS and cli_render.DEFAULT_SIZE == R.DEFAULT_SIZE
