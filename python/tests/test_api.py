"""The API against closed forms computed here in numpy from MODEL.md (§3,
§4), the GIL, Ctrl-C and the shapes of the results."""

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import voi

LONG_HORIZON = Path(__file__).resolve().parents[2] / "experiments" / "tests" / "bad_inputs" / "long_horizon.toml"


def reduction(A, B, W, Q, R, Qf, R0, tau, T):
    """MODEL.md §3–4 in numpy: the stage weights M_k, the constant C, the
    policy-independent mse part and Σ_j."""
    n = A.shape[0]
    P = [None] * (T + 2)
    P[T + 1] = Qf
    G = [None] * (T + 1)
    for k in range(T, -1, -1):
        Lam = R + B.T @ P[k + 1] @ B
        L = -np.linalg.solve(Lam, B.T @ P[k + 1] @ A)
        P[k] = Q + A.T @ P[k + 1] @ A + A.T @ P[k + 1] @ B @ L
        G[k] = L.T @ Lam @ L
    Sig = [np.zeros((n, n))]
    for _ in range(max(tau, T + 1)):
        Sig.append(A @ Sig[-1] @ A.T + W)
    At = np.linalg.matrix_power(A, tau)
    K = T - tau + 1
    M = [At.T @ G[k + tau] @ At for k in range(K)]
    C = np.trace(P[0] @ R0) + sum(np.trace(P[k + 1] @ W) for k in range(T + 1))
    mse0 = 0.0
    Ak = np.eye(n)
    for k in range(min(tau, T + 1)):
        cov = Ak @ R0 @ Ak.T + Sig[k]
        C += np.trace(G[k] @ cov)
        mse0 += np.trace(cov)
        Ak = A @ Ak
    C += sum(np.trace(G[k + tau] @ Sig[tau]) for k in range(K))
    mse0 += K * np.trace(Sig[tau])
    return M, C, mse0, Sig, At


PLANT = dict(
    A=np.array([[1.05, 0.2], [0.0, 0.95]]),
    B=np.array([[0.0], [0.1]]),
    W=np.array([[0.002, 0.0005], [0.0005, 0.001]]),
    Q=np.diag([1.0, 0.5]),
    R=np.array([[0.2]]),
    Qf=np.diag([2.0, 1.0]),
    R0=np.diag([0.01, 0.02]),
)
TAU, T = 3, 60


@pytest.fixture(scope="module")
def plant():
    p = PLANT
    return voi.System(p["A"], p["B"], p["W"], p["Q"], p["R"], delay=TAU, horizon=T, Qf=p["Qf"], R0=p["R0"])


def test_stage_weights_are_the_closed_form(plant):
    M, *_ = reduction(*PLANT.values(), TAU, T)
    got = plant.stage_weights()
    assert got.shape == (T - TAU + 1, 2, 2)
    assert np.allclose(got, np.array(M), rtol=1e-10, atol=1e-13)


def test_always_and_never_are_the_closed_forms(plant):
    """Always: (T+1)Ψ = C + θK; never: C + Σ_k tr(M_k Cov(η_k)) with
    η_k ~ N(0, A^k R0 A^k' + Σ_k) (MODEL.md §4)."""
    p = PLANT
    M, C, mse0, Sig, At = reduction(*p.values(), TAU, T)
    K, steps, theta = T - TAU + 1, T + 1, 0.25
    recs = {r["policy"]: r for r in voi.compare(plant, theta, policies=["always", "never"])}
    a = recs["always"]
    assert a["rate"] == pytest.approx(K / steps, rel=1e-14)
    assert a["total_cost"] == pytest.approx((C + theta * K) / steps, rel=1e-10)
    assert a["lqg_cost"] == pytest.approx(C / steps, rel=1e-10)
    assert a["mse"] == pytest.approx(mse0 / steps, rel=1e-10)
    assert a["gap"] is None
    cov = [np.linalg.matrix_power(p["A"], k) @ p["R0"] @ np.linalg.matrix_power(p["A"], k).T + Sig[k] for k in range(K)]
    never_cost = C + sum(np.trace(M[k] @ cov[k]) for k in range(K))
    never_mse = mse0 + sum(np.trace(At.T @ At @ cov[k]) for k in range(K))
    nv = recs["never"]
    assert nv["rate"] == 0.0
    assert nv["total_cost"] == pytest.approx(never_cost / steps, rel=1e-10)
    assert nv["mse"] == pytest.approx(never_mse / steps, rel=1e-10)


