//! The data of the directions no stage weight sees (MODEL.md §5b), in
//! the grid's coordinates: what [`crate::dp::Prepared`] carries for the
//! forward pass of their mse (built and used by `reduce`).

/// The dynamics and weights of the unseen coordinates z₂ in the grid's
/// whitened coordinates ξ of z₁ (row-major): what the forward pass of
/// `reduce::unseen_mse` needs.
#[derive(Debug, Clone)]
pub struct Unseen {
    /// The full state dimension n.
    pub n: usize,
    /// dim N.
    pub n2: usize,
    /// A₂₂ (n2×n2).
    pub(super) a22: Vec<f64>,
    /// A₂₁S − GÃ (n2×r).
    pub(super) d: Vec<f64>,
    /// G (n2×r).
    pub(super) g: Vec<f64>,
    /// Q_v (n2×n2).
    pub(super) qv: Vec<f64>,
    /// S'L₁'EL₂ (r×n2).
    pub(super) e12: Vec<f64>,
    /// L₂'EL₂ (n2×n2).
    pub(super) e22: Vec<f64>,
    /// η_0 Gaussian: E[z₂ | ξ_0] = B₀ξ_0 (n2×r) and the residual covariance.
    pub(super) init: Option<(Vec<f64>, Vec<f64>)>,
}
