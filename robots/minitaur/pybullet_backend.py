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

import numpy as np

from robots.backend import TOE_TIP_RADIUS_M, Backend, BackendError, Observation, Scene, Truth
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
        estimate_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        """``estimate_noise``: standard deviations of the state estimate's Gaussian noise
        (position [m], velocity [m/s], attitude [rad], rates [rad/s]); zeros: exact."""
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
        self._truth = Truth()
        if len(estimate_noise) != 4 or any(not (0.0 <= float(s) < 1.0) for s in estimate_noise):
            raise ValueError("estimate_noise needs four standard deviations in [0, 1)")
        self.estimate_noise = tuple(float(s) for s in estimate_noise)
        self._noise: np.random.Generator | None = None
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
        self._mass_properties(links)
        free = self._motor_ids + [k for pair in self._knee_ids for k in pair]
        # Disable the default velocity motors once (a body id, not a joint id, goes first).
        pb.setJointMotorControlArray(
            rob, free, pybullet.VELOCITY_CONTROL, targetVelocities=[0.0] * len(free),
            forces=[0.0] * len(free),
        )

    def _mass_properties(self, links: dict[str, int]) -> None:
        """Masses of the 16 leg links and of the body-fixed rest (base, chassis, motors) with
        the rest's COM offset in the base frame, for the whole-robot COM (truth)."""
        pb, rob = self._pb, self._robot
        pos, orn = pb.getBasePositionAndOrientation(rob)
        inv_pos, inv_orn = pb.invertTransform(pos, orn)
        self._leg_links: list[int] = []
        self._leg_mass: list[float] = []
        self._toe_slot: list[int] = []  # per leg link: its leg's index if its tip is the toe, else -1
        toe_of = {idx: li for li, idx in enumerate(self._toe_link)}
        fixed_m = pb.getDynamicsInfo(rob, -1)[0]
        acc = [0.0, 0.0, 0.0]  # base COM at the base frame's origin (its inertial origin)
        for name, idx in sorted(links.items(), key=lambda kv: kv[1]):
            m = pb.getDynamicsInfo(rob, idx)[0]
            if "_leg_" in name:
                self._leg_links.append(idx)
                self._leg_mass.append(m)
                self._toe_slot.append(toe_of.get(idx, -1))
                continue
            com = pb.getLinkState(rob, idx, computeForwardKinematics=1)[0]
            local, _ = pb.multiplyTransforms(inv_pos, inv_orn, com, [0, 0, 0, 1])
            fixed_m += m
            for k in range(3):
                acc[k] += m * local[k]
        if len(set(self._leg_mass)) != 1:
            raise BackendError("pedictl expects Minitaur's 16 leg links to weigh the same")
        self._leg_link_mass = self._leg_mass[0]
        # Per leg: the index, among the 16 leg links, of the lower link whose tip is the toe.
        self._toe_slot_of_leg = [self._toe_slot.index(li) for li in range(4)]
        self._fixed_mass = fixed_m
        self._fixed_offset = tuple(a / fixed_m for a in acc) if fixed_m > 0 else (0.0, 0.0, 0.0)
        self._total_mass = fixed_m + sum(self._leg_mass)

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
        self._noise = np.random.default_rng(scene.noise_seed) if any(self.estimate_noise) else None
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
        """Query the world once for this tick; fill the truth and the observation in place.

        Toe positions need a forward-kinematics pass: without it pybullet returns the link
        frames from before the last step (~4 mm stale). The 16 leg links are read in one call,
        with their velocities, for the toes and the whole-robot COM alike."""
        rob, tr = self._robot, self._truth
        tr.t_s = self._t
        pos, orn = self._get_base_pose(rob)
        lin, ang = self._get_base_vel(rob)
        roll, pitch, yaw = pybullet.getEulerFromQuaternion(orn)
        tr.x, tr.y, tr.z = pos
        tr.phi = -pitch  # pybullet's rotation about +y is nose-down
        tr.roll, tr.yaw = roll, yaw
        tr.xd, tr.yd, tr.zd = lin
        tr.phid = -ang[1]
        tr.roll_rate, tr.yaw_rate = ang[0], ang[2]
        o = self._obs
        o.t_s = self._t
        states = self._get_joint_states(rob, self._motor_ids)
        dirs = C.MOTOR_DIRECTIONS
        for k in range(8):
            s = states[k]
            o.q[k] = dirs[k] * s[0]
            o.qd[k] = dirs[k] * s[1]
        # Whole-robot COM: the body-fixed links (base, chassis, motors) as one mass at a fixed
        # offset in the base frame, plus the 16 leg links at their own COMs.
        qx, qy, qz, qw = orn
        ox, oy, oz = self._fixed_offset
        # Rotate the body-fixed offset into the world (quaternion rotation, expanded).
        wx = (1 - 2 * (qy * qy + qz * qz)) * ox + 2 * (qx * qy - qz * qw) * oy + 2 * (qx * qz + qy * qw) * oz
        wy = 2 * (qx * qy + qz * qw) * ox + (1 - 2 * (qx * qx + qz * qz)) * oy + 2 * (qy * qz - qx * qw) * oz
        wz = 2 * (qx * qz - qy * qw) * ox + 2 * (qy * qz + qx * qw) * oy + (1 - 2 * (qx * qx + qy * qy)) * oz
        mf = self._fixed_mass
        cx, cy, cz = mf * (pos[0] + wx), mf * (pos[1] + wy), mf * (pos[2] + wz)
        # Velocity of the fixed part's COM: v + omega x offset.
        cvx = mf * (lin[0] + ang[1] * wz - ang[2] * wy)
        cvy = mf * (lin[1] + ang[2] * wx - ang[0] * wz)
        cvz = mf * (lin[2] + ang[0] * wy - ang[1] * wx)
        states = self._get_link_states(rob, self._leg_links, computeLinkVelocity=1, computeForwardKinematics=1)
        # The 16 leg links weigh the same (checked at load): sum, then weigh once.
        sx = sy = sz = svx = svy = svz = 0.0
        for ls in states:
            p, v = ls[0], ls[6]
            sx += p[0]
            sy += p[1]
            sz += p[2]
            svx += v[0]
            svy += v[1]
            svz += v[2]
        m = self._leg_link_mass
        cx += m * sx
        cy += m * sy
        cz += m * sz
        cvx += m * svx
        cvy += m * svy
        cvz += m * svz
        tip = C.TOE_IN_LOWER_LEG[2]
        for li, j in enumerate(self._toe_slot_of_leg):
            (px, py, pz), (lx, ly, lz, lw) = states[j][4], states[j][5]
            tp = tr.toe_pos[li]
            # Link z axis (third column of the rotation matrix) times the tip offset.
            tp[0] = px + tip * 2.0 * (lx * lz + lw * ly)
            # +7.5 mm in y: midway between the leg's two lower links (its R and L tips).
            tp[1] = py + tip * 2.0 * (ly * lz - lw * lx) + 0.0075
            tp[2] = pz + tip * (1.0 - 2.0 * (lx * lx + ly * ly))
        inv = 1.0 / self._total_mass
        tr.com_x, tr.com_y, tr.com_z = cx * inv, cy * inv, cz * inv
        tr.com_xd, tr.com_yd, tr.com_zd = cvx * inv, cvy * inv, cvz * inv
        self._read_contacts()
        if self._obj_main is not None:
            st = self._obj_main.state()
            tr.obj_x, tr.obj_y, tr.obj_z, tr.obj_yaw = st.x, st.y, st.z, st.yaw
            tr.obj_xd, tr.obj_yd, tr.obj_yaw_rate = st.xd, st.yd, st.yaw_rate
        self._estimate()
        return o

    def _read_contacts(self) -> None:
        """Sort every contact of the robot: a toe tip (within TOE_TIP_RADIUS_M of its lower
        leg's distal end) on the ground or an object, or another link (bitmask). The sensed
        toe contact is any contact on the lower leg, as a robot's leg-force estimate gives."""
        tr, o = self._truth, self._obs
        for li in range(4):
            tr.tip_ground[li] = tr.tip_object[li] = False
            tr.tip_ground_fn[li] = tr.tip_object_fn[li] = tr.tip_object_fx[li] = 0.0
            o.toe_contact[li] = False
        omask = gmask = 0
        zmax = 0.0
        leg_of, plane, rob = self._lower_leg_of, self._plane, self._robot
        r2 = TOE_TIP_RADIUS_M * TOE_TIP_RADIUS_M
        for c in self._get_contacts(bodyA=rob):
            link, body, fn = c[3], c[2], c[9]
            # Bullet also reports points a few mm apart (within its contact margin) with no
            # force: only touching points (penetrating, or carrying a force) are contacts.
            if body == rob or (c[8] > 0.0 and fn <= 0.0):
                continue
            li = leg_of.get(link)
            at_tip = False
            if li is not None:
                o.toe_contact[li] = True
                pa, tp = c[5], tr.toe_pos[li]
                dx, dy, dz = pa[0] - tp[0], pa[1] - tp[1], pa[2] - tp[2]
                at_tip = dx * dx + dy * dy + dz * dz <= r2
            if body == plane:
                if at_tip:
                    tr.tip_ground[li] = True
                    tr.tip_ground_fn[li] += fn
                else:
                    gmask |= 1 << (link if link >= 0 else 31)
            else:
                z = c[6][2]
                if z > zmax:
                    zmax = z
                if at_tip:
                    tr.tip_object[li] = True
                    tr.tip_object_fn[li] += fn
                    # The force on the robot (body A) is fn n - f1 d1 - f2 d2 (n: contactNormalOnB);
                    # the toe puts its opposite on the object.
                    tr.tip_object_fx[li] -= fn * c[7][0] - c[10] * c[11][0] - c[12] * c[13][0]
                else:
                    omask |= 1 << (link if link >= 0 else 31)
        tr.ground_links = gmask
        tr.object_links = omask
        tr.object_contact_z_max = zmax

    def _estimate(self) -> None:
        """The controller's body state: the truth, plus Gaussian noise when configured."""
        tr, o = self._truth, self._obs
        o.x, o.y, o.z, o.phi, o.roll, o.yaw = tr.x, tr.y, tr.z, tr.phi, tr.roll, tr.yaw
        o.xd, o.yd, o.zd = tr.xd, tr.yd, tr.zd
        o.phid, o.roll_rate, o.yaw_rate = tr.phid, tr.roll_rate, tr.yaw_rate
        for li in range(4):
            t, e = tr.toe_pos[li], o.toe_pos[li]
            e[0], e[1], e[2] = t[0], t[1], t[2]
        if self._noise is None:
            return
        sp, sv, sa, sr = self.estimate_noise
        n = self._noise.standard_normal(11)
        o.x += sp * n[0]
        o.y += sp * n[1]
        o.z += sp * n[2]
        o.phi += sa * n[3]
        o.roll += sa * n[4]
        o.xd += sv * n[5]
        o.yd += sv * n[6]
        o.zd += sv * n[7]
        o.phid += sr * n[8]
        o.roll_rate += sr * n[9]
        o.yaw_rate += sr * n[10]
        # The toes are forward kinematics of the estimate: they move with its position error.
        for li in range(4):
            e = o.toe_pos[li]
            e[0] += sp * n[0]
            e[1] += sp * n[1]
            e[2] += sp * n[2]

    def truth(self) -> Truth:
        return self._truth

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
            "state_estimate": ("exact (the simulator's base state)" if not any(self.estimate_noise) else
                               "simulator state + Gaussian noise, sd (pos m, vel m/s, att rad, rate rad/s) = "
                               + repr(self.estimate_noise)),
            "toe_tip_radius_m": TOE_TIP_RADIUS_M,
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

