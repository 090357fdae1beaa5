"""Force-allocation QP: matrices, fast path, constraints, failure handling (pure units)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.allocation import (
    AllocationFailed,
    AllocationProblem,
    AllocationStatus,
    Allocator,
    AllocatorSettings,
    build_qp,
    constraint_violation,
    random_problem,
    unconstrained_solution,
    wrench_matrix,
)

GOOD = {AllocationStatus.OPTIMAL, AllocationStatus.UNCONSTRAINED, AllocationStatus.CLIPPED}
FLAGGED = {AllocationStatus.INFEASIBLE, AllocationStatus.FAILED, AllocationStatus.MAX_ITER}


def simple_problem(**kw) -> AllocationProblem:
    """Level body, both legs vertical under the hips, roomy torque bounds."""
    jt = np.array([[[0.0, -0.2], [0.05, -0.2]]] * 4)  # |tau| ~ 0.2 m * f_z/2
    base = dict(
        wrench=np.array([0.0, 6.0 * 9.81, 0.0]),
        p_front=np.array([0.2, -0.2]),
        p_rear=np.array([-0.2, -0.2]),
        contact=(True, True),
        jt=jt,
        tau_lo=np.full((4, 2), -3.5),
        tau_hi=np.full((4, 2), 3.5),
    )
    base.update(kw)
    return AllocationProblem(**base)


def independent_checks(p: AllocationProblem, f: np.ndarray, tol: float = 1e-6) -> None:
    """Constraints recomputed from the problem's own fields (not from build_qp)."""
    mu = (p.mu, p.mu) if np.isscalar(p.mu) else p.mu
    jt = np.asarray(p.jt, dtype=float)
    for v, contact in enumerate(p.contact):
        fx, fz = f[2 * v], f[2 * v + 1]
        if not contact:
            assert fx == 0.0 and fz == 0.0
            continue
        assert fz >= p.f_min - tol
        assert abs(fx) <= mu[v] * fz + tol
        for k in (2 * v, 2 * v + 1):
            tau = jt[k] @ (np.array([fx, fz]) / 2.0)
            assert np.all(tau >= np.asarray(p.tau_lo)[k] - tol)
            assert np.all(tau <= np.asarray(p.tau_hi)[k] + tol)


def cost(p: AllocationProblem, f: np.ndarray) -> float:
    A = wrench_matrix(p.p_front, p.p_rear)
    W = np.diag(p.weights)
    lam = p.regularisation * 0.5 * (p.weights[0] + p.weights[1])
    r = A @ f - np.asarray(p.wrench)
    return float(r @ W @ r + lam * f @ f)


