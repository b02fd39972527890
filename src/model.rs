//! The plant, its cost weights and the network delay (MODEL.md §1–2).
//!
//! `x_{k+1} = A x_k + B u_k + w_k`, `w_k ~ N(0, W)`, `x_0 ~ N(0, R0)`, a
//! constant delay τ and a horizon T (steps k = 0..T). A [`System`] can only
//! be built through validation: shapes agree, entries are finite, W, Q, Qf,
//! R0 are symmetric positive semidefinite and R is positive definite
//! (tolerance [`MATRIX_TOL`](crate::error::MATRIX_TOL) relative to the
//! largest entry).

use crate::continuous::ContinuousSpec;
use crate::error::{Error, Result};
use crate::linalg::{check_pd, check_psd, check_shape, from_rows, to_rows, Matrix};
use serde::{Deserialize, Serialize};

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &[
    "paper",
    "double_integrator",
    "dc_motor",
    "batch_reactor",
    "cart_pole",
    "mass_chain_3",
    "mass_chain_6",
];

/// The `[system]` table of a config, as written (unchecked).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    pub b: Vec<Vec<f64>>,
    #[serde(rename = "W")]
    pub w: Vec<Vec<f64>>,
    #[serde(rename = "Q")]
    pub q: Vec<Vec<f64>>,
    #[serde(rename = "R")]
    pub r: Vec<Vec<f64>>,
    #[serde(rename = "Qf", default, skip_serializing_if = "Option::is_none")]
    pub qf: Option<Vec<Vec<f64>>>,
    #[serde(rename = "R0", default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<Vec<Vec<f64>>>,
    pub delay: i64,
    pub horizon: i64,
}

/// A validated delayed networked control system.
#[derive(Debug, Clone)]
pub struct System {
    pub(crate) a: Matrix,
    pub(crate) b: Matrix,
    pub(crate) w: Matrix,
    pub(crate) q: Matrix,
    pub(crate) r: Matrix,
    pub(crate) qf: Matrix,
    pub(crate) r0: Matrix,
    /// Constant network delay τ (steps).
    pub(crate) delay: usize,
    /// Horizon T: steps k = 0..T.
    pub(crate) horizon: usize,
}

impl SystemSpec {
    /// Validates the spec into a [`System`] (one error variant per rule).
    pub fn check(&self) -> Result<System> {
        let a = from_rows("A", &self.a)?;
        let n = a.nrows();
        check_shape("A", &a, n, n)?;
        let b = from_rows("B", &self.b)?;
        check_shape("B", &b, n, b.ncols())?;
        let m = b.ncols();
        let w = from_rows("W", &self.w)?;
        check_shape("W", &w, n, n)?;
        let q = from_rows("Q", &self.q)?;
        check_shape("Q", &q, n, n)?;
        let r = from_rows("R", &self.r)?;
        check_shape("R", &r, m, m)?;
        let qf = match &self.qf {
            Some(rows) => from_rows("Qf", rows)?,
            None => q.clone(),
        };
        check_shape("Qf", &qf, n, n)?;
        let r0 = match &self.r0 {
            Some(rows) => from_rows("R0", rows)?,
            None => Matrix::zeros(n, n),
        };
        check_shape("R0", &r0, n, n)?;
        check_psd("W", &w)?;
        check_psd("Q", &q)?;
        check_psd("Qf", &qf)?;
        check_psd("R0", &r0)?;
        check_pd("R", &r)?;
        if self.delay < 0 {
            return Err(Error::NegativeDelay(self.delay));
        }
        if self.horizon < 1 {
            return Err(Error::BadHorizon(self.horizon));
        }
        Ok(System {
            a,
            b,
            w,
            q,
            r,
            qf,
            r0,
            delay: self.delay as usize,
            horizon: self.horizon as usize,
        })
    }
}

