//! The integration tests of the core library and the solvers (one test binary: the harness runs every file's tests on one pool, and the crates link once).
//!
//! Each file is a module; run one with `cargo test --release --test all FILE::`
//! (e.g. `certify::`).

mod common;

mod certify;
mod channel;
mod control_variate;
mod dp_vs_monte_carlo;
mod four_dim;
mod large_plants;
mod loss_dp;
mod lqg;
mod monte_carlo;
mod multiloop;
mod oracles;
mod par;
mod properties;
mod report;
mod singular;
mod stationary_tables;
mod trigger_mc;
mod tuned;
mod validation;
