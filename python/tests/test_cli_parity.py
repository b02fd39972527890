"""The Python results are the CLI's, bit for bit: dp_solve's summary.json and
.npy tables, simulate --json. The expected values come from the release
binaries, never from the module."""

import json

import numpy as np
import pytest

import voi

from conftest import ROOT

THETAS = [0.0, 0.12, 0.3]
GRID = 33


@pytest.fixture(scope="module")
def paper():
    return voi.System.preset("paper")


@pytest.fixture(scope="module")
def dp_run(cli, tmp_path_factory):
    """dp_solve on the paper preset at a cheap grid, with a named period."""
    out = tmp_path_factory.mktemp("dp") / "out"
    args = ["--preset", "paper", "--grid", GRID, "--period", 3, "--quiet", "--out", out]
    for t in THETAS:
        args += ["--theta", t]
    cli("dp_solve", *args)
    summary = json.loads((out / "summary.json").read_text())
    return out, {r["theta"]: r for r in summary["results"]}


def theta_dir(out, theta):
    """dp_solve's folder of θ: theta_<θ> with θ as Rust prints it (0, not 0.0)."""
    t = repr(float(theta))
    return out / ("theta_" + (t[:-2] if t.endswith(".0") else t))


def same(a, b):
    """Equal to the bit (also for NaN) with the same dtype and shape."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("theta", THETAS)
def test_solve_equals_dp_solve_summary_and_tables(paper, dp_run, theta):
    out, rows = dp_run
    row = rows[theta]
    sol = voi.solve(paper, theta, grid=GRID)
    assert sol.optimal_cost == row["optimal_cost"]
    assert sol.optimal_rate == row["optimal_rate"]
    assert sol.optimal_mse == row["optimal_mse"]
    assert sol.optimal_lqg_cost == row["optimal_lqg_cost"]
    assert sol.grid == row["grid"] == GRID
    tdir = theta_dir(out, theta)
    assert same(sol.V, np.load(tdir / "V.npy"))
    assert same(sol.rho, np.load(tdir / "rho.npy"))
    assert same(sol.decision, np.load(tdir / "decision.npy"))
    axes = np.load(tdir / "axes.npz")
    assert len(sol.axes) == paper.n
    for i, a in enumerate(sol.axes):
        assert same(a, axes[f"axis_{i}"])
    assert same(sol.whitening, axes["whitening"])
    meta = json.loads((tdir / "meta.json").read_text())
    assert sol.stages == meta["stages"] == sol.V.shape[0]


def test_compare_equals_dp_solve_summary(paper, dp_run):
    _, rows = dp_run
    recs = voi.compare(paper, THETAS, grid=GRID, policies=["optimal", "voip", "aoi", "age_optimal", "periodic:3"])
    assert len(recs) == 5 * len(THETAS)
    for r in recs:
        row = rows[r["theta"]]
        p = r["policy"]
        if p == "optimal":
            assert r["total_cost"] == row["optimal_cost"]
            assert r["rate"] == row["optimal_rate"]
            assert r["mse"] == row["optimal_mse"]
            assert r["lqg_cost"] == row["optimal_lqg_cost"]
            assert r["gap"] == 0.0
        elif p.startswith("periodic"):
            named = row["periodic"][0]
            assert (r["period"], r["offset"]) == (named["period"], 0)
            assert r["total_cost"] == named["cost"]
            assert r["rate"] == named["rate"]
            assert r["mse"] == named["mse"]
            assert r["gap"] == named["gap"]
        else:
            assert r["total_cost"] == row[f"{p}_cost"]
            assert r["rate"] == row[f"{p}_rate"]
            assert r["mse"] == row[f"{p}_mse"]
            assert r["gap"] == row[f"gap_{p}"]


def test_default_policies_are_dp_solves(paper):
    recs = voi.compare(paper, 0.3, grid=GRID)
    assert [r["policy"] for r in recs] == ["optimal", "voip", "aoi", "age_optimal"]


@pytest.mark.parametrize("theta", THETAS)
def test_best_period_equals_dp_solve(paper, dp_run, theta):
    row = dp_run[1][theta]
    b = voi.best_period(paper, theta)
    assert b["period"] == row["periodic_best_period"]
    assert b["total_cost"] == row["periodic_best_cost"]
    assert b["rate"] == row["periodic_best_rate"]
    assert b["mse"] == row["periodic_best_mse"]


def test_loss_equals_dp_solve_loss(cli, paper, tmp_path):
    out = tmp_path / "out"
    cli("dp_solve", "--preset", "paper", "--grid", GRID, "--theta", 0.2, "--loss", 0.1, "--quiet", "--out", out)
    row = json.loads((out / "summary.json").read_text())["results"][0]
    sol = voi.solve(paper, 0.2, grid=GRID, loss=0.1)
    assert sol.optimal_cost == row["optimal_cost"]
    assert sol.optimal_rate == row["optimal_rate"]
    assert same(sol.V, np.load(theta_dir(out, 0.2) / "V.npy"))
    recs = {r["policy"]: r for r in voi.compare(paper, 0.2, grid=GRID, loss=0.1)}
    assert set(recs) == {"optimal", "voip", "aoi", "age_optimal", "voip_loss_aware"}
    for p in ("voip", "voip_loss_aware", "aoi", "age_optimal"):
        assert recs[p]["total_cost"] == row[f"{p}_cost"]
        assert recs[p]["gap"] == row[f"gap_{p}"]


def test_toml_config_and_abstract_problem_equal_dp_solve(cli, tmp_path):
    """from_toml reads what --config reads: a [system] written by to_toml and
    a [trigger] table."""
    sys_toml = tmp_path / "sys.toml"
    sys_toml.write_text(voi.System.preset("double_integrator").to_toml())
    trig_toml = tmp_path / "trig.toml"
    trig_toml.write_text(
        "[trigger]\nA = [[1.1, 0.2], [0.0, 0.9]]\nW = [[1.0, 0.3], [0.3, 0.5]]\n"
        "M = [[1.0, 0.0], [0.0, 2.0]]\nstages = 40\n"
    )
    for path, theta in ((sys_toml, 0.15), (trig_toml, 2.0)):
        out = tmp_path / ("out_" + path.stem)
        cli("dp_solve", "--config", path, "--grid", GRID, "--theta", theta, "--quiet", "--out", out)
        row = json.loads((out / "summary.json").read_text())["results"][0]
        sol = voi.solve(voi.System.from_toml(path), theta, grid=GRID)
        assert sol.optimal_cost == row["optimal_cost"]
        assert sol.optimal_rate == row["optimal_rate"]
        assert sol.optimal_mse == row["optimal_mse"]
        assert same(sol.V, np.load(theta_dir(out, theta) / "V.npy"))
        assert same(sol.decision, np.load(theta_dir(out, theta) / "decision.npy"))


def test_continuous_config_equals_system_continuous(tmp_path):
    """The [continuous] table and System.continuous sample the same plant."""
    text = (
        "[continuous]\nA = [[0.0, 1.0], [0.0, 0.0]]\nB = [[0.0], [1.0]]\n"
        "W = [[0.0, 0.0], [0.0, 0.01]]\nQ = [[1.0, 0.0], [0.0, 0.1]]\nR = [[0.1]]\n"
        "h = 0.1\ndelay = 2\nhorizon = 100\n"
    )
    a = voi.System.from_toml_str(text)
    b = voi.System.continuous(
        [[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.diag([0.0, 0.01]), np.diag([1.0, 0.1]), 0.1,
        h=0.1, delay=2, horizon=100,
    )
    for m in ("A", "B", "W", "Q", "R", "Qf", "R0"):
        assert same(getattr(a, m), getattr(b, m)), m
    assert b.dt == 0.1


@pytest.mark.parametrize(
    "policy, extra, py",
    [
        ("voip", ["--theta", 0.3], dict(theta=0.3)),
        ("optimal", ["--theta", 0.3, "--grid", GRID], dict(theta=0.3, grid=GRID)),
        ("periodic", ["--period", 4, "--offset", 1], dict(period=4, offset=1)),
        ("aoi", ["--theta", 0.1, "--loss", 0.2, "--acks"], dict(theta=0.1, channel={"loss": 0.2, "acks": True})),
        (
            "optimal",
            ["--theta", 0.2, "--grid", GRID, "--loss", 0.1, "--acks"],
            dict(theta=0.2, grid=GRID, channel={"loss": 0.1, "acks": True}),
        ),
        ("always", ["--delay-pmf", "2=0.7,3=0.3"], dict(channel={"delay_pmf": {2: 0.7, 3: 0.3}})),
        (
            "voip",
            ["--theta", 0.3, "--gilbert-elliott", "0.05,0.3,0.0,0.8"],
            dict(theta=0.3, channel={"gilbert_elliott": (0.05, 0.3, 0.0, 0.8)}),
        ),
    ],
)
def test_simulate_equals_simulate_json(cli, paper, policy, extra, py):
    trials, seed = 300, 11
    res = cli("simulate", "--preset", "paper", "--policy", policy, "--trials", trials, "--seed", seed, "--json", *extra)
    expected = json.loads(res.stdout)
    got = voi.simulate(paper, policy, trials=trials, seed=seed, **py)
    assert got == expected
    assert list(sorted(got)) == list(sorted(expected))


def test_reduced_problem_equals_dp_solve(cli, tmp_path):
    """A plant with a direction no stage weight sees (MODEL.md §5b): the grids
    have fewer dimensions than the state; tables and whitening as dp_solve
    writes them."""
    path = ROOT / "experiments" / "tests" / "bad_inputs" / "unstabilisable.toml"
    out = tmp_path / "out"
    cli("dp_solve", "--config", path, "--grid", GRID, "--theta", 0.3, "--quiet", "--out", out)
    summary = json.loads((out / "summary.json").read_text())
    # The fixture is built so that a direction is seen by no stage weight:
    # a dp_solve that does not reduce it has lost the reduction.
    assert "reduction" in summary, "dp_solve did not reduce the problem"
    row = summary["results"][0]
    system = voi.System.from_toml(path)
    sol = voi.solve(system, 0.3, grid=GRID)
    assert sol.grid_dim == summary["reduction"]["grid_dim"] < system.n
    assert sol.optimal_cost == row["optimal_cost"]
    assert sol.optimal_rate == row["optimal_rate"]
    assert sol.optimal_mse == row["optimal_mse"]
    tdir = theta_dir(out, 0.3)
    for name, arr in (("V", sol.V), ("rho", sol.rho), ("decision", sol.decision)):
        assert same(arr, np.load(tdir / f"{name}.npy")), name
    axes = np.load(tdir / "axes.npz")
    assert same(sol.whitening, axes["whitening"]) and sol.whitening.shape == (system.n, sol.grid_dim)
    for i, a in enumerate(sol.axes):
        assert same(a, axes[f"axis_{i}"])
    recs = {r["policy"]: r for r in voi.compare(system, 0.3, grid=GRID)}
    assert recs["voip"]["total_cost"] == row["voip_cost"]
    assert recs["aoi"]["gap"] == row["gap_aoi"]


def test_certify_equals_the_certify_binary(cli, paper, tmp_path):
    # One library call behind both: the same bits in every number but the
    # wall time.
    out = tmp_path / "cert"
    cli("certify", "--theta", "0.1", "--trials", "500", "--samples", "500", "--out", out, "--quiet")
    summary = json.loads((out / "summary.json").read_text())
    c = voi.certify(paper, 0.1, trials=500, samples=500)
    row = summary["results"][0]
    for key in ("theta", "lower_bound", "lower_bound_se", "best", "width_relative", "fit_rms_over_theta"):
        assert row[key] == c[key], key
    assert [{k: v for k, v in p.items()} for p in row["policies"]] == c["policies"]
    assert np.array_equal(np.load(out / "theta_0.1" / "b.npy"), c["fitted"]["b"])
