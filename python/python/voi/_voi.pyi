"""Type stubs of the native module ``voi._voi`` (re-exported by ``voi``).

Notation used throughout. A plant ``x_{k+1} = A x_k + B u_k + w_k`` is
controlled over a network with a constant delay of ``τ`` steps; a sensor
decides at every stage whether to send its state (at price ``θ`` per
transmission). ``η`` (length ``n``) is the sensor error: the part of the
state that the controller's information does not predict, the noise
accumulated since the last delivered send (``η_{k+1} = A η_k + w_k``
without a send, ``w_k`` after one). ``M_k`` is the stage weight that turns
it into control cost, ``K`` the number of decision stages. A policy's *total cost* ``Ψ`` is its LQG cost per step
plus ``θ`` times its transmission rate.
"""

from os import PathLike
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence, Tuple, Union, final, overload

import numpy as np
import numpy.typing as npt

__all__ = [
    "System",
    "Solution",
    "solve",
    "compare",
    "best_period",
    "certify",
    "simulate",
    "_bench_library_solve",
    "__version__",
    "PRESETS",
    "POLICIES",
    "DEFAULT_GRID",
    "DEFAULT_GRID_4D",
    "DEFAULT_GRADE_4D",
    "DEFAULT_MAX_MEMORY",
    "DEFAULT_MAX_PERIOD",
]

__version__: str
"""The toolkit's version (the Rust crates' version)."""
PRESETS: list[str]
"""The names ``System.preset`` accepts."""
POLICIES: list[str]
"""The policy names ``compare`` and ``simulate`` accept (``periodic`` is
given with its period, ``"periodic:P"`` or ``"periodic:P:OFFSET"``)."""
DEFAULT_GRID: int
"""Nodes per grid axis when ``grid=None`` and the grids have at most three
dimensions (65)."""
DEFAULT_GRID_4D: int
"""Nodes per grid axis when ``grid=None`` and the grids have four
dimensions (21)."""
DEFAULT_GRADE_4D: float
"""The grading used when ``grade=None`` and the grids have four dimensions
(3)."""
DEFAULT_MAX_MEMORY: int
"""The default ``max_memory`` of ``solve`` and ``compare``, in bytes
(4 GiB)."""
DEFAULT_MAX_PERIOD: int
"""The default ``max_period`` of ``best_period`` and ``certify``: the
largest period of the best-period search (20)."""

_MatrixLike = Union[npt.ArrayLike, float]
"""A matrix: a 2-D array, a list of rows, or a number for a 1×1 matrix."""
_ChannelSpec = Mapping[str, Any]
"""A channel for ``simulate``: a dict with any of ``delay_pmf``, ``loss``,
``gilbert_elliott`` and ``acks``."""
_StrPath = Union[str, PathLike[str]]

