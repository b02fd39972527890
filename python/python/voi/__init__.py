"""voi — Value-of-Information scheduling in networked control with delay.

Python bindings of the Rust toolkit (the same library calls as its
binaries, so the same numbers, bit for bit):

- ``voi.System``: a plant (A, B, W, Q, R, delay, horizon) from numpy arrays,
  a preset (``System.preset("paper")``), a TOML config
  (``System.from_toml(path)``), a continuous-time plant
  (``System.continuous``) or a python-control ``StateSpace``
  (``System.from_statespace``);
- ``voi.solve(system, theta)``: the exact optimal triggering policy and its
  value tables (``dp_solve``);
- ``voi.compare(system, thetas, policies=...)``: every policy valued exactly,
  one record per (θ, policy), ready for ``pandas.DataFrame``;
- ``voi.best_period(system, theta)``: the best periodic schedule;
- ``voi.simulate(system, policy, theta=...)``: Monte Carlo
  (``simulate --json``).

Bad input raises ``ValueError`` with the library's message; long calls
release the GIL and stop on Ctrl-C (``KeyboardInterrupt``).

Example::

    import voi
    sol = voi.solve(voi.System.preset("paper"), theta=0.3)
    print(sol.optimal_cost, sol.optimal_rate, sol.V.shape)
"""

from ._voi import (
    DEFAULT_GRID,
    DEFAULT_GRADE_4D,
    DEFAULT_GRID_4D,
    DEFAULT_MAX_MEMORY,
    POLICIES,
    PRESETS,
    Solution,
    System,
    __version__,
    best_period,
    compare,
    simulate,
    solve,
)

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_GRADE_4D",
    "DEFAULT_GRID_4D",
    "DEFAULT_MAX_MEMORY",
    "POLICIES",
    "PRESETS",
    "Solution",
    "System",
    "__version__",
    "best_period",
    "compare",
    "simulate",
    "solve",
]
