"""Placing an object in a pybullet world and reading its ground-truth state.

``client`` is anything with pybullet's functions bound to one physics client, e.g.
:class:`robots.minitaur.pybullet_backend.Engine` or pybullet_utils' ``BulletClient``.

pybullet quirks handled here (measured on pybullet 3.2.7):

* ``loadURDF``'s ``basePosition`` places the base *link* frame, but
  ``getBasePositionAndOrientation`` / ``getBaseVelocity`` report the base's centre of mass
  (its inertial frame). :meth:`PlacedObject.state` converts back to the object frame, whose
  origin is the base link's origin on the floor.
* Every revolute joint of a loaded URDF comes with a velocity motor (target 0) that locks it.
  We keep that motor with its force limit set to the data file's joint friction torque, so it
  acts as dry friction; ``force=0`` would leave the joint free.
* The URDF's ``<dynamics damping>`` is applied as viscous joint damping (the same value
  ``changeDynamics(jointDamping=...)`` sets); ``<dynamics friction>`` is read into
  ``getJointInfo`` but has no effect, hence the motor above.
* Bullet damps every link's motion by default (linear and angular damping 0.04, applied as
  ``m v (k + k |v|)``): that is drag no real stool has, so objects get 0; rolling resistance
  comes only from the joints' friction and damping.
* Cylinders are loaded as implicit cylinders (``URDF_USE_IMPLICIT_CYLINDER``) so that wheels
  roll smoothly instead of as polygons.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import pybullet

from objects.model import ObjectSpec
from objects.urdf import object_urdf_path


@dataclasses.dataclass
class ObjectState:
    """The object frame's origin in the world [m, rad, m/s, rad/s] (z up, yaw about z)."""

    x: float
    y: float
    z: float
    yaw: float
    xd: float
    yd: float
    yaw_rate: float
    zd: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0


def _qmul(a: tuple, b: tuple) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _qrot(q: tuple, v: tuple) -> tuple[float, float, float]:
    """Rotate vector v by unit quaternion q = (x, y, z, w)."""
    qx, qy, qz, qw = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (vx + qw * tx + qy * tz - qz * ty,
            vy + qw * ty + qz * tx - qx * tz,
            vz + qw * tz + qx * ty - qy * tx)