@final
class System:
    """A networked control system, or an abstract triggering problem.

    A plant ``x_{k+1} = A x_k + B u_k + w_k`` with ``w_k ~ N(0, W)`` and
    ``x_0 ~ N(0, R0)``, LQG weights ``Q``, ``R`` (and terminal weight
    ``Qf``), a constant network delay ``τ`` (steps) and a horizon ``T``
    (steps ``k = 0..T``); or an abstract triggering problem (error dynamics
    ``A``, noise ``W``, a constant stage weight ``M`` and ``K`` stages).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Plant matrix (a 2-D array, a list of rows, or a number when n = 1).
    B : array_like, shape (n, m)
        Input matrix.
    W : array_like, shape (n, n)
        Process-noise covariance, symmetric positive semidefinite.
    Q : array_like, shape (n, n)
        State weight, symmetric positive semidefinite.
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.
    delay : int
        The network delay ``τ`` in steps (≥ 0).
    horizon : int
        The horizon ``T`` in steps (≥ 1).
    Qf : array_like, shape (n, n), optional
        Terminal state weight, positive semidefinite (default ``Q``).
    R0 : array_like, shape (n, n), optional
        Covariance of ``x_0``, positive semidefinite (default 0).

    Raises
    ------
    ValueError
        When any rule is broken (shapes, finite entries, symmetry,
        semidefiniteness, delay, horizon, overflow of the Riccati recursion
        or of ``A^τ``), with a message that names the argument.

    Notes
    -----
    Systems compare equal when they define the same problem; they are
    hashable and pickle.
    """

    def __new__(
        cls,
        A: _MatrixLike,
        B: _MatrixLike,
        W: _MatrixLike,
        Q: _MatrixLike,
        R: _MatrixLike,
        *,
        delay: int,
        horizon: int,
        Qf: Optional[_MatrixLike] = None,
        R0: Optional[_MatrixLike] = None,
    ) -> "System": ...
    def __eq__(self, other: object, /) -> bool:
        """Whether ``other`` is a ``System`` with the same problem.

        Parameters
        ----------
        other : object
            Any object.

        Returns
        -------
        bool
            True when ``other`` is a ``System`` that defines the same
            problem (the same kind, matrices, delay and horizon or stages).
        """
    def __hash__(self) -> int:
        """A hash consistent with ``==``.

        Returns
        -------
        int
            The hash of the system's defining numbers.
        """
    def __reduce__(self) -> Tuple[Any, ...]:
        """Support for ``pickle`` and ``copy``.

        Returns
        -------
        tuple
            A callable and its arguments that rebuild an equal system.
        """
    @classmethod
    def preset(cls, name: str) -> "System":
        """A built-in plant.

        Parameters
        ----------
        name : str
            One of ``voi.PRESETS``: ``"paper"`` (the two-state example of
            the VoI-scheduling paper, delay 2, horizon 150),
            ``"double_integrator"``, ``"dc_motor"``, ``"batch_reactor"``,
            ``"cart_pole"``, or beyond the grid solver's four states (for
            ``simulate`` and the schedule-only policies of ``compare``)
            ``"mass_chain_3"`` (6 states) and ``"mass_chain_6"`` (12).

        Returns
        -------
        System

        Raises
        ------
        ValueError
            For an unknown name (the message lists the known ones).
        """
    @classmethod
    def from_toml(cls, path: _StrPath) -> "System":
        """A system from a TOML config file.

        The file holds one of three tables: ``[system]`` (a plant: ``A``,
        ``B``, ``W``, ``Q``, ``R``, ``delay``, ``horizon``, optionally
        ``Qf``, ``R0``), ``[continuous]`` (a continuous-time plant and its
        sampling period ``h``, sampled as ``System.continuous`` does) or
        ``[trigger]`` (an abstract triggering problem, as
        ``System.abstract``).

        Parameters
        ----------
        path : str or os.PathLike
            The config file.

        Returns
        -------
        System

        Raises
        ------
        FileNotFoundError
            For a file that does not exist (``PermissionError``,
            ``IsADirectoryError``: the ``OSError`` of its kind for a file
            that cannot be read otherwise).
        ValueError
            For a syntax error, an unknown key or a wrong type (with line
            and column), or a system that breaks a rule of ``System()``.
        """
    @classmethod
    def from_toml_str(cls, text: str) -> "System":
        """A system from the text of a TOML config (see ``from_toml``).

        Parameters
        ----------
        text : str
            The config's text.

        Returns
        -------
        System

        Raises
        ------
        ValueError
            As ``from_toml`` (for the text).
        """
    @classmethod
    def continuous(
        cls,
        A: _MatrixLike,
        B: _MatrixLike,
        W: _MatrixLike,
        Q: _MatrixLike,
        R: _MatrixLike,
        *,
        h: float,
        delay: int,
        horizon: int,
        Qf: Optional[_MatrixLike] = None,
        R0: Optional[_MatrixLike] = None,
    ) -> "System":
        """A continuous-time plant, sampled with period ``h``.

        The plant ``dx = (A x + B u) dt + dβ`` with ``E dβ dβ' = W dt`` is
        sampled by the exact zero-order hold, its noise covariance by Van
        Loan's method.

        Parameters
        ----------
        A : array_like, shape (n, n)
            Continuous-time plant matrix.
        B : array_like, shape (n, m)
            Continuous-time input matrix.
        W : array_like, shape (n, n)
            Noise intensity, positive semidefinite.
        Q, R : array_like
            Weights of each sampled step, as for ``System()``.
        h : float
            The sampling period in seconds (> 0).
        delay : int
            The delay ``τ`` in sampling periods.
        horizon : int
            The horizon ``T`` in sampling periods.
        Qf, R0 : array_like, optional
            As for ``System()``.

        Returns
        -------
        System
            The sampled plant; its ``dt`` is ``h``.

        Raises
        ------
        ValueError
            For a bad ``h`` or when the sampled plant breaks a rule of
            ``System()``.
        """
    @classmethod
    def from_statespace(
        cls,
        sys: Any,
        W: _MatrixLike,
        Q: _MatrixLike,
        R: _MatrixLike,
        *,
        delay: int,
        horizon: int,
        Qf: Optional[_MatrixLike] = None,
        R0: Optional[_MatrixLike] = None,
        h: Optional[float] = None,
    ) -> "System":
        """A plant from a python-control ``StateSpace``.

        The sensor sees the state, so ``C`` must be the identity and ``D``
        zero; a square, invertible ``C`` is brought to the identity by the
        change of state x̃ = C x (Ã = C A C⁻¹, B̃ = C B; ``W``, ``Q``,
        ``Qf`` and ``R0`` are then taken in x̃'s coordinates, those of the
        outputs). A discrete-time ``sys`` (``dt > 0`` or ``dt=True``) is
        taken as it is; a continuous-time one (``dt = 0``) is sampled with
        period ``h`` as ``System.continuous`` does (``W`` is then the noise
        intensity). A ``TransferFunction`` is converted with
        ``control.ss`` first: a realisation with as many outputs as states
        (e.g. a first-order one) is brought to C = I as above; one with
        fewer outputs than states is refused (the toolkit does not model
        an output map).

        Parameters
        ----------
        sys : control.StateSpace
            The plant (or anything with ``A``, ``B`` and ``dt``).
        W, Q, R, Qf, R0 : array_like
            As for ``System()``.
        delay, horizon : int
            As for ``System()``, in steps of the sampled plant.
        h : float, optional
            Sampling period in seconds, needed for a continuous-time
            ``sys``.

        Returns
        -------
        System

        Raises
        ------
        ValueError
            For a continuous-time ``sys`` without ``h``, or a plant that
            breaks a rule of ``System()``.
        ImportError
            When python-control is needed and not installed.
        """
    @classmethod
    def abstract(
        cls,
        A: _MatrixLike,
        W: _MatrixLike,
        M: _MatrixLike,
        *,
        stages: int,
        eta0_cov: Optional[_MatrixLike] = None,
    ) -> "System":
        """An abstract triggering problem.

        The error evolves as ``η_{k+1} = A η_k + w_k`` without a send and
        restarts from ``w_k`` after one; each stage costs ``η'Mη`` plus
        ``θ`` per send. Its costs are per stage (``V_0/K``), and
        ``simulate`` does not take it.

        Parameters
        ----------
        A : array_like, shape (n, n)
            Error dynamics.
        W : array_like, shape (n, n)
            Noise covariance, positive semidefinite.
        M : array_like, shape (n, n)
            The constant stage weight, positive semidefinite.
        stages : int
            The number of stages ``K`` (≥ 1).
        eta0_cov : array_like, shape (n, n), optional
            Covariance of ``η_0`` (default 0).

        Returns
        -------
        System
            A system of ``kind`` ``"abstract"``.

        Raises
        ------
        ValueError
            When a rule is broken (shapes, finite entries, symmetry,
            semidefiniteness, ``stages``).
        """
    def to_statespace(self) -> Any:
        """The plant as a discrete-time python-control ``StateSpace``.

        Returns
        -------
        control.StateSpace
            ``(A, B, C = I, D = 0)`` with ``dt`` the sampling period when
            known, else ``True``.

        Raises
        ------
        ValueError
            For an abstract problem.
        ImportError
            When python-control is not installed.
        """
    def to_toml(self) -> str:
        """The system as the text of a TOML config.

        Returns
        -------
        str
            A ``[system]`` or ``[trigger]`` table;
            ``System.from_toml_str(s.to_toml()) == s``, bit for bit.
        """
    def stage_weights(self) -> npt.NDArray[np.float64]:
        """The stage weights of the triggering problem.

        ``M_k = (A^τ)' Γ_{k+τ} A^τ``: the control cost per unit of squared
        estimation error at stage ``k`` (``Γ`` from the LQG Riccati
        recursion).

        Returns
        -------
        numpy.ndarray of float64, shape (K, n, n)
            ``M_k`` for ``k = 0..K-1``.
        """
    @property
    def kind(self) -> str:
        """``"plant"`` or ``"abstract"``."""
    @property
    def A(self) -> npt.NDArray[np.float64]:
        """Plant matrix ``A``, shape (n, n) (an abstract problem's error
        dynamics)."""
    @property
    def B(self) -> Optional[npt.NDArray[np.float64]]:
        """Input matrix ``B``, shape (n, m); None for an abstract
        problem."""
    @property
    def W(self) -> npt.NDArray[np.float64]:
        """Process-noise covariance ``W``, shape (n, n)."""
    @property
    def Q(self) -> Optional[npt.NDArray[np.float64]]:
        """State weight ``Q``, shape (n, n); None for an abstract
        problem."""
    @property
    def R(self) -> Optional[npt.NDArray[np.float64]]:
        """Input weight ``R``, shape (m, m); None for an abstract
        problem."""
    @property
    def Qf(self) -> Optional[npt.NDArray[np.float64]]:
        """Terminal weight ``Qf``, shape (n, n); None for an abstract
        problem."""
    @property
    def R0(self) -> Optional[npt.NDArray[np.float64]]:
        """Covariance of ``x_0``, shape (n, n); None for an abstract
        problem."""
    @property
    def delay(self) -> Optional[int]:
        """Network delay ``τ`` in steps; None for an abstract problem."""
    @property
    def horizon(self) -> Optional[int]:
        """Horizon ``T`` in steps; None for an abstract problem."""
    @property
    def n(self) -> int:
        """State dimension ``n``."""
    @property
    def m(self) -> Optional[int]:
        """Input dimension ``m``; None for an abstract problem."""
    @property
    def stages(self) -> int:
        """Number of decision stages ``K`` (``T − τ + 1`` for a plant)."""
    @property
    def dt(self) -> Optional[float]:
        """Sampling period in seconds when known (continuous-time plants,
        a ``StateSpace`` with a numeric ``dt``, the sampled presets), else
        None."""