impl System {
    /// Plant matrix A (n×n).
    pub fn a(&self) -> &Matrix {
        &self.a
    }
    /// Input matrix B (n×m).
    pub fn b(&self) -> &Matrix {
        &self.b
    }
    /// Process noise covariance W (n×n, PSD).
    pub fn w(&self) -> &Matrix {
        &self.w
    }
    /// State weight Q (n×n, PSD).
    pub fn q(&self) -> &Matrix {
        &self.q
    }
    /// Input weight R (m×m, PD).
    pub fn r(&self) -> &Matrix {
        &self.r
    }
    /// Terminal state weight Q_f.
    pub fn qf(&self) -> &Matrix {
        &self.qf
    }
    /// Weight R_0 of the initial input.
    pub fn r0(&self) -> &Matrix {
        &self.r0
    }
    /// Constant network delay τ (steps).
    pub fn delay(&self) -> usize {
        self.delay
    }
    /// Horizon T: steps k = 0..T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// A copy with another horizon T (checked as the spec is).
    pub fn with_horizon(&self, horizon: usize) -> Result<System> {
        SystemSpec {
            horizon: i64::try_from(horizon).unwrap_or(i64::MAX),
            ..self.spec()
        }
        .check()
    }
    /// State dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Input dimension m.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }
    /// Number of decisions that can matter: K = T − τ + 1 (0 when τ > T).
    pub fn stages(&self) -> usize {
        (self.horizon + 1).saturating_sub(self.delay)
    }
    /// True when τ > T: no packet can arrive within the horizon.
    pub fn delay_exceeds_horizon(&self) -> bool {
        self.delay > self.horizon
    }
    /// The spec this system was built from (for provenance records).
    pub fn spec(&self) -> SystemSpec {
        SystemSpec {
            a: to_rows(&self.a),
            b: to_rows(&self.b),
            w: to_rows(&self.w),
            q: to_rows(&self.q),
            r: to_rows(&self.r),
            qf: Some(to_rows(&self.qf)),
            r0: Some(to_rows(&self.r0)),
            delay: self.delay as i64,
            horizon: self.horizon as i64,
        }
    }
    /// A copy with another delay.
    pub fn with_delay(&self, delay: usize) -> System {
        System {
            delay,
            ..self.clone()
        }
    }
}

/// A continuous-time plant's `[continuous]` table becomes a system here:
/// sampled by [`crate::continuous::sample`], then validated as a
/// `[system]` table is.
impl ContinuousSpec {
    /// The sampled system's `[system]` table (unchecked).
    pub fn sampled_spec(&self) -> Result<SystemSpec> {
        let a = from_rows("A", &self.a)?;
        let n = a.nrows();
        check_shape("A", &a, n, n)?;
        let b = from_rows("B", &self.b)?;
        check_shape("B", &b, n, b.ncols())?;
        let w = from_rows("W", &self.w)?;
        check_shape("W", &w, n, n)?;
        check_psd("W", &w)?;
        let s = crate::continuous::sample(&a, &b, &w, self.h)?;
        Ok(SystemSpec {
            a: to_rows(&s.a),
            b: to_rows(&s.b),
            w: to_rows(&s.w),
            q: self.q.clone(),
            r: self.r.clone(),
            qf: self.qf.clone(),
            r0: self.r0.clone(),
            delay: self.delay,
            horizon: self.horizon,
        })
    }
    /// Samples and validates into a [`System`].
    pub fn check(&self) -> Result<System> {
        self.sampled_spec()?.check()
    }
}

/// The paper's Section IV example: A = diag(1.15, 1.1), B = 0.1 I,
/// W = diag(0.001, 0.0001), Q = Qf = R = I, R0 = 0, τ = 2, T = 150.
pub fn paper_spec() -> SystemSpec {
    SystemSpec {
        a: vec![vec![1.15, 0.0], vec![0.0, 1.1]],
        b: vec![vec![0.1, 0.0], vec![0.0, 0.1]],
        w: vec![vec![0.001, 0.0], vec![0.0, 0.0001]],
        q: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        r: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        qf: Some(vec![vec![1.0, 0.0], vec![0.0, 1.0]]),
        r0: Some(vec![vec![0.0, 0.0], vec![0.0, 0.0]]),
        delay: 2,
        horizon: 150,
    }
}

/// A double integrator ẍ = u (position and velocity, one input) sampled
/// by the exact zero-order hold with h = 0.1 s (A = [[1, h], [0, 1]],
/// B = [h²/2, h]'), with per-step noise W = diag(1e-4, 1e-3), Q = diag(1,
/// 0.1), R = 0.1, τ = 2, T = 100 (docs/presets.md).
pub fn double_integrator_spec() -> SystemSpec {
    SystemSpec {
        a: vec![vec![1.0, 0.1], vec![0.0, 1.0]],
        b: vec![vec![0.005], vec![0.1]],
        w: vec![vec![0.0001, 0.0], vec![0.0, 0.001]],
        q: vec![vec![1.0, 0.0], vec![0.0, 0.1]],
        r: vec![vec![0.1]],
        qf: None,
        r0: None,
        delay: 2,
        horizon: 100,
    }
}

