"""Snapshots of a stored trial (the paper's Figs. 7, 9, 11), drawn off-screen from its record.

Nothing is simulated again. The trial's recorded states are put back into a fresh pybullet world
(``p.DIRECT``, no display) one chosen tick at a time and drawn by pybullet's TinyRenderer
(``getCameraImage``, software, no GPU or window):

* the robot: base pose from the recorded ``x y z`` [m] and ``roll phi yaw`` [rad] (pitch phi is
  nose-up positive, pybullet's rotation about +y nose-down; y, roll, yaw are 0 where a log
  lacks them), the 8 motors from ``q.*`` [rad]
  (pedictl's sign convention, times each motor's direction), and each leg's two knees set so
  that the five-bar closes at that motor mean (:func:`robots.minitaur.kinematics.knee_angle`, as
  the pybullet backend sets them at reset). The URDF is the one the trial ran on (untilted or
  stock, from ``params.engine.urdf``).
* the object: rebuilt from the spec recorded in the trial's params (``params.object``, or a task
  behavior's), posed from ``obj_x obj_y obj_z`` [m] and ``obj_yaw`` [rad] (the object frame's
  origin; the recording has no object roll or pitch). Where a hardware trial's object pose is
  missing (NaN) the object is left out of that frame.

The camera looks at the robot from its right side (from -y: x to the right, z up) and stays
fixed over the trial, framed on everything the trial's robot and object covered, so frames
compare.

Outputs, by the file's suffix: ``.png`` or ``.pdf`` a strip of frames (one row of up to
:data:`ONE_ROW_MAX` frames, else rows of about 6; ``columns`` sets it),
each captioned with its time [s] and mode; ``.gif`` an animation (matplotlib's PillowWriter),
played back in real time. By default the strip has a frame at the trial's start, at every mode
transition and at the end; a GIF a frame every :data:`GIF_PERIOD_S` (at most
:data:`MAX_FRAMES`, spaced wider for a long trial). ``frames=N`` asks for N
frames evenly spaced over the trial, ``at=[t, ...]`` for frames at those times [s].
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pedictl.records import Trajectory
from pedictl.store.writer import Store, TrialDetail

FORMATS = ("png", "pdf", "gif")
DEFAULT_SIZE = (320, 240)  # one frame, width x height [px]
MIN_SIZE, MAX_SIZE = 32, 4096  # per frame side [px]
MAX_FRAMES = 400
GIF_PERIOD_S = 0.05  # default GIF frame spacing [s of trial time]
CAPTION_PX = 24  # caption band under each frame [px]
GAP_PX = 4  # white gap between frames [px]
ONE_ROW_MAX = 8  # a strip of up to this many frames is one row
ROW_TARGET = 6  # longer strips wrap into rows of about this many
DPI = 100

_MOTORS = ("front_leftL", "front_leftR", "back_leftL", "back_leftR",
           "front_rightL", "front_rightR", "back_rightL", "back_rightR")
BODY_CHANNELS = ("t", "x", "z", "phi")
OPTIONAL_BODY_CHANNELS = ("y", "roll", "yaw")  # 0 where not recorded (a sagittal mocap log)
MOTOR_CHANNELS = tuple(f"q.{m}" for m in _MOTORS)
OBJECT_CHANNELS = ("obj_x", "obj_y", "obj_z", "obj_yaw")


class RenderError(ValueError):
    """The trial cannot be drawn as asked (missing channels, times outside the trial, a bad
    size or frame count); the message is one line."""


@dataclasses.dataclass
class Frame:
    """One drawn instant: trial time [s], the tick's index, its caption and RGB pixels (H, W, 3)."""

    t_s: float
    tick: int
    caption: str
    image: np.ndarray


@dataclasses.dataclass
class RenderSummary:
    """What :func:`render_trial` wrote: the file, its format, the frames' times [s] and
    captions, the frame size [px] and the strip's column count (GIF: 1)."""

    path: Path
    fmt: str
    trial_id: int
    times_s: list[float]
    captions: list[str]
    size: tuple[int, int]
    columns: int
    with_object: bool


# --------------------------------------------------------------------------- choosing frames


def output_format(out: str | os.PathLike[str]) -> str:
    """The output format named by the suffix (RenderError unless .png, .pdf or .gif)."""
    suffix = Path(out).suffix
    fmt = suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise RenderError(f"unsupported output format {suffix or '(no suffix)'!r} of {str(out)!r}; "
                          f"use one of .{', .'.join(FORMATS)}")
    return fmt


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    """A frame size (width, height) [px] within [MIN_SIZE, MAX_SIZE] (RenderError if not)."""
    w, h = (int(v) for v in size)
    if not (MIN_SIZE <= w <= MAX_SIZE and MIN_SIZE <= h <= MAX_SIZE):
        raise RenderError(f"frame size {w}x{h} outside {MIN_SIZE}..{MAX_SIZE} px per side")
    return w, h


