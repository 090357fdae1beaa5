"""Object specifications: the parameter table, loading and validating TOML files, ObjectSpec.

Every dimension of an object lives in its TOML data file (``objects/data/<name>.toml`` or a
user file); this module holds only what a file may contain: :data:`PARAMETERS`, the one table
of allowed keys with their ranges, units and meanings (docs/objects.md's table is generated from
it by :func:`ranges_markdown`), and the cross-checks between keys.

Frames (SI units): the object frame has its origin on the floor under the object's centre
(the basin's or shelves' centre), x pointing away from the robot (the robot approaches along
+x, so the object's *near* side faces -x), z up.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

KINDS = ("stool", "cart", "box")
BUILTIN_OBJECTS = ("stool", "low_cart", "high_cart", "low_box", "high_box")
#: Top-level keys besides the parameter tables.
TOP_LEVEL_KEYS = ("kind", "name", "description")


class ObjectFileError(ValueError):
    """A data file (or an override) that cannot describe an object; the message is one line
    naming the file, the key and what is allowed."""


@dataclasses.dataclass(frozen=True)
class Range:
    """What one parameter may be: ``lo <= value <= hi`` [unit], an int or a number."""

    lo: float
    hi: float
    unit: str
    description: str
    integer: bool = False

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"[{self.lo:g}, {self.hi:g}]{unit}"


# The one table of allowed keys: (kinds, dotted key, lo, hi, unit, description[, "int"]).
# Ranges are generous on purpose: heights are tuned together with the behaviors.
_CASTERS = ("stool", "cart")
_ALL = KINDS
_TABLE: tuple[tuple, ...] = (
    # -- stool -------------------------------------------------------------------------
    (("stool",), "base.radius_m", 0.12, 0.30, "m", "basin radius, to the rim's outside"),
    (("stool",), "base.floor_top_m", 0.03, 0.15, "m", "basin floor top above the ground (L1: the front toes land on it)"),
    (("stool",), "base.thickness_m", 0.005, 0.05, "m", "basin plate thickness (its underside carries the casters' swivels)"),
    (("stool",), "base.rim_height_m", 0.005, 0.06, "m", "rim height above the basin floor"),
    (("stool",), "base.rim_thickness_m", 0.005, 0.03, "m", "rim thickness (radial)"),
    (("stool",), "base.rim_segments", 8, 64, "", "number of box segments forming the rim (the first faces the robot)", "int"),
    (("stool",), "base.mass_kg", 0.3, 10.0, "kg", "basin mass, rim included"),
    (("stool",), "column.radius_m", 0.01, 0.05, "m", "central column radius"),
    (("stool",), "column.mass_kg", 0.05, 5.0, "kg", "central column mass"),
    (("stool",), "seat.radius_m", 0.08, 0.30, "m", "seat radius"),
    (("stool",), "seat.underside_m", 0.30, 0.80, "m", "seat underside height (L2: the body must stay below it)"),
    (("stool",), "seat.thickness_m", 0.01, 0.10, "m", "seat thickness"),
    (("stool",), "seat.mass_kg", 0.3, 10.0, "kg", "seat mass"),
    (("stool",), "casters.count", 3, 8, "", "number of casters, evenly spaced, the first at +x", "int"),
    (("stool",), "casters.radius_m", 0.06, 0.28, "m", "radius of the casters' swivel axes"),
    # -- cart --------------------------------------------------------------------------
    (("cart",), "footprint.length_m", 0.30, 1.00, "m", "shelf length along x (both shelves)"),
    (("cart",), "footprint.width_m", 0.25, 0.80, "m", "shelf width along y (both shelves)"),
    (("cart",), "lower.top_m", 0.04, 0.25, "m", "lower shelf top above the ground (L1: the front toes land on it)"),
    (("cart",), "lower.thickness_m", 0.005, 0.05, "m", "lower shelf thickness (its underside carries the casters' swivels)"),
    (("cart",), "lower.lip_height_m", 0.005, 0.10, "m", "lip height above the lower shelf"),
    (("cart",), "lower.lip_thickness_m", 0.005, 0.03, "m", "lip thickness"),
    (("cart",), "lower.mass_kg", 0.3, 15.0, "kg", "lower shelf mass, lip included"),
    (("cart",), "posts.size_m", 0.01, 0.06, "m", "corner post side (square section)"),
    (("cart",), "posts.mass_kg", 0.05, 5.0, "kg", "mass of the four posts together"),
    (("cart",), "upper.underside_m", 0.35, 1.00, "m", "upper shelf underside height (L2: the body must stay below it)"),
    (("cart",), "upper.thickness_m", 0.005, 0.05, "m", "upper shelf thickness"),
    (("cart",), "upper.mass_kg", 0.3, 15.0, "kg", "upper shelf mass"),
    (("cart",), "casters.x_m", 0.05, 0.50, "m", "|x| of the four swivel axes"),
    (("cart",), "casters.y_m", 0.05, 0.40, "m", "|y| of the four swivel axes"),
    # -- casters (stool and cart) ------------------------------------------------------
    (_CASTERS, "casters.wheel_radius_m", 0.01, 0.08, "m", "wheel radius"),
    (_CASTERS, "casters.wheel_width_m", 0.005, 0.05, "m", "wheel width"),
    (_CASTERS, "casters.trail_m", 0.005, 0.05, "m", "swivel trail: wheel axle behind the swivel axis (it makes a caster swivel)"),
    (_CASTERS, "casters.fork_mass_kg", 0.005, 0.5, "kg", "mass of one fork (swivelling link)"),
    (_CASTERS, "casters.wheel_mass_kg", 0.005, 0.5, "kg", "mass of one wheel"),
    (_CASTERS, "casters.swivel_damping_nms", 0.0, 0.05, "N·m·s/rad", "viscous damping of each swivel joint"),
    (_CASTERS, "casters.wheel_damping_nms", 0.0, 0.05, "N·m·s/rad", "viscous damping of each wheel joint"),
    (_CASTERS, "casters.joint_friction_nm", 0.0, 0.05, "N·m", "dry friction torque of every swivel and wheel joint"),
    # -- box ---------------------------------------------------------------------------
    (("box",), "box.length_m", 0.20, 2.00, "m", "length along x"),
    (("box",), "box.width_m", 0.20, 2.00, "m", "width along y"),
    (("box",), "box.height_m", 0.05, 0.60, "m", "top height (L1: the ledge)"),
    # -- every kind --------------------------------------------------------------------
    (_ALL, "surface.lateral_friction", 0.1, 2.0, "", "lateral friction coefficient of all the object's surfaces (bullet multiplies it with the other body's)"),
    (_ALL, "cage.depth_m", 0.01, 0.30, "m", "cage region: depth behind the near rim/lip inner face (box: behind the near edge)"),
    (_ALL, "cage.half_width_m", 0.02, 0.50, "m", "cage region: half width in y"),
    (_ALL, "cage.below_m", 0.0, 0.02, "m", "cage region: extends this far below the landing surface"),
    (_ALL, "cage.above_m", 0.005, 0.10, "m", "cage region: extends this far above the landing surface"),
)


def _build_parameters() -> dict[str, dict[str, Range]]:
    out: dict[str, dict[str, Range]] = {k: {} for k in KINDS}
    for row in _TABLE:
        kinds, key, lo, hi, unit, desc, *rest = row
        rng = Range(float(lo), float(hi), unit, desc, integer=bool(rest and rest[0] == "int"))
        for kind in kinds:
            out[kind][key] = rng
    return out


#: kind -> dotted key -> allowed Range (built from the one table above).
PARAMETERS: dict[str, dict[str, Range]] = _build_parameters()


def ranges_markdown(kind: str, values: Sequence["ObjectSpec"] = ()) -> str:
    """The allowed parameters of ``kind`` as a Markdown table; one extra column per spec in
    ``values`` shows its value."""
    if kind not in PARAMETERS:
        raise ValueError(f"unknown kind {kind!r} (allowed: {', '.join(KINDS)})")
    head = "| key | allowed | unit | meaning |" + "".join(f" `{s.name}` |" for s in values)
    rule = "|---|---|---|---|" + "---|" * len(values)
    lines = [head, rule]
    for key, r in PARAMETERS[kind].items():
        rng = f"{int(r.lo)}–{int(r.hi)}" if r.integer else f"{r.lo:g}–{r.hi:g}"
        row = f"| `{key}` | {rng} | {r.unit} | {r.description} |"
        row += "".join(f" {_get(s.params, key):g} |" for s in values)
        lines.append(row)
    return "\n".join(lines) + "\n"


# -- the cage region ------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _polygon_normals(sides: int) -> tuple[tuple[float, float], ...]:
    """Outward face normals of a regular polygon whose first face faces -x."""
    return tuple(
        (math.cos(math.pi + 2 * math.pi * k / sides), math.sin(math.pi + 2 * math.pi * k / sides))
        for k in range(sides)
    )


@functools.lru_cache(maxsize=None)
def _near_normals(sides: int) -> tuple[tuple[float, float], ...]:
    """The normals of :func:`_polygon_normals` of the faces on the near side (c < 0), in order."""
    return tuple((c, s) for c, s in _polygon_normals(sides) if c < -1e-12)


@dataclasses.dataclass(frozen=True)
class CageRegion:
    """Toe positions (object frame [m]) from which a squeezing cage holds the object.

    An axis-aligned box. For the stool's round basin the box is its bounding box and a point
    must also lie inside the rim's inner face (a regular polygon of ``rim_sides`` faces at
    distance ``rim_apothem_m`` from the centre, the first facing -x) and no more than
    ``depth_m`` behind the near inner face along +x at its own y.
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float
    rim_apothem_m: float | None = None
    rim_sides: int = 0
    depth_m: float = 0.0

    def near_face_x(self, y: float) -> float:
        """x of the near inner face at ``y`` (the round basin's polygon; else ``x_min``)."""
        if not self.rim_sides:
            return self.x_min
        a = self.rim_apothem_m
        xf = -math.inf
        # The faces on the near side (x*c + y*s <= a  <=>  x >= (a - y*s)/c), taken as max()
        # would (a NaN never replaces xf); read every control tick of the approach.
        for c, s in _near_normals(self.rim_sides):
            v = (a - y * s) / c
            if v > xf:
                xf = v
        return xf

    def contains(self, x: float, y: float, z: float) -> bool:
        if not (self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max
                and self.z_min <= z <= self.z_max):
            return False
        if not self.rim_sides:
            return True
        a = self.rim_apothem_m
        for c, s in _polygon_normals(self.rim_sides):
            if x * c + y * s > a:
                return False  # outside the rim's inner face
        return x - self.near_face_x(y) <= self.depth_m

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# -- the spec ---------------------------------------------------------------------------
_LANDING_KEY = {"stool": "base.floor_top_m", "cart": "lower.top_m", "box": "box.height_m"}


