"""The departures from the paper's graphs, equations and numbers that the dismount and the leap
run with, each with its reason. Every trial records its behavior's list as ``params.departures``
(``pedictl show`` prints it); docs/behaviors.md gives the measured effect of each."""

from __future__ import annotations

#: Departures from the paper, recorded with every trial (docs/behaviors.md gives the reasons).
DISMOUNT = {
    "PRE": "a crouch mode before DSS: body lowered and the front hip moved back over the front toes",
    "DSS_four_legs": "DSS pushes with all four legs (front GRF vertical, eq. 8), not the front legs alone",
    "SSG_pitch_rate_guard": "SSG also leaves on phid <= -ssg_pitch_rate_radps, before guard (13)",
    "front_legs_back": "front legs swung behind the hips in flight until clear of the object",
    "LAND_hold": "airborne leg of a landed pair holds its posture; x target frozen once four toes are down",
    "PRE_rear_step": "a rear toe far from its place (7.8 cm ahead of the rear hip at the crouch) steps there "
                     "on a three-leg stance before the push",
    "front_over_lip": "in SSG (once over the rim/lip top) and in flight the front toes are led back over the top "
                      "in leg space before the legs fold",
    "LAND_per_leg": "a leg of a landed pair not touching for 20 ms holds its posture, its partner carrying the pair",
    "LAND_toe_damping": "each stance toe's fore-aft velocity damped after the QP (10 N*s/m): a lightly loaded toe "
                        "slid under the body at low friction and the robot rolled over",
    "eq12_reading": "zd_f <= sqrt(2 a (limit - z_f)); a = hip_decel_mps2 (8.5 m/s^2, measured after the guard "
                    "9.5-9.9), not eq. 11's -zdd_f (with eq. 11's value the stool's hip peaked at the limit)",
    "friction": "QP friction bound 0.38 and eq. 9's mu 0.4: randomized ground friction goes down to 0.4",
    "eq14_reading": "rear toe at x_hip + r sin(theta) + xd0 t, t from eq. 7 with zd0",
}


#: The departures from the paper's graph and numbers a leap trial runs with (recorded with each
#: trial as ``params.departures``, shown by ``pedictl show``), each with its reason. See the
#: module docstring and docs/behaviors.md, "Leap".
LEAP = [
    "start 0.55/0.67 m rear toe to face (paper 0.45 m): the crouched front knee stands 7-12 cm ahead "
    "of the hip and strikes the face from 0.45 m",
    "guard (15) kept but not the way out of DSG: DSG also hands over on the front legs' stroke end, which "
    "always fires first (15 needs 5.7 J/kg on the low box; DSG has gained ~2.3 J/kg when the front stroke ends)",
    "SSG kept as a contact mode but without the paper's rear push (ssg_push off): the push along the toe-COM "
    "line lies outside the friction cone and pitches the body nose-down; SSG lasts 5-8 ms and ends on "
    "rear_liftoff, never on guard (16) (the front hip is still ~0.2 m behind the edge)",
    "A1 is a real ~0.25-0.36 s flight with the rear legs recirculated toward a foothold behind the face "
    "(the paper integrates a short A1 into R_SSG,DSS)",
    "TD1 added: the first pair down carries half the weight until the other lands",
    "DSG pitch target ramps at 5 rad/s from 0.07 s (dsg_pitch_ramp_*) so that both pairs "
    "land together after A1",
    "DSS0 added, a crouch between the A1 landing and DSS (not in Fig. 5): it absorbs the ~-0.9 m/s "
    "touchdown and gives DSS its stroke; pitch held (capped at dss0_phi_max_rad) to keep the chassis off the corner "
    "(high box: the pitch at which both pairs are dss0_r_m long)",
    "DSS also leaves on its stroke end or an early lift-off (guard (5) is what a success must reach)",
    "the QP's friction bound is mu capped by the world's least friction: rand_friction_lo (0.4) with "
    "--randomize, else the nominal ground and box friction; the low box runs at 0.4 always (hop and mount 0.5)",
    "leap-low-box: DSS phi* steps -0.1 rad and ramps at -1 rad/s (about the paper's -0.2 at lift-off): with "
    "the step alone the rear pair lands first and the body pivots nose-down over it; front legs 0.24 m in A2; "
    "DSS zdd* 18 m/s^2 (16 ran one seed in five out of rear stroke)",
    "leap-high-box: DSS phi* ramps at -1 rad/s from the onset pitch, no step (the paper's -0.2 step failed every "
    "trial of the prototype study; held, 9/10 landed tilted past 0.5 rad); DSG zdd* 26 m/s^2; DSS0 crouches both "
    "pairs to 0.14 m at the equal-leg pitch (~0.87 rad) keeping 0.8 m/s forward, with the first pair down carrying "
    "0.6 mg and DSS0's friction bound 0.3; DSS zdd* 20 m/s^2 and stroke to r 0.29 m; A2 rear legs land at +0.3 rad",
    "leap-high-box: guard (5) fires once zd reaches zd* - 0.05 m/s, inside the basin (the lexicon's hand-over "
    "aims at the centre): at the centre 9 of 13 randomized failures ran DSS out of stroke within 0.05 m/s of zd*",
    "leap-high-box: A1's rear foothold moves with the body (0.26 m behind the face when the body is 0.24 m behind "
    "it): with the foothold fixed to the edge a first leap that landed forward left a long rear leg and DSS ran out "
    "of stroke (every DSS onset forward of 12 cm behind the edge failed)",
    "leap-high-box: DSG's friction bound 0.37 (front toes 0.35), below the world's least (0.4): DSG asks for "
    "more forward force than friction allows, so its toes run at the bound; at 0.4 on ground friction 0.41-0.50 "
    "the front toes slid back 5-17 cm and the first leap lost its pitch rate",
    "LAND damps each landed toe's own fore-aft velocity (10 N*s/m, after the QP): a lightly loaded toe under force "
    "control slid 20-30 cm along the top, off its far edge or ahead of the body",
]

__all__ = ["DISMOUNT", "LEAP"]
