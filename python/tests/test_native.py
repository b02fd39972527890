"""The package as a Python library: errors of Python's own kinds, labels
that round-trip, pickling and value equality, a process-pool sweep, and
MemoryError instead of an abort."""

import concurrent.futures
import copy
import math
import multiprocessing
import pickle
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

import voi

PAPER = voi.System.preset("paper")


# ---- errors of Python's own kinds, each naming the argument -------------

TYPE_ERRORS = [
    (lambda: voi.System(None, 1, 1, 1, 1, delay=1, horizon=5), "A: expected a matrix (a 2-D array or a list of rows), got None"),
    (lambda: voi.System(1, 1, 1, 1, 1, delay=1.5, horizon=5), "delay"),
    (lambda: voi.solve(PAPER, 0.3, grid=65.0), "grid"),
    (lambda: voi.simulate(PAPER, "always", trials="many"), "trials"),
]


@pytest.mark.parametrize("call, fragment", TYPE_ERRORS)
def test_wrong_types_raise_type_error(call, fragment):
    with pytest.raises(TypeError) as e:
        call()
    assert fragment in str(e.value)


VALUE_ERRORS = [
    (lambda: voi.solve(PAPER, 0.3, grid=-5), "grid = -5: must be an odd number of nodes per axis, at least 9"),
    (lambda: voi.solve(PAPER, 0.3, max_memory=-1), "max_memory = -1: must be a number of bytes in [0, 2^64)"),
    (lambda: voi.compare(PAPER, 0.3, max_memory=2**64), "max_memory = 18446744073709551616: must be a number of bytes"),
    (lambda: voi.System(1, 1, 1, 1, 1, delay=2**70, horizon=5), "delay = 1180591620717411303424: must be an integer in [-2^63, 2^63)"),
    (lambda: voi.System(1, 1, 1, 1, 1, delay=1, horizon=-(2**200)), "horizon = (an integer below -2^127)"),
    (lambda: voi.simulate(PAPER, "always", seed=2**64), "seed = 18446744073709551616: must be an integer in [0, 2^64)"),
    (lambda: voi.best_period(PAPER, 0.3, max_period=-1), "max_period = -1"),
    (lambda: voi.simulate(PAPER, "always", trials=2**64 - 1), "per-trial results"),
]


@pytest.mark.parametrize("call, fragment", VALUE_ERRORS)
def test_out_of_range_integers_raise_value_error_naming_the_argument(call, fragment):
    with pytest.raises(ValueError) as e:
        call()
    assert fragment in str(e.value)