def _get(params: Mapping[str, Any], dotted: str) -> Any:
    table, key = dotted.split(".", 1)
    return params[table][key]


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """A validated object description. ``params`` is the nested dict of the data file's
    parameter tables (``params["base"]["radius_m"]``); ``source`` the file it came from."""

    kind: str
    name: str
    params: dict[str, Any] = dataclasses.field(hash=False)
    source: Path | None = None
    description: str = ""

    def p(self, dotted: str) -> Any:
        """One parameter by its dotted key, e.g. ``spec.p("base.rim_height_m")``."""
        return _get(self.params, dotted)

    # -- what the behaviors read -------------------------------------------------------
    @property
    def wheeled(self) -> bool:
        return self.kind in _CASTERS

    @property
    def n_casters(self) -> int:
        return {"stool": lambda: int(self.p("casters.count")), "cart": lambda: 4,
                "box": lambda: 0}[self.kind]()

    @property
    def mass_kg(self) -> float:
        """Total mass [kg] (0 for a fixed box)."""
        if self.kind == "box":
            return 0.0
        caster = self.p("casters.fork_mass_kg") + self.p("casters.wheel_mass_kg")
        if self.kind == "stool":
            body = self.p("base.mass_kg") + self.p("column.mass_kg") + self.p("seat.mass_kg")
        else:
            body = self.p("lower.mass_kg") + self.p("posts.mass_kg") + self.p("upper.mass_kg")
        return body + self.n_casters * caster

    @property
    def landing_height_m(self) -> float:
        """L1 (eq. 7's front-toe term): the surface the front toes land on [m]."""
        return self.p(_LANDING_KEY[self.kind])

    @property
    def clear_height_m(self) -> float:
        """Top of the rim / lip the toe must clear [m]; a box's top."""
        if self.kind == "stool":
            return self.p("base.floor_top_m") + self.p("base.rim_height_m")
        if self.kind == "cart":
            return self.p("lower.top_m") + self.p("lower.lip_height_m")
        return self.p("box.height_m")

    @property
    def max_height_m(self) -> float:
        """L2 for the stool and cart: the seat's / upper shelf's underside [m], which the body
        must stay below; ``inf`` for a box (nothing above it)."""
        if self.kind == "stool":
            return self.p("seat.underside_m")
        if self.kind == "cart":
            return self.p("upper.underside_m")
        return math.inf

    @property
    def near_edge_x_m(self) -> float:
        """Object-frame x of the near rim's / lip's inner face; a box's near edge [m] (< 0)."""
        if self.kind == "stool":
            return -(self.p("base.radius_m") - self.p("base.rim_thickness_m"))
        if self.kind == "cart":
            return -(0.5 * self.p("footprint.length_m") - self.p("lower.lip_thickness_m"))
        return -0.5 * self.p("box.length_m")

    @property
    def near_outer_x_m(self) -> float:
        """Object-frame x of the near rim's / lip's outer face; a box's near edge [m] (< 0)."""
        if self.kind == "stool":
            return -self.p("base.radius_m")
        if self.kind == "cart":
            return -0.5 * self.p("footprint.length_m")
        return -0.5 * self.p("box.length_m")

    def cage_region(self) -> CageRegion:
        """Where a toe resting on the landing surface just inside the near rim / lip (a box:
        just behind its near edge) cages the object; see :class:`CageRegion`."""
        depth, w = self.p("cage.depth_m"), self.p("cage.half_width_m")
        z0 = self.landing_height_m
        z_min, z_max = z0 - self.p("cage.below_m"), z0 + self.p("cage.above_m")
        x0 = self.near_edge_x_m
        if self.kind == "stool":
            sides = int(self.p("base.rim_segments"))
            probe = CageRegion(x0, x0, -w, w, z_min, z_max, -x0, sides, depth)
            x_max = max(probe.near_face_x(w), probe.near_face_x(0.0)) + depth
            return CageRegion(x0, x_max, -w, w, z_min, z_max, -x0, sides, depth)
        return CageRegion(x0, x0 + depth, -w, w, z_min, z_max, depth_m=depth)

    def l_params(self, standoff_m: float) -> dict[str, float]:
        """Fig. 2's intrinsic parameters. L0 is the standoff (set by the case); L1 the landing
        height; L2 the maximum height (stool, cart) or, for a ledge, the horizontal limit
        surface: the depth of the top from its near edge [m]."""
        l2 = self.p("box.length_m") if self.kind == "box" else self.max_height_m
        return {"L0": float(standoff_m), "L1": self.landing_height_m, "L2": l2}

    # -- randomisation and recording ---------------------------------------------------
    def with_overrides(self, mapping: Mapping[str, Any]) -> "ObjectSpec":
        """A new validated spec with some parameters replaced. Keys are dotted
        (``"surface.lateral_friction"``) or nested dicts (``{"seat": {"mass_kg": 3}}``);
        ``"mass_scale"`` multiplies every ``*mass_kg`` parameter (applied after the others)."""
        params = copy.deepcopy(self.params)
        label = f"{_label(self)} (overrides)"
        scale = None
        for key, value in _flatten(mapping):
            if key == "mass_scale":
                scale = value
                continue
            if "." not in key:
                raise ObjectFileError(f"{label}: unknown key {key} (overrides take dotted keys "
                                      f"like surface.lateral_friction, or mass_scale)")
            table, sub = key.split(".", 1)
            params.setdefault(table, {})[sub] = value
        if scale is not None:
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (
                    0.0 < scale < math.inf):
                raise ObjectFileError(f"{label}: mass_scale = {scale!r} must be a positive number")
            for key in PARAMETERS[self.kind]:
                if key.endswith("mass_kg"):
                    table, sub = key.split(".", 1)
                    if isinstance(params.get(table, {}).get(sub), (int, float)):
                        params[table][sub] = params[table][sub] * scale
        raw = {"kind": self.kind, "name": self.name, **params}
        if self.description:
            raw["description"] = self.description
        return _spec_from_raw(raw, label, self.source)

    def to_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the object, for the trial record."""
        return {"kind": self.kind, "name": self.name,
                "source": str(self.source) if self.source else None,
                "params": copy.deepcopy(self.params)}


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> Iterable[tuple[str, Any]]:
    for k, v in mapping.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from _flatten(v, key + ".")
        else:
            yield key, v


def _label(spec: ObjectSpec) -> str:
    if spec.source is None:
        return spec.name
    return _source_label(spec.source)


def _source_label(path: Path) -> str:
    try:
        builtin_dir = Path(str(resources.files("objects").joinpath("data")))
        if path.parent.resolve() == builtin_dir.resolve():
            return f"objects/data/{path.name}"
    except Exception:  # pragma: no cover - exotic resource loaders
        pass
    return str(path)


# -- loading and validation -----------------------------------------------------------
def load_object(name_or_path: str | Path) -> ObjectSpec:
    """A built-in object by name (:data:`BUILTIN_OBJECTS`) or a user TOML file by path."""
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_OBJECTS:
        res = resources.files("objects").joinpath("data", f"{name_or_path}.toml")
        label = f"objects/data/{name_or_path}.toml"
        return _spec_from_text(res.read_text(encoding="utf-8"), label, Path(str(res)))
    path = Path(name_or_path)
    label = str(path)
    if not path.is_file():
        raise ObjectFileError(f"{label}: no such file, and not a built-in object "
                              f"({', '.join(BUILTIN_OBJECTS)})")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ObjectFileError(f"{label}: cannot read: {exc}") from None
    return _spec_from_text(text, label, path)


def _spec_from_text(text: str, label: str, source: Path | None) -> ObjectSpec:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = " ".join(str(exc).split())
        raise ObjectFileError(f"{label}: TOML syntax error: {msg}") from None
    return _spec_from_raw(raw, label, source)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _spec_from_raw(raw: Mapping[str, Any], label: str, source: Path | None) -> ObjectSpec:
    def fail(msg: str) -> None:
        raise ObjectFileError(f"{label}: {msg}")

    kind = raw.get("kind")
    if kind is None:
        fail(f"missing key kind (allowed: {', '.join(KINDS)})")
    if kind not in KINDS:
        fail(f"unknown kind {kind!r} (allowed: {', '.join(KINDS)})")
    name = raw.get("name")
    if name is None:
        fail("missing key name (a non-empty string)")
    if not isinstance(name, str) or not name.strip():
        fail(f"name = {name!r} has the wrong type (expected a non-empty string)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        fail(f"description = {description!r} has the wrong type (expected a string)")

    allowed = PARAMETERS[kind]
    tables: dict[str, list[str]] = {}
    for key in allowed:
        t, sub = key.split(".", 1)
        tables.setdefault(t, []).append(sub)

    # Unknown keys first (a typo shows up as unknown, not as a missing key).
    for top, value in raw.items():
        if top in TOP_LEVEL_KEYS:
            continue
        if top not in tables:
            fail(f"unknown key {top} (allowed keys for a {kind}: "
                 f"{', '.join(list(TOP_LEVEL_KEYS) + list(tables))})")
        if not isinstance(value, Mapping):
            fail(f"{top} = {value!r} has the wrong type (expected a table [{top}] with keys "
                 f"{', '.join(tables[top])})")
        for sub in value:
            if sub not in tables[top]:
                fail(f"unknown key {top}.{sub} (allowed keys: "
                     f"{', '.join(f'{top}.{s}' for s in tables[top])})")

    params: dict[str, dict[str, Any]] = {}
    for key, rng in allowed.items():
        t, sub = key.split(".", 1)
        if t not in raw or sub not in raw[t]:
            fail(f"missing key {key} (allowed {rng.text()})")
        v = raw[t][sub]
        if rng.integer:
            if not isinstance(v, int) or isinstance(v, bool):
                fail(f"{key} = {v!r} has the wrong type (expected an integer in {rng.text()})")
        elif not _is_number(v):
            fail(f"{key} = {v!r} has the wrong type (expected a number in {rng.text()})")
        if not rng.lo <= v <= rng.hi:
            fail(f"{key} = {v:g} is out of range {rng.text()}")
        params.setdefault(t, {})[sub] = v if rng.integer else float(v)

    spec = ObjectSpec(kind=kind, name=name, params=params, source=source,
                      description=description)
    problem = _cross_check(spec)
    if problem:
        fail(problem)
    return spec


def _cross_check(s: ObjectSpec) -> str | None:
    """The first inconsistency between keys, as a message naming them; None if consistent."""
    p = s.p

    def need(ok: bool, msg: str) -> str | None:
        return None if ok else msg

    checks: list[tuple[bool, str]] = []
    if s.wheeled:
        r_w = p("casters.wheel_radius_m")
        under = (p("base.floor_top_m") - p("base.thickness_m") if s.kind == "stool"
                 else p("lower.top_m") - p("lower.thickness_m"))
        under_key = "base" if s.kind == "stool" else "lower"
        top_key = "floor_top_m" if s.kind == "stool" else "top_m"
        checks.append((under - r_w >= 0.005,
                       f"casters.wheel_radius_m = {r_w:g} must be at least 0.005 m below the "
                       f"{under_key} underside ({under_key}.{top_key} - {under_key}.thickness_m"
                       f" = {under:g} m): the fork needs room between axle and swivel"))
    if s.kind == "stool":
        R, t = p("base.radius_m"), p("base.rim_thickness_m")
        a = R - t
        checks += [
            (t <= R / 4, f"base.rim_thickness_m = {t:g} must be at most base.radius_m / 4 "
                         f"= {R / 4:g} m"),
            (p("seat.underside_m") >= s.clear_height_m + 0.2,
             f"seat.underside_m = {p('seat.underside_m'):g} must be at least rim top + 0.2 m "
             f"= {s.clear_height_m + 0.2:g} m"),
            (p("casters.radius_m") + p("casters.trail_m") <= R,
             f"casters.radius_m + casters.trail_m = "
             f"{p('casters.radius_m') + p('casters.trail_m'):g} m must be within "
             f"base.radius_m = {R:g} m (casters under the base)"),
            (p("column.radius_m") < p("seat.radius_m"),
             f"column.radius_m = {p('column.radius_m'):g} must be less than seat.radius_m = "
             f"{p('seat.radius_m'):g} m"),
            (p("cage.half_width_m") < a,
             f"cage.half_width_m = {p('cage.half_width_m'):g} must be less than the rim's inner "
             f"radius base.radius_m - base.rim_thickness_m = {a:g} m"),
            (p("cage.depth_m") < a - p("column.radius_m"),
             f"cage.depth_m = {p('cage.depth_m'):g} must be less than the rim-to-column gap "
             f"{a - p('column.radius_m'):g} m"),
        ]
    elif s.kind == "cart":
        L, W = p("footprint.length_m"), p("footprint.width_m")
        lip = p("lower.lip_thickness_m")
        side = max(lip, p("posts.size_m"))
        checks += [
            (lip <= min(L, W) / 4, f"lower.lip_thickness_m = {lip:g} must be at most a quarter "
                                   f"of the shelf ({min(L, W) / 4:g} m)"),
            (p("posts.size_m") <= min(L, W) / 4,
             f"posts.size_m = {p('posts.size_m'):g} must be at most a quarter of the shelf "
             f"({min(L, W) / 4:g} m)"),
            (p("upper.underside_m") >= s.clear_height_m + 0.2,
             f"upper.underside_m = {p('upper.underside_m'):g} must be at least lip top + 0.2 m "
             f"= {s.clear_height_m + 0.2:g} m"),
            (p("casters.x_m") + p("casters.trail_m") <= L / 2,
             f"casters.x_m + casters.trail_m = {p('casters.x_m') + p('casters.trail_m'):g} m "
             f"must be within footprint.length_m / 2 = {L / 2:g} m (casters under the shelf)"),
            (p("casters.y_m") + p("casters.trail_m") <= W / 2,
             f"casters.y_m + casters.trail_m = {p('casters.y_m') + p('casters.trail_m'):g} m "
             f"must be within footprint.width_m / 2 = {W / 2:g} m (casters under the shelf)"),
            (p("cage.half_width_m") <= W / 2 - side,
             f"cage.half_width_m = {p('cage.half_width_m'):g} must be within the lip and posts "
             f"(footprint.width_m / 2 - {side:g} = {W / 2 - side:g} m)"),
            (p("cage.depth_m") < L - 2 * lip,
             f"cage.depth_m = {p('cage.depth_m'):g} must be less than the shelf's inner length "
             f"{L - 2 * lip:g} m"),
        ]
    else:
        L, W = p("box.length_m"), p("box.width_m")
        checks += [
            (p("cage.half_width_m") <= W / 2,
             f"cage.half_width_m = {p('cage.half_width_m'):g} must be within box.width_m / 2 "
             f"= {W / 2:g} m"),
            (p("cage.depth_m") <= L,
             f"cage.depth_m = {p('cage.depth_m'):g} must be within box.length_m = {L:g} m"),
        ]
    for ok, msg in checks:
        if not ok:
            return msg
    return None
