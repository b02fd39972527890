//! The blur's one SIMD layer: pulp's run-time dispatch (the crate faer
//! builds on), instead of a hand-written `#[target_feature]` copy of each
//! kernel. [`vectorized`] runs a kernel compiled for the widest instruction
//! set the CPU has among those pulp is built for (x86-64-v3 — AVX2 and FMA
//! — here, AVX-512 if the build enables pulp's `x86-v4`, NEON on aarch64),
//! else for the baseline.
//!
//! The kernels are plain loops over independent accumulators, which the
//! compiler vectorises for the target it is given. Their arithmetic is the
//! same on every target: each output summed over its terms in one order,
//! with separate multiplies and adds (Rust does not let LLVM contract them
//! into fused multiply-adds), so every path gives the same bits, as the
//! engines' tests check against the baseline build of the same loop.

use std::sync::LazyLock;

/// The instruction set detected once per process.
static ARCH: LazyLock<pulp::Arch> = LazyLock::new(pulp::Arch::new);

/// A vectorised kernel: its arguments, and a `run` that must be
/// `#[inline(always)]` and call only `#[inline(always)]` loops, so that the
/// whole kernel is compiled inside the dispatched function (a call to any
/// other function runs that function's baseline build: a closure is one,
/// which is why a kernel is a struct).
pub(super) trait Kernel {
    type Output;
    fn run(self) -> Self::Output;
}

/// pulp's view of a kernel.
struct Dispatch<K>(K);

impl<K: Kernel> pulp::WithSimd for Dispatch<K> {
    type Output = K::Output;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> K::Output {
        self.0.run()
    }
}

/// Runs `kernel` compiled for the detected instruction set.
#[inline(always)]
pub(super) fn vectorized<K: Kernel>(kernel: K) -> K::Output {
    ARCH.dispatch(Dispatch(kernel))
}
