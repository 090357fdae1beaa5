"""Physical constants of pybullet's Minitaur model and of the real robot's motors.

Geometry and masses are those of ``pybullet_data/quadruped/minitaur.urdf``; motor constants
are those of ``pybullet_envs/minitaur/envs/motor.py`` (Minitaur's measured motor model).
"""

from __future__ import annotations

import math

# --- Mass properties -------------------------------------------------------------------
MASS_KG = 6.0  # whole robot: base 3, rails 0.2, 8 motors 2.0, 16 leg links 0.8
PITCH_INERTIA_KGM2 = 0.165  # whole-body I_yy about the COM (pybullet computes it from shapes)
ROLL_INERTIA_KGM2 = 0.058
YAW_INERTIA_KGM2 = 0.208
GRAVITY_MPS2 = 9.81

# --- Geometry --------------------------------------------------------------------------
HIP_X_M = 0.21  # fore-aft distance of each hip from the base origin: d of eq. 2 / eq. 3
HIP_Y_M = 0.0925  # lateral distance of each toe (mid of its two lower links) from the base origin
# A leg's two lower links (1 cm wide) run HIP_Y_M -+ 0.0075 m: each one's outer side is this far
# from the toe's line, laterally (the untilted minitaur.urdf's collision boxes).
LOWER_LINK_OUTBOARD_M = 0.0125
UPPER_LEG_M = 0.115  # motor axis to knee (l1)
LOWER_LEG_M = 0.2  # knee to toe (l2)
R_MIN_M = LOWER_LEG_M - UPPER_LEG_M  # fully folded
R_MAX_M = LOWER_LEG_M + UPPER_LEG_M  # singular, straight
R_USABLE_MAX_M = 0.29  # beyond this the Jacobian is near singular: treat as end of stroke

# --- Legs and motors, in the order pybullet_envs uses ----------------------------------
LEG_NAMES = ("front_left", "back_left", "front_right", "back_right")
LEG_ABBREV = ("FL", "RL", "FR", "RR")
LEG_IS_FRONT = (True, False, True, False)
LEG_SIDE = (1, 1, -1, -1)  # +1 left, -1 right: leg angle theta = side * (q_L - q_R) / 2
MOTOR_NAMES = (
    "motor_front_leftL_joint",
    "motor_front_leftR_joint",
    "motor_back_leftL_joint",
    "motor_back_leftR_joint",
    "motor_front_rightL_joint",
    "motor_front_rightR_joint",
    "motor_back_rightL_joint",
    "motor_back_rightR_joint",
)
# Motor i belongs to leg i // 2; pybullet reads raw angles, ours are raw * direction.
MOTOR_DIRECTIONS = (-1, -1, -1, -1, 1, 1, 1, 1)
KNEE_CONSTRAINT_POINT_RIGHT = (0.0, 0.005, 0.2)
KNEE_CONSTRAINT_POINT_LEFT = (0.0, 0.01, 0.2)
TOE_IN_LOWER_LEG = (0.0, 0.0, 0.2)  # toe tip in the lower-leg link frame [m]

# --- Motor model (pybullet_envs' Minitaur motor) ----------------------------------------
MOTOR_VOLTAGE_V = 16.0
MOTOR_RESISTANCE_OHM = 0.186
MOTOR_TORQUE_CONSTANT_NM_PER_A = 0.0954
MOTOR_VOLTAGE_CLIP_V = 50.0
MOTOR_CURRENT_TABLE_A = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
MOTOR_TORQUE_TABLE_NM = (0.0, 1.0, 1.9, 2.45, 3.0, 3.25, 3.5)
MOTOR_MAX_TORQUE_NM = MOTOR_TORQUE_TABLE_NM[-1]
MOTOR_NO_LOAD_SPEED_RADPS = MOTOR_VOLTAGE_V / MOTOR_TORQUE_CONSTANT_NM_PER_A

HALF_PI = math.pi / 2.0
