"""How long does one force allocation take? (a script, not a test: tests never assert times)

    /tmp/venv/bin/python benchmarks/bench_allocation.py [--n 2000] [--seed 0] [--repeat 3]

Times, over N realistic random stance problems (controllers.allocation.random_problem):

1. piqp.DenseSolver set up once, then ``update`` + ``solve`` per problem (the QP alone);
2. ``qpsolvers.solve_qp(..., solver="piqp")`` per problem (sets a solver up every call);
3. ``Allocator.solve`` end to end (problem -> forces, everything the loop pays) with the
   dense backend, split into fast-path hits (no solver call) and QP ticks, and with the
   qpsolvers backend.

Medians are in microseconds; each figure is the best median of ``--repeat`` passes (the
machine's noise only ever adds time). Per-call timing uses time.perf_counter.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import piqp
import qpsolvers

from controllers.allocation import (
    AllocationStatus,
    Allocator,
    AllocatorSettings,
    build_qp,
    random_problem,
    unconstrained_solution,
)


def best_median(fn, items, repeat: int) -> float:
    """Best (over passes) median per-call time of fn(item) [us]."""
    best = float("inf")
    for _ in range(repeat):
        ts = []
        for it in items:
            t0 = time.perf_counter()
            fn(it)
            ts.append(time.perf_counter() - t0)
        best = min(best, statistics.median(ts))
    return best * 1e6


def one_sided(m):
    """h_l <= G f <= h_u as G1 f <= h1 (finite sides only), for qpsolvers."""
    up, dn = np.isfinite(m.h_u), np.isfinite(m.h_l)
    return np.vstack([m.G[up], -m.G[dn]]), np.concatenate([m.h_u[up], -m.h_l[dn]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="number of random problems")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    problems = [random_problem(rng) for _ in range(args.n)]

    # Classify by what the allocator does with them.
    probe = Allocator()
    statuses = [probe.solve(p).status for p in problems]
    fast = [p for p, s in zip(problems, statuses) if s is AllocationStatus.UNCONSTRAINED]
    qp = [p for p, s in zip(problems, statuses) if s is not AllocationStatus.UNCONSTRAINED]

    # The QPs exactly as the allocator hands them to piqp (centred on the least squares).
    mats = [build_qp(p, unconstrained_solution(p)) for p in qp]
    mats1 = [(m, *one_sided(m)) for m in mats]

    solver = piqp.DenseSolver()
    m0 = mats[0]
    solver.setup(m0.P, m0.c, None, None, m0.G, m0.h_l, m0.h_u, m0.x_l, m0.x_u)

    def dense(m):
        solver.update(P=m.P, c=m.c, G=m.G, h_l=m.h_l, h_u=m.h_u, x_l=m.x_l, x_u=m.x_u)
        solver.solve()

    def fresh(m):
        s = piqp.DenseSolver()
        s.setup(m.P, m.c, None, None, m.G, m.h_l, m.h_u, m.x_l, m.x_u)
        s.solve()

    def via_qpsolvers(item):
        m, G1, h1 = item
        qpsolvers.solve_qp(m.P, m.c, G1, h1, lb=m.x_l, ub=m.x_u, solver="piqp")

    # Agreement of the two routes (same solver, same tolerances).
    diff = 0.0
    for m, G1, h1 in mats1[:200]:
        dense(m)
        x1 = solver.result.x.copy()
        x2 = qpsolvers.solve_qp(m.P, m.c, G1, h1, lb=m.x_l, ub=m.x_u, solver="piqp")
        diff = max(diff, float(np.max(np.abs(x1 - x2))))

    al = Allocator()
    al_qps = Allocator(AllocatorSettings(backend="qpsolvers"))
    for p in qp[:50]:  # set the dense solver up outside the timing
        al.solve(p)

    iters = [probe.solve(p).iterations for p in qp]

    rows = [
        ("piqp.DenseSolver update+solve (warm)", best_median(dense, mats, args.repeat)),
        ("piqp.DenseSolver setup+solve (fresh)", best_median(fresh, mats, args.repeat)),
        ('qpsolvers.solve_qp(solver="piqp")', best_median(via_qpsolvers, mats1, args.repeat)),
        ("Allocator.solve, fast-path hit", best_median(al.solve, fast, args.repeat)),
        ("Allocator.solve, QP tick (dense)", best_median(al.solve, qp, args.repeat)),
        ("Allocator.solve, all ticks (dense)", best_median(al.solve, problems, args.repeat)),
        ("Allocator.solve, QP tick (qpsolvers)", best_median(al_qps.solve, qp, args.repeat)),
    ]
    print(f"{args.n} problems (seed {args.seed}): {len(fast)} fast-path hits "
          f"({100 * len(fast) / args.n:.0f} %), {len(qp)} QP ticks; piqp iterations "
          f"median {statistics.median(iters):.0f}, max {max(iters)}")
    print(f"max |x_dense - x_qpsolvers| over 200 QPs: {diff:.2e} N")
    w = max(len(r[0]) for r in rows)
    for name, us in rows:
        print(f"  {name:<{w}}  p50 {us:7.1f} us")


if __name__ == "__main__":
    main()
