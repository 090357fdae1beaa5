"""URDF generation for an :class:`~objects.model.ObjectSpec`.

Every link's frame coincides with the object frame (origin on the floor under the object's
centre, x away from the robot, z up) except the casters' forks (at their swivel axes) and
wheels (at their axles). Each link carries its shapes as collision and visual elements and
an inertial element whose centre of mass and inertia tensor are computed here from the shapes
(uniform density per link), so the URDF is valid on its own. pybullet, loaded without
``URDF_USE_INERTIA_FROM_FILE``, recomputes the inertia from the collision shapes but keeps
the URDF's mass and centre of mass.

* stool: ``base`` (basin plate + ``rim_segments`` box segments, the first facing -x),
  ``column`` and ``seat`` on fixed joints, and per caster ``swivel_<k>`` (continuous, vertical
  axis at the basin's underside) -> ``fork_<k>`` -> ``wheel_<k>`` (continuous, horizontal
  axle ``trail_m`` behind the swivel axis) -> ``wheel_<k>`` (a cylinder).
* cart: ``base`` (lower shelf + four lip boxes), ``posts`` and ``upper`` on fixed joints,
  four casters as the stool's under the lower shelf.
* box: one static link (mass 0; load it with ``useFixedBase``).

At rest each fork points its trail radially outward (wheels outside their swivel axes).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from objects.model import ObjectSpec
from common.tempfiles import write_once

_COLOURS = {
    "base": "0.35 0.35 0.40 1", "rim": "0.35 0.35 0.40 1", "column": "0.6 0.6 0.6 1",
    "seat": "0.15 0.3 0.6 1", "posts": "0.6 0.6 0.6 1", "upper": "0.55 0.4 0.25 1",
    "fork": "0.7 0.7 0.7 1", "wheel": "0.1 0.1 0.1 1", "box": "0.6 0.45 0.3 1",
}


@dataclasses.dataclass
class Shape:
    """A box (size = (sx, sy, sz)) or a cylinder (size = (radius, length), axis along its
    local z), centred at ``xyz`` and rotated by ``rpy`` in its link's frame [m, rad]."""

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def volume(self) -> float:
        if self.kind == "box":
            sx, sy, sz = self.size
            return sx * sy * sz
        r, length = self.size
        return math.pi * r * r * length

    def inertia(self, mass: float) -> np.ndarray:
        """Inertia tensor about the shape's centre, in the link's axes [kg m^2]."""
        if self.kind == "box":
            sx, sy, sz = self.size
            d = np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2]) * mass / 12.0
        else:
            r, length = self.size
            ixx = mass * (3 * r * r + length * length) / 12.0
            d = np.diag([ixx, ixx, 0.5 * mass * r * r])
        rot = _rpy_matrix(self.rpy)
        return rot @ d @ rot.T


