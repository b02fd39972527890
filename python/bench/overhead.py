"""What a voi.solve call adds over the Rust library call it wraps.

For each setting, interleaves `reps` rounds of (a) voi.solve from Python
(argument conversion, the worker thread and the Ctrl-C polling, the numpy
arrays, the Solution object) and (b) voi._voi._bench_library_solve, which
times the same library work (the checks, voi_solvers::compare with the
optimum, the tables gathered) inside Rust, on one thread, without Python.
Prints the medians and their difference.

    python python/bench/overhead.py [reps]
"""

import statistics
import sys
import time

import voi
from voi import _voi

reps = int(sys.argv[1]) if len(sys.argv) > 1 else 30
paper = voi.System.preset("paper")
# A problem so small that the fixed cost of a call shows: 1-D, 10 stages.
tiny = voi.System.abstract(1.1, 1.0, 1.0, stages=10)
cases = [
    ("tiny: 1-D, 10 stages, grid 9", tiny, 1.0, 9, True, 20 * reps),
    ("paper, θ = 0.3, grid 33", paper, 0.3, 33, True, reps),
    ("paper, θ = 0.3, grid 65", paper, 0.3, 65, True, reps),
    ("paper, θ = 0.3, grid 65, no tables", paper, 0.3, 65, False, reps),
]
print(f"{'setting':<36} {'rounds':>6} {'python ms':>10} {'rust ms':>10} {'added ms':>9} {'added %':>8}")
for name, system, theta, grid, tables, n in cases:
    py_t, rs_t = [], []
    voi.solve(system, theta, grid=grid, tables=tables)  # warm-up
    for _ in range(n):
        t = time.perf_counter()
        voi.solve(system, theta, grid=grid, tables=tables)
        py_t.append(time.perf_counter() - t)
        rs_t.append(_voi._bench_library_solve(system, theta, grid=grid, reps=1, tables=tables)[0])
    p, r = statistics.median(py_t) * 1e3, statistics.median(rs_t) * 1e3
    print(f"{name:<36} {n:>6} {p:>10.3f} {r:>10.3f} {p - r:>9.3f} {100 * (p - r) / r:>7.1f}%")
