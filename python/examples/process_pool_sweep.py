"""A θ sweep over worker processes: every voi object pickles, so a sweep
can go to concurrent.futures (or joblib, dask, ray) and gives the numbers
of one process, bit for bit.

Use the "spawn" (or "forkserver") start method: a forked child would
inherit the parent's worker threads half-made.

    python examples/process_pool_sweep.py
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing

import voi


def optimal_cost(system: voi.System, theta: float) -> float:
    """The optimum's total cost per step at θ (no tables: less to send)."""
    return voi.solve(system, theta, tables=False).optimal_cost


def main() -> None:
    system = voi.System.preset("paper")
    thetas = [0.05 * i for i in range(1, 9)]
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        pooled = list(pool.map(optimal_cost, [system] * len(thetas), thetas))
    serial = [optimal_cost(system, t) for t in thetas]
    for theta, cost in zip(thetas, pooled):
        print(f"theta = {theta:.2f}  optimal cost Psi = {cost:.6f}")
    print("the same as one process:", pooled == serial)


if __name__ == "__main__":
    main()
