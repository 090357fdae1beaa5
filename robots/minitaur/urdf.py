"""The Minitaur URDF pedictl loads: pybullet_data's model with the side-chassis tilt removed.

Model decision (documented in docs/model-decisions.md): the stock ``minitaur.urdf`` mounts both side
chassis at +-5 deg roll (``chassis_left_center`` / ``chassis_right_center``, rpy +-0.0873
about x), so the legs splay. As a splayed leg extends, its toe must move sideways (~12 mm per
side over the take-off stroke); friction resists, a left-right squeeze builds up (|F_y| up to
~0.9 F_z), little friction is left for F_x, the toes slip and no sagittal take-off target is
reached. The sagittal templates of the paper assume legs in the sagittal plane, as on the
real robot, so we generate a copy with those two rotations set to zero. Nothing else changes:
masses, links, contact parameters and the motor model are the stock ones.
"""

from __future__ import annotations

import re
from pathlib import Path

import pybullet_data

from common.tempfiles import write_once

STOCK_URDF = Path(pybullet_data.getDataPath()) / "quadruped" / "minitaur.urdf"
_TILT = re.compile(r'rpy="(-?)0\.0872665 0 0"')


def untilted_urdf_text(stock: Path = STOCK_URDF) -> str:
    """The stock URDF's text with the side-chassis roll removed and mesh paths absolute."""
    text = stock.read_text()
    n_tilts = len(_TILT.findall(text))
    if n_tilts != 2:
        raise RuntimeError(f"{stock}: expected 2 tilted side-chassis joints, found {n_tilts}")
    text = _TILT.sub('rpy="0 0 0"', text)
    # The copy lives elsewhere: point mesh references back at pybullet_data's files.
    mesh_dir = stock.parent
    return re.sub(r'filename="([^"/]+)"', lambda m: f'filename="{mesh_dir / m.group(1)}"', text)


def untilted_urdf_path(stock: Path = STOCK_URDF) -> Path:
    """Write (once per content) the untilted URDF in the temp directory and return its path."""
    return write_once(untilted_urdf_text(stock), "pedictl-minitaur-untilted", ".urdf")
