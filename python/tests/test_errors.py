"""Every class of bad input of docs/errors.md that the Python API can meet
raises ValueError with the library's message (the message of the table,
read from docs/errors.md, not from the module), never a panic. Rows that
cannot arise from Python are listed, with the reason, in NOT_APPLICABLE: a
new row of the table fails test_every_row_is_decided until it is placed."""

import math

import numpy as np
import pytest

import voi

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    tomllib = pytest.importorskip("tomli")

PAPER = voi.System.preset("paper")


def config(bad_inputs, name):
    return bad_inputs / f"{name}.toml"


def arrays(bad_inputs, name):
    """The [system] table of a bad-input file as numpy arrays, for System()."""
    t = tomllib.loads(config(bad_inputs, name).read_text())["system"]
    kw = {k: np.array(t[k], dtype=float) for k in ("Qf", "R0") if k in t}
    return voi.System(
        *(np.array(t[k], dtype=float) for k in ("A", "B", "W", "Q", "R")),
        delay=t["delay"],
        horizon=t["horizon"],
        **kw,
    )


# Rows built as a plant: (docs class, bad-input file, what raises it).
CONSTRUCTION = [
    ("wrong shapes", "shape"),
    ("NaN in a matrix", "nan"),
    ("±inf in a matrix", "inf"),
    ("non-symmetric W", "nonsym_w"),
    ("indefinite Q", "indef_q"),
    ("indefinite Qf", "indef_qf"),
    ("indefinite R0", "indef_r0"),
    ("R not positive definite", "r_singular"),
    ("negative delay", "neg_delay"),
    ("horizon 0", "zero_horizon"),
    ("Riccati iterates overflow", "overflow"),
    ("A^τ overflows", "a_tau_overflow"),
]

# Rows that a solve refuses: (docs class, file, θ).
SOLVE_FILES = [
    ("delay larger than the horizon (solver: refused)", "delay_gt_horizon", 0.1),
    ("state dimension above 4", "five_dim", 0.1),
    ("every stage weight zero (nothing to decide)", "zero_weights", 0.1),
]

TOML_ONLY = [
    ("unknown key in TOML", "unknown_key"),
    ("wrong type in TOML", "wrong_type"),
    ("TOML syntax error", "syntax"),
]

# Rows raised by calls: (docs class, call, exact message or None for a
# fragment of it, the fragment).
nan, inf = math.nan, math.inf
CALLS = [
    ("NaN θ", lambda: voi.solve(PAPER, nan), None),
    ("NaN θ", lambda: voi.compare(PAPER, [0.1, nan]), None),
    ("infinite θ", lambda: voi.simulate(PAPER, "voip", theta=inf), None),
    ("infinite θ", lambda: voi.best_period(PAPER, inf), None),
    ("NaN grid margin (box span)", lambda: voi.solve(PAPER, 0.1, margin=nan), None),
    ("negative grid margin", lambda: voi.solve(PAPER, 0.1, margin=-1), None),
    ("negative grid margin", lambda: voi.compare(PAPER, 0.1, margin=-1), None),
    ("zero grid margin (simulate's optimal rule)", lambda: voi.solve(PAPER, 0.3, margin=0), None),
    ("grid grading above 8", lambda: voi.solve(PAPER, 0.3, grade=9), None),
    ("grid grading above 8", lambda: voi.compare(PAPER, 0.3, grade=9), None),
    ("NaN grid grading (simulate's optimal rule)", lambda: voi.simulate(PAPER, "optimal", theta=0.3, grade=nan), None),
    ("zero trials", lambda: voi.simulate(PAPER, "always", trials=0), None),
    ("negative count", lambda: voi.simulate(PAPER, "always", trials=-5), "trials = -5: must be at least 1"),
    ("empty θ list", lambda: voi.compare(PAPER, []), "give at least one θ"),
    ("grid below the minimum", lambda: voi.solve(PAPER, 0.1, grid=7), None),
    ("even grid", lambda: voi.solve(PAPER, 0.1, grid=64), None),
    ("even grid", lambda: voi.simulate(PAPER, "optimal", theta=0.1, grid=64), None),
    ("grid too large for the memory limit", lambda: voi.solve(PAPER, 0.1, grid=100001), None),
    ("memory limit below the tables", lambda: voi.solve(PAPER, 0.1, max_memory=1000), None),
    ("unknown preset", lambda: voi.System.preset("nope"), None),
    ("policy needs θ", lambda: voi.simulate(PAPER, "voip"), "policy `voip` needs a transmission cost"),
    ("delay pmf not summing to 1", lambda: voi.simulate(PAPER, "always", channel={"delay_pmf": {2: 0.7, 3: 0.2}}), None),
    ("malformed delay pmf", lambda: voi.simulate(PAPER, "always", channel={"delay_pmf": "2:0.7"}), "`2:0.7` is not DELAY=PROBABILITY (e.g. 2=0.7,3=0.3)"),
    ("loss probability outside [0, 1]", lambda: voi.simulate(PAPER, "always", channel={"loss": 1.5}), None),
    ("period 0", lambda: voi.compare(PAPER, 0.1, policies=["periodic:0"]), None),
    ("period 0", lambda: voi.simulate(PAPER, "periodic", period=0), None),
    ("best-period search over no period", lambda: voi.best_period(PAPER, 0.1, max_period=0), None),
    ("DP loss probability of 1", lambda: voi.solve(PAPER, 0.1, loss=1), None),
    ("DP loss probability of 1", lambda: voi.compare(PAPER, 0.1, loss=1), None),
    ("θ beyond the problem's scale", lambda: voi.solve(PAPER, 1e308), None),
    ("negative θ", lambda: voi.solve(PAPER, -0.1), None),
    ("negative θ", lambda: voi.compare(PAPER, [0.1, -0.1]), None),
    ("negative θ", lambda: voi.best_period(PAPER, -0.1), None),
    ("negative θ (simulate)", lambda: voi.simulate(PAPER, "voip", theta=-0.1), None),
    ("θ = 0 in certify (nothing to bracket)", lambda: voi.certify(PAPER, 0.0), None),
    ("a θ given twice", lambda: voi.compare(PAPER, [0.1, 0.3, 0.1]), None),
]

