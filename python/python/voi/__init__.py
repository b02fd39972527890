"""voi — Value-of-Information scheduling in networked control with delay.

Python bindings of the Rust toolkit (the same library calls as its
command-line tools, so the same numbers, bit for bit):

- ``voi.System``: a plant (A, B, W, Q, R, delay, horizon) from numpy arrays,
  a preset (``System.preset("paper")``), a TOML config
  (``System.from_toml(path)``), a continuous-time plant
  (``System.continuous``) or a python-control ``StateSpace``
  (``System.from_statespace``);
- ``voi.solve(system, theta)``: the exact optimal triggering policy and its
  value tables (a ``voi.Solution``);
- ``voi.compare(system, thetas, policies=...)``: every policy valued exactly,
  one record per (θ, policy), as a ``voi.Records`` (a list of dicts;
  ``.to_pandas()`` makes a ``pandas.DataFrame``);
- ``voi.best_period(system, theta)``: the best periodic schedule;
- ``voi.certify(system, theta)``: the certified interval [lower bound,
  best policy] on the optimal cost, any dimension (the fitted VoI trigger
  and the information-relaxation bound);
- ``voi.simulate(system, policy, theta=...)``: Monte Carlo.

Bad input raises ``ValueError`` with the library's message; long calls
release the GIL and stop on Ctrl-C (``KeyboardInterrupt``).

Example::

    import voi
    sol = voi.solve(voi.System.preset("paper"), theta=0.3)
    print(sol.optimal_cost, sol.optimal_rate, sol.V.shape)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterable, Optional, Union

from . import _voi
from ._voi import (
    DEFAULT_GRADE_4D,
    DEFAULT_GRID,
    DEFAULT_GRID_4D,
    DEFAULT_MAX_MEMORY,
    DEFAULT_MAX_PERIOD,
    POLICIES,
    PRESETS,
    Solution,
    System,
    __version__,
    best_period,
    certify,
    simulate,
    solve,
)

if TYPE_CHECKING:
    import pandas

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_GRADE_4D",
    "DEFAULT_GRID_4D",
    "DEFAULT_MAX_MEMORY",
    "DEFAULT_MAX_PERIOD",
    "POLICIES",
    "PRESETS",
    "Records",
    "Solution",
    "System",
    "__version__",
    "best_period",
    "certify",
    "compare",
    "simulate",
    "solve",
]


# The column types of ``Records.to_pandas``, the same whichever policies
# the records hold: ``period`` and ``offset`` are nullable integers (<NA>
# for a policy that is not periodic), ``gap`` a float (NaN where the
# optimum was not compared).
RECORD_DTYPES: dict[str, str] = {
    "theta": "float64",
    "policy": "str",
    "period": "Int64",
    "offset": "Int64",
    "total_cost": "float64",
    "rate": "float64",
    "mse": "float64",
    "lqg_cost": "float64",
    "gap": "float64",
}


class Records(list[dict[str, Any]]):
    """The records of ``voi.compare``: a list of dicts, one per (θ, policy).

    Each record has the keys ``theta``, ``policy``, ``period``, ``offset``,
    ``total_cost``, ``rate``, ``mse``, ``lqg_cost`` and ``gap``. A
    ``Records`` is a ``list`` in every way (indexing, iteration, ``len``,
    ``pickle``); ``to_pandas`` makes a table of it.
    """

    __slots__ = ()

    def to_pandas(self) -> pandas.DataFrame:
        """The records as a table.

        Returns
        -------
        pandas.DataFrame
            One row per record, one column per key, typed as
            ``RECORD_DTYPES`` says whichever policies are present
            (``period`` and ``offset`` nullable integers, ``gap`` a float,
            NaN where the optimum was not compared).

        Raises
        ------
        ImportError
            When pandas is not installed.
        """
        try:
            import pandas
        except ImportError as e:
            raise ImportError(
                "voi.Records.to_pandas needs pandas, which is not installed: "
                "pip install pandas (or use the records as the list of dicts they are)"
            ) from e
        frame = pandas.DataFrame(list(self), columns=list(RECORD_DTYPES))
        return frame.astype(RECORD_DTYPES)


def compare(
    system: System,
    thetas: Union[float, Iterable[float]],
    *,
    policies: Optional[Union[str, Iterable[str]]] = None,
    grid: Optional[int] = None,
    margin: float = 4.0,
    grade: Optional[float] = None,
    loss: float = 0.0,
    max_memory: int = DEFAULT_MAX_MEMORY,
    observer: Optional[Callable[[dict[str, Any]], object]] = None,
) -> Records:
    return Records(
        _voi.compare(
            system,
            thetas,
            policies=policies,
            grid=grid,
            margin=margin,
            grade=grade,
            loss=loss,
            max_memory=max_memory,
            observer=observer,
        )
    )


compare.__doc__ = _voi.compare.__doc__