def test_optimum_is_below_every_policy_and_solution_shapes(plant):
    recs = voi.compare(plant, [0.05, 0.2], grid=33, policies=["optimal", "voip", "aoi", "age_optimal", "always", "never", "periodic:3:1"])
    for theta in (0.05, 0.2):
        rows = [r for r in recs if r["theta"] == theta]
        opt = rows[0]
        assert opt["policy"] == "optimal" and opt["gap"] == 0.0
        for r in rows[1:]:
            assert r["total_cost"] >= opt["total_cost"] * (1 - 1e-3), r
    per = recs[-1]
    assert (per["policy"], per["period"], per["offset"]) == ("periodic:3:1", 3, 1)
    sol = voi.solve(plant, 0.2, grid=33)
    K = T - TAU + 1
    assert sol.V.shape == sol.rho.shape == sol.decision.shape == (K, 33, 33)
    assert sol.V.dtype == np.float64 and sol.decision.dtype == np.uint8
    assert [a.shape for a in sol.axes] == [(K, 33), (K, 33)] and sol.whitening.shape == (2, 2)
    # The whitening S: η = S ξ with S S' = W.
    S = sol.whitening
    assert np.allclose(S @ S.T, PLANT["W"], rtol=1e-12, atol=1e-15)
    # V ≤ θ + G_{k+1}(0): at nodes that send, V is the same bound, the max.
    for k in (0, K // 2):
        v, d = sol.V[k], sol.decision[k]
        assert d.any() and not d.all()
        assert np.allclose(v[d == 1], v.max())
    # The exact VoI is negative at η = 0 (never send a zero error, θ > 0)
    # and its sign is the decision at a node.
    assert sol.voi(0, [0.0, 0.0]) < 0
    c = 16
    assert sol.decision[0][c, c] == 0
    d = sol.to_dict()
    assert d["optimal_cost"] == sol.optimal_cost and d["V"] is sol.V
    with pytest.raises(ValueError, match="tables=False"):
        voi.solve(plant, 0.2, grid=33, tables=False).V


def test_four_state_plants_default_to_dp_solves_4d_grid():
    # 65^4 nodes would not fit the memory limit: without grid=, a 4-D
    # plant is solved and simulated on dp_solve's 4-D default, the same
    # numbers as grid=21; a 2-D plant keeps 65.
    # (A short-horizon 4-state plant: the default follows the dimension.)
    eye = np.eye(4)
    A = 0.9 * eye + 0.1 * np.eye(4, k=1)
    four = voi.System(A, eye, eye, eye, eye, delay=1, horizon=8)
    sol = voi.solve(four, 0.5, tables=False)
    assert voi.DEFAULT_GRID_4D == 21 and sol.grid == voi.DEFAULT_GRID_4D
    assert sol.optimal_cost == voi.solve(four, 0.5, grid=21, tables=False).optimal_cost
    sim = voi.simulate(four, "optimal", theta=0.5, trials=20)
    assert sim == voi.simulate(four, "optimal", theta=0.5, trials=20, grid=21)
    assert voi.solve(voi.System.preset("paper"), 0.3, tables=False).grid == voi.DEFAULT_GRID


def test_graded_grids_solve_the_same_problem():
    # grade= reaches the solver (a different grid, so other bits) and the
    # graded grid solves the same problem: the paper preset's optimum
    # within 0.2 % of the uniform grid's (docs/graded.md), the grid's
    # nodes finer at the centre than at the edge.
    paper = voi.System.preset("paper")
    uni = voi.solve(paper, 0.3, grid=33)
    gra = voi.solve(paper, 0.3, grid=33, grade=2.0)
    assert gra.optimal_cost != uni.optimal_cost
    assert abs(gra.optimal_cost - uni.optimal_cost) < 2e-3 * uni.optimal_cost
    assert abs(gra.optimal_rate - uni.optimal_rate) < 5e-3 * uni.optimal_rate
    x = np.asarray(gra.axes[0])[0]
    w = np.diff(x)
    assert w[len(w) // 2] < w[0] and np.allclose(x, -x[::-1])
    rec = voi.compare(paper, 0.3, policies="optimal", grid=33, grade=2.0)[0]
    assert rec["total_cost"] == gra.optimal_cost


def test_system_accessors(plant):
    assert plant.kind == "plant" and (plant.n, plant.m, plant.delay, plant.horizon) == (2, 1, TAU, T)
    assert plant.stages == T - TAU + 1
    for k in ("A", "B", "W", "Q", "R", "Qf", "R0"):
        assert np.array_equal(getattr(plant, k), PLANT[k]), k
    again = voi.System.from_toml_str(plant.to_toml())
    for k in ("A", "B", "W", "Q", "R", "Qf", "R0"):
        assert np.array_equal(getattr(again, k), PLANT[k]), k
    scalar = voi.System(1.1, 1.0, 0.1, 1.0, 1.0, delay=1, horizon=10)
    assert scalar.A.shape == (1, 1) and scalar.n == 1
    ab = voi.System.abstract(np.eye(2), np.eye(2), np.eye(2), stages=5)
    assert ab.kind == "abstract" and ab.B is None and ab.delay is None and ab.stages == 5
    assert "paper" in voi.PRESETS and "optimal" in voi.POLICIES
    for name in voi.PRESETS:
        assert voi.System.preset(name).n >= 2
    assert voi.System.preset("dc_motor").dt == 0.05


def long_system(horizon=6000):
    """A solve of a few seconds whose stages each take about a millisecond
    (a marginally stable paper plant over a long horizon)."""
    p = voi.System.preset("paper")
    return voi.System(np.diag([1.0, 0.98]), p.B, p.W, p.Q, p.R, delay=2, horizon=horizon)


def test_solve_releases_the_gil():
    system = long_system(1500)
    done = threading.Event()
    t = threading.Thread(target=lambda: (voi.solve(system, 0.3, tables=False), done.set()))
    t.start()
    ticks, start = 0, time.perf_counter()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    elapsed = time.perf_counter() - start
    t.join()
    # The main thread ran on during the solve, ticking about once a
    # millisecond (with the GIL held it would get no tick until the end).
    assert elapsed > 0.05 and ticks > 0.25 * elapsed / 0.001, (ticks, elapsed)


@pytest.mark.parametrize(
    "call",
    [
        lambda s: voi.solve(s, 0.3, tables=False),
        lambda s: voi.compare(s, [0.2, 0.3], policies=["optimal", "voip"]),
        lambda s: voi.simulate(voi.System.preset("paper"), "voip", theta=0.3, trials=3_000_000),
        # Many θ on a fine grid: the queued θ must stop before they prepare
        # their grids (the 400 would take minutes).
        lambda s: voi.compare(
            voi.System.preset("paper"), np.linspace(0.01, 1.0, 400), grid=257, policies=["optimal", "voip"]
        ),
        # The reduction of a horizon of 3·10⁶ steps (many seconds).
        lambda s: voi.System.from_toml(LONG_HORIZON),
    ],
    ids=["solve", "compare", "simulate", "compare_400_theta_grid_257", "system_of_a_long_horizon"],
)
def test_ctrl_c_stops_a_long_call_within_a_second(call):
    # Python turns SIGINT into KeyboardInterrupt only if the process
    # started with SIGINT at its default; a test runner started in the
    # background of a shell without job control inherits it ignored. So
    # the test installs Python's handler itself (and puts back the old one).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        ctrl_c_stops(call)
    finally:
        signal.signal(signal.SIGINT, previous)


def ctrl_c_stops(call):
    system = long_system()
    fired = {}

    def fire():
        fired["at"] = time.perf_counter()
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(0.5, fire)
    start = time.perf_counter()
    returned = None
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        call(system)
        # Not reached when interrupted. If the call ended before the timer,
        # wait for the signal here so it cannot land elsewhere, and fail
        # below: the call was not interrupted.
        returned = time.perf_counter()
        timer.join()
        time.sleep(0.2)
    end = time.perf_counter()
    timer.join()
    assert "at" in fired
    assert returned is None, f"the call ended {returned - start:.3f} s in, before the SIGINT"
    assert end - fired["at"] < 1.0, f"returned {end - fired['at']:.3f} s after SIGINT"
    assert fired["at"] - start < 1.0


def test_observer_sees_every_stage_with_the_decision_tables_share():
    # A scalar abstract problem (A = W = M = 1, definite: one backward
    # pass). At the last stage G_K = 0, so sending is optimal exactly where
    # η² > θ: a closed form for that stage's share.
    K, theta = 6, 2.0
    ab = voi.System.abstract([[1.0]], [[1.0]], [[1.0]], stages=K)
    events = []
    sol = voi.solve(ab, theta, grid=33, observer=events.append)
    assert [e["stage"] for e in events] == list(range(K - 1, -1, -1))
    assert [e["done"] for e in events] == list(range(1, K + 1))
    assert all(e["total"] == K and e["nodes"] == 33 for e in events)
    elapsed = [e["elapsed"] for e in events]
    assert elapsed == sorted(elapsed) and elapsed[0] >= 0.0
    for e in events:
        assert e["send_share"] == sol.decision[e["stage"]].mean()
    eta = sol.whitening[0, 0] * sol.axes[0][K - 1]
    assert events[0]["send_share"] == np.mean(eta**2 > theta)
    assert 0.0 < events[0]["send_share"] < 1.0


def test_an_observers_exception_stops_the_solve_and_is_raised():
    ab = voi.System.abstract([[1.0]], [[1.0]], [[1.0]], stages=50)
    calls = []

    def stop(e):
        calls.append(e)
        raise ValueError("stop here")

    with pytest.raises(ValueError, match="stop here"):
        voi.solve(ab, 2.0, grid=33, observer=stop)
    assert len(calls) == 1
    with pytest.raises(TypeError, match="observer"):
        voi.solve(ab, 2.0, grid=33, observer=3)


def test_tuned_proxy_in_compare_and_simulate():
    # MODEL.md §10: the same rule with its own threshold θ′; its exact cost
    # is not below the optimum's (the paper preset's grid is exact:
    # docs/validation.md), it removes most of VoIP's gap there (the grid's
    # search: 0.16 % above the optimum against VoIP's 18 %, README), and a
    # Monte Carlo of the rule simulate builds agrees with the grid's
    # valuation. (tuned ≤ voip and θ′ ≤ θ hold by construction: the search
    # tries θ′ = θ; tests/tuned.rs holds the search to an independent scan.)
    paper = voi.System.preset("paper")
    recs = voi.compare(paper, 0.3, policies=["optimal", "voip", "voip_tuned"])
    cost = {r["policy"]: r["total_cost"] for r in recs}
    assert cost["optimal"] <= cost["voip_tuned"]
    assert cost["voip_tuned"] - cost["optimal"] <= 0.1 * (cost["voip"] - cost["optimal"])
    assert "voip_tuned" in voi.POLICIES
    sim = voi.simulate(paper, "voip_tuned", theta=0.3, trials=20000, seed=4)
    assert sim["policy"] == "voip_tuned"
    z = (sim["total_cost"] - cost["voip_tuned"]) / sim["total_cost_se"]
    assert abs(z) < 3.0, z


def test_compare_tells_its_observer_of_each_thetas_stages():
    ab = voi.System.abstract([[1.0]], [[1.0]], [[1.0]], stages=5)
    events = []
    recs = voi.compare(ab, [1.0, 2.0], policies=["optimal", "voip"], grid=33, observer=events.append)
    assert len(recs) == 4
    for theta in (1.0, 2.0):
        mine = [e for e in events if e["theta"] == theta]
        assert sorted(e["stage"] for e in mine) == list(range(5))
        assert all(e["total"] == 5 and 0.0 <= e["send_share"] <= 1.0 for e in mine)

    def stop(e):
        raise RuntimeError("enough")

    with pytest.raises(RuntimeError, match="enough"):
        voi.compare(ab, [1.0, 2.0], grid=33, observer=stop)


def test_certify_brackets_the_exact_optimum():
    # MODEL.md §10: the information-relaxation bound lies at or below the
    # exact optimum (within 3 se and the grid's own error, here far below
    # the 2 % target), every policy at or above the bound, and the fitted
    # VoI trigger, valued exactly by compare, within 0.5 % of the optimum.
    paper = voi.System.preset("paper")
    theta = 0.3
    recs = voi.compare(paper, theta, policies=["optimal", "voip", "voi_fitted"])
    cost = {r["policy"]: r["total_cost"] for r in recs}
    assert "voi_fitted" in voi.POLICIES
    assert cost["optimal"] <= cost["voi_fitted"] <= 1.005 * cost["optimal"]
    c = voi.certify(paper, theta, trials=2000, samples=2000)
    lb, se = c["lower_bound"], c["lower_bound_se"]
    assert 0 < se < 1e-3 * lb
    assert 0.98 * cost["optimal"] <= lb <= cost["optimal"] + 3 * se
    names = [p["label"] for p in c["policies"]]
    assert names[:3] == ["voip", "voip_tuned", "voi_fitted"] and "age_optimal" in names
    for p in c["policies"]:
        assert p["cost"] >= lb - 3 * (p["gap_se"] + se), p
    best = min(c["policies"], key=lambda p: p["cost"])
    assert c["best"] == best["label"]
    k, n = paper.stages, paper.n
    assert c["fitted"]["b"].shape == (k,) and c["fitted"]["lambda"].shape == (k, n, n)
    with pytest.raises(ValueError, match="theta"):
        voi.certify(paper, 0.0)