@final
class Solution:
    """The exact optimal triggering policy at one ``θ`` and its value
    tables (made by ``voi.solve``).

    The tables live on a grid of ``grid_dim = d`` axes in whitened
    coordinates ``ξ`` (``η = S ξ`` with ``S = whitening``), ``grid`` nodes
    per axis, one grid per stage. With ``tables=False`` the tables are not
    kept and reading ``V``, ``rho``, ``decision``, ``axes`` or
    ``whitening`` raises ``ValueError`` (``has_tables`` tells). A solution
    pickles and deep-copies (its arrays are copied).
    """

    @property
    def theta(self) -> float:
        """The transmission cost ``θ``."""
    @property
    def optimal_cost(self) -> float:
        """The optimal policy's total cost: ``Ψ`` per step for a plant,
        ``V_0/K`` per stage for an abstract problem (see ``units``)."""
    @property
    def optimal_rate(self) -> float:
        """The optimal policy's transmission rate (sends per step)."""
    @property
    def optimal_mse(self) -> float:
        """The optimal policy's mean squared estimation error per step."""
    @property
    def optimal_lqg_cost(self) -> float:
        """``optimal_cost − θ · optimal_rate``: the control cost alone."""
    @property
    def expected_cost(self) -> float:
        """``E V_0(η_0)`` from the backward induction itself (before the
        constant and the normalisation that make ``optimal_cost``); it
        agrees with ``optimal_cost`` to the grid's resolution."""
    @property
    def grid(self) -> int:
        """Nodes per grid axis."""
    @property
    def margin(self) -> float:
        """The box margin beyond the no-send region, in noise standard
        deviations."""
    @property
    def grade(self) -> float:
        """The grading of the grids: 0 for uniform nodes, more for nodes
        finer where the policy switches."""
    @property
    def loss(self) -> float:
        """The probability that a sent packet is lost."""
    @property
    def stages(self) -> int:
        """The number of decision stages ``K``."""
    @property
    def grid_dim(self) -> int:
        """The grids' dimension ``d``: ``n``, or fewer when some
        directions of the error are seen by no stage weight (they cost
        nothing and are dropped exactly)."""
    @property
    def units(self) -> str:
        """What the costs are (total cost per step, or cost per stage)."""
    @property
    def has_tables(self) -> bool:
        """Whether the tables (``V``, ``rho``, ``decision``, ``axes``,
        ``whitening``) are kept (``tables=True``)."""
    @property
    def V(self) -> npt.NDArray[np.float64]:
        """The value function at the grid nodes.

        ``V[k, i_1, ..., i_d]`` is ``V_k`` (the optimal expected cost from
        stage ``k`` on) at the node whose coordinate along axis ``j`` is
        ``axes[j][k, i_j]``. Shape (K, grid, ..., grid), d grid axes.

        Raises
        ------
        ValueError
            When solved with ``tables=False``.
        """
    @property
    def rho(self) -> npt.NDArray[np.float64]:
        """The future part of the value of information at the nodes.

        ``ρ_k(η) = G_{k+1}(Aη) − G_{k+1}(0)``, with ``G_{k+1}(y)`` the
        expected optimal cost from stage ``k+1`` on when the error before
        the next noise is ``y``: what not sending now costs later. Same
        shape as ``V``; ``VoI_k(η) = η'M_kη + ρ_k(η) − θ``.

        Raises
        ------
        ValueError
            When solved with ``tables=False``.
        """
    @property
    def decision(self) -> npt.NDArray[np.uint8]:
        """The optimal decision at the nodes: 1 = send (``VoI_k > 0``),
        0 = wait. Same shape as ``V``.

        Raises
        ------
        ValueError
            When solved with ``tables=False``.
        """
    @property
    def axes(self) -> Tuple[npt.NDArray[np.float64], ...]:
        """The grid's nodes: ``d`` arrays of shape (K, grid);
        ``axes[j][k]`` are the nodes of stage ``k`` along axis ``j``, in
        whitened coordinates.

        Raises
        ------
        ValueError
            When solved with ``tables=False``.
        """
    @property
    def whitening(self) -> npt.NDArray[np.float64]:
        """The whitening ``S``, shape (n, d): a node ``ξ`` of the grid is
        the error ``η = S ξ``.

        Raises
        ------
        ValueError
            When solved with ``tables=False``.
        """
    @overload
    def voi(self, k: int, eta: Sequence[float]) -> float: ...
    @overload
    def voi(self, k: int, eta: npt.ArrayLike) -> Any:
        """The exact value of information at stage ``k``.

        ``VoI_k(η) = η'M_kη + ρ_k(η) − θ``, exact in its quadratic part and
        interpolated in ``ρ_k``, anywhere (off the grid too). The optimal
        policy sends iff it is positive.

        Parameters
        ----------
        k : int
            The stage, ``0 ≤ k < K``.
        eta : array_like, shape (n,) or (..., n)
            One error ``η`` or an array of them (the last axis of length
            ``n``).

        Returns
        -------
        float or numpy.ndarray of float64, shape (...)
            A float for one point, an array of the leading shape for many.

        Raises
        ------
        ValueError
            For ``k`` out of range or a last axis not of length ``n``.
        """
    def to_dict(self) -> dict[str, Any]:
        """The attributes as a dict.

        Returns
        -------
        dict
            ``theta``, ``optimal_cost``, ``optimal_rate``,
            ``optimal_mse``, ``optimal_lqg_cost``, ``expected_cost``,
            ``grid``, ``margin``, ``loss``, ``stages``, ``grid_dim``,
            ``units`` and, when the tables were kept, ``V``, ``rho``,
            ``decision``, ``axes``, ``whitening``.
        """
    def __reduce__(self) -> Tuple[Any, ...]:
        """Support for ``pickle`` and ``copy``.

        Returns
        -------
        tuple
            A callable and its arguments that rebuild the solution.
        """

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
    observer: Optional[Callable[[dict[str, Any]], object]] = None,
) -> Solution:
    """The exact optimal triggering policy at transmission cost ``θ``.

    Backward induction on a grid in whitened coordinates, then one exact
    evaluation of the policy found on the same grid.

    Parameters
    ----------
    system : System
        The plant or abstract problem.
    theta : float
        The transmission cost ``θ`` (finite).
    grid : int, optional
        Nodes per axis (odd, ≥ 9); default ``voi.DEFAULT_GRID`` (65), or
        ``voi.DEFAULT_GRID_4D`` (21) when the grids have four dimensions.
    margin : float, default 4.0
        The box's margin beyond the no-send region, in noise standard
        deviations.
    grade : float, optional
        Graded grids, 0 (uniform) to 8: nodes finer where the policy
        switches. Default 0, or ``voi.DEFAULT_GRADE_4D`` (3) when the grids
        have four dimensions.
    loss : float, default 0.0
        Probability that a sent packet is lost (i.i.d., acknowledged), in
        [0, 1).
    max_memory : int, default 4 GiB
        Refuse a solve whose tables would take more bytes than this.
    tables : bool, default True
        Keep ``V``, ``rho``, ``decision``, ``axes`` and ``whitening``.
    observer : callable, optional
        Called with one dict per stage of every backward pass (the
        optimum's, and those by which a singular problem's boxes are
        sized): ``stage`` (k, from K − 1 down to 0), ``done`` and ``total``
        (stages of this pass), ``nodes`` (of the stage's grid),
        ``send_share`` (the share of those nodes at which sending is
        optimal: the mean of the stage's ``decision`` table) and
        ``elapsed`` (seconds since the pass began). An exception it raises
        stops the solve and is raised by ``solve``.

    Returns
    -------
    Solution

    Raises
    ------
    ValueError
        For bad input (with a message naming the argument), or tables
        larger than ``max_memory``.
    TypeError
        For an argument of the wrong type (the message names it).
    MemoryError
        When the run would take more memory than this process can
        allocate (the machine's, ``ulimit -v``, its cgroup's).
    KeyboardInterrupt
        On Ctrl-C (the solve stops within a stage).

    Notes
    -----
    The solve runs without the GIL.
    """

