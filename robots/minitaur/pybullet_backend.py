"""Minitaur in pybullet: the stepped backend.

Physics at ``physics_hz`` (1 kHz by default, or an integer multiple of the 1 kHz control rate;
torques are re-evaluated through the motor model at every physics step because pybullet's
TORQUE_CONTROL is cleared after each ``stepSimulation``). The four five-bar legs are closed
with point-to-point constraints as pybullet_envs does; the default velocity motors of the 8
motors and the 8 knees are disabled once at load; the 8 motors are driven in torque mode
through Minitaur's motor model (:mod:`robots.minitaur.motor`).
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import pybullet
import pybullet_data
from pybullet_utils import bullet_client

from robots.backend import Backend, BackendError, Observation, Scene
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur import motor as M
from robots.minitaur.urdf import STOCK_URDF, untilted_urdf_path


class PybulletBackend(Backend):
    """Minitaur on a plane in pybullet (headless ``DIRECT`` unless ``gui``)."""

    name = "pybullet"
    clocked = False

    def __init__(
        self,
        *,
        gui: bool = False,
        physics_hz: int = 1000,
        control_hz: int = 1000,
        solver_iterations: int = 50,
        knee_constraint_force_n: float = 10000.0,
        untilted: bool = True,
    ) -> None:
        if physics_hz % control_hz:
            raise ValueError("physics_hz must be an integer multiple of control_hz")
        self.control_dt_s = 1.0 / control_hz
        self._substeps = physics_hz // control_hz
        self.physics_hz = physics_hz
        self.solver_iterations = solver_iterations
        self.knee_constraint_force_n = knee_constraint_force_n
        self.untilted = untilted
        self._gui = gui
        self._pb = bullet_client.BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self._obs = Observation()
        self._robot = -1
        self._plane = -1
        self._object_ids: list[int] = []
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        self._raw = [0.0] * 8
        self._t = 0.0
        self.last_other_ground_link: int | None = None
        self._build_world()

    # -- world construction -------------------------------------------------------------
    def _build_world(self) -> None:
        pb = self._pb
        pb.resetSimulation()
        pb.setAdditionalSearchPath(pybullet_data.getDataPath())
        pb.setGravity(0, 0, -C.GRAVITY_MPS2)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / self.physics_hz, numSolverIterations=self.solver_iterations
        )
        self._plane = pb.loadURDF("plane.urdf")
        urdf = str(untilted_urdf_path() if self.untilted else STOCK_URDF)
        self._robot = pb.loadURDF(urdf, [0, 0, 0.2])
        rob = self._robot
        joints = {pb.getJointInfo(rob, i)[1].decode(): i for i in range(pb.getNumJoints(rob))}
        links = {pb.getJointInfo(rob, i)[12].decode(): i for i in range(pb.getNumJoints(rob))}
        self._joint_ids = joints
        self._motor_ids = [joints[n] for n in C.MOTOR_NAMES]
        self._knee_ids: list[tuple[int, int]] = []  # (L, R) per leg
        self._toe_link = []  # lower-leg R link per leg: its tip is the toe
        self._lower_leg_of: dict[int, int] = {}  # link index -> leg index
        for li, leg in enumerate(C.LEG_NAMES):
            kl, kr = joints[f"knee_{leg}L_link"], joints[f"knee_{leg}R_link"]
            self._knee_ids.append((kl, kr))
            self._toe_link.append(links[f"lower_leg_{leg}R_link"])
            self._lower_leg_of[links[f"lower_leg_{leg}R_link"]] = li
            self._lower_leg_of[links[f"lower_leg_{leg}L_link"]] = li
            cid = pb.createConstraint(
                rob, kr, rob, kl, pybullet.JOINT_POINT2POINT, [0, 0, 0],
                C.KNEE_CONSTRAINT_POINT_RIGHT, C.KNEE_CONSTRAINT_POINT_LEFT,
            )
            pb.changeConstraint(cid, maxForce=self.knee_constraint_force_n)
        free = self._motor_ids + [k for pair in self._knee_ids for k in pair]
        # Disable the default velocity motors once (a body id, not a joint id, goes first).
        pb.setJointMotorControlArray(
            rob, free, pybullet.VELOCITY_CONTROL, targetVelocities=[0.0] * len(free),
            forces=[0.0] * len(free),
        )

    def set_ground_friction(self, mu: float) -> None:
        """Lateral friction of the plane. Bullet multiplies the two bodies' coefficients and
        the URDF's toes carry 1.0, so the toe-ground friction is ``mu``."""
        self._pb.changeDynamics(self._plane, -1, lateralFriction=mu)

    def reset(self, scene: Scene) -> Observation:
        pb = self._pb
        rob = self._robot
        r0, th0 = scene.start_extension_m, scene.start_leg_angle_rad
        phi0 = scene.start_pitch_rad
        for li in range(4):
            side = C.LEG_SIDE[li]
            # Keep the legs vertical in the world whatever the start pitch.
            ql, qr = K.motor_angles(r0, th0 - phi0, side)
            qm = 0.5 * (ql + qr)
            knee = K.knee_angle(qm)
            for k, q in ((2 * li, ql), (2 * li + 1, qr)):
                d = C.MOTOR_DIRECTIONS[k]
                pb.resetJointState(rob, self._motor_ids[k], d * q, 0.0)
            kl, kr = self._knee_ids[li]
            pb.resetJointState(rob, kl, C.MOTOR_DIRECTIONS[2 * li] * knee, 0.0)
            pb.resetJointState(rob, kr, C.MOTOR_DIRECTIONS[2 * li + 1] * knee, 0.0)
        # Start with the toes a hair (0.5 mm) above the plane; the behavior's first mode settles.
        z0 = r0 * math.cos(th0) + C.HIP_X_M * abs(math.sin(phi0)) + 0.0005
        quat = pb.getQuaternionFromEuler([0.0, -phi0, scene.start_yaw_rad])
        pb.resetBasePositionAndOrientation(rob, [scene.start_x_m, 0.0, z0], quat)
        pb.resetBaseVelocity(rob, [0, 0, 0], [0, 0, 0])
        self.set_ground_friction(scene.ground_friction)
        self._t = 0.0
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        # Contacts are those of the last step until collision detection runs again: refresh
        # them so the first observation does not report the previous trial's contacts.
        pb.performCollisionDetection()
        return self.read()

    # -- per tick ----------------------------------------------------------------------
    def read(self) -> Observation:
        pb, rob, o = self._pb, self._robot, self._obs
        o.t_s = self._t
        pos, orn = pb.getBasePositionAndOrientation(rob)
        lin, ang = pb.getBaseVelocity(rob)
        roll, pitch, yaw = pb.getEulerFromQuaternion(orn)
        o.x, o.y, o.z = pos
        o.phi = -pitch  # pybullet's rotation about +y is nose-down
        o.roll, o.yaw = roll, yaw
        o.xd, o.yd, o.zd = lin
        o.phid = -ang[1]
        o.roll_rate, o.yaw_rate = ang[0], ang[2]
        states = pb.getJointStates(rob, self._motor_ids)
        dirs = C.MOTOR_DIRECTIONS
        for k in range(8):
            s = states[k]
            o.q[k] = dirs[k] * s[0]
            o.qd[k] = dirs[k] * s[1]
        for li, ls in enumerate(pb.getLinkStates(rob, self._toe_link, computeForwardKinematics=1)):
            (px, py, pz), (qx, qy, qz, qw) = ls[4], ls[5]
            tip = C.TOE_IN_LOWER_LEG[2]
            tp = o.toe_pos[li]
            # Link z axis (third column of the rotation matrix) times the tip offset.
            tp[0] = px + tip * 2.0 * (qx * qz + qw * qy)
            # +7.5 mm in y: midway between the leg's two lower links (its R and L tips).
            tp[1] = py + tip * 2.0 * (qy * qz - qw * qx) + 0.0075
            tp[2] = pz + tip * (1.0 - 2.0 * (qx * qx + qy * qy))
        for li in range(4):
            o.toe_ground[li] = False
            o.toe_ground_fn[li] = 0.0
            o.toe_object[li] = False
            o.toe_object_fn[li] = 0.0
        o.other_ground_contact = False
        o.other_object_contact = False
        leg_of = self._lower_leg_of
        for c in pb.getContactPoints(bodyA=rob):
            link, body, fn = c[3], c[2], c[9]
            li = leg_of.get(link)
            if body == self._plane:
                if li is None:
                    o.other_ground_contact = True
                    self.last_other_ground_link = link
                else:
                    o.toe_ground[li] = True
                    o.toe_ground_fn[li] += fn
            elif body != rob:
                if li is None:
                    o.other_object_contact = True
                else:
                    o.toe_object[li] = True
                    o.toe_object_fn[li] += fn
        return o

    def motor_torque_bounds(self, out_lo: list[float], out_hi: list[float]) -> None:
        qd = self._obs.qd
        for k in range(8):
            out_lo[k], out_hi[k] = M.torque_bounds(qd[k])

    def apply(self, tau_cmd: Sequence[float]) -> Sequence[float]:
        # The driver turns each request into a duty cycle and holds it for the control
        # period; what the motor gives follows from the model at the shaft's speed.
        qd = self._obs.qd
        for k in range(8):
            pwm = M.pwm_for_torque(tau_cmd[k], qd[k])
            self._pwm[k] = pwm
            self._tau[k] = M.torque_from_pwm(pwm, qd[k])
        return self._tau

    def step(self) -> None:
        pb, rob = self._pb, self._robot
        dirs = C.MOTOR_DIRECTIONS
        raw = self._raw
        try:
            for sub in range(self._substeps):
                if sub:  # later substeps: the shaft speed has changed under the held PWM
                    js = pb.getJointStates(rob, self._motor_ids)
                    for k in range(8):
                        self._tau[k] = M.torque_from_pwm(self._pwm[k], dirs[k] * js[k][1])
                for k in range(8):
                    raw[k] = dirs[k] * self._tau[k]
                pb.setJointMotorControlArray(rob, self._motor_ids, pybullet.TORQUE_CONTROL, forces=raw)
                pb.stepSimulation()
        except pybullet.error as exc:  # the engine went away
            raise BackendError(f"pybullet: {exc}") from exc
        self._t += self.control_dt_s
        if self._gui:
            time.sleep(self.control_dt_s)

    # -- extras ------------------------------------------------------------------------
    def engine_info(self) -> dict[str, Any]:
        return {
            "backend": self.name,
            "engine": "pybullet " + str(pybullet.getAPIVersion()),
            "physics_hz": self.physics_hz,
            "control_hz": round(1.0 / self.control_dt_s),
            "solver_iterations": self.solver_iterations,
            "knee_constraint_force_n": self.knee_constraint_force_n,
            "urdf": "minitaur.urdf, side-chassis tilt removed" if self.untilted else "minitaur.urdf (stock)",
        }

    def robot_id(self) -> int:
        return self._robot

    def client(self) -> bullet_client.BulletClient:
        """The engine handle, for tests and object placement (never for controllers)."""
        return self._pb

    def bare_step_rate(self, n_steps: int) -> float:
        """Steps/s of this same world with fixed zero torques and no controller or reads."""
        pb, rob, ids = self._pb, self._robot, self._motor_ids
        zeros = [0.0] * 8
        t0 = time.perf_counter()
        for _ in range(n_steps):
            pb.setJointMotorControlArray(rob, ids, pybullet.TORQUE_CONTROL, forces=zeros)
            pb.stepSimulation()
        return n_steps / (time.perf_counter() - t0)

    def close(self) -> None:
        try:
            self._pb.disconnect()
        except pybullet.error:
            pass