/// A DC motor's angle, speed and current with the parameters of the
/// Control Tutorials for MATLAB and Simulink (Messner and Tilbury, "DC
/// Motor Speed: System Modeling"): J = 0.01 kg m², b = 0.1 N m s,
/// K = 0.01 N m/A, R = 1 Ω, L = 0.5 H; input the voltage; torque and
/// voltage disturbances of intensity 1; sampled with h = 0.05 s;
/// Q = diag(1, 0, 0) (the angle), R = 0.1, τ = 2, T = 100
/// (docs/presets.md).
pub fn dc_motor_spec() -> ContinuousSpec {
    let (j, b, k, r, l) = (0.01, 0.1, 0.01, 1.0, 0.5);
    ContinuousSpec {
        a: vec![
            vec![0.0, 1.0, 0.0],
            vec![0.0, -b / j, k / j],
            vec![0.0, -k / l, -r / l],
        ],
        b: vec![vec![0.0], vec![0.0], vec![1.0 / l]],
        w: vec![
            vec![0.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ],
        q: vec![
            vec![1.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0],
        ],
        r: vec![vec![0.1]],
        qf: None,
        r0: None,
        h: 0.05,
        delay: 2,
        horizon: 100,
    }
}

/// The linearised batch reactor of Walsh, Ye and Bushnell (2002), the
/// benchmark of networked control (two inputs, four states, open-loop
/// unstable: eigenvalues 1.99, 0.06, −5.06, −8.67), sampled with
/// h = 0.05 s (a tenth of the unstable time constant 1/1.99 s); unit noise
/// intensity on every state, Q = I, R = I, τ = 2, T = 100
/// (docs/presets.md).
pub fn batch_reactor_spec() -> ContinuousSpec {
    let eye = |n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect()
    };
    ContinuousSpec {
        a: vec![
            vec![1.38, -0.2077, 6.715, -5.676],
            vec![-0.5814, -4.29, 0.0, 0.675],
            vec![1.067, 4.273, -6.654, 5.893],
            vec![0.048, 4.273, 1.343, -2.104],
        ],
        b: vec![
            vec![0.0, 0.0],
            vec![5.679, 0.0],
            vec![1.136, -3.146],
            vec![1.136, 0.0],
        ],
        w: eye(4),
        q: eye(4),
        r: eye(2),
        qf: None,
        r0: None,
        h: 0.05,
        delay: 2,
        horizon: 100,
    }
}

/// The cart-pole (inverted pendulum on a cart) linearised about upright,
/// states (x, ẋ, φ, φ̇), input the force on the cart, with the parameters
/// of Barto, Sutton and Anderson (1983): cart 1.0 kg, pole 0.1 kg, pole
/// half-length 0.5 m (a uniform rod), g = 9.8 m/s²; force and torque
/// disturbances of intensity 0.01 on the two velocities; sampled with
/// h = 0.02 s (their simulation step); Q = diag(1, 0, 10, 0), R = 0.1,
/// τ = 2, T = 100 (docs/presets.md).
pub fn cart_pole_spec() -> ContinuousSpec {
    let (mc, mp, l, g) = (1.0, 0.1, 0.5, 9.8);
    let mt = mc + mp;
    // φ̈ = (g φ − F/mt) / (l (4/3 − mp/mt)), ẍ = (F − mp l φ̈)/mt.
    let den = l * (4.0 / 3.0 - mp / mt);
    let (a_pp, b_p) = (g / den, -1.0 / (mt * den));
    let (a_xp, b_x) = (-mp * l * a_pp / mt, (1.0 - mp * l * b_p) / mt);
    ContinuousSpec {
        a: vec![
            vec![0.0, 1.0, 0.0, 0.0],
            vec![0.0, 0.0, a_xp, 0.0],
            vec![0.0, 0.0, 0.0, 1.0],
            vec![0.0, 0.0, a_pp, 0.0],
        ],
        b: vec![vec![0.0], vec![b_x], vec![0.0], vec![b_p]],
        w: vec![
            vec![0.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.01, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.01],
        ],
        q: vec![
            vec![1.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 10.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.0],
        ],
        r: vec![vec![0.1]],
        qf: None,
        r0: None,
        h: 0.02,
        delay: 2,
        horizon: 100,
    }
}