def test_missing_config_is_file_not_found(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(FileNotFoundError) as e:
        voi.System.from_toml(missing)
    assert str(missing) in str(e.value)
    with pytest.raises(IsADirectoryError):
        voi.System.from_toml(tmp_path)


@pytest.fixture(scope="module")
def paper_solution():
    return voi.solve(PAPER, 0.3, grid=33)


def test_voi_refuses_points_that_are_not_finite(paper_solution):
    for bad in ([math.nan, 0.0], [0.0, math.inf], [[0.0, 0.0], [math.nan, 1.0]]):
        with pytest.raises(ValueError, match="must be finite"):
            paper_solution.voi(0, bad)
    with pytest.raises(ValueError, match="k = -1: must be a stage in"):
        paper_solution.voi(-1, [0.0, 0.0])


def test_voi_is_vectorised_over_points(paper_solution):
    rng = np.random.default_rng(1)
    pts = rng.normal(scale=0.1, size=(3, 4, 2))
    many = paper_solution.voi(5, pts)
    assert isinstance(many, np.ndarray) and many.shape == (3, 4)
    for idx in np.ndindex(3, 4):
        one = paper_solution.voi(5, pts[idx])
        assert isinstance(one, float)
        assert many[idx] == one  # the same evaluation, point by point
    # At η = 0 the value of information is −θ: nothing to gain (ρ_0(0) =
    # G_1(0) − G_1(0) = 0, to the rounding of the interpolation at a node).
    assert abs(paper_solution.voi(0, [0.0, 0.0]) + 0.3) < 1e-12


def test_tables_false_raises_on_the_tables():
    sol = voi.solve(PAPER, 0.3, grid=17, tables=False)
    assert not sol.has_tables
    with pytest.raises(ValueError, match="tables=False"):
        sol.V


# ---- labels, missing numbers, deterministic standard errors -------------


def test_periodic_labels_round_trip_in_compare():
    records = voi.compare(PAPER, 0.1, policies=["periodic:3", "periodic:4:1", "voip"], grid=17)
    labels = [r["policy"] for r in records]
    assert labels == ["periodic:3", "periodic:4:1", "voip"]
    assert [(r["period"], r["offset"]) for r in records[:2]] == [(3, 0), (4, 1)]
    again = voi.compare(PAPER, 0.1, policies=labels, grid=17)
    assert [dict(r) for r in again] == [dict(r) for r in records]


def test_simulate_record_labels_and_channel_and_deterministic_se():
    r = voi.simulate(PAPER, "periodic:3", trials=50)
    assert r["policy"] == "periodic:3"
    assert r["channel"]["loss"] is None
    # A periodic schedule sends the same number of times in every trial:
    # its rate is a constant, with no sampling error at all.
    assert r["rate_se"] == 0.0
    assert r["ci95"]["rate"] == [r["rate"], r["rate"]]
    assert r["mse_se"] > 0.0  # the error is random
    # The channel is echoed in the input's own words, and given back as
    # the input it runs the same simulation.
    for channel in (
        {"loss": 0.25},
        {"loss": 0.1, "acks": True, "delay_pmf": {2: 0.7, 3: 0.3}},
        {"gilbert_elliott": {"p_gb": 0.05, "p_bg": 0.3, "loss_good": 0.0, "loss_bad": 0.8}},
    ):
        lossy = voi.simulate(PAPER, "always", trials=20, channel=channel)
        echo = lossy["channel"]
        for key, value in channel.items():
            want = [[d, p] for d, p in value.items()] if key == "delay_pmf" else value
            assert echo[key] == want, (key, echo)
        assert voi.simulate(PAPER, "always", trials=20, channel=echo) == lossy


def test_presets_have_their_sampling_period():
    assert voi.System.preset("paper").dt is None  # discrete-time as published
    for name in ("double_integrator", "dc_motor", "batch_reactor", "cart_pole"):
        assert voi.System.preset(name).dt > 0, name
    # The double integrator's A = [[1, h], [0, 1]]: its dt is that h.
    di = voi.System.preset("double_integrator")
    assert di.A[0, 1] == di.dt


def test_from_statespace_refuses_what_it_would_ignore():
    control = pytest.importorskip("control")
    a, b = [[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]]
    w, q, r = np.eye(2) * 1e-3, np.eye(2), [[0.1]]
    ok = voi.System.from_statespace(control.ss(a, b, np.eye(2), 0, dt=0.1), w, q, r, delay=1, horizon=20)
    assert ok.dt == 0.1
    with pytest.raises(ValueError, match="sys.C: must be the identity"):
        voi.System.from_statespace(control.ss(a, b, [[1.0, 0.0]], 0, dt=0.1), w, q, r, delay=1, horizon=20)
    with pytest.raises(ValueError, match="sys.D: must be zero"):
        voi.System.from_statespace(control.ss(a, b, np.eye(2), [[0.0], [1.0]], dt=0.1), w, q, r, delay=1, horizon=20)
    assert "noise intensity" in voi.System.from_statespace.__doc__


# ---- pickling, copying, equality ----------------------------------------


def test_system_value_equality_and_pickle():
    a, b = voi.System.preset("paper"), voi.System.preset("paper")
    assert a == b and hash(a) == hash(b)
    assert a != voi.System.preset("double_integrator")
    same = voi.System(PAPER.A, PAPER.B, PAPER.W, PAPER.Q, PAPER.R, delay=2, horizon=150, Qf=PAPER.Qf, R0=PAPER.R0)
    assert same == a  # where it came from does not count
    for s in (a, voi.System.preset("dc_motor"), voi.System.abstract(np.eye(2), np.eye(2), np.eye(2), stages=4)):
        back = pickle.loads(pickle.dumps(s))
        assert back == s and back.dt == s.dt and repr(back) == repr(s)
        assert copy.deepcopy(s) == s
    assert len({a, b, voi.System.preset("dc_motor")}) == 2


def test_solution_pickles_and_copies(paper_solution):
    for back in (pickle.loads(pickle.dumps(paper_solution)), copy.deepcopy(paper_solution)):
        for k in ("theta", "optimal_cost", "optimal_rate", "optimal_mse", "grid", "grade", "stages", "grid_dim", "units"):
            assert getattr(back, k) == getattr(paper_solution, k), k
        np.testing.assert_array_equal(back.V, paper_solution.V)
        np.testing.assert_array_equal(back.decision, paper_solution.decision)
        assert back.V is not paper_solution.V
        # voi() on the copy: the same solve rebuilt, the same bits.
        pts = np.array([[0.01, -0.02], [0.3, 0.1]])
        np.testing.assert_array_equal(back.voi(3, pts), paper_solution.voi(3, pts))
    records = voi.compare(PAPER, [0.1, 0.2], grid=17)
    assert pickle.loads(pickle.dumps(records)) == records


def _solve_cost(theta):
    return voi.solve(voi.System.preset("paper"), theta, grid=33, tables=False).optimal_cost


def test_process_pool_sweep_equals_the_serial_one():
    thetas = [0.05, 0.1, 0.2, 0.4]
    serial = [_solve_cost(t) for t in thetas]
    # spawn: a forked child would inherit the parent's thread pool half-made.
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        pooled = list(ex.map(_solve_cost, thetas))
        # A Solution sent back whole, too.
        sol = ex.submit(voi.solve, PAPER, 0.2, grid=33).result()
    assert pooled == serial
    assert sol.optimal_cost == serial[2]


# ---- MemoryError, not an abort -------------------------------------------


def test_memory_error_under_a_process_memory_limit():
    # grid 2001 on the double integrator needs about 3.5 GiB (the solve's
    # value tables, 3.2 GB, and its work arrays; tables=False returns no
    # V, rho, decision): within max_memory and the free memory of a
    # machine like this one, so the checks pass, but not within a 2.5 GiB
    # address-space limit. The allocator's refusal must be a MemoryError,
    # and the interpreter must live on. (Where less than that is free, the
    # check against the available memory raises the MemoryError instead.)
    script = textwrap.dedent(
        """
        import resource
        import voi
        limit = 5 << 29
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        di = voi.System.preset("double_integrator")
        try:
            voi.solve(di, 1e-3, grid=2001, max_memory=1 << 40, tables=False)
        except MemoryError as e:
            print("MemoryError:", e)
        print("alive")
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "MemoryError: could not allocate" in r.stdout or "of memory available" in r.stdout, (
        r.stdout,
        r.stderr[-2000:],
    )
    assert r.stdout.strip().endswith("alive")


def test_memory_beyond_the_machine_is_refused_before_the_solve():
    # A grid whose tables exceed any machine's memory but not max_memory:
    # refused at once by the check against the available memory.
    with pytest.raises(MemoryError, match="memory available"):
        voi.solve(PAPER, 0.3, grid=200001, max_memory=2**63)


# ---- the resolution warning ----------------------------------------------


def test_a_policy_valued_below_the_optimum_warns_with_the_fix():
    # grid 11 on the double integrator at θ = 3 is far too coarse: the
    # schedule-only rules (valued without a grid) come out below the grid's
    # optimum by more than its own discretisation estimate.
    di = voi.System.preset("double_integrator")
    with pytest.warns(UserWarning, match="valued below the optimum") as w:
        records = voi.compare(di, 3.0, grid=11, grade=0)
    assert "grade" in str(w[0].message) and "grid" in str(w[0].message)
    opt = next(r for r in records if r["policy"] == "optimal")["total_cost"]
    assert any(r["total_cost"] < opt for r in records)
    # On the default grid every policy costs at least the optimum: no word.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fine = voi.compare(di, 3.0)
    opt = next(r for r in fine if r["policy"] == "optimal")["total_cost"]
    assert all(r["total_cost"] >= opt for r in fine)


def test_equality_and_the_toml_round_trip_agree_across_constructors():
    """One continuous-time plant built four ways (a [continuous] file,
    System.continuous, from_statespace, and read back from its own
    to_toml()) is one system: equal, with equal hashes. dt labels the time
    base and is not part of equality (nor of the TOML); every constructor
    that knows it sets it."""
    control = pytest.importorskip("control")
    ac, bc = [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]]
    w, q, r = np.diag([0.0, 0.01]), np.diag([1.0, 0.1]), [[0.1]]
    text = (
        "[continuous]\nA = [[0.0, 1.0], [0.0, 0.0]]\nB = [[0.0], [1.0]]\n"
        "W = [[0.0, 0.0], [0.0, 0.01]]\nQ = [[1.0, 0.0], [0.0, 0.1]]\nR = [[0.1]]\n"
        "h = 0.1\ndelay = 2\nhorizon = 100\n"
    )
    ways = {
        "file": voi.System.from_toml_str(text),
        "continuous": voi.System.continuous(ac, bc, w, q, r, h=0.1, delay=2, horizon=100),
        "statespace": voi.System.from_statespace(
            control.ss(ac, bc, np.eye(2), np.zeros((2, 1))), w, q, r, delay=2, horizon=100, h=0.1
        ),
    }
    ways["round trip"] = voi.System.from_toml_str(ways["continuous"].to_toml())
    first = ways["continuous"]
    for name, s in ways.items():
        assert s == first and hash(s) == hash(first), name
    assert [ways[k].dt for k in ("file", "continuous", "statespace")] == [0.1, 0.1, 0.1]
    # Equal systems give equal numbers, bit for bit.
    costs = {voi.solve(s, 0.2, grid=17, tables=False).optimal_cost for s in ways.values()}
    assert len(costs) == 1
    # Every preset reads back from its TOML as itself.
    for name in voi.PRESETS:
        s = voi.System.preset(name)
        assert voi.System.from_toml_str(s.to_toml()) == s, name
    # Different plants stay different.
    other = voi.System.continuous(ac, bc, w, q, r, h=0.2, delay=2, horizon=100)
    assert other != first