def _initial_mode(detail: TrialDetail) -> str:
    if detail.transitions:
        return detail.transitions[0].src
    graph = (detail.params or {}).get("graph") or {}
    return str(graph.get("initial", "")) if isinstance(graph, dict) else ""


def mode_at(detail: TrialDetail, t_s: float) -> str:
    """The mode the trial was in at time ``t_s`` [s] (the last transition at or before it)."""
    mode = _initial_mode(detail)
    for tr in detail.transitions:
        if tr.t_s <= t_s + 1e-9:
            mode = tr.dst
        else:
            break
    return mode


def choose_frames(detail: TrialDetail, t: np.ndarray, fmt: str, frames: int | None = None,
                  at: Sequence[float] | None = None) -> list[tuple[int, str]]:
    """(tick index, caption) of each frame to draw; ``t`` is the trajectory's time [s].

    Default: the start, every mode transition (captioned ``SRC → DST``) and the end for a
    strip; a frame every GIF_PERIOD_S for a GIF. ``frames``: that many evenly spaced over the
    trial. ``at``: the ticks nearest those times [s] (each within the trial)."""
    if frames is not None and at is not None:
        raise RenderError("give either a frame count or frame times, not both")
    if len(t) == 0:
        raise RenderError("the trial's trajectory has no ticks")
    t0, t1 = float(t[0]), float(t[-1])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3

    def tick(ts: float) -> int:
        return int(np.clip(np.searchsorted(t, ts - 0.5 * dt), 0, len(t) - 1))

    def plain(ts: float) -> tuple[int, str]:
        i = tick(ts)
        return i, f"t = {t[i]:.3f} s   {mode_at(detail, float(t[i]))}"

    if at is not None:
        if not at:
            raise RenderError("no frame times given")
        bad = [v for v in at if not (math.isfinite(v) and t0 - 0.5 * dt <= v <= t1 + 0.5 * dt)]
        if bad:
            raise RenderError(f"frame time(s) {', '.join(f'{v:g}' for v in bad)} s outside the "
                              f"trial ({t0:g} .. {t1:g} s)")
        out = [plain(v) for v in at]
    elif frames is not None:
        if frames < 1:
            raise RenderError(f"--frames must be at least 1, got {frames}")
        out = [plain(v) for v in np.linspace(t0, t1, frames)] if frames > 1 else [plain(t0)]
    elif fmt == "gif":
        n = min(MAX_FRAMES, max(2, int(round((t1 - t0) / GIF_PERIOD_S)) + 1))  # long: sparser
        out = [plain(v) for v in np.linspace(t0, t1, n)]
    else:
        out = [(0, f"t = {t[0]:.3f} s   {_initial_mode(detail)}")]
        for tr in detail.transitions:
            i = tick(tr.t_s)
            out.append((i, f"t = {t[i]:.3f} s   {tr.src} → {tr.dst}"))
        if out[-1][0] != len(t) - 1:
            out.append(plain(t1))
    if len(out) > MAX_FRAMES:
        raise RenderError(f"{len(out)} frames asked; at most {MAX_FRAMES}")
    return out


# --------------------------------------------------------------------------- the world


def _object_spec_dict(params: dict[str, Any]) -> dict[str, Any] | None:
    """The recorded object spec: ``params.object`` or, in a task, the first behavior's."""
    obj = params.get("object")
    if isinstance(obj, dict) and "kind" in obj and "params" in obj:
        return obj
    for name in params.get("behaviors") or []:
        sub = params.get(name)
        if isinstance(sub, dict):
            found = _object_spec_dict(sub)
            if found is not None:
                return found
    return None