/// The oscillating masses of Wang and Boyd (2010, Section V-A): `masses`
/// unit masses in a line, joined to each other and to a wall at either end
/// by unit springs, no damping; the inputs are tensions between the pairs
/// of masses (1, 2), (3, 4), …; states (positions, velocities), n =
/// 2·`masses`. A white force disturbance of intensity 1/12 (the variance
/// of their uniform disturbance on [−0.5, 0.5]) on every mass; sampled
/// with their h = 0.5 s; Q = I, R = I (theirs), τ = 2, T = 100
/// (docs/presets.md).
pub fn mass_chain_spec(masses: usize) -> ContinuousSpec {
    let n = 2 * masses;
    let inputs = masses / 2;
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![vec![0.0; inputs]; n];
    let mut w = vec![vec![0.0; n]; n];
    for i in 0..masses {
        // ẋ_i = v_i; v̇_i = −2x_i + x_{i−1} + x_{i+1} + forces.
        a[i][masses + i] = 1.0;
        a[masses + i][i] = -2.0;
        if i > 0 {
            a[masses + i][i - 1] = 1.0;
        }
        if i + 1 < masses {
            a[masses + i][i + 1] = 1.0;
        }
        w[masses + i][masses + i] = 1.0 / 12.0;
    }
    // A tension u_j pulls masses 2j and 2j + 1 towards each other.
    for j in 0..inputs {
        b[masses + 2 * j][j] = 1.0;
        b[masses + 2 * j + 1][j] = -1.0;
    }
    let eye = |n: usize| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect()
    };
    ContinuousSpec {
        a,
        b,
        w,
        q: eye(n),
        r: eye(inputs),
        qf: None,
        r0: None,
        h: 0.5,
        delay: 2,
        horizon: 100,
    }
}

/// The sampling period in seconds of a preset that is a sampled
/// continuous-time plant (the double integrator's h = 0.1 s, the
/// `h` of the continuous specs); `None` for the paper's example, which is
/// discrete-time as published, and for an unknown name.
pub fn preset_period(name: &str) -> Option<f64> {
    match name {
        "double_integrator" => Some(DOUBLE_INTEGRATOR_H),
        "dc_motor" => Some(dc_motor_spec().h),
        "batch_reactor" => Some(batch_reactor_spec().h),
        "cart_pole" => Some(cart_pole_spec().h),
        "mass_chain_3" => Some(mass_chain_spec(3).h),
        "mass_chain_6" => Some(mass_chain_spec(6).h),
        _ => None,
    }
}

/// The double integrator's sampling period (its A and B are the exact
/// zero-order hold with this h).
pub const DOUBLE_INTEGRATOR_H: f64 = 0.1;

