"""python-control round trip: a discrete StateSpace in, the same plant out;
the core's zero-order hold against python-control's c2d."""

import numpy as np
import pytest

import voi

# python/test.sh installs python-control: a missing one is a failure of
# the set-up, not a reason to pass.
import control  # noqa: E402

AC = np.array([[0.0, 1.0], [0.0, 0.0]])
BC = np.array([[0.0], [1.0]])
W = np.diag([1e-4, 1e-3])
Q = np.diag([1.0, 0.1])
R = np.array([[0.1]])


def test_discrete_statespace_round_trip():
    sysd = control.c2d(control.ss(AC, BC, np.eye(2), np.zeros((2, 1))), 0.1, method="zoh")
    s = voi.System.from_statespace(sysd, W, Q, R, delay=2, horizon=100)
    assert np.array_equal(s.A, sysd.A) and np.array_equal(s.B, sysd.B)
    assert s.dt == 0.1 and (s.delay, s.horizon, s.n, s.m) == (2, 100, 2, 1)
    back = s.to_statespace()
    assert isinstance(back, control.StateSpace)
    assert np.array_equal(back.A, sysd.A) and np.array_equal(back.B, sysd.B)
    assert back.dt == 0.1
    assert np.array_equal(back.C, np.eye(2)) and np.array_equal(back.D, np.zeros((2, 1)))
    # The same plant as from the arrays: the same optimum, bit for bit.
    direct = voi.System(sysd.A, sysd.B, W, Q, R, delay=2, horizon=100)
    a, b = voi.solve(s, 0.15, grid=33), voi.solve(direct, 0.15, grid=33)
    assert a.optimal_cost == b.optimal_cost and np.array_equal(a.V, b.V)
    # And the double-integrator preset is this plant (its A, B are the
    # exact hold of the double integrator, docs/presets.md).
    preset = voi.System.preset("double_integrator")
    assert np.allclose(preset.A, sysd.A, rtol=0, atol=1e-15)
    assert np.allclose(preset.B, sysd.B, rtol=0, atol=1e-15)


def test_continuous_statespace_is_sampled_as_control_c2d():
    sysc = control.ss(AC, BC, np.eye(2), np.zeros((2, 1)))
    s = voi.System.from_statespace(sysc, W, Q, R, delay=2, horizon=50, h=0.1)
    sysd = control.c2d(sysc, 0.1, method="zoh")
    assert np.allclose(s.A, sysd.A, rtol=0, atol=1e-14)
    assert np.allclose(s.B, sysd.B, rtol=0, atol=1e-14)
    # Van Loan's sampled noise of a white noise of intensity W_c on the
    # double integrator, in closed form: ∫_0^h e^{As} W_c e^{A's} ds.
    h, q1, q2 = 0.1, W[0, 0], W[1, 1]
    closed = np.array(
        [[q1 * h + q2 * h**3 / 3, q2 * h**2 / 2], [q2 * h**2 / 2, q2 * h]]
    )
    assert np.allclose(s.W, closed, rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="give h="):
        voi.System.from_statespace(sysc, W, Q, R, delay=2, horizon=50)
    with pytest.raises(ValueError, match="only for a continuous-time sys"):
        voi.System.from_statespace(sysd, W, Q, R, delay=2, horizon=50, h=0.1)


def test_transfer_function_and_unspecified_dt():
    # 1/(z - 0.9) with dt = 0.5: a first-order discrete plant.
    tf = control.tf([1.0], [1.0, -0.9], 0.5)
    s = voi.System.from_statespace(tf, 0.01, 1.0, 1.0, delay=1, horizon=20)
    assert s.n == 1 and s.dt == 0.5
    assert np.allclose(control.ss(tf).A, s.A)
    d = control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], True)
    s = voi.System.from_statespace(d, 0.01, 1.0, 1.0, delay=1, horizon=20)
    assert s.dt is None and s.to_statespace().dt is True
    with pytest.raises(TypeError, match="StateSpace"):
        voi.System.from_statespace(object(), 0.01, 1.0, 1.0, delay=1, horizon=20)


def test_an_invertible_output_map_is_brought_to_the_identity():
    """x̃ = C x: Ã = C A C⁻¹, B̃ = C B, the weights in x̃'s coordinates; the
    same plant as built from those arrays, bit for bit."""
    a = np.array([[1.1, 0.2], [0.0, 0.9]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[2.0, 1.0], [0.0, 1.0]])
    sysd = control.ss(a, b, c, np.zeros((2, 1)), 0.1)
    s = voi.System.from_statespace(sysd, W, Q, R, delay=1, horizon=40)
    at, bt = c @ a @ np.linalg.inv(c), c @ b
    assert np.array_equal(s.A, at) and np.array_equal(s.B, bt)
    direct = voi.System(at, bt, W, Q, R, delay=1, horizon=40)
    assert voi.solve(s, 0.1, grid=17).optimal_cost == voi.solve(direct, 0.1, grid=17).optimal_cost
    # A first-order transfer function with a gain: C ≠ 1, brought to 1
    # (the state is the output).
    tf = control.tf([2.0], [1.0, -0.9], 0.5)
    s = voi.System.from_statespace(tf, 0.01, 1.0, 1.0, delay=1, horizon=20)
    real = control.ss(tf)
    assert np.allclose(s.A, real.A) and np.allclose(s.B, real.C @ real.B)
    # A second-order SISO one has one output for two states: refused.
    with pytest.raises(ValueError, match="square and invertible"):
        voi.System.from_statespace(control.tf([1.0], [1.0, -1.5, 0.56], 0.5), W, Q, R, delay=1, horizon=20)
    # A singular square C is refused, not inverted.
    singular = control.ss(a, b, np.array([[1.0, 1.0], [1.0, 1.0]]), np.zeros((2, 1)), 0.1)
    with pytest.raises(ValueError, match="square and invertible"):
        voi.System.from_statespace(singular, W, Q, R, delay=1, horizon=20)
