//! The integration tests of the binaries and the studies (one test binary: the harness runs every file's tests on one pool, and the crates link once).
//!
//! Each file is a module; run one with `cargo test --release --test all FILE::`
//! (e.g. `benchmarks::`).

mod common;
/// The renewal–reward oracle of the core tests (tests/common/renewal.rs).
#[path = "../../tests/common/renewal.rs"]
mod renewal;

mod benchmarks;
mod channel_study;
mod cli;
mod cluster;
mod errors_doc;
mod multiloop;
mod out_folder;
mod reproduce;
mod runaway;
mod scale_study;
mod toy_policy;