NOT_APPLICABLE = {
    "singular stage weights, box worse than --box-tolerance": "voi.solve makes no box-convergence report (dp_solve only)",
    "--box-tolerance not positive": "dp_solve option",
    "--max-hours not positive": "simulate option (Python's simulate has no time limit; Ctrl-C stops it)",
    "unknown --tables value": "dp_solve option",
    "--float32 with no float table written": "dp_solve option",
    "value-table options with the stationary solver": "dp_solve option",
    "singular stage weights, box not converged (warning, runs)": "voi.solve makes no box-convergence report (dp_solve only)",
    "(A, B) not stabilisable where a DARE is needed": "no stationary solver in the Python API",
    "DP loss with the stationary solver": "no stationary solver in the Python API",
    "output path is a file": "nothing is written",
    "output path not writable": "nothing is written",
    "missing required argument": "Python's own TypeError",
    "malformed shard": "dp_solve option",
    "merge of a folder that is not a complete dp_solve output": "dp_solve option",
    "unknown key in an experiment spec": "reproduce specs",
    "--shard on the paper-figure spec": "reproduce option",
    "reproduce --merge of a folder that is not a shard": "reproduce option",
    "channel study with a delay beyond the horizon": "reproduce specs",
    "delay larger than the horizon (simulator: warning, runs)": "a warning, tested in test_delay_beyond_horizon_warns",
    "--out a folder of the user's (nothing touched)": "nothing is written",
    "--out the current folder": "nothing is written",
    "a valued send rate below zero (warning, runs)": "a warning, tested in test_a_negative_valued_rate_is_reported_as_zero_with_a_warning",
    "a policy valued below the optimum beyond the resolution (warning, runs)": "a warning, tested in test_native.py: test_a_policy_valued_below_the_optimum_warns_with_the_fix",
}


def message(error_rows, cls):
    # A class this test names must be documented: a row that went missing
    # is a failure, not a skip.
    assert cls in error_rows, f"docs/errors.md has no row `{cls}`"
    return error_rows[cls]


def raises(fn, expected, exact=True):
    with pytest.raises(ValueError) as e:
        fn()
    if exact:
        assert str(e.value) == expected
    else:
        assert expected in str(e.value)


@pytest.mark.parametrize("cls, name", CONSTRUCTION, ids=[c for c, _ in CONSTRUCTION])
def test_construction(error_rows, bad_inputs, cls, name):
    expected = message(error_rows, cls)
    raises(lambda: voi.System.from_toml(config(bad_inputs, name)), expected)
    raises(lambda: arrays(bad_inputs, name), expected)


@pytest.mark.parametrize("cls, name, theta", SOLVE_FILES, ids=[c for c, _, _ in SOLVE_FILES])
def test_solve_refuses(error_rows, bad_inputs, cls, name, theta):
    expected = message(error_rows, cls)
    assert config(bad_inputs, name).exists(), f"no bad-input file {name}.toml"
    system = voi.System.from_toml(config(bad_inputs, name))
    raises(lambda: voi.solve(system, theta), expected)
    raises(lambda: voi.compare(system, theta), expected)
    if system.kind == "abstract":
        t = tomllib.loads(config(bad_inputs, name).read_text())["trigger"]
        from_arrays = voi.System.abstract(
            np.array(t["A"]), np.array(t["W"]), np.array(t["M"]), stages=t["stages"]
        )
        raises(lambda: voi.solve(from_arrays, theta), expected)
    else:
        raises(lambda: voi.solve(arrays(bad_inputs, name), theta), expected)