class ReplayWorld:
    """A pybullet DIRECT world holding the trial's robot and object, posed tick by tick."""

    def __init__(self, params: dict[str, Any], traj: Trajectory) -> None:
        import pybullet
        import pybullet_data

        from robots.minitaur import constants as C
        from robots.minitaur.kinematics import knee_angle
        from robots.minitaur.urdf import STOCK_URDF, untilted_urdf_path

        self.p = pybullet
        self.C = C
        self.knee_angle = knee_angle
        self.cid = pybullet.connect(pybullet.DIRECT)
        if self.cid < 0:
            raise RenderError("pybullet: cannot start an off-screen physics client")
        cid = self.cid
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        pybullet.loadURDF("plane.urdf", physicsClientId=cid)
        stock = "stock" in str(((params.get("engine") or {}).get("urdf") or ""))
        urdf = str(STOCK_URDF if stock else untilted_urdf_path())
        self.robot = pybullet.loadURDF(urdf, [0, 0, 0.2], physicsClientId=cid)
        joints = {pybullet.getJointInfo(self.robot, i, physicsClientId=cid)[1].decode(): i
                  for i in range(pybullet.getNumJoints(self.robot, physicsClientId=cid))}
        self.motor_ids = [joints[n] for n in C.MOTOR_NAMES]
        self.knee_ids = [(joints[f"knee_{leg}L_link"], joints[f"knee_{leg}R_link"])
                         for leg in C.LEG_NAMES]
        names = set(traj.names())
        self.cols = {n: np.asarray(traj.get(n), dtype=float) for n in (*BODY_CHANNELS, *MOTOR_CHANNELS)}
        for n in OPTIONAL_BODY_CHANNELS:
            self.cols[n] = (np.nan_to_num(np.asarray(traj.get(n), dtype=float)) if n in names
                            else np.zeros(len(traj)))
        self.obj = None
        spec_d = _object_spec_dict(params)
        if spec_d is not None and all(n in names for n in OBJECT_CHANNELS):
            from objects.model import ObjectSpec
            from objects.world import place_object

            spec = ObjectSpec(kind=spec_d["kind"], name=spec_d.get("name", spec_d["kind"]),
                              params=spec_d["params"])
            self.obj = place_object(_Client(cid), spec, 0.0, 0.0, 0.0).body_id
            self.cols.update({n: np.asarray(traj.get(n), dtype=float) for n in OBJECT_CHANNELS})
            info = pybullet.getDynamicsInfo(self.obj, -1, physicsClientId=cid)
            self.obj_inertial = (info[3], info[4])  # the base's COM frame in its link frame

    def close(self) -> None:
        try:
            self.p.disconnect(physicsClientId=self.cid)
        except self.p.error:
            pass

    def pose(self, i: int) -> bool:
        """Put the robot and object at tick ``i``; returns whether the object is shown."""
        p, cid, C, c, knee_angle = self.p, self.cid, self.C, self.cols, self.knee_angle

        quat = p.getQuaternionFromEuler([c["roll"][i], -c["phi"][i], c["yaw"][i]])
        p.resetBasePositionAndOrientation(self.robot, [c["x"][i], c["y"][i], c["z"][i]], quat,
                                          physicsClientId=cid)
        q = [c[n][i] for n in MOTOR_CHANNELS]
        for li in range(4):
            for k in (2 * li, 2 * li + 1):
                p.resetJointState(self.robot, self.motor_ids[k], C.MOTOR_DIRECTIONS[k] * q[k],
                                  physicsClientId=cid)
            knee = knee_angle(0.5 * (q[2 * li] + q[2 * li + 1]))
            kl, kr = self.knee_ids[li]
            p.resetJointState(self.robot, kl, C.MOTOR_DIRECTIONS[2 * li] * knee, physicsClientId=cid)
            p.resetJointState(self.robot, kr, C.MOTOR_DIRECTIONS[2 * li + 1] * knee, physicsClientId=cid)
        if self.obj is None:
            return False
        pose = [c[n][i] for n in OBJECT_CHANNELS]
        shown = all(math.isfinite(v) for v in pose)
        if shown:
            x, y, z, yaw = pose
            origin_q = p.getQuaternionFromEuler([0.0, 0.0, yaw])
            com, com_q = p.multiplyTransforms([x, y, z], origin_q, *self.obj_inertial)
        else:  # out of sight
            com, com_q = [0.0, 0.0, -50.0], [0.0, 0.0, 0.0, 1.0]
        p.resetBasePositionAndOrientation(self.obj, com, com_q, physicsClientId=cid)
        return shown

    def extent(self, ticks: Sequence[int]) -> tuple[float, float, float]:
        """(x_min, x_max, z_max) [m] of the robot and object over the given ticks (AABBs)."""
        p, cid = self.p, self.cid
        xs: list[float] = []
        zs: list[float] = [0.3]
        for i in ticks:
            self.pose(i)
            bodies = [self.robot] + ([self.obj] if self.obj is not None else [])
            for b in bodies:
                for link in range(-1, p.getNumJoints(b, physicsClientId=cid)):
                    lo, hi = p.getAABB(b, link, physicsClientId=cid)
                    if lo[2] < -10:  # a hidden object
                        continue
                    xs += [lo[0], hi[0]]
                    zs.append(hi[2])
        return min(xs), max(xs), max(zs)

    def camera(self, ticks: Sequence[int], size: tuple[int, int]) -> tuple[list[float], list[float]]:
        """A fixed side camera (view, projection matrices) that frames every given tick."""
        p = self.p
        w, h = size
        x0, x1, ztop = self.extent(ticks)
        margin = 0.08
        x0, x1, ztop = x0 - margin, x1 + margin, ztop + margin
        zbot = -0.03
        fov_v = 30.0
        aspect = w / h
        half_v = math.radians(fov_v) / 2.0
        half_h = math.atan(math.tan(half_v) * aspect)
        cx, cz = 0.5 * (x0 + x1), 0.5 * (zbot + ztop)
        dist = max((x1 - x0) / 2.0 / math.tan(half_h), (ztop - zbot) / 2.0 / math.tan(half_v))
        dist += 0.25  # the robot is ~0.45 m wide: its near side sits in front of y = 0
        view = p.computeViewMatrix(cameraEyePosition=[cx, -dist, cz + 0.05 * dist],
                                   cameraTargetPosition=[cx, 0.0, cz], cameraUpVector=[0, 0, 1])
        proj = p.computeProjectionMatrixFOV(fov=fov_v, aspect=aspect, nearVal=0.05, farVal=dist + 5)
        return view, proj

    def image(self, size: tuple[int, int], view: list[float], proj: list[float]) -> np.ndarray:
        """RGB pixels (H, W, 3) uint8 of the world as posed, by the TinyRenderer."""
        p = self.p
        w, h = size
        _, _, rgba, _, _ = p.getCameraImage(
            w, h, viewMatrix=view, projectionMatrix=proj, renderer=p.ER_TINY_RENDERER,
            lightDirection=[-0.4, -1.0, 1.5], shadow=0, physicsClientId=self.cid)
        return np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()


