"""Minitaur in pybullet: the stepped backend.

Physics at ``physics_hz`` (1 kHz by default, or an integer multiple of the 1 kHz control rate;
torques are re-evaluated through the motor model at every physics step because pybullet's
TORQUE_CONTROL is cleared after each ``stepSimulation``). The four five-bar legs are closed
with point-to-point constraints as pybullet_envs does; the default velocity motors of the 8
motors and the 8 knees are disabled once at load; the 8 motors are driven in torque mode
through Minitaur's motor model (:mod:`robots.minitaur.motor`).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any, Sequence


import pybullet
import pybullet_data

from robots.backend import Backend, BackendError, Observation, Scene
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur import motor as M
from robots.minitaur.urdf import STOCK_URDF, untilted_urdf_path


class Engine:
    """One pybullet physics client: ``engine.f(...)`` calls ``pybullet.f(..., physicsClientId=id)``.

    Like pybullet_utils' BulletClient, without its connect options (which print
    "argv[0]=" on stdout and would spoil ``--json`` output)."""

    def __init__(self, mode: int) -> None:
        self.client_id = pybullet.connect(mode)
        if self.client_id < 0:
            raise BackendError("pybullet: cannot connect to a physics server")

    def __getattr__(self, name: str) -> Any:
        attr = getattr(pybullet, name)
        if callable(attr):
            return functools.partial(attr, physicsClientId=self.client_id)
        return attr

    def disconnect(self) -> None:
        pybullet.disconnect(physicsClientId=self.client_id)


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
        self._pb = Engine(pybullet.GUI if gui else pybullet.DIRECT)
        self._bind_hot_calls()
        self._obs = Observation()
        self._robot = -1
        self._plane = -1
        self._object_ids: list[int] = []
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        self._raw = [0.0] * 8
        self._t = 0.0
        self.placed: list[Any] = []
        self._obj_main: Any = None
        self._build_world()

    def _bind_hot_calls(self) -> None:
        """Module functions bound to our client: BulletClient's ``__getattr__`` costs ~1 µs a
        call, and the loop makes about ten calls a tick."""
        cid = self._pb.client_id
        bind = functools.partial
        self._get_base_pose = bind(pybullet.getBasePositionAndOrientation, physicsClientId=cid)
        self._get_base_vel = bind(pybullet.getBaseVelocity, physicsClientId=cid)
        self._get_joint_states = bind(pybullet.getJointStates, physicsClientId=cid)
        self._get_link_states = bind(pybullet.getLinkStates, physicsClientId=cid)
        self._get_contacts = bind(pybullet.getContactPoints, physicsClientId=cid)
        self._set_motors = bind(pybullet.setJointMotorControlArray, physicsClientId=cid)
        self._step_sim = bind(pybullet.stepSimulation, physicsClientId=cid)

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
        # A fresh world every trial: bullet keeps warm-start and contact caches across
        # steps, so reusing a world would make a trial depend on the one before it.
        self._build_world()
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
        self._place_objects(scene)
        self._t = 0.0
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        # Contact points exist only after collision detection: run it so the first
        # observation already reports the toes' contacts.
        pb.performCollisionDetection()
        return self.read()

    def _place_objects(self, scene: Scene) -> None:
        self.placed = []
        if scene.objects:
            from objects.world import place_object
        for so in scene.objects:
            placed = place_object(self._pb, so.spec, so.x_m, so.y_m, so.yaw_rad)
            placed.set_dynamics(mass_scale=so.mass_scale, lateral_friction=so.lateral_friction)
            self.placed.append(placed)
        self._object_ids = [p.body_id for p in self.placed]
        self._obj_main = self.placed[0] if self.placed else None

    # -- per tick ----------------------------------------------------------------------
    def read(self) -> Observation:
        """The observation, updated in place. Toe positions need a forward-kinematics pass:
        without it pybullet returns the link frames from before the last step (~4 mm stale)."""
        rob, o = self._robot, self._obs
        o.t_s = self._t
        pos, orn = self._get_base_pose(rob)
        lin, ang = self._get_base_vel(rob)
        roll, pitch, yaw = pybullet.getEulerFromQuaternion(orn)
        o.x, o.y, o.z = pos
        o.phi = -pitch  # pybullet's rotation about +y is nose-down
        o.roll, o.yaw = roll, yaw
        o.xd, o.yd, o.zd = lin
        o.phid = -ang[1]
        o.roll_rate, o.yaw_rate = ang[0], ang[2]
        states = self._get_joint_states(rob, self._motor_ids)
        dirs = C.MOTOR_DIRECTIONS
        for k in range(8):
            s = states[k]
            o.q[k] = dirs[k] * s[0]
            o.qd[k] = dirs[k] * s[1]
        for li, ls in enumerate(self._get_link_states(rob, self._toe_link, computeForwardKinematics=1)):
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
        mask = gmask = 0
        leg_of = self._lower_leg_of
        for c in self._get_contacts(bodyA=rob):
            link, body, fn = c[3], c[2], c[9]
            li = leg_of.get(link)
            if body == self._plane:
                if li is None:
                    o.other_ground_contact = True
                    gmask |= 1 << (link if link >= 0 else 31)
                else:
                    o.toe_ground[li] = True
                    o.toe_ground_fn[li] += fn
            elif body != rob:
                mask |= 1 << (link if link >= 0 else 31)
                if li is None:
                    o.other_object_contact = True
                else:
                    o.toe_object[li] = True
                    o.toe_object_fn[li] += fn
        o.object_contact_links = mask
        o.ground_contact_links = gmask
        if self._obj_main is not None:
            st = self._obj_main.state()
            o.obj_x, o.obj_y, o.obj_z, o.obj_yaw = st.x, st.y, st.z, st.yaw
            o.obj_xd, o.obj_yd, o.obj_yaw_rate = st.xd, st.yd, st.yaw_rate
        return o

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
        rob, ids = self._robot, self._motor_ids
        dirs = C.MOTOR_DIRECTIONS
        raw = self._raw
        set_motors, step_sim, ctrl = self._set_motors, self._step_sim, pybullet.TORQUE_CONTROL
        try:
            for sub in range(self._substeps):
                if sub:  # later substeps: the shaft speed has changed under the held PWM
                    js = self._get_joint_states(rob, ids)
                    for k in range(8):
                        self._tau[k] = M.torque_from_pwm(self._pwm[k], dirs[k] * js[k][1])
                for k in range(8):
                    raw[k] = dirs[k] * self._tau[k]
                set_motors(rob, ids, ctrl, forces=raw)
                step_sim()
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
            "contact_link_bits": self.link_names(),
        }

    def link_names(self) -> dict[int, str]:
        """Bit of ``Observation.object_contact_links`` / ``ground_contact_links`` -> link name."""
        n = self._pb.getNumJoints(self._robot)
        names = {i: self._pb.getJointInfo(self._robot, i)[12].decode() for i in range(n)}
        names[31] = "base_chassis_link"
        return names

    def robot_id(self) -> int:
        return self._robot

    def client(self) -> "Engine":
        """The engine handle, for tests and object placement (never for controllers)."""
        return self._pb

    def bare_step_rate(self, raw_torques: Sequence[Sequence[float]]) -> tuple[float, float]:
        """Steps/s of this same world with no controller: the given per-step raw joint
        torques (e.g. a trial's recorded applied torques) are replayed open loop, so the
        engine sees a comparable motion and contact load; no reads, no motor model.
        Returns (per wall second, per CPU second of this process)."""
        rob, ids = self._robot, self._motor_ids
        set_motors, step_sim, ctrl = self._set_motors, self._step_sim, pybullet.TORQUE_CONTROL
        t0, c0 = time.perf_counter(), time.process_time()
        for raw in raw_torques:
            for _ in range(self._substeps):
                set_motors(rob, ids, ctrl, forces=raw)
                step_sim()
        n = len(raw_torques)
        return n / (time.perf_counter() - t0), n / max(time.process_time() - c0, 1e-9)

    def raw_torques(self, tau: Sequence[float]) -> list[float]:
        """Our-convention motor torques [N*m] -> pybullet's joint torques (direction signs)."""
        return [d * t for d, t in zip(C.MOTOR_DIRECTIONS, tau)]

    def close(self) -> None:
        try:
            self._pb.disconnect()
        except pybullet.error:
            pass

