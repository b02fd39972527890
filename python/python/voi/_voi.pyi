"""Type stubs of the native module voi._voi (re-exported by voi)."""

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
PRESETS: list[str]
POLICIES: list[str]
DEFAULT_GRID: int
DEFAULT_GRID_4D: int
DEFAULT_GRADE_4D: float
DEFAULT_MAX_MEMORY: int

MatrixLike = Union[npt.ArrayLike, float]
ChannelSpec = Mapping[str, Any]

class System:
    """A networked control system (plant, LQG weights, delay, horizon), or
    an abstract triggering problem from a [trigger] config."""

    def __init__(
        self,
        A: MatrixLike,
        B: MatrixLike,
        W: MatrixLike,
        Q: MatrixLike,
        R: MatrixLike,
        *,
        delay: int,
        horizon: int,
        Qf: Optional[MatrixLike] = None,
        R0: Optional[MatrixLike] = None,
    ) -> None:
        """The plant x_{k+1} = A x_k + B u_k + w_k, w_k ~ N(0, W),
        x_0 ~ N(0, R0), weights Q, R, Qf, delay τ and horizon T (steps
        k = 0..T). Raises ValueError with the library's message on bad
        input."""
    @classmethod
    def preset(cls, name: str) -> "System":
        """A built-in preset: "paper", "double_integrator" or "dc_motor"."""
    @classmethod
    def from_toml(cls, path: Union[str, PathLike[str]]) -> "System":
        """A TOML config ([system], [continuous] or [trigger] table), read by
        the binaries' parser."""
    @classmethod
    def from_toml_str(cls, text: str) -> "System":
        """As from_toml, from the text of a config."""
    @classmethod
    def continuous(
        cls,
        A: MatrixLike,
        B: MatrixLike,
        W: MatrixLike,
        Q: MatrixLike,
        R: MatrixLike,
        *,
        h: float,
        delay: int,
        horizon: int,
        Qf: Optional[MatrixLike] = None,
        R0: Optional[MatrixLike] = None,
    ) -> "System":
        """A continuous-time plant (A_c, B_c, noise intensity W_c) sampled
        with period h by the exact zero-order hold and Van Loan's method."""
    @classmethod
    def from_statespace(
        cls,
        sys: Any,
        W: MatrixLike,
        Q: MatrixLike,
        R: MatrixLike,
        *,
        delay: int,
        horizon: int,
        Qf: Optional[MatrixLike] = None,
        R0: Optional[MatrixLike] = None,
        h: Optional[float] = None,
    ) -> "System":
        """A python-control StateSpace: discrete (dt > 0 or True) as it is,
        continuous (dt = 0) sampled with period h."""
    @classmethod
    def abstract(
        cls,
        A: MatrixLike,
        W: MatrixLike,
        M: MatrixLike,
        *,
        stages: int,
        eta0_cov: Optional[MatrixLike] = None,
    ) -> "System":
        """An abstract triggering problem (A, W, constant stage weight M,
        K stages)."""
    def to_statespace(self) -> Any:
        """The plant as a discrete-time control.StateSpace (C = I, D = 0)."""
    def to_toml(self) -> str:
        """The config as TOML text, as the binaries read it."""
    def stage_weights(self) -> npt.NDArray[np.float64]:
        """The stage weights M_k, a K×n×n array."""
    @property
    def kind(self) -> str:
        """"plant" or "abstract"."""
    @property
    def A(self) -> npt.NDArray[np.float64]: ...
    @property
    def B(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def W(self) -> npt.NDArray[np.float64]: ...
    @property
    def Q(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def R(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def Qf(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def R0(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def delay(self) -> Optional[int]: ...
    @property
    def horizon(self) -> Optional[int]: ...
    @property
    def n(self) -> int: ...
    @property
    def m(self) -> Optional[int]: ...
    @property
    def stages(self) -> int: ...
    @property
    def dt(self) -> Optional[float]: ...

class Solution:
    """The exact optimum of one θ and its value tables (voi.solve)."""

    theta: float
    optimal_cost: float
    optimal_rate: float
    optimal_mse: float
    optimal_lqg_cost: float
    expected_cost: float
    grid: int
    margin: float
    loss: float
    stages: int
    grid_dim: int
    units: str
    V: Optional[npt.NDArray[np.float64]]
    rho: Optional[npt.NDArray[np.float64]]
    decision: Optional[npt.NDArray[np.uint8]]
    axes: Optional[Tuple[npt.NDArray[np.float64], ...]]
    whitening: Optional[npt.NDArray[np.float64]]
    def voi(self, k: int, eta: Sequence[float]) -> float:
        """The exact VoI_k(η); the optimal policy sends iff it is positive."""
    def to_dict(self) -> dict[str, Any]: ...

def solve(
    system: System,
    theta: float,
    *,
    grid: Optional[int] = None,
    margin: float = 4.0,
    grade: Optional[float] = None,
    loss: float = 0.0,
    max_memory: int = 4294967296,
    tables: bool = True,
) -> Solution:
    """The exact optimal triggering policy at θ (dp_solve's numbers)."""

def compare(
    system: System,
    thetas: Union[float, Sequence[float]],
    *,
    policies: Optional[Union[str, Sequence[str]]] = None,
    grid: Optional[int] = None,
    margin: float = 4.0,
    grade: Optional[float] = None,
    loss: float = 0.0,
    max_memory: int = 4294967296,
) -> list[dict[str, Any]]:
    """Every policy valued exactly at every θ: one record per (θ, policy)
    with theta, policy, period, offset, total_cost, rate, mse, lqg_cost,
    gap."""

def best_period(
    system: System,
    theta: float,
    *,
    max_period: int = 20,
    loss: float = 0.0,
) -> dict[str, Any]:
    """The best periodic schedule at θ: period, total_cost, rate, mse,
    lqg_cost."""

def simulate(
    system: System,
    policy: str,
    *,
    theta: Optional[float] = None,
    trials: int = 1000,
    seed: int = 0,
    period: int = 1,
    offset: int = 0,
    grid: Optional[int] = None,
    grade: Optional[float] = None,
    channel: Optional[ChannelSpec] = None,
) -> dict[str, Any]:
    """Monte Carlo of one policy: the keys of simulate --json."""

def _bench_library_solve(
    system: System,
    theta: float,
    *,
    grid: int = 65,
    reps: int = 10,
    tables: bool = True,
) -> list[float]: ...