@dataclasses.dataclass
class Link:
    name: str
    mass: float
    shapes: list[Shape]
    colour: str

    def inertial(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre of mass, inertia tensor about it) with the mass spread by volume."""
        vols = np.array([s.volume for s in self.shapes])
        masses = self.mass * vols / vols.sum()
        centres = np.array([s.xyz for s in self.shapes])
        com = (masses[:, None] * centres).sum(axis=0) / max(self.mass, 1e-300)
        inertia = np.zeros((3, 3))
        for s, m, c in zip(self.shapes, masses, centres):
            d = c - com
            inertia += s.inertia(m) + m * (d @ d * np.eye(3) - np.outer(d, d))
        return com, inertia


@dataclasses.dataclass
class Joint:
    name: str
    kind: str  # "fixed" | "continuous"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    damping: float = 0.0
    friction: float = 0.0


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


# -- the objects' structure -------------------------------------------------------------
def _casters(spec: ObjectSpec, swivel_z: float, positions: list[tuple[float, float]],
             links: list[Link], joints: list[Joint]) -> None:
    p = spec.p
    r_w, w_w, trail = p("casters.wheel_radius_m"), p("casters.wheel_width_m"), p("casters.trail_m")
    drop = swivel_z - r_w  # swivel axis above the axle
    fork_x = trail + 0.01
    fork = Shape("box", (fork_x, w_w + 0.006, drop), (-trail / 2, 0.0, -drop / 2))
    wheel = Shape("cylinder", (r_w, w_w), (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0))
    friction = p("casters.joint_friction_nm")
    for k, (cx, cy) in enumerate(positions):
        heading = math.atan2(cy, cx) + math.pi  # the fork's +x points inward: trail outward
        links.append(Link(f"fork_{k}", p("casters.fork_mass_kg"), [fork], _COLOURS["fork"]))
        links.append(Link(f"wheel_{k}", p("casters.wheel_mass_kg"), [wheel], _COLOURS["wheel"]))
        joints.append(Joint(f"swivel_{k}", "continuous", "base", f"fork_{k}", (cx, cy, swivel_z),
                            (0.0, 0.0, heading), (0.0, 0.0, 1.0),
                            p("casters.swivel_damping_nms"), friction))
        joints.append(Joint(f"wheel_{k}", "continuous", f"fork_{k}", f"wheel_{k}",
                            (-trail, 0.0, -drop), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0),
                            p("casters.wheel_damping_nms"), friction))


def _stool(spec: ObjectSpec) -> tuple[list[Link], list[Joint]]:
    p = spec.p
    R, f, th = p("base.radius_m"), p("base.floor_top_m"), p("base.thickness_m")
    h, t, n_seg = p("base.rim_height_m"), p("base.rim_thickness_m"), int(p("base.rim_segments"))
    seg_len = 2.0 * R * math.tan(math.pi / n_seg)  # adjacent segments meet at the outside
    # The basin plate is a regular polygon built of radial boxes (each covers its wedge; they
    # overlap near the centre): a toe pressing on a box face gets one clean upward normal,
    # where a thin cylinder gave bullet's box-cylinder contact spurious downward normals and
    # wedged the toe (large internal forces that dragged the stool).
    base = [Shape("box", (R, seg_len, th), (0.5 * R * math.cos(a), 0.5 * R * math.sin(a), f - th / 2), (0.0, 0.0, a))
            for a in (math.pi + 2.0 * math.pi * k / n_seg for k in range(n_seg))]
    for k in range(n_seg):
        a = math.pi + 2.0 * math.pi * k / n_seg  # segment 0 faces the robot (-x)
        rc = R - t / 2
        base.append(Shape("box", (t, seg_len, h), (rc * math.cos(a), rc * math.sin(a), f + h / 2),
                          (0.0, 0.0, a)))
    under = p("seat.underside_m")
    col = Shape("cylinder", (p("column.radius_m"), under - f), (0.0, 0.0, (f + under) / 2))
    ts = p("seat.thickness_m")
    seat = Shape("cylinder", (p("seat.radius_m"), ts), (0.0, 0.0, under + ts / 2))
    links = [Link("base", p("base.mass_kg"), base, _COLOURS["base"]),
             Link("column", p("column.mass_kg"), [col], _COLOURS["column"]),
             Link("seat", p("seat.mass_kg"), [seat], _COLOURS["seat"])]
    joints = [Joint("column_fixed", "fixed", "base", "column", (0.0, 0.0, 0.0)),
              Joint("seat_fixed", "fixed", "base", "seat", (0.0, 0.0, 0.0))]
    n, rc = int(p("casters.count")), p("casters.radius_m")
    pos = [(rc * math.cos(2 * math.pi * k / n), rc * math.sin(2 * math.pi * k / n)) for k in range(n)]
    _casters(spec, f - th, pos, links, joints)
    return links, joints


def _cart(spec: ObjectSpec) -> tuple[list[Link], list[Joint]]:
    p = spec.p
    L, W = p("footprint.length_m"), p("footprint.width_m")
    top, th = p("lower.top_m"), p("lower.thickness_m")
    lh, lt = p("lower.lip_height_m"), p("lower.lip_thickness_m")
    zl = top + lh / 2
    base = [
        Shape("box", (L, W, th), (0.0, 0.0, top - th / 2)),
        Shape("box", (lt, W, lh), (-(L - lt) / 2, 0.0, zl)),  # near lip (faces the robot)
        Shape("box", (lt, W, lh), ((L - lt) / 2, 0.0, zl)),
        Shape("box", (L - 2 * lt, lt, lh), (0.0, -(W - lt) / 2, zl)),
        Shape("box", (L - 2 * lt, lt, lh), (0.0, (W - lt) / 2, zl)),
    ]
    ps, under = p("posts.size_m"), p("upper.underside_m")
    posts = [Shape("box", (ps, ps, under - top), (sx * (L - ps) / 2, sy * (W - ps) / 2, (top + under) / 2))
             for sx in (-1, 1) for sy in (-1, 1)]
    tu = p("upper.thickness_m")
    upper = Shape("box", (L, W, tu), (0.0, 0.0, under + tu / 2))
    links = [Link("base", p("lower.mass_kg"), base, _COLOURS["base"]),
             Link("posts", p("posts.mass_kg"), posts, _COLOURS["posts"]),
             Link("upper", p("upper.mass_kg"), [upper], _COLOURS["upper"])]
    joints = [Joint("posts_fixed", "fixed", "base", "posts", (0.0, 0.0, 0.0)),
              Joint("upper_fixed", "fixed", "base", "upper", (0.0, 0.0, 0.0))]
    cx, cy = p("casters.x_m"), p("casters.y_m")
    pos = [(sx * cx, sy * cy) for sx in (1, -1) for sy in (1, -1)]
    _casters(spec, top - th, pos, links, joints)
    return links, joints


def _box(spec: ObjectSpec) -> tuple[list[Link], list[Joint]]:
    p = spec.p
    L, W, H = p("box.length_m"), p("box.width_m"), p("box.height_m")
    return [Link("base", 0.0, [Shape("box", (L, W, H), (0.0, 0.0, H / 2))], _COLOURS["box"])], []


def structure(spec: ObjectSpec) -> tuple[list[Link], list[Joint]]:
    """The object's links and joints (the first link is the base)."""
    return {"stool": _stool, "cart": _cart, "box": _box}[spec.kind](spec)