def reference_least_squares(p: AllocationProblem) -> np.ndarray:
    """min |A f - w|_W^2 + lam |f|^2 over the contact legs' columns, by numpy."""
    A = wrench_matrix(p.p_front, p.p_rear)
    W = np.diag(p.weights)
    lam = p.regularisation * 0.5 * (p.weights[0] + p.weights[1])
    cols = [i for i in range(4) if p.contact[i // 2]]
    As = A[:, cols]
    fs = np.linalg.solve(As.T @ W @ As + lam * np.eye(len(cols)), As.T @ W @ np.asarray(p.wrench))
    f = np.zeros(4)
    f[cols] = fs
    return f


# ---- build_qp -------------------------------------------------------------------------------


def test_build_qp_shapes_and_order():
    m = build_qp(simple_problem())
    assert m.P.shape == (4, 4) and m.G.shape == (12, 4)
    assert m.c.shape == (4,) and m.h_l.shape == m.h_u.shape == (12,)
    assert m.x_l.shape == m.x_u.shape == (4,)
    assert m.P.flags.f_contiguous and m.G.flags.f_contiguous
    for a in (m.P, m.c, m.G, m.h_l, m.h_u, m.x_l, m.x_u):
        assert a.dtype == np.float64


def test_build_qp_contents_double_stance():
    rng = np.random.default_rng(0)
    p = random_problem(rng, contact=(True, True))
    m = build_qp(p)
    A = wrench_matrix(p.p_front, p.p_rear)
    W = np.diag(p.weights)
    lam = p.regularisation * 0.5 * (p.weights[0] + p.weights[1])
    np.testing.assert_allclose(m.P, A.T @ W @ A + lam * np.eye(4), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.c, -A.T @ W @ p.wrench, rtol=1e-12, atol=1e-12)
    mu = p.mu
    np.testing.assert_array_equal(m.G[0], [1, mu, 0, 0])
    np.testing.assert_array_equal(m.G[1], [1, -mu, 0, 0])
    np.testing.assert_array_equal(m.G[2], [0, 0, 1, mu])
    np.testing.assert_array_equal(m.G[3], [0, 0, 1, -mu])
    jt = np.asarray(p.jt)
    np.testing.assert_allclose(m.G[4:8, 0:2], np.vstack([jt[0], jt[1]]) / 2)
    np.testing.assert_allclose(m.G[8:12, 2:4], np.vstack([jt[2], jt[3]]) / 2)
    assert np.all(m.G[4:8, 2:4] == 0) and np.all(m.G[8:12, 0:2] == 0)
    np.testing.assert_array_equal(m.h_l[:4], [0, -np.inf, 0, -np.inf])
    np.testing.assert_array_equal(m.h_u[:4], [np.inf, 0, np.inf, 0])
    np.testing.assert_array_equal(m.h_l[4:], np.asarray(p.tau_lo).ravel())
    np.testing.assert_array_equal(m.h_u[4:], np.asarray(p.tau_hi).ravel())
    np.testing.assert_array_equal(m.x_l, [-np.inf, p.f_min, -np.inf, p.f_min])
    np.testing.assert_array_equal(m.x_u, [np.inf] * 4)


@pytest.mark.parametrize("contact", [(True, False), (False, True)])
def test_build_qp_air_leg_fixed_at_zero_and_rows_not_doubly_infinite(contact):
    m = build_qp(random_problem(np.random.default_rng(1), contact=contact))
    air = 0 if not contact[0] else 1
    cols = [2 * air, 2 * air + 1]
    np.testing.assert_array_equal(m.x_l[cols], 0.0)
    np.testing.assert_array_equal(m.x_u[cols], 0.0)
    # piqp prints a warning for rows infinite on both sides: there must be none
    assert not np.any(np.isinf(m.h_l) & np.isinf(m.h_u))
    # the air leg's rows are non-binding at f_air = 0
    rows = [2 * air, 2 * air + 1] + list(range(4 + 4 * air, 8 + 4 * air))
    assert np.all(m.h_l[rows] < 0) and np.all(m.h_u[rows] > 0)


def test_build_qp_offset_is_the_same_problem():
    rng = np.random.default_rng(2)
    p = random_problem(rng)
    o = rng.normal(0, 10, 4) * np.repeat(p.contact, 2)
    m0, m1 = build_qp(p), build_qp(p, offset=o)
    np.testing.assert_allclose(m1.P, m0.P)
    np.testing.assert_allclose(m1.c, m0.P @ o + m0.c, atol=1e-9)
    np.testing.assert_allclose(m1.x_l, m0.x_l - o)
    finite = np.isfinite(m0.h_l) & (m0.h_l != -1.0)  # air rows are not shifted (G o = 0)
    np.testing.assert_allclose(m1.h_l[finite], (m0.h_l - m0.G @ o)[finite], atol=1e-12)


def test_build_qp_is_pure():
    p = simple_problem()
    before = dataclasses.asdict(p)
    a, b = build_qp(p), build_qp(p)
    assert not np.shares_memory(a.P, b.P)
    np.testing.assert_array_equal(a.G, b.G)
    for k, v in dataclasses.asdict(p).items():
        np.testing.assert_array_equal(v, before[k])


# ---- least squares and the fast path ----------------------------------------------------------


@pytest.mark.parametrize("contact", [(True, True), (True, False), (False, True)])
def test_closed_form_least_squares_matches_numpy(contact):
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = random_problem(rng, contact=contact)
        np.testing.assert_allclose(unconstrained_solution(p), reference_least_squares(p),
                                   rtol=1e-9, atol=1e-9)


def test_no_active_constraint_gives_the_least_squares():
    p = simple_problem()
    r = Allocator().solve(p)
    assert r.status is AllocationStatus.UNCONSTRAINED and r.iterations == 0
    np.testing.assert_allclose(r.f, reference_least_squares(p), atol=1e-6)
    # the same problem through piqp (fast path off) lands on the same point
    q = Allocator(AllocatorSettings(fast_path=False)).solve(p)
    assert q.status is AllocationStatus.OPTIMAL and q.iterations > 0
    np.testing.assert_allclose(q.f, reference_least_squares(p), atol=1e-6)
    # symmetric stance: each leg carries half the weight, the wrench is met
    np.testing.assert_allclose(r.f[[1, 3]], 6 * 9.81 / 2, rtol=1e-3)
    assert not r.clipped and np.all(np.abs(r.wrench_residual) < 0.1)


def test_fast_path_matches_piqp_when_both_apply():
    rng = np.random.default_rng(4)
    fast, slow = Allocator(), Allocator(AllocatorSettings(fast_path=False))
    n = 0
    for _ in range(600):
        p = random_problem(rng)
        a = fast.solve(p)
        if a.status is not AllocationStatus.UNCONSTRAINED:
            continue
        n += 1
        b = slow.solve(p)
        assert b.status is AllocationStatus.OPTIMAL
        A = wrench_matrix(p.p_front, p.p_rear)
        # the delivered wrench agrees tightly; the front/rear F_x split is held only by the
        # small regularisation, along which piqp's stopping residual is amplified by 1/lam
        np.testing.assert_allclose(A @ a.f, A @ b.f, atol=1e-5)
        np.testing.assert_allclose(a.f, b.f, atol=1e-3)
        np.testing.assert_allclose(a.f, reference_least_squares(p), atol=1e-6)
    assert n > 100


# ---- constrained problems ---------------------------------------------------------------------


def test_random_problems_satisfy_every_constraint():
    rng = np.random.default_rng(5)
    al = Allocator()
    seen = set()
    for _ in range(1500):
        p = random_problem(rng)
        r = al.solve(p)
        seen.add(r.status)
        assert r.status in GOOD, r.status
        assert r.f.shape == (4,) and np.all(np.isfinite(r.f))
        assert constraint_violation(p, r.f) <= 1e-6
        independent_checks(p, r.f)
        np.testing.assert_allclose(
            r.wrench_residual, wrench_matrix(p.p_front, p.p_rear) @ r.f - p.wrench, atol=1e-9)
        assert r.solve_time_s > 0
    # the generator exercises the fast path, the QP, and clipping
    assert {AllocationStatus.UNCONSTRAINED, AllocationStatus.OPTIMAL,
            AllocationStatus.CLIPPED} <= seen


def test_qp_answer_is_optimal_among_nearby_feasible_points():
    """Convexity: no feasible point (found by random perturbation) has a lower cost."""
    rng = np.random.default_rng(6)
    al = Allocator()
    checked = 0
    for _ in range(200):
        p = random_problem(rng)
        r = al.solve(p)
        if r.status not in (AllocationStatus.OPTIMAL, AllocationStatus.CLIPPED):
            continue
        c0 = cost(p, r.f)
        mask = np.repeat(np.asarray(p.contact, dtype=float), 2)
        for scale in (1e-2, 1e-1, 1.0):
            for _ in range(30):
                g = r.f + rng.normal(0, scale, 4) * mask
                if constraint_violation(p, g) == 0.0:
                    assert cost(p, g) >= c0 - 1e-6 * max(1.0, c0)
                    checked += 1
    assert checked > 500


def test_large_fx_with_small_mu_is_clipped_not_failed():
    p = simple_problem(wrench=np.array([40.0, 60.0, 0.0]), mu=0.1)
    r = Allocator().solve(p)
    assert r.status is AllocationStatus.CLIPPED and r.clipped
    independent_checks(p, r.f)
    assert abs(r.f[0] + r.f[2]) <= 0.1 * (r.f[1] + r.f[3]) + 1e-6
    assert r.wrench_residual[0] < -20  # most of the demanded F_x is missing, and reported


def test_mu_zero_pins_a_legs_horizontal_force():
    p = simple_problem(wrench=np.array([10.0, 60.0, 0.0]), mu=(0.0, 0.5))
    r = Allocator().solve(p)
    assert r.ok
    assert abs(r.f[0]) < 1e-6
    np.testing.assert_allclose(r.f[2], 10.0, atol=0.05)


def test_torque_limits_bind():
    # a heavy take-off push the motors cannot give: F_z capped by tau_hi
    p = simple_problem(wrench=np.array([0.0, 400.0, 0.0]))
    r = Allocator().solve(p)
    assert r.status is AllocationStatus.CLIPPED
    independent_checks(p, r.f)
    # jt row 0 is (0, -0.2): tau = -0.1 f_z >= -3.5 -> f_z <= 35 N per virtual leg
    np.testing.assert_allclose(r.f[[1, 3]], 35.0, atol=1e-4)


# ---- infeasible and broken inputs -------------------------------------------------------------


def test_infeasible_f_min_returns_finite_flagged_forces():
    p = simple_problem(f_min=500.0)  # motors give at most 35 N per leg
    al = Allocator()
    r = al.solve(p)
    assert r.status in FLAGGED and not r.ok
    assert np.all(np.isfinite(r.f))
    # feasible as possible: friction and torques kept, f_z as high as the motors allow
    jt = np.asarray(p.jt)
    for v in (0, 1):
        fx, fz = r.f[2 * v], r.f[2 * v + 1]
        assert abs(fx) <= p.mu * fz + 1e-9
        for k in (2 * v, 2 * v + 1):
            tau = jt[k] @ np.array([fx, fz]) / 2
            assert np.all(tau >= -3.5 - 1e-9) and np.all(tau <= 3.5 + 1e-9)
        assert fz == pytest.approx(35.0, abs=1e-6)
    assert r.clipped
    with pytest.raises(AllocationFailed) as exc:
        if not r.ok:
            raise AllocationFailed(p, r)
    assert exc.value.problem is p and exc.value.result is r
    assert r.status.value in str(exc.value)


def test_torque_bounds_excluding_zero_gives_zero_not_nan():
    # tau_lo > 0 on every motor: no force through the origin axis is allowed
    p = simple_problem(tau_lo=np.full((4, 2), 1.0), tau_hi=np.full((4, 2), 2.0))
    r = Allocator().solve(p)
    assert np.all(np.isfinite(r.f)) and r.status in FLAGGED | GOOD


@pytest.mark.parametrize("bad", [
    dict(wrench=np.array([np.nan, 50.0, 0.0])),
    dict(p_front=np.array([np.inf, -0.2])),
    dict(jt=np.full((4, 2, 2), np.nan)),
])
def test_non_finite_input_never_raises_or_returns_nan(bad):
    al = Allocator()
    al.solve(simple_problem())  # a previous feasible answer exists
    r = al.solve(simple_problem(**bad))
    assert np.all(np.isfinite(r.f)) and np.all(np.isfinite(r.wrench_residual))
    assert r.status in FLAGGED


def test_malformed_problem_never_raises():
    r = Allocator().solve(simple_problem(jt=np.zeros((3, 2, 2))))
    assert r.status is AllocationStatus.FAILED
    np.testing.assert_array_equal(r.f, 0.0)


def test_solver_exception_is_contained(monkeypatch):
    al = Allocator()
    p = simple_problem(wrench=np.array([0.0, 400.0, 0.0]))

    def boom():
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(al, "_solve_dense", boom)
    r = al.solve(p)
    assert r.status is AllocationStatus.FAILED and np.all(np.isfinite(r.f))
    independent_checks(p, r.f)  # the fallback is feasible here


def test_nonfinite_solver_output_uses_feasible_fallback(monkeypatch):
    al = Allocator()
    prev = al.solve(simple_problem(wrench=np.array([0.0, 300.0, 0.0])))
    assert prev.status is AllocationStatus.CLIPPED
    monkeypatch.setattr(al, "_solve_dense",
                        lambda: ([math.nan] * 4, AllocationStatus.OPTIMAL, 7))
    p = simple_problem(wrench=np.array([0.0, 310.0, 0.0]))
    r = al.solve(p)
    assert r.status is AllocationStatus.FAILED
    independent_checks(p, r.f)
    np.testing.assert_allclose(r.f, prev.f, atol=1e-9)  # last tick's answer is still feasible


# ---- flight, backends, state ------------------------------------------------------------------


def test_flight_returns_zero_without_the_solver():
    al = Allocator()
    r = al.solve(simple_problem(contact=(False, False)))
    assert r.status is AllocationStatus.FLIGHT and r.iterations == 0 and r.ok
    np.testing.assert_array_equal(r.f, 0.0)
    assert al._solver is None
    np.testing.assert_allclose(r.wrench_residual, -simple_problem().wrench)


def test_solver_set_up_once_and_updated():
    rng = np.random.default_rng(7)
    al = Allocator()
    solvers = set()
    for _ in range(200):
        al.solve(random_problem(rng))
        if al._solver is not None:
            solvers.add(id(al._solver))
    assert len(solvers) == 1
    al.reset()
    assert al._solver is None


def test_piqp_prints_nothing(capfd):
    """piqp printf()s a warning for rows infinite on both sides; we never send one."""
    rng = np.random.default_rng(8)
    al = Allocator(AllocatorSettings(fast_path=False))
    for contact in [(True, False), (False, True), (True, True)] * 5:
        al.solve(random_problem(rng, contact=contact))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_qpsolvers_backend_agrees_with_dense():
    rng = np.random.default_rng(9)
    dense = Allocator(AllocatorSettings(fast_path=False))
    qps = Allocator(AllocatorSettings(fast_path=False, backend="qpsolvers"))
    for _ in range(60):
        p = random_problem(rng)
        a, b = dense.solve(p), qps.solve(p)
        assert a.status is b.status
        np.testing.assert_allclose(a.f, b.f, atol=1e-3)
        assert constraint_violation(p, b.f) <= 1e-6


def test_weight_scale_does_not_change_the_answer():
    rng = np.random.default_rng(10)
    for _ in range(20):
        p = random_problem(rng)
        q = dataclasses.replace(p, weights=tuple(10.0 * w for w in p.weights))
        np.testing.assert_allclose(Allocator().solve(p).f, Allocator().solve(q).f, atol=2e-3)


def test_settings_validate():
    with pytest.raises(ValueError):
        AllocatorSettings(backend="osqp")
    with pytest.raises(ValueError):
        AllocatorSettings(max_iter=0)


def test_plain_python_inputs_equal_array_inputs():
    """Callers may pass tuples and nested lists (as the anchor does) instead of arrays."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        p = random_problem(rng)
        q = dataclasses.replace(
            p, wrench=tuple(p.wrench.tolist()), p_front=tuple(p.p_front.tolist()),
            p_rear=list(p.p_rear.tolist()), jt=p.jt.tolist(), tau_lo=p.tau_lo.tolist(),
            tau_hi=p.tau_hi.tolist())
        a, b = Allocator().solve(p), Allocator().solve(q)
        assert a.status is b.status
        np.testing.assert_array_equal(a.f, b.f)
        np.testing.assert_array_equal(build_qp(p).G, build_qp(q).G)


def test_per_leg_minimum_normal_force() -> None:
    """A squeeze: the front pair must carry at least 30 N, the rear 2 N."""
    rng = np.random.default_rng(11)
    alloc = Allocator()
    for _ in range(50):
        p = random_problem(rng, contact=(True, True))
        p.f_min = (30.0, 2.0)
        res = alloc.solve(p)
        assert np.all(np.isfinite(res.f))
        if res.ok:
            assert res.f[1] >= 30.0 - 1e-6 and res.f[3] >= 2.0 - 1e-6
        assert constraint_violation(p, res.f) <= 1e-6 or not res.ok


def test_a_zero_friction_bound_pins_f_x_and_matches_the_qpsolvers_path() -> None:
    """Toes on a rolling object push straight down (mu = 0 for that pair): f_x is pinned by
    its bounds, the fast path still applies, and the answer agrees with qpsolvers."""
    rng = np.random.default_rng(12)
    dense, ref = Allocator(), Allocator(AllocatorSettings(backend="qpsolvers"))
    fast = 0
    for _ in range(200):
        p = random_problem(rng, contact=(True, True))
        p.mu = (0.0, 0.5)
        a, b = dense.solve(p), ref.solve(p)
        assert a.f[0] == 0.0
        assert constraint_violation(p, a.f) <= 1e-6
        if a.ok and b.ok:
            assert np.allclose(a.f, b.f, atol=5e-3)
        fast += a.status is AllocationStatus.UNCONSTRAINED
    assert fast > 0


def test_constants_reused_by_identity_never_go_stale() -> None:
    """mu, f_min and the weights are converted once per object: the same tuple reused gives the
    same answer as a fresh equal one, and a list changed in place between ticks is read anew."""
    rng = np.random.default_rng(12)
    base = random_problem(rng, contact=(True, True))
    mu, fm, w = (0.3, 0.6), (5.0, 2.0), (1.0, 2.0, 10.0)
    alloc = Allocator()
    first = alloc.solve(dataclasses.replace(base, mu=mu, f_min=fm, weights=w)).forces
    again = alloc.solve(dataclasses.replace(base, mu=mu, f_min=fm, weights=w)).forces
    fresh = Allocator().solve(dataclasses.replace(base, mu=(0.3, 0.6), f_min=(5.0, 2.0),
                                                  weights=(1.0, 2.0, 10.0))).forces
    assert first == again == fresh
    # A mutable list (never cached) changed in place: the second tick sees the new bound.
    fm_list = [0.0, 0.0]
    loose = alloc.solve(dataclasses.replace(base, f_min=fm_list)).forces
    fm_list[0] = 60.0
    tight = alloc.solve(dataclasses.replace(base, f_min=fm_list)).forces
    fresh = Allocator().solve(dataclasses.replace(base, f_min=(60.0, 0.0))).forces
    assert tight == pytest.approx(fresh, abs=1e-4)  # the solver's warm start differs
    assert tight[1] >= 60.0 - 1e-6 and loose != tight
