"""Parametric objects the robot pedipulates (Fig. 2 of the paper): a rolling stool, low and
high carts on swivel casters, and fixed boxes (ledges).

Every dimension lives in a TOML data file (built-ins in ``objects/data/``, or a user file);
:mod:`objects.model` validates it against one table of allowed ranges, :mod:`objects.urdf`
generates the URDF, :mod:`objects.world` places it in a pybullet world and reads its state.
Object frame: origin on the floor under the object's centre, x away from the robot (its near
side faces -x), z up; SI units.
"""

from objects.model import (
    BUILTIN_OBJECTS,
    KINDS,
    PARAMETERS,
    CageRegion,
    ObjectFileError,
    ObjectSpec,
    Range,
    load_object,
    ranges_markdown,
)
from objects.urdf import object_urdf_path, object_urdf_text
from objects.world import ObjectState, PlacedObject, place_object

__all__ = [
    "BUILTIN_OBJECTS", "KINDS", "PARAMETERS", "CageRegion", "ObjectFileError", "ObjectSpec",
    "ObjectState", "PlacedObject", "Range", "load_object", "object_urdf_path",
    "object_urdf_text", "place_object", "ranges_markdown",
]
