//! The network between sensor and controller, one type for the simulator
//! and the exact DP (docs/channel.md).
//!
//! A [`Channel`] is a delay pmf, a loss model and whether the sensor is
//! told of losses (acknowledgements). The Monte Carlo simulates any
//! channel exactly; [`crate::NcsProblem::on_channel`] builds the
//! triggering problem the DP solves for it: exact for a constant delay
//! with acknowledged i.i.d. loss (the sensor error η stays a sufficient
//! state), the pmf-averaged stage weight for a random delay without loss
//! (an approximation whose error docs/channel.md measures), refused
//! otherwise.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Packet loss on the channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Loss {
    /// Every packet arrives.
    None,
    /// Each packet is lost with this probability, independently.
    Bernoulli(f64),
    /// Gilbert–Elliott bursts: a two-state Markov chain (good, bad) moves
    /// once per step, good → bad with `p_gb`, bad → good with `p_bg`; a
    /// packet sent in a state is lost with that state's probability. The
    /// chain starts in its stationary distribution.
    GilbertElliott {
        p_gb: f64,
        p_bg: f64,
        loss_good: f64,
        loss_bad: f64,
    },
}

/// An imperfect network between sensor and controller: random delay,
/// loss, acknowledgements. The paper's channel is
/// [`Channel::constant`]: every packet arrives after exactly τ steps.
///
/// Each sent packet draws its delay from the pmf; packets may overtake one
/// another, and the controller keeps the freshest generation time it has
/// received. Without acknowledgements the sensor assumes every packet it
/// sends arrives (its prediction, and so η, restarts at each send); with
/// them it learns at once whether a packet was lost (a link-layer
/// acknowledgement) and restarts only when it was delivered.
///
/// The channel's randomness has its own stream per trial, drawn at every
/// step whether or not the policy sends, so that all policies of a run
/// face the same channel (common random numbers) and the plant noise is
/// untouched by the channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// (delay in steps, probability), probabilities summing to 1.
    pub delay: Vec<(usize, f64)>,
    pub loss: Loss,
    pub acks: bool,
}

impl Channel {
    /// The paper's channel: delay τ, no loss.
    pub fn constant(tau: usize) -> Channel {
        Channel {
            delay: vec![(tau, 1.0)],
            loss: Loss::None,
            acks: false,
        }
    }
    /// True for a one-point delay and no loss: no random draws needed.
    pub fn is_deterministic(&self) -> bool {
        self.delay.len() == 1 && self.loss == Loss::None
    }
    /// Checks the pmf and the loss parameters.
    pub fn check(&self) -> Result<()> {
        let prob = |name: &str, p: f64| -> Result<()> {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::param(name, p, "must be a probability in [0, 1]"));
            }
            Ok(())
        };
        if self.delay.is_empty() {
            return Err(Error::param("delay_pmf", "{}", "give at least one delay"));
        }
        let mut total = 0.0;
        for &(d, p) in &self.delay {
            prob(&format!("delay_pmf[{d}]"), p)?;
            total += p;
        }
        if (total - 1.0).abs() > 1e-9 {
            return Err(Error::param(
                "sum of delay_pmf",
                format!("{total:.6}"),
                "probabilities must sum to 1",
            ));
        }
        match self.loss {
            Loss::None => {}
            Loss::Bernoulli(p) => prob("loss", p)?,
            Loss::GilbertElliott {
                p_gb,
                p_bg,
                loss_good,
                loss_bad,
            } => {
                prob("p_gb", p_gb)?;
                prob("p_bg", p_bg)?;
                prob("loss_good", loss_good)?;
                prob("loss_bad", loss_bad)?;
                if p_gb + p_bg == 0.0 {
                    return Err(Error::param(
                        "p_gb + p_bg",
                        0,
                        "must be positive (the chain needs a stationary distribution)",
                    ));
                }
            }
        }
        Ok(())
    }
}