class _Client:
    """pybullet's functions bound to one client (what objects.world.place_object takes)."""

    def __init__(self, cid: int) -> None:
        self.client_id = cid

    def __getattr__(self, name: str) -> Any:
        import pybullet

        attr = getattr(pybullet, name)
        return functools.partial(attr, physicsClientId=self.client_id) if callable(attr) else attr


def missing_channels(names: Sequence[str]) -> list[str]:
    """The body and motor channels a render needs that ``names`` lacks."""
    have = set(names)
    return [n for n in (*BODY_CHANNELS, *MOTOR_CHANNELS) if n not in have]


def render_frames(detail: TrialDetail, traj: Trajectory, fmt: str = "png",
                  size: tuple[int, int] = DEFAULT_SIZE, frames: int | None = None,
                  at: Sequence[float] | None = None) -> tuple[list[Frame], bool]:
    """Draw the chosen frames of a trial; returns (frames, whether the object is in the world)."""
    size = check_size(size)
    missing = missing_channels(traj.names())
    if missing:
        raise RenderError(f"trial {detail.id} has no recorded {', '.join(missing)}: "
                          f"its robot state cannot be put back")
    t = np.asarray(traj.get("t"), dtype=float)
    chosen = choose_frames(detail, t, fmt, frames=frames, at=at)
    needed = np.column_stack([np.asarray(traj.get(n), dtype=float)
                              for n in (*BODY_CHANNELS, *MOTOR_CHANNELS)])
    gaps = [float(t[i]) for i, _ in chosen if not np.all(np.isfinite(needed[i]))]
    if gaps:
        raise RenderError(f"trial {detail.id}: the robot's state is not recorded (NaN) at "
                          f"t = {', '.join(f'{v:.3f}' for v in gaps[:5])} s")
    world = ReplayWorld(detail.params or {}, traj)
    try:
        # Frame the camera on the whole trial (sampled), so that every choice of frames shares it.
        sample = sorted({*np.linspace(0, len(t) - 1, min(len(t), 60)).astype(int).tolist(),
                         *(i for i, _ in chosen)})
        view, proj = world.camera(sample, size)
        out = []
        for i, caption in chosen:
            world.pose(i)
            out.append(Frame(float(t[i]), i, caption, world.image(size, view, proj)))
        return out, world.obj is not None
    finally:
        world.close()


# --------------------------------------------------------------------------- files