# -- text ---------------------------------------------------------------------------------
def _f(x: float) -> str:
    return f"{x:.9g}"


def _v(xs) -> str:
    return " ".join(_f(float(x) if abs(float(x)) > 1e-12 else 0.0) for x in xs)


def _geometry(s: Shape) -> str:
    if s.kind == "box":
        return f'<box size="{_v(s.size)}"/>'
    return f'<cylinder radius="{_f(s.size[0])}" length="{_f(s.size[1])}"/>'


def _link_text(link: Link, friction: float) -> str:
    out = [f'  <link name="{link.name}">']
    out.append(f'    <contact><lateral_friction value="{_f(friction)}"/></contact>')
    if link.mass > 0:
        com, i = link.inertial()
        # Symmetric shapes leave round-off off the diagonal; bullet would diagonalise it into
        # an arbitrarily rotated inertial frame. Drop what is below 1e-9 of the trace.
        i = np.where(np.abs(i) < 1e-9 * np.trace(i), 0.0, i)
        com = np.where(np.abs(com) < 1e-12, 0.0, com)
        out.append(f'    <inertial><origin xyz="{_v(com)}" rpy="0 0 0"/><mass value="{_f(link.mass)}"/>'
                   f'<inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
                   f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/></inertial>')
    else:  # static: bullet's convention for a fixed body, as pybullet_data's plane.urdf
        out.append('    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
                   '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')
    for s in link.shapes:
        origin = f'<origin xyz="{_v(s.xyz)}" rpy="{_v(s.rpy)}"/>'
        out.append(f'    <visual>{origin}<geometry>{_geometry(s)}</geometry>'
                   f'<material name="{link.name}_colour"><color rgba="{link.colour}"/></material></visual>')
        out.append(f'    <collision>{origin}<geometry>{_geometry(s)}</geometry></collision>')
    out.append("  </link>")
    return "\n".join(out)


def _joint_text(j: Joint) -> str:
    parts = [f'  <joint name="{j.name}" type="{j.kind}">',
             f'    <parent link="{j.parent}"/><child link="{j.child}"/>',
             f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>']
    if j.kind != "fixed":
        parts.append(f'    <axis xyz="{_v(j.axis)}"/>')
        # pybullet applies <dynamics damping> as viscous joint damping; it reads but does not
        # apply <friction>: objects.world turns it into a velocity motor's force limit.
        parts.append(f'    <dynamics damping="{_f(j.damping)}" friction="{_f(j.friction)}"/>')
    parts.append("  </joint>")
    return "\n".join(parts)


def object_urdf_text(spec: ObjectSpec) -> str:
    """The URDF of ``spec`` (see the module docstring for its links and joints)."""
    links, joints = structure(spec)
    friction = spec.p("surface.lateral_friction")
    body = [_link_text(link, friction) for link in links] + [_joint_text(j) for j in joints]
    robot = re.sub(r"[^A-Za-z0-9_]", "_", spec.name)
    return (f'<?xml version="1.0"?>\n<!-- generated by pedictl objects.urdf from {spec.kind} '
            f'"{spec.name}" -->\n<robot name="{robot}">\n' + "\n".join(body) + "\n</robot>\n")


def object_urdf_path(spec: ObjectSpec) -> Path:
    """Write (once per content) ``spec``'s URDF in the temp directory and return its path."""
    safe = re.sub(r"[^A-Za-z0-9_-]", "_", spec.name)[:40]
    return write_once(object_urdf_text(spec), f"pedictl-object-{safe}", ".urdf")