@pytest.mark.parametrize("cls, name", TOML_ONLY, ids=[c for c, _ in TOML_ONLY])
def test_toml(error_rows, bad_inputs, cls, name):
    expected = message(error_rows, cls)
    raises(lambda: voi.System.from_toml(config(bad_inputs, name)), expected)
    text = config(bad_inputs, name).read_text()
    raises(lambda: voi.System.from_toml_str(text), expected)


@pytest.mark.parametrize("cls, call, fragment", CALLS, ids=[c for c, _, _ in CALLS])
def test_calls(error_rows, cls, call, fragment):
    if fragment is None:
        raises(call, message(error_rows, cls))
    else:
        raises(call, fragment, exact=False)


def test_missing_config_is_file_not_found_with_the_cli_message(error_rows):
    with pytest.raises(FileNotFoundError) as e:
        voi.System.from_toml("no/such/file.toml")
    assert str(e.value) == message(error_rows, "config file missing")


def test_delay_beyond_horizon_warns(error_rows, bad_inputs):
    expected = message(error_rows, "delay larger than the horizon (simulator: warning, runs)")
    system = voi.System.from_toml(config(bad_inputs, "delay_gt_horizon"))
    with pytest.warns(UserWarning) as w:
        r = voi.simulate(system, "always", trials=10)
    assert [str(x.message) for x in w] == [expected]
    assert r["trials"] == 10


def test_a_negative_valued_rate_is_reported_as_zero_with_a_warning(error_rows):
    expected = message(error_rows, "a valued send rate below zero (warning, runs)")
    system = voi.System.preset("double_integrator")
    with pytest.warns(UserWarning) as w:
        recs = voi.compare(system, 30.0, policies=["optimal", "voip"])
    assert expected in [str(x.message) for x in w]
    assert all(r["rate"] >= 0.0 for r in recs)


# Numerical failures (exit status 1 in the CLI): RuntimeError, with the
# row's message. dp_solve's default grid and grade for cart_pole at
# --grid 9 are voi.solve's at grid=9.
NUMERICAL = [
    (
        "graded grid too coarse for a singular weight's boxes (negative optimal cost)",
        lambda: voi.solve(voi.System.preset("cart_pole"), 0.01, grid=9, tables=False),
    ),
]


@pytest.mark.parametrize("cls, call", NUMERICAL, ids=[c for c, _ in NUMERICAL])
def test_numerical_failures(error_rows, cls, call):
    with pytest.raises(RuntimeError) as e:
        call()
    assert str(e.value) == message(error_rows, cls)


def test_every_row_is_decided(error_rows):
    covered = {c for c, _ in CONSTRUCTION} | {c for c, _, _ in SOLVE_FILES}
    covered |= {c for c, _ in TOML_ONLY} | {c for c, _, _ in CALLS}
    covered |= {c for c, _ in NUMERICAL} | {"config file missing"}
    undecided = set(error_rows) - covered - set(NOT_APPLICABLE)
    assert not undecided, f"rows of docs/errors.md neither tested nor marked not applicable: {undecided}"


