//! Random families of loop types from one seed.

use super::*;
use crate::error::{Error, Result};
use crate::model::System;
use crate::montecarlo::trial_rng;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Salt of a family's type-assignment stream.
const ASSIGN_SALT: u64 = 0x6173_7369_676e_6d74;

/// A family of random loop types (issue 7): K types of dimension n with
/// randomised parameters, and a random type per loop, all from one seed.
///
/// - n = 1: A = r;
/// - n = 2: A = r·Rot(φ);
/// - n = 3: A = diag(r·Rot(φ), r₂);
///
/// with r, r₂ uniform in `radius`, φ uniform in `angle` (radians), Q = I,
/// R = I, W = s² I with s uniform in `noise`, τ uniform in `delay` (both
/// ends included), and B = I (every state actuated). The default ranges
/// r ∈ [0.85, 1.15], φ ∈ [0.2, 1.2], s ∈ [0.5, 1.5], τ ∈ {0, …, 3} mix
/// stable and unstable open loops; every type is stabilisable.
///
/// With `single_input = true`, B = [0; 1] (n = 2) or [0 0; 1 0; 0 1]
/// (n = 3) instead: reachable since sin φ ≠ 0, but then Γ = L'ΛL has rank
/// m < n and M = (A^τ)'ΓA^τ is singular: the exact-VoI DP then sizes its
/// box by where the error goes (MODEL.md §5b, docs/singular.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilySpec {
    /// Number of types K.
    pub types: usize,
    /// Seed of the types' parameters and of the assignment.
    pub seed: u64,
    #[serde(default = "default_dim")]
    pub dim: usize,
    #[serde(default = "default_radius")]
    pub radius: [f64; 2],
    #[serde(default = "default_angle")]
    pub angle: [f64; 2],
    #[serde(default = "default_noise")]
    pub noise: [f64; 2],
    #[serde(default = "default_delay")]
    pub delay: [usize; 2],
    /// B = [0; 1]-like single (n = 2) or partial (n = 3) input instead of
    /// B = I.
    #[serde(default)]
    pub single_input: bool,
}

pub(super) fn default_dim() -> usize {
    2
}
pub(super) fn default_radius() -> [f64; 2] {
    [0.85, 1.15]
}
pub(super) fn default_angle() -> [f64; 2] {
    [0.2, 1.2]
}
pub(super) fn default_noise() -> [f64; 2] {
    [0.5, 1.5]
}
pub(super) fn default_delay() -> [usize; 2] {
    [0, 3]
}

impl FamilySpec {
    /// A family with the default ranges.
    pub fn new(types: usize, seed: u64, dim: usize) -> FamilySpec {
        FamilySpec {
            types,
            seed,
            dim,
            radius: default_radius(),
            angle: default_angle(),
            noise: default_noise(),
            delay: default_delay(),
            single_input: false,
        }
    }

    /// Checks the ranges.
    pub fn check(&self) -> Result<()> {
        if self.types == 0 {
            return Err(Error::param("family.types", 0, "give at least one type"));
        }
        if self.types > u32::MAX as usize {
            return Err(Error::param("family.types", self.types, "too many types"));
        }
        if !(1..=MAX_DIM).contains(&self.dim) {
            return Err(Error::param(
                "family.dim",
                self.dim,
                &format!("must be 1 to {MAX_DIM}"),
            ));
        }
        let range = |name: &str, r: [f64; 2], lo_min: f64| -> Result<()> {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] && r[0] >= lo_min) {
                return Err(Error::param(
                    name,
                    format!("[{}, {}]", r[0], r[1]),
                    &format!("must be finite [low, high] with {lo_min} ≤ low ≤ high"),
                ));
            }
            Ok(())
        };
        range("family.radius", self.radius, 0.0)?;
        range("family.noise", self.noise, 0.0)?;
        range("family.angle", self.angle, 0.0)?;
        if self.dim >= 2 && self.single_input {
            let bad = |x: f64| x.sin().abs() < 1e-3;
            if self.angle[1] >= std::f64::consts::PI || bad(self.angle[0]) || bad(self.angle[1]) {
                return Err(Error::param(
                    "family.angle",
                    format!("[{}, {}]", self.angle[0], self.angle[1]),
                    "must lie inside (0, π): at φ = 0 the rotation is not reachable from B = [0; 1]",
                ));
            }
        }
        if self.noise[1] <= 0.0 {
            return Err(Error::param(
                "family.noise",
                format!("[{}, {}]", self.noise[0], self.noise[1]),
                "the upper noise level must be positive",
            ));
        }
        if self.delay[0] > self.delay[1] || self.delay[1] > 1000 {
            return Err(Error::param(
                "family.delay",
                format!("[{}, {}]", self.delay[0], self.delay[1]),
                "must be [low, high] with low ≤ high ≤ 1000",
            ));
        }
        Ok(())
    }

    /// The K systems (horizon 1; only the stationary data are used).
    pub fn systems(&self) -> Result<Vec<System>> {
        self.check()?;
        let n = self.dim;
        (0..self.types)
            .map(|t| {
                let mut rng = trial_rng(self.seed, t as u64);
                let mut u = |r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
                let r = u(self.radius);
                let phi = u(self.angle);
                let r2 = u(self.radius);
                let s = u(self.noise);
                let tau = rng.random_range(self.delay[0]..=self.delay[1]);
                let (c, sn) = (phi.cos(), phi.sin());
                let eye = |k: usize, v: f64| -> Vec<Vec<f64>> {
                    (0..k)
                        .map(|i| (0..k).map(|j| if i == j { v } else { 0.0 }).collect())
                        .collect()
                };
                let a: Vec<Vec<f64>> = match n {
                    1 => vec![vec![r]],
                    2 => vec![vec![r * c, -r * sn], vec![r * sn, r * c]],
                    _ => vec![
                        vec![r * c, -r * sn, 0.0],
                        vec![r * sn, r * c, 0.0],
                        vec![0.0, 0.0, r2],
                    ],
                };
                let b = match (n, self.single_input) {
                    (2, true) => vec![vec![0.0], vec![1.0]],
                    (3, true) => vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 1.0]],
                    _ => eye(n, 1.0),
                };
                let m = b[0].len();
                crate::model::SystemSpec {
                    a,
                    b,
                    w: eye(n, s * s),
                    q: eye(n, 1.0),
                    r: eye(m, 1.0),
                    qf: None,
                    r0: None,
                    delay: tau as i64,
                    horizon: 1,
                }
                .check()
            })
            .collect()
    }

    /// The loop types of the family.
    pub fn loop_types(&self) -> Result<Vec<LoopType>> {
        self.systems()?.iter().map(LoopType::from_system).collect()
    }

    /// A type index per loop, uniform over the K types, from the seed.
    pub fn assignment(&self, loops: usize) -> Vec<u32> {
        let mut rng = trial_rng(self.seed ^ ASSIGN_SALT, 0);
        (0..loops)
            .map(|_| rng.random_range(0..self.types as u32))
            .collect()
    }
}