def compare(
    system: System,
    thetas: Union[float, Iterable[float]],
    *,
    policies: Optional[Union[str, Iterable[str]]] = None,
    grid: Optional[int] = None,
    margin: float = 4.0,
    grade: Optional[float] = None,
    loss: float = 0.0,
    max_memory: int = 4294967296,
    observer: Optional[Callable[[dict[str, Any]], object]] = None,
) -> list[dict[str, Any]]:
    """Every policy valued exactly at every ``θ`` (the native list; the
    package's ``voi.compare`` wraps it in a ``voi.Records``).

    Parameters
    ----------
    system : System
        The plant or abstract problem.
    thetas : float or iterable of float
        One ``θ`` or several (finite; at least one).
    policies : str or iterable of str, optional
        Names from ``voi.POLICIES``, periodic as ``"periodic:P"`` or
        ``"periodic:P:OFFSET"`` (send iff ``k ≡ OFFSET mod P``). Default
        optimal, voip, aoi and age_optimal (and voip_loss_aware when
        ``loss > 0``).
    grid, margin, grade, loss, max_memory
        As for ``solve``.
    observer : callable, optional
        As for ``solve``, told of every stage of each θ's optimum, the dict
        with ``theta`` too (the θ run in parallel: their events interleave,
        from several threads, one call at a time under the GIL).

    Returns
    -------
    list of dict
        One record per (θ, policy) with keys ``theta``, ``policy``,
        ``period`` and ``offset`` (None unless periodic), ``total_cost``,
        ``rate``, ``mse``, ``lqg_cost`` and ``gap`` (``(total_cost −
        optimal)/optimal``; None unless ``"optimal"`` is compared).

    Raises
    ------
    ValueError
        For bad input, with a message naming the argument.
    TypeError
        For an argument of the wrong type (the message names it).
    MemoryError
        When the run would take more memory than this process can
        allocate (the machine's, ``ulimit -v``, its cgroup's).
    KeyboardInterrupt
        On Ctrl-C.

    Warns
    -----
    UserWarning
        When a policy is valued below the optimum by more than the grid's
        own error estimate: the grid does not resolve the policies (the
        warning says what to refine); when the grid values a send rate
        below zero (reported as 0: the policy sends more rarely than the
        grid resolves).
    """