# Bad input the table does not list, of the Python API itself.
MORE = [
    (lambda: voi.System([1.0, 2.0], 1, 1, 1, 1, delay=1, horizon=5), "A: expected a matrix"),
    (lambda: voi.System(np.ones((2, 2, 2)), 1, 1, 1, 1, delay=1, horizon=5), "a 3-D array"),
    (lambda: voi.System([[1.0, 0.0], [0.0]], np.eye(2), np.eye(2), np.eye(2), np.eye(2), delay=1, horizon=5), "A: row 1 has 1 entries but row 0 has 2"),
    (lambda: voi.System([], 1, 1, 1, 1, delay=1, horizon=5), "A: matrix is empty"),
    (lambda: voi.System([[1j]], 1, 1, 1, 1, delay=1, horizon=5), "A[0][0] = 1j: not a real number"),
    (lambda: voi.System(np.array([[1j]]), 1, 1, 1, 1, delay=1, horizon=5), "A: expected a matrix (a 2-D array or a list of rows), got a complex array"),
    (lambda: voi.System([["a"]], 1, 1, 1, 1, delay=1, horizon=5), "A[0][0] = 'a': not a real number"),
    (lambda: voi.System.continuous(0.0, 1.0, 1.0, 1.0, 1.0, h=0.0, delay=1, horizon=5), "h = 0: must be a positive finite period"),
    (lambda: voi.System.abstract(np.eye(2), np.eye(2), np.eye(2), stages=0), "stages = 0: must be at least 1"),
    (lambda: voi.compare(PAPER, 0.1, policies=["nope"]), "policy = nope: unknown policy; allowed: optimal, voip"),
    (lambda: voi.compare(PAPER, 0.1, policies=["periodic"]), "give the period"),
    (lambda: voi.compare(PAPER, 0.1, policies=["periodic:x"]), "give periodic:P"),
    (lambda: voi.compare(PAPER, 0.1, policies=[]), "give at least one policy"),
    (lambda: voi.simulate(PAPER, "always", seed=-1), "seed = -1"),
    (lambda: voi.simulate(PAPER, "always", channel={"colour": 1}), "channel: unknown key `colour`"),
    (lambda: voi.simulate(PAPER, "always", channel={"loss": 0.1, "gilbert_elliott": (0.1, 0.1, 0, 1)}), "not both"),
    (lambda: voi.simulate(PAPER, "always", channel={"gilbert_elliott": (0.1, 0.1)}), "give four numbers"),
    (lambda: voi.simulate(PAPER, "always", channel={"delay_pmf": {-1: 1.0}}), "is not a (delay, probability) pair"),
    (lambda: voi.simulate(voi.System.abstract(np.eye(2), np.eye(2), np.eye(2), stages=3), "always"), "simulate needs a plant"),
    (lambda: voi.simulate(PAPER, "optimal", theta=0.1, channel={"loss": 0.1}), "has no DP model"),
    (lambda: voi.solve(PAPER, 0.1).voi(10**6, [0.0, 0.0]), "k = 1000000: must be a stage in [0, "),
    (lambda: voi.solve(PAPER, 0.1).voi(0, [0.0]), "eta: expected 2 entries"),
]


@pytest.mark.parametrize("call, fragment", MORE)
def test_more_bad_input(call, fragment):
    raises(call, fragment, exact=False)


# Every TypeError names its argument (PyO3 alone only adds a note that
# str(error) does not show).
PAPER_TYPE_ERRORS = [
    (lambda: voi.solve(PAPER, theta="0.3"), "theta: expected a real number, got str"),
    (lambda: voi.solve("paper", 0.3), "system: expected a voi.System, got str (a preset by name is voi.System.preset(NAME))"),
    (lambda: voi.solve(PAPER, 0.3, margin="4"), "margin: expected a real number, got str"),
    (lambda: voi.solve(PAPER, 0.3, grade=[3]), "grade: expected a real number, got list"),
    (lambda: voi.solve(PAPER, 0.3, loss=None), "loss: expected a real number, got NoneType"),
    (lambda: voi.solve(PAPER, 0.3, tables="yes"), "tables: expected True or False, got str"),
    (lambda: voi.compare(PAPER, "0.3"), "thetas: expected a number or a sequence of numbers, got str"),
    (lambda: voi.compare(PAPER, ["0.3"]), "thetas: expected a number or a sequence of numbers, got a sequence holding a str"),
    (lambda: voi.compare(PAPER, 0.3, policies=[1]), "policies: expected a name or a sequence of names, got a sequence holding a int"),
    (lambda: voi.compare(None, 0.3), "system: expected a voi.System, got NoneType"),
    (lambda: voi.best_period(PAPER, "0.3"), "theta: expected a real number, got str"),
    (lambda: voi.simulate(PAPER, "voip", theta="0.3"), "theta: expected a real number, got str"),
    (lambda: voi.simulate(PAPER, "optimal", theta=0.3, grade="3"), "grade: expected a real number, got str"),
    (lambda: voi.certify(PAPER, "1"), "theta: expected a real number, got str"),
    (lambda: voi.certify(42, 1.0), "system: expected a voi.System, got int"),
    (
        lambda: voi.System.continuous([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], h="0.1", delay=1, horizon=5),
        "h: expected a real number, got str",
    ),
]


def test_certify_refuses_a_run_of_weeks_with_its_estimate():
    with pytest.raises(MemoryError, match="10000000000000 trials"):
        voi.certify(PAPER, 1.0, trials=10**13)
    with pytest.raises(ValueError, match=r"trials = 10000000: .*would take about .*a pilot of 2000 trials"):
        voi.certify(PAPER, 1.0, trials=10**7, max_hours=1e-4)
    with pytest.raises(ValueError, match="max_hours = 0"):
        voi.certify(PAPER, 1.0, max_hours=0)


@pytest.mark.parametrize("call, message", PAPER_TYPE_ERRORS, ids=[m.split(":")[0] + str(i) for i, (_, m) in enumerate(PAPER_TYPE_ERRORS)])
def test_every_type_error_names_its_argument(call, message):
    with pytest.raises(TypeError) as e:
        call()
    assert str(e.value) == message