/// A built-in preset by name.
pub fn preset(name: &str) -> Result<System> {
    match name {
        "paper" => paper_spec().check(),
        "double_integrator" => double_integrator_spec().check(),
        "dc_motor" => dc_motor_spec().check(),
        "batch_reactor" => batch_reactor_spec().check(),
        "cart_pole" => cart_pole_spec().check(),
        "mass_chain_3" => mass_chain_spec(3).check(),
        "mass_chain_6" => mass_chain_spec(6).check(),
        _ => Err(Error::UnknownPreset {
            name: name.into(),
            allowed: PRESETS.join(", "),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The double integrator's A and B are the exact zero-order hold of
    /// ẍ = u with h = 0.1.
    #[test]
    fn double_integrator_is_the_sampled_double_integrator() {
        let s = preset("double_integrator").unwrap();
        let c = crate::continuous::sample(
            &from_rows("A", &[vec![0.0, 1.0], vec![0.0, 0.0]]).unwrap(),
            &from_rows("B", &[vec![0.0], vec![1.0]]).unwrap(),
            &from_rows("W", &[vec![0.0, 0.0], vec![0.0, 0.0]]).unwrap(),
            preset_period("double_integrator").unwrap(),
        )
        .unwrap();
        for i in 0..2 {
            assert!((s.b[(i, 0)] - c.b[(i, 0)]).abs() < 1e-15);
            for j in 0..2 {
                assert!((s.a[(i, j)] - c.a[(i, j)]).abs() < 1e-15);
            }
        }
        assert_eq!((s.n(), s.m()), (2, 1));
    }

    /// The batch reactor's continuous A has the eigenvalues the
    /// literature quotes (1.99, 0.064, −5.057, −8.67), and the cart-pole's
    /// the double zero and ±√(g/(l(4/3 − m_p/m_t))) of its linearisation.
    #[test]
    fn four_state_presets_have_their_published_poles() {
        let eig = |a: &[Vec<f64>]| -> Vec<f64> {
            let m = from_rows("A", a).unwrap();
            let mut v: Vec<f64> = m
                .eigenvalues()
                .unwrap()
                .iter()
                .map(|z| {
                    assert!(z.im.abs() < 1e-9, "real poles");
                    z.re
                })
                .collect();
            v.sort_by(f64::total_cmp);
            v
        };
        let br = eig(&batch_reactor_spec().a);
        for (x, want) in br.iter().zip([-8.67, -5.057, 0.064, 1.99]) {
            assert!((x - want).abs() < 0.01, "{br:?}");
        }
        let cp = eig(&cart_pole_spec().a);
        let pole = (9.8f64 / (0.5 * (4.0 / 3.0 - 0.1 / 1.1))).sqrt();
        for (x, want) in cp.iter().zip([-pole, 0.0, 0.0, pole]) {
            assert!((x - want).abs() < 1e-6, "{cp:?}");
        }
        for name in ["batch_reactor", "cart_pole"] {
            let s = preset(name).unwrap();
            assert_eq!(s.n(), 4, "{name}");
        }
    }

    /// The mass chains: the continuous A has the undamped modes of N unit
    /// masses between walls, ±i·2 sin(jπ/(2(N + 1))), j = 1..N (the
    /// eigenvalues 2 − 2cos(jπ/(N + 1)) of the stiffness matrix), and the
    /// sampled plant is controllable through the tensions alone.
    #[test]
    fn mass_chains_have_the_modes_of_the_chain_and_are_controllable() {
        for (name, masses) in [("mass_chain_3", 3usize), ("mass_chain_6", 6)] {
            let spec = mass_chain_spec(masses);
            let mut im: Vec<f64> = from_rows("A", &spec.a)
                .unwrap()
                .eigenvalues()
                .unwrap()
                .iter()
                .map(|z| {
                    assert!(z.re.abs() < 1e-9, "undamped: {z:?}");
                    z.im
                })
                .filter(|&x| x > 0.0)
                .collect();
            im.sort_by(f64::total_cmp);
            let want: Vec<f64> = (1..=masses)
                .map(|j| {
                    2.0 * (j as f64 * std::f64::consts::PI / (2.0 * (masses as f64 + 1.0))).sin()
                })
                .collect();
            assert_eq!(im.len(), masses, "{name}");
            for (x, w) in im.iter().zip(&want) {
                assert!((x - w).abs() < 1e-9, "{name}: {im:?} against {want:?}");
            }
            let s = preset(name).unwrap();
            assert_eq!((s.n(), s.m()), (2 * masses, masses / 2), "{name}");
            // rank [B, AB, …, A^{n−1}B] = n.
            let n = s.n();
            let mut blocks = Vec::new();
            let mut ab = s.b.clone();
            for _ in 0..n {
                blocks.push(ab.clone());
                ab = &s.a * &ab;
            }
            let mut c = Matrix::zeros(n, n * s.m());
            for (k, blk) in blocks.iter().enumerate() {
                for i in 0..n {
                    for j in 0..s.m() {
                        c[(i, k * s.m() + j)] = blk[(i, j)];
                    }
                }
            }
            let sv = c.singular_values().unwrap();
            let (hi, lo) = (sv[0], sv[n - 1]);
            assert!(lo > 1e-9 * hi, "{name}: singular values {sv:?}");
        }
    }

    #[test]
    fn every_preset_is_valid() {
        for name in PRESETS {
            let s = preset(name).unwrap();
            assert!(s.stages() > 0, "{name}");
        }
    }

    #[test]
    fn paper_preset_is_valid() {
        let s = preset("paper").unwrap();
        assert_eq!((s.n(), s.m(), s.delay, s.horizon), (2, 2, 2, 150));
        assert_eq!(s.stages(), 149);
    }
}