def best_period(
    system: System,
    theta: float,
    *,
    max_period: int = 20,
    loss: float = 0.0,
) -> dict[str, Any]:
    """The periodic schedule of least total cost at ``θ``.

    The policy sends iff ``k ≡ 0 mod p``; every ``p = 1..max_period`` is
    valued exactly over the schedule and the first of least total cost is
    returned.

    Parameters
    ----------
    system : System
        The plant or abstract problem.
    theta : float
        The transmission cost ``θ``.
    max_period : int, default 20
        The largest period searched (≥ 1).
    loss : float, default 0.0
        Acknowledged i.i.d. loss probability, in [0, 1).

    Returns
    -------
    dict
        Keys ``period``, ``total_cost``, ``rate``, ``mse``, ``lqg_cost``.

    Raises
    ------
    ValueError
        For bad input.
    TypeError
        For an argument of the wrong type (the message names it).
    """

def certify(
    system: System,
    theta: float,
    *,
    trials: int = 4000,
    seed: int = 29,
    samples: int = 4000,
    max_period: int = 20,
    max_hours: float = 24.0,
) -> dict[str, Any]:
    """The certified interval of every implementable policy at ``θ``.

    Fits a value function by fitted value iteration, takes its greedy rule
    (the fitted VoI trigger ``voi_fitted``) and computes the
    information-relaxation lower bound on the optimal cost with the fitted
    value as penalty, on the same Monte Carlo trials as VoIP, the tuned
    proxy and the fitted trigger; AoI, the best period and the age-optimal
    schedule are valued exactly. The optimum lies in
    ``[lower_bound, cost of best]``. Any dimension; lossless channel.

    Parameters
    ----------
    system : System
        The plant or abstract problem.
    theta : float
        The transmission cost ``θ`` > 0.
    trials : int, default 4000
        Monte Carlo trials of the bound and the policies (≥ 2).
    seed : int, default 29
        Seed of the trials.
    samples : int, default 4000
        Sampled paths of the fit (≥ 100).
    max_period : int, default 20
        The largest period searched for the best period.
    max_hours : float, default 24
        Refuse (``ValueError``, with the estimate) a run whose trials a
        pilot of 1 % of them, after the fit, puts above this many hours.

    Returns
    -------
    dict
        ``theta``, ``lower_bound``, ``lower_bound_se``, ``policies`` (dicts
        with ``name``, ``label``, ``cost``, ``cost_se``, ``method``,
        ``rate``, ``gap``, ``gap_se``, ``gap_relative``), ``best``,
        ``width_relative``, ``width_relative_se``, ``interval``
        (``"certified"``, or ``"unresolved"`` when the best policy's gap
        over the bound is within two standard errors: then only
        ``confidence``, the 95 % confidence interval [bound − 1.96 se,
        best + 1.96 se] on the optimum, is a statement), ``confidence``,
        ``fit_rms_over_theta``,
        ``trials``, ``seed``, ``seconds`` and ``fitted`` (numpy arrays
        ``b``, ``beta``, ``lambda``: the fitted value's parameters per
        stage).

    Raises
    ------
    ValueError
        For bad input.
    TypeError
        For an argument of the wrong type (the message names it).
    MemoryError
        When the run would take more memory than this process can
        allocate (the machine's, ``ulimit -v``, its cgroup's).
    """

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
    channel: Optional[_ChannelSpec] = None,
) -> dict[str, Any]:
    """Monte Carlo estimate of one policy's figures per step.

    Runs ``trials`` independent trials of the closed loop (plant, sensor
    with the policy's send rule, network, controller); the estimates are
    the same for any number of threads.

    Parameters
    ----------
    system : System
        A plant (not an abstract problem).
    policy : str
        ``optimal``, ``voip`` (send iff ``η'M_kη > θ``),
        ``voip_loss_aware``, ``voip_tuned`` (send iff ``η'M_kη > θ′``,
        ``θ′ ≤ θ`` minimising its own cost, found on the grid first, or
        beyond four states by paired Monte Carlo; the record's
        ``threshold``), ``aoi``, ``age_optimal``,
        ``periodic``, ``always`` or ``never`` (``voi.POLICIES``); periodic
        also as ``"periodic:P"``.
    theta : float, optional
        The transmission cost ``θ``; needed by optimal, voip,
        voip_loss_aware, aoi and age_optimal; default 0 for the others
        (where it only enters the total cost).
    trials : int, default 1000
        Number of simulated runs (≥ 1).
    seed : int, default 0
        Seed of the random streams.
    period, offset : int, default 1 and 0
        Of the periodic policy (send iff ``k ≡ offset mod period``).
    grid, grade : optional
        Of the exact solve behind policy ``optimal``, as for ``solve``.
    channel : dict, optional
        None (the system's constant delay, no loss) or a dict with any of
        ``delay_pmf`` (``{delay: probability}``, pairs, or
        ``"2=0.7,3=0.3"``), ``loss`` (i.i.d. loss probability),
        ``gilbert_elliott`` (``(p_gb, p_bg, loss_good, loss_bad)``, bursts)
        and ``acks`` (bool: the sensor learns of each loss at once).

    Returns
    -------
    dict
        ``policy``, ``theta``, ``period``, ``offset``, ``trials``,
        ``seed``; the estimates ``rate``, ``mse``, ``lqg_cost``,
        ``total_cost`` with their standard errors (``rate_se``, ...);
        ``ci95`` (a dict of ``[low, high]`` 95 % confidence intervals of
        the four); ``delay``, ``horizon``, ``system``, ``channel``,
        ``rule_built_for`` (the problem the rule was built on, as its
        definition says: the configured system, or the simulated channel's
        DP problem) and ``version``.

    Raises
    ------
    ValueError
        For bad input, or an abstract problem.
    TypeError
        For an argument of the wrong type (the message names it).
    MemoryError
        When the run would take more memory than this process can
        allocate (the machine's, ``ulimit -v``, its cgroup's).
    KeyboardInterrupt
        On Ctrl-C (within a trial).

    Warns
    -----
    UserWarning
        When the delay exceeds the horizon.
    """

def _bench_library_solve(
    system: System,
    theta: float,
    *,
    grid: int = 65,
    reps: int = 10,
    tables: bool = True,
) -> list[float]: ...
