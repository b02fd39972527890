//! The dimensions that have fixed-size fast paths, said once.
//!
//! The hot loops are compiled once for each state (and input) dimension in
//! 1..=[`FIXED_MAX`] with the dimension a compile-time constant, so every
//! short vector loop is unrolled and bounds-checked once: the quadratic
//! forms and matrix–vector products of [`crate::linalg`], the Monte Carlo
//! trial loop ([`crate::montecarlo`]), the many-loop simulation
//! ([`crate::multiloop`], which has no other path) and the grid solver's
//! interpolation (`voi_solvers::grid`). Other dimensions take the generic
//! path (run-time sizes) where there is one.
//!
//! [`fixed_dim!`](crate::fixed_dim) and [`fixed_dims!`](crate::fixed_dims)
//! are the only lists of those dimensions: every dispatch goes through
//! them, so a new fast dimension is one arm in each macro plus
//! [`FIXED_MAX`] (a test checks that the three agree).
//!
//! Measured when the Monte Carlo loop got its fixed copies: 15.3 → 37.8 ·
//! 10⁶ plant-steps/s (README, "Performance").

/// The largest dimension with a fixed-size fast path.
pub const FIXED_MAX: usize = 4;

/// `fixed_dim!(n, D => fast, _ => generic)`: `fast` with `const D: usize =
/// n` when n is in 1..=[`FIXED_MAX`], `generic` otherwise.
///
/// ```
/// fn sum<const D: usize>(x: &[f64]) -> f64 {
///     x[..D].iter().sum()
/// }
/// let x = [1.0, 2.0, 3.0];
/// let s = voi::fixed_dim!(x.len(), D => sum::<D>(&x), _ => x.iter().sum());
/// assert_eq!(s, 6.0);
/// ```
#[macro_export]
macro_rules! fixed_dim {
    ($n:expr, $D:ident => $fast:expr, _ => $generic:expr $(,)?) => {
        match $n {
            1 => {
                const $D: usize = 1;
                $fast
            }
            2 => {
                const $D: usize = 2;
                $fast
            }
            3 => {
                const $D: usize = 3;
                $fast
            }
            4 => {
                const $D: usize = 4;
                $fast
            }
            _ => $generic,
        }
    };
}

/// `fixed_dims!((r, c), (R, C) => fast, _ => generic)`: `fast` with `const
/// R`, `const C` when both r and c are in 1..=[`FIXED_MAX`] (rows and
/// columns of a matrix, or the state and input dimensions of a plant),
/// `generic` otherwise.
#[macro_export]
macro_rules! fixed_dims {
    (($r:expr, $c:expr), ($R:ident, $C:ident) => $fast:expr, _ => $generic:expr $(,)?) => {
        match ($r, $c) {
            (1, 1) => $crate::fixed_dims!(@arm 1, 1, $R, $C, $fast),
            (1, 2) => $crate::fixed_dims!(@arm 1, 2, $R, $C, $fast),
            (1, 3) => $crate::fixed_dims!(@arm 1, 3, $R, $C, $fast),
            (1, 4) => $crate::fixed_dims!(@arm 1, 4, $R, $C, $fast),
            (2, 1) => $crate::fixed_dims!(@arm 2, 1, $R, $C, $fast),
            (2, 2) => $crate::fixed_dims!(@arm 2, 2, $R, $C, $fast),
            (2, 3) => $crate::fixed_dims!(@arm 2, 3, $R, $C, $fast),
            (2, 4) => $crate::fixed_dims!(@arm 2, 4, $R, $C, $fast),
            (3, 1) => $crate::fixed_dims!(@arm 3, 1, $R, $C, $fast),
            (3, 2) => $crate::fixed_dims!(@arm 3, 2, $R, $C, $fast),
            (3, 3) => $crate::fixed_dims!(@arm 3, 3, $R, $C, $fast),
            (3, 4) => $crate::fixed_dims!(@arm 3, 4, $R, $C, $fast),
            (4, 1) => $crate::fixed_dims!(@arm 4, 1, $R, $C, $fast),
            (4, 2) => $crate::fixed_dims!(@arm 4, 2, $R, $C, $fast),
            (4, 3) => $crate::fixed_dims!(@arm 4, 3, $R, $C, $fast),
            (4, 4) => $crate::fixed_dims!(@arm 4, 4, $R, $C, $fast),
            _ => $generic,
        }
    };
    (@arm $r:literal, $c:literal, $R:ident, $C:ident, $fast:expr) => {{
        const $R: usize = $r;
        const $C: usize = $c;
        $fast
    }};
}

#[cfg(test)]
mod tests {
    use super::FIXED_MAX;

    /// The macros and the constant list the same dimensions.
    #[test]
    fn the_macros_cover_exactly_one_to_fixed_max() {
        for n in 0..=FIXED_MAX + 2 {
            let fast = fixed_dim!(n, D => Some(D), _ => None);
            let expected = (1..=FIXED_MAX).contains(&n).then_some(n);
            assert_eq!(fast, expected, "n = {n}");
            for m in 0..=FIXED_MAX + 2 {
                let fast = fixed_dims!((n, m), (R, C) => Some((R, C)), _ => None);
                let both = (1..=FIXED_MAX).contains(&n) && (1..=FIXED_MAX).contains(&m);
                assert_eq!(fast, both.then_some((n, m)), "({n}, {m})");
            }
        }
    }
}
