"""Minitaur in pybullet: the stepped backend.

Physics at ``physics_hz`` (1 kHz by default, or an integer multiple of the 1 kHz control rate;
torques are re-evaluated through the motor model at every physics step because pybullet's
TORQUE_CONTROL is cleared after each ``stepSimulation``). The four five-bar legs are closed
with point-to-point constraints as pybullet_envs does; the default velocity motors of the 8
motors and the 8 knees are disabled once at load; the 8 motors are driven in torque mode
through Minitaur's motor model (:mod:`robots.minitaur.motor`).

A trial's :class:`robots.mismatch.Mismatch` (``Scene.mismatch``) makes the world depart from
that model: motor strength, robot and object mass, control latency, sensor noise, an IMU pitch
bias; the nominal default changes nothing.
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
from robots.mismatch import NOMINAL, CommandDelay, Mismatch, SensorNoise, scale_robot_mass, scaled_objects
from robots.minitaur import constants as C
from robots.minitaur import kinematics as K
from robots.minitaur import motor as M
from robots.minitaur.urdf import STOCK_URDF, untilted_urdf_path


_NO_LEGS = (False, False, False, False)
_base_pose = pybullet.getBasePositionAndOrientation
_base_velocity = pybullet.getBaseVelocity
_joint_states = pybullet.getJointStates
_link_states = pybullet.getLinkStates
_euler = pybullet.getEulerFromQuaternion
_ZERO_LEGS = (0.0, 0.0, 0.0, 0.0)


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
        self._mismatch: Mismatch = NOMINAL
        self._strength = 1.0  # Mismatch.motor_strength of the trial
        self._delay = CommandDelay(0)
        self._sensor_noise: SensorNoise | None = None
        self._qd_true = [0.0] * 8  # the shafts' true speeds [rad/s] (the motor model's; obs.qd may be noisy)
        self._robot = -1
        self._plane = -1
        self._object_ids: list[int] = []
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        self._raw = [0.0] * 8
        self._t = 0.0
        self.placed: list[Any] = []
        self._obj_main: Any = None
        self._chain_model: Any = None  # see _sample_chains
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
        # link index + 1 (the base is -1) -> its leg, for the contact loop (a tuple index is
        # cheaper than a dict lookup, ~10 times a tick).
        n_links = pb.getNumJoints(rob)
        self._leg_of_link = tuple(self._lower_leg_of.get(i) for i in range(-1, n_links))
        self._mass_properties(links)
        free = self._motor_ids + [k for pair in self._knee_ids for k in pair]
        # Disable the default velocity motors once (a body id, not a joint id, goes first).
        pb.setJointMotorControlArray(
            rob, free, pybullet.VELOCITY_CONTROL, targetVelocities=[0.0] * len(free),
            forces=[0.0] * len(free),
        )

    def _mass_properties(self, links: dict[str, int]) -> None:
        """Mass model of the whole-robot COM (truth): the links that never move in the base frame
        (base, chassis) as one sum, and per motor the links it swings (the motor's rotor, its
        upper leg and, hinged at the knee, the lower leg).

        A lower leg's COM lies on its knee axis (its inertial frame is its joint frame), so
        where it is depends on its motor's angle only, never on the knee's. Each motor's chain
        then puts its mass-weighted COM sum, in the base frame, at ``K + A cos q + B sin q`` of
        its raw joint angle q: an exact identity of a rigid chain on one revolute joint. K, A, B
        are sampled from pybullet's own forward kinematics once per backend and checked at
        other motor and knee angles; the per-tick COM is then base state and encoders only,
        with no link-state reads (16 of them cost ~12 us a tick)."""
        pb, rob = self._pb, self._robot
        self._toe_links = list(self._toe_link)  # per leg, the lower link whose tip is the toe
        if self._chain_model is None:  # the URDF is the same every build: sample it once
            self._chain_model = self._sample_chains(links)
        chains, k_chain, owned = self._chain_model
        self._chains = chains
        pos, orn = pb.getBasePositionAndOrientation(rob)
        inv_pos, inv_orn = pb.invertTransform(pos, orn)
        total = fixed_m = pb.getDynamicsInfo(rob, -1)[0]
        acc = [0.0, 0.0, 0.0]  # base COM at the base frame's origin (its inertial origin)
        for idx in sorted(links.values()):
            m = pb.getDynamicsInfo(rob, idx)[0]
            total += m
            if idx in owned:
                continue
            com = pb.getLinkState(rob, idx, computeForwardKinematics=1)[0]
            local, _ = pb.multiplyTransforms(inv_pos, inv_orn, com, [0, 0, 0, 1])
            fixed_m += m
            for k in range(3):
                acc[k] += m * local[k]
        self._total_mass = total
        # Everything that does not turn with a motor, as one mass-weighted sum [kg*m].
        self._com_const = (acc[0] + k_chain[0], acc[1] + k_chain[1], acc[2] + k_chain[2])

    def _sample_chains(self, links: dict[str, int]) -> tuple[list[tuple[float, ...]], tuple[float, float, float], set[int]]:
        """Per motor (MOTOR_NAMES order) the (A_x, A_y, A_z, B_x, B_y, B_z) [kg*m] of its chain's
        COM sum ``K + A cos q + B sin q`` in the base frame; the sum of the K's [kg*m]; the links
        the chains own. Sampled at q = 0, pi/2, pi and checked at two other motor angles with the
        knees bent (BackendError if a chain is not rigid on its motor's joint, e.g. a lower-leg
        COM off its knee axis). The joints are put back at rest, as loaded (``reset`` sets them
        for the trial anyway)."""
        pb, rob = self._pb, self._robot
        parent = {i: pb.getJointInfo(rob, i)[16] for i in links.values()}
        mass = {i: pb.getDynamicsInfo(rob, i)[0] for i in links.values()}
        knees = [k for pair in self._knee_ids for k in pair]
        pos, orn = pb.getBasePositionAndOrientation(rob)
        inv_pos, inv_orn = pb.invertTransform(pos, orn)

        def chain_sum(chain: list[int]) -> list[float]:
            out = [0.0, 0.0, 0.0]
            for ls, idx in zip(pb.getLinkStates(rob, chain, computeForwardKinematics=1), chain):
                local, _ = pb.multiplyTransforms(inv_pos, inv_orn, ls[0], [0, 0, 0, 1])
                for k in range(3):
                    out[k] += mass[idx] * local[k]
            return out

        chains: list[tuple[float, ...]] = []
        k_sum = [0.0, 0.0, 0.0]
        owned: set[int] = set()
        for j in self._motor_ids:
            chain = []
            for idx in links.values():
                a = idx
                while a >= 0 and a != j:
                    a = parent[a]
                if a == j:
                    chain.append(idx)
            owned.update(chain)
            samples = []
            for q in (0.0, 0.5 * math.pi, math.pi):
                pb.resetJointState(rob, j, q, 0.0)
                samples.append(chain_sum(chain))
            s0, s90, s180 = samples
            kc = [0.5 * (s0[k] + s180[k]) for k in range(3)]
            a_ = [0.5 * (s0[k] - s180[k]) for k in range(3)]
            b_ = [s90[k] - kc[k] for k in range(3)]
            for q_check, knee in ((0.7, 0.4), (-2.3, -1.1)):
                pb.resetJointState(rob, j, q_check, 0.0)
                for kn in knees:
                    pb.resetJointState(rob, kn, knee, 0.0)
                got = chain_sum(chain)
                c, s = math.cos(q_check), math.sin(q_check)
                if max(abs(kc[k] + a_[k] * c + b_[k] * s - got[k]) for k in range(3)) > 1e-7:
                    raise BackendError("pedictl expects each leg's links to turn rigidly with their motor "
                                       "(the lower legs' COMs on their knee axes)")
            for kn in knees:
                pb.resetJointState(rob, kn, 0.0, 0.0)
            pb.resetJointState(rob, j, 0.0, 0.0)
            chains.append((a_[0], a_[1], a_[2], b_[0], b_[1], b_[2]))
            for k in range(3):
                k_sum[k] += kc[k]
        leg_links = {idx for name, idx in links.items() if "_leg_" in name}
        if not leg_links <= owned:
            raise BackendError("pedictl expects every leg link to hang from one of the 8 motors")
        return chains, (k_sum[0], k_sum[1], k_sum[2]), owned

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
            # Keep the legs vertical in the world whatever the start pitch.
            self.set_leg_polar(li, r0, th0 - phi0)
        # Start with the toes a hair (0.5 mm) above the plane; the behavior's first mode settles.
        z0 = r0 * math.cos(th0) + C.HIP_X_M * abs(math.sin(phi0)) + 0.0005
        quat = pb.getQuaternionFromEuler([0.0, -phi0, scene.start_yaw_rad])
        pb.resetBasePositionAndOrientation(rob, [scene.start_x_m, 0.0, z0], quat)
        pb.resetBaseVelocity(rob, [0, 0, 0], [0, 0, 0])
        self.set_ground_friction(scene.ground_friction)
        mm = scene.mismatch
        # A uniform mass scale leaves every COM where it was: the truth's mass model (sampled from
        # the URDF's masses, see _mass_properties) stays exact.
        scale_robot_mass(pb, rob, mm.robot_mass_scale)
        self._place_objects(scene, mm.object_mass_scale)
        self._t = 0.0
        self._tau = [0.0] * 8
        self._pwm = [0.0] * 8
        noisy = any(self.estimate_noise) or mm.noisy
        self._noise = np.random.default_rng(scene.noise_seed) if noisy else None
        self._delay = CommandDelay(mm.latency_ticks)
        self.set_mismatch(mm)
        # Contact points exist only after collision detection: run it so the first
        # observation already reports the toes' contacts.
        pb.performCollisionDetection()
        return self.read()

    def set_leg_polar(self, leg: int, r: float, theta: float) -> tuple[float, float]:
        """Put leg ``leg`` (``C.LEG_ABBREV`` order) at extension r [m] and body-frame angle theta
        [rad], at rest, its knees closing the five-bar; returns its motor angles (q_L, q_R)
        [rad] as recorded (raw angle times direction). For ``reset`` and for posing the robot
        in tests (never for controllers)."""
        pb, rob = self._pb, self._robot
        ql, qr = K.motor_angles(r, theta, C.LEG_SIDE[leg])
        knee = K.knee_angle(0.5 * (ql + qr))
        for k, q, kn in ((2 * leg, ql, self._knee_ids[leg][0]), (2 * leg + 1, qr, self._knee_ids[leg][1])):
            d = C.MOTOR_DIRECTIONS[k]
            pb.resetJointState(rob, self._motor_ids[k], d * q, 0.0)
            pb.resetJointState(rob, kn, d * knee, 0.0)
        return ql, qr

    def set_mismatch(self, mm: Mismatch) -> None:
        """Take the run-time part of ``mm`` now: motor strength, sensor noise and bias (the
        emulator's SET_FAULTS). Masses and latency are set at :meth:`reset` only. Noise drawn
        before the trial's first reset uses seed 0."""
        self._mismatch = mm
        self._strength = float(mm.motor_strength)
        if mm.noisy and self._noise is None:
            self._noise = np.random.default_rng(0)
        self._sensor_noise = SensorNoise(mm, self._noise) if mm.noisy or mm.imu_pitch_bias_rad else None

    def _place_objects(self, scene: Scene, mass_scale: float = 1.0) -> None:
        self.placed = []
        if scene.objects:
            from objects.world import place_object
        for so in scaled_objects(scene.objects, mass_scale):
            placed = place_object(self._pb, so.spec, so.x_m, so.y_m, so.yaw_rad)
            placed.set_dynamics(mass_scale=so.mass_scale, lateral_friction=so.lateral_friction)
            self.placed.append(placed)
        self._object_ids = [p.body_id for p in self.placed]
        self._obj_main = self.placed[0] if self.placed else None

    # -- per tick ----------------------------------------------------------------------
    def read(self) -> Observation:
        """Query the world once for this tick; fill the truth and the observation in place.

        Toe positions need a forward-kinematics pass: without it pybullet returns the link
        frames from before the last step (~4 mm stale); only the four toe links are read. The
        whole-robot COM and its velocity follow exactly from the base state and the motor
        encoders (see :meth:`_mass_properties`)."""
        rob, tr, cid = self._robot, self._truth, self._pb.client_id
        tr.t_s = self._t
        # The client id passed positionally: pybullet parses keywords slower (~0.1 us a call).
        pos, orn = _base_pose(rob, cid)
        lin, ang = _base_velocity(rob, cid)
        roll, pitch, yaw = _euler(orn)
        tr.x, tr.y, tr.z = pos
        tr.phi = -pitch  # pybullet's rotation about +y is nose-down
        tr.roll, tr.yaw = roll, yaw
        tr.xd, tr.yd, tr.zd = lin
        tr.phid = -ang[1]
        tr.roll_rate, tr.yaw_rate = ang[0], ang[2]
        o = self._obs
        o.t_s = self._t
        states = _joint_states(rob, self._motor_ids, cid)
        dirs = C.MOTOR_DIRECTIONS
        oq, oqd, qd_true = o.q, o.qd, self._qd_true
        # The encoders, and the whole-robot COM: sum of mass * position over every link, in the
        # base frame: the constant part, plus each motor's chain at K + A cos q + B sin q (see
        # _mass_properties); its rate in the base frame from the motor rates.
        lx, ly, lz = self._com_const
        dlx = dly = dlz = 0.0
        cos, sin = math.cos, math.sin
        for k, (ax, ay, az, bx, by, bz) in enumerate(self._chains):
            s = states[k]
            q, w = s[0], s[1]
            d = dirs[k]
            oq[k] = d * q
            oqd[k] = qd_true[k] = d * w
            c, sq = cos(q), sin(q)
            lx += ax * c + bx * sq
            ly += ay * c + by * sq
            lz += az * c + bz * sq
            c *= w
            sq *= w
            dlx += bx * c - ax * sq
            dly += by * c - ay * sq
            dlz += bz * c - az * sq
        # Into the world (quaternion rotation, expanded): r = R l and r_dot = R l_dot.
        qx, qy, qz, qw = orn
        r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)
        r10, r11, r12 = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)
        r20, r21, r22 = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)
        inv = 1.0 / self._total_mass
        wx = (r00 * lx + r01 * ly + r02 * lz) * inv
        wy = (r10 * lx + r11 * ly + r12 * lz) * inv
        wz = (r20 * lx + r21 * ly + r22 * lz) * inv
        tr.com_x, tr.com_y, tr.com_z = pos[0] + wx, pos[1] + wy, pos[2] + wz
        # Velocity: v + omega x r + R l_dot.
        tr.com_xd = lin[0] + ang[1] * wz - ang[2] * wy + (r00 * dlx + r01 * dly + r02 * dlz) * inv
        tr.com_yd = lin[1] + ang[2] * wx - ang[0] * wz + (r10 * dlx + r11 * dly + r12 * dlz) * inv
        tr.com_zd = lin[2] + ang[0] * wy - ang[1] * wx + (r20 * dlx + r21 * dly + r22 * dlz) * inv
        # The toe tips: the four lower links whose distal end is the toe, frames only.
        tip = C.TOE_IN_LOWER_LEG[2]
        tip2 = tip * 2.0  # the products below group as (tip * 2.0) * (...)
        toes, est = tr.toe_pos, o.toe_pos
        # getLinkStates(body, links, computeLinkVelocity=0, computeForwardKinematics=1, client).
        for li, ls in enumerate(_link_states(rob, self._toe_links, 0, 1, cid)):
            (px, py, pz), (lx, ly, lz, lw) = ls[4], ls[5]
            tp, ep = toes[li], est[li]
            # Link z axis (third column of the rotation matrix) times the tip offset. The
            # estimate's toes start as the truth's (in place: the controller holds these lists);
            # _estimate adds its noise.
            tp[0] = ep[0] = px + tip2 * (lx * lz + lw * ly)
            # +7.5 mm in y: midway between the leg's two lower links (its R and L tips).
            tp[1] = ep[1] = py + tip2 * (ly * lz - lw * lx) + 0.0075
            tp[2] = ep[2] = pz + tip * (1.0 - 2.0 * (lx * lx + ly * ly))
        self._read_contacts()
        if self._obj_main is not None:
            (tr.obj_x, tr.obj_y, tr.obj_z, tr.obj_yaw, tr.obj_xd, tr.obj_yd,
             tr.obj_yaw_rate) = self._obj_main.planar_state()
        self._estimate()
        if self._sensor_noise is not None:
            self._sensor_noise.apply(o)
        return o

    def _read_contacts(self) -> None:
        """Sort every contact of the robot: a toe tip (within TOE_TIP_RADIUS_M of its lower
        leg's distal end) on the ground or an object, or another link (bitmask). The sensed
        toe contact is any contact on the lower leg, as a robot's leg-force estimate gives."""
        tr, o = self._truth, self._obs
        tip_ground, tip_ground_fn, tip_object, tip_object_fn = tr.tip_ground, tr.tip_ground_fn, tr.tip_object, tr.tip_object_fn
        tip_object_fx = tr.tip_object_fx
        sensed, toes = o.toe_contact, tr.toe_pos
        # Cleared in place (the recorder and the controller hold these lists).
        tip_ground[:] = tip_object[:] = sensed[:] = _NO_LEGS
        tip_ground_fn[:] = tip_object_fn[:] = tip_object_fx[:] = _ZERO_LEGS
        omask = gmask = 0
        zmax = 0.0
        leg_of, plane, rob = self._leg_of_link, self._plane, self._robot
        r2 = TOE_TIP_RADIUS_M * TOE_TIP_RADIUS_M
        # One query for every body the robot touches (the plane and each object: contact points
        # once per pair). Each contact unpacked in one go: (flag, A, B, link A, link B, point on
        # A, point on B, normal on B, distance, normal force, friction 1, its direction,
        # friction 2, its direction). Classified in Python, not numpy: for the ~10 contacts of
        # a tick, building the arrays alone costs more than this loop.
        for _, _, body, link, _, pa, pb, nb, dist, fn, f1, d1, f2, d2 in self._get_contacts(bodyA=rob):
            if body == rob:
                continue
            # Bullet also reports points a few mm apart (within its contact margin) with no
            # force: only touching points (penetrating, or carrying a force) are contacts.
            if dist > 0.0 and fn <= 0.0:
                continue
            li = leg_of[link + 1]  # the base is link -1
            if li is not None:
                sensed[li] = True
                tp = toes[li]
                dx, dy, dz = pa[0] - tp[0], pa[1] - tp[1], pa[2] - tp[2]
                at_tip = dx * dx + dy * dy + dz * dz <= r2
            else:
                at_tip = False
            if body == plane:
                if at_tip:
                    tip_ground[li] = True
                    tip_ground_fn[li] += fn
                else:
                    gmask |= 1 << (link if link >= 0 else 31)
            else:
                z = pb[2]
                if z > zmax:
                    zmax = z
                if at_tip:
                    tip_object[li] = True
                    tip_object_fn[li] += fn
                    # The force on the robot (body A) is fn n - f1 d1 - f2 d2 (n: contactNormalOnB);
                    # the toe puts its opposite on the object.
                    tip_object_fx[li] -= fn * nb[0] - f1 * d1[0] - f2 * d2[0]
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
        # The toes: copied from the truth's by read() as it computes them.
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
        # period; what the motor gives follows from the model at the shaft's (true) speed.
        # With latency the request is the one of latency_ticks ticks ago; with a motor
        # strength the shaft gives that fraction of the nominal model's torque (cap included).
        M.drive(self._delay.push(tau_cmd), self._qd_true, self._pwm, self._tau)
        s = self._strength
        if s != 1.0:
            tau = self._tau
            for k in range(8):
                tau[k] *= s
        return self._tau

    def step(self) -> None:
        rob, ids = self._robot, self._motor_ids
        dirs = C.MOTOR_DIRECTIONS
        raw = self._raw
        strength = self._strength
        set_motors, step_sim, ctrl = self._set_motors, self._step_sim, pybullet.TORQUE_CONTROL
        try:
            for sub in range(self._substeps):
                if sub:  # later substeps: the shaft speed has changed under the held PWM
                    js = self._get_joint_states(rob, ids)
                    for k in range(8):
                        self._tau[k] = strength * M.torque_from_pwm(self._pwm[k], dirs[k] * js[k][1])
                raw[:] = [d * t for d, t in zip(dirs, self._tau)]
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
            **({"mismatch": self._mismatch.describe()} if not self._mismatch.nominal else {}),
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