def strip_size(n: int, size: tuple[int, int], columns: int) -> tuple[int, int]:
    """Pixel size (width, height) of a strip of ``n`` frames of ``size`` in rows of ``columns``."""
    w, h = size
    rows = -(-n // columns)
    cols = min(n, columns)
    return cols * w + (cols - 1) * GAP_PX, rows * (h + CAPTION_PX) + (rows - 1) * GAP_PX


def default_columns(n: int) -> int:
    """Columns of a strip of ``n`` frames: one row up to ONE_ROW_MAX, else balanced rows of
    at most ROW_TARGET."""
    if n <= ONE_ROW_MAX:
        return max(n, 1)
    rows = -(-n // ROW_TARGET)
    return -(-n // rows)


def _caption_font_pt(w: int) -> float:
    return max(5.0, min(10.0, w / 32.0))


def strip_figure(frames: Sequence[Frame], size: tuple[int, int], columns: int) -> Any:
    """A matplotlib Figure, exactly :func:`strip_size` pixels at DPI, holding the frames in
    rows with their captions under them (no pyplot)."""
    from matplotlib.figure import Figure

    w, h = size
    W, H = strip_size(len(frames), size, columns)
    canvas = np.full((H, W, 3), 255, dtype=np.uint8)
    fig = Figure(figsize=(W / DPI, H / DPI), dpi=DPI)
    for k, fr in enumerate(frames):
        r, c = divmod(k, columns)
        x, y = c * (w + GAP_PX), r * (h + CAPTION_PX + GAP_PX)
        canvas[y:y + h, x:x + w] = fr.image
        fig.text((x + w / 2) / W, 1.0 - (y + h + CAPTION_PX / 2) / H, fr.caption,
                 ha="center", va="center", fontsize=_caption_font_pt(w), family="DejaVu Sans")
    fig.figimage(canvas, 0, 0, origin="upper", zorder=0)
    return fig


def write_gif(frames: Sequence[Frame], size: tuple[int, int], out: Path) -> None:
    """An animated GIF of the frames with their captions, played back in trial time."""
    from matplotlib.animation import PillowWriter
    from matplotlib.figure import Figure

    w, h = size
    W, H = w, h + CAPTION_PX
    period = (frames[-1].t_s - frames[0].t_s) / (len(frames) - 1) if len(frames) > 1 else 0.5
    fps = 1.0 / max(period, 0.02)  # GIF frame times are in 10 ms steps; 20 ms is the floor
    fig = Figure(figsize=(W / DPI, H / DPI), dpi=DPI)
    img = fig.figimage(np.full((H, W, 3), 255, dtype=np.uint8), 0, 0, origin="upper")
    text = fig.text(0.5, 1.0 - (h + CAPTION_PX / 2) / H, "", ha="center", va="center",
                    fontsize=_caption_font_pt(w), family="DejaVu Sans")
    writer = PillowWriter(fps=fps)
    writer.setup(fig, str(out), dpi=DPI)
    for fr in frames:
        canvas = np.full((H, W, 3), 255, dtype=np.uint8)
        canvas[:h] = fr.image
        img.set_data(canvas)
        text.set_text(fr.caption)
        writer.grab_frame()
    writer.finish()


def render_trial(store: Store, trial_id: int, out: str | os.PathLike[str],
                 size: tuple[int, int] = DEFAULT_SIZE, frames: int | None = None,
                 at: Sequence[float] | None = None, columns: int | None = None) -> RenderSummary:
    """Draw trial ``trial_id`` of ``store`` into ``out`` (.png/.pdf strip, .gif animation).

    Everything is read and drawn before the file is opened, so a bad trial, a missing channel
    or a bad option leaves no file. Raises RenderError (also for an output directory that
    does not exist), the store's errors (TrialNotFound, NoTrajectory) and OSError when the
    file cannot be written."""
    out = Path(out)
    fmt = output_format(out)
    size = check_size(size)
    if columns is not None and columns < 1:
        raise RenderError(f"--columns must be at least 1, got {columns}")
    if not out.parent.is_dir():
        raise RenderError(f"output directory {str(out.parent)!r} does not exist")
    detail = store.get_trial(trial_id)
    traj = store.get_trajectory(trial_id)
    drawn, with_object = render_frames(detail, traj, fmt, size, frames=frames, at=at)
    if fmt == "gif":
        cols = 1
        _write_atomic(out, lambda tmp: write_gif(drawn, size, tmp))
    else:
        cols = min(len(drawn), columns or default_columns(len(drawn)))
        fig = strip_figure(drawn, size, cols)
        _write_atomic(out, lambda tmp: fig.savefig(tmp, format=fmt, dpi=DPI))
    return RenderSummary(path=out, fmt=fmt, trial_id=trial_id, times_s=[f.t_s for f in drawn],
                         captions=[f.caption for f in drawn], size=size, columns=cols,
                         with_object=with_object)


def _write_atomic(out: Path, write: Any) -> None:
    """Write through a temporary file beside ``out`` (same suffix), renamed into place: a
    failure never leaves a half-written file nor destroys an older one."""
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=out.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