class PlacedObject:
    """An object in a pybullet world: its body, its spec, its state in the object frame."""

    def __init__(self, client: Any, body_id: int, spec: ObjectSpec) -> None:
        self.client = client
        self.body_id = body_id
        self.spec = spec
        #: The spec's cage region (object frame), computed once.
        self.cage = spec.cage_region()
        cid = getattr(client, "client_id", getattr(client, "_client", 0))
        # Bound once (read every control tick): a partial costs less per call than a lambda.
        self._pose = functools.partial(pybullet.getBasePositionAndOrientation, body_id, physicsClientId=cid)
        self._vel = functools.partial(pybullet.getBaseVelocity, body_id, physicsClientId=cid)
        self.n_links = client.getNumJoints(body_id)
        self.links = list(range(-1, self.n_links))
        # The base's inertial frame in its link frame, inverted: link = com * inv(inertial).
        info = client.getDynamicsInfo(body_id, -1)
        ipos, iorn = info[3], info[4]
        inv_pos, inv_orn = client.invertTransform(ipos, iorn)
        self._inv_pos = tuple(inv_pos)
        self._inv_orn = tuple(inv_orn)
        self._nominal = {i: (client.getDynamicsInfo(body_id, i)[0],
                             tuple(client.getDynamicsInfo(body_id, i)[2])) for i in self.links}
        self.joint_ids = [j for j in range(self.n_links)
                          if client.getJointInfo(body_id, j)[2] == pybullet.JOINT_REVOLUTE]

    # -- state --------------------------------------------------------------------------
    def _frame(self) -> tuple[tuple[float, float, float], tuple, tuple[float, float, float]]:
        """(origin, orientation, centre of mass of the base) in the world."""
        com, orn = self._pose()
        off = _qrot(orn, self._inv_pos)
        origin = (com[0] + off[0], com[1] + off[1], com[2] + off[2])
        return origin, _qmul(orn, self._inv_orn), com

    def state(self) -> ObjectState:
        """Pose and velocity of the object frame's origin (ground truth)."""
        origin, q, com = self._frame()
        (vx, vy, vz), (wx, wy, wz) = self._vel()
        rx, ry, rz = origin[0] - com[0], origin[1] - com[1], origin[2] - com[2]
        qx, qy, qz, qw = q
        roll, pitch, yaw = pybullet.getEulerFromQuaternion(q)
        return ObjectState(
            x=origin[0], y=origin[1], z=origin[2], yaw=yaw,
            xd=vx + wy * rz - wz * ry, yd=vy + wz * rx - wx * rz, yaw_rate=wz,
            zd=vz + wx * ry - wy * rx, roll=roll, pitch=pitch,
        )

    def planar_state(self) -> tuple[float, float, float, float, float, float, float]:
        """(x, y, z, yaw, xd, yd, yaw_rate) of :meth:`state`, the same arithmetic without the
        record object (read every control tick) [m, rad, m/s, rad/s]."""
        com, orn = self._pose()
        (vx, vy, vz), (wx, wy, wz) = self._vel()
        off = _qrot(orn, self._inv_pos)
        ox, oy, oz = com[0] + off[0], com[1] + off[1], com[2] + off[2]
        rx, ry, rz = ox - com[0], oy - com[1], oz - com[2]
        yaw = pybullet.getEulerFromQuaternion(_qmul(orn, self._inv_orn))[2]
        return ox, oy, oz, yaw, vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, wz

    def world_to_object(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """A world point [m] in the object frame."""
        origin, (qx, qy, qz, qw), _ = self._frame()
        return _qrot((-qx, -qy, -qz, qw), (x - origin[0], y - origin[1], z - origin[2]))

    def object_to_world(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """An object-frame point [m] in the world."""
        origin, q, _ = self._frame()
        d = _qrot(q, (x, y, z))
        return origin[0] + d[0], origin[1] + d[1], origin[2] + d[2]

    def in_cage(self, x: float, y: float, z: float) -> bool:
        """Whether a world point (a toe) lies in the object's cage region."""
        return self.cage.contains(*self.world_to_object(x, y, z))

    def com_world(self) -> tuple[float, float, float]:
        """The whole object's centre of mass in the world [m]."""
        c = self.client
        base_com, _ = self._pose()
        total = self._mass(-1)
        acc = [total * v for v in base_com]
        if self.n_links:
            for i, ls in zip(range(self.n_links), c.getLinkStates(self.body_id, list(range(self.n_links)))):
                m = self._mass(i)
                total += m
                for k in range(3):
                    acc[k] += m * ls[0][k]
        if total <= 0.0:
            return tuple(base_com)
        return acc[0] / total, acc[1] / total, acc[2] / total

    def _mass(self, link: int) -> float:
        return self.client.getDynamicsInfo(self.body_id, link)[0]

    def total_mass_kg(self) -> float:
        """The mass pybullet simulates [kg] (0 for a fixed box)."""
        return sum(self._mass(i) for i in self.links)

    # -- randomisation --------------------------------------------------------------------
    def set_dynamics(self, mass_scale: float = 1.0, lateral_friction: float | None = None) -> None:
        """Scale every link's mass (and inertia) from its nominal value by ``mass_scale`` and
        set the lateral friction of all links (None: the spec's ``surface.lateral_friction``).
        Absolute, not cumulative: calling it twice with the same arguments changes nothing."""
        if not mass_scale > 0.0:
            raise ValueError(f"mass_scale = {mass_scale!r} must be positive")
        mu = self.spec.p("surface.lateral_friction") if lateral_friction is None else lateral_friction
        for i in self.links:
            m0, i0 = self._nominal[i]
            if m0 > 0.0:
                self.client.changeDynamics(self.body_id, i, mass=m0 * mass_scale,
                                           localInertiaDiagonal=[v * mass_scale for v in i0],
                                           lateralFriction=mu)
            else:
                self.client.changeDynamics(self.body_id, i, lateralFriction=mu)

    def remove(self) -> None:
        self.client.removeBody(self.body_id)


def place_object(client: Any, spec: ObjectSpec, x_m: float, y_m: float = 0.0,
                 yaw_rad: float = 0.0) -> PlacedObject:
    """Load ``spec`` with its object-frame origin at (x_m, y_m) on the floor, turned by
    ``yaw_rad`` about z; wheels touch the floor, joints get their friction and damping."""
    path = object_urdf_path(spec)
    fixed = not spec.wheeled
    body = client.loadURDF(
        str(path), basePosition=[x_m, y_m, 0.0],
        baseOrientation=pybullet.getQuaternionFromEuler([0.0, 0.0, yaw_rad]),
        useFixedBase=fixed, flags=pybullet.URDF_USE_IMPLICIT_CYLINDER,
    )
    placed = PlacedObject(client, body, spec)
    if placed.joint_ids:
        friction = spec.p("casters.joint_friction_nm")
        n = len(placed.joint_ids)
        client.setJointMotorControlArray(body, placed.joint_ids, pybullet.VELOCITY_CONTROL,
                                         targetVelocities=[0.0] * n, forces=[friction] * n)
    if not fixed:
        for i in placed.links:
            client.changeDynamics(body, i, linearDamping=0.0, angularDamping=0.0)
    return placed
