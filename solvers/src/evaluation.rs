//! What an exact evaluation of a policy returns: the expected totals over
//! the K stages of the triggering problem (MODEL.md §5), from which a
//! plant's Ψ, rate and mse follow ([`voi::NcsProblem::metrics`]).

/// Expected totals of a policy over the K stages.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Evaluation {
    /// E Σ [θ δ_k + (1−δ_k) η_k'M_kη_k].
    pub cost: f64,
    /// E Σ δ_k.
    pub sends: f64,
    /// E Σ (1−δ_k) η_k'Eη_k (E the problem's mse weight).
    pub mse_part: f64,
}
