//! Parallel loops over the nodes of a stage, as the caller's [`Par`] says:
//! split over the rayon pool, or on the calling thread, the same
//! arithmetic either way.

use rayon::prelude::*;

/// The default [`Par::rayon`]'s `min_nodes`: grids of at least this many
/// nodes split each stage's node loops and blur lines over the rayon pool;
/// smaller ones (the default 65² grid, solved many θ at a time) stay on one
/// thread. Every node's arithmetic is the same either way, so results do
/// not depend on the split.
pub const PAR_MIN_NODES: usize = 1 << 14;

/// The default [`Par::rayon`]'s `min_light`: light passes over a table (a
/// few operations a node: mirroring, send flags, the no-send support, the
/// crossings of the greedy decision) split over the pool only on grids of
/// at least this many nodes: a parallel region costs the order of 10 µs,
/// such a pass over 2^16 nodes some 30 µs. (On 129² nodes, splitting them
/// made a stage 25 % slower.)
pub const PAR_MIN_LIGHT: usize = 1 << 16;

/// How a solve's loops over nodes run, in the manner of faer's `Par`: the
/// caller says it ([`crate::SolveParams::par`]) and every loop obeys.
/// Results are the same to the bit whichever it is (each node's arithmetic
/// does not depend on the split); only the time differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Par {
    /// Every loop on the calling thread (e.g. when the caller runs many
    /// solves side by side, as `dp_solve` does its θ).
    Seq,
    /// Loops over at least `min_nodes` nodes, and light passes over at
    /// least `min_light`, split over the current rayon pool; shorter ones
    /// on the calling thread, where a parallel region would cost more than
    /// it saves.
    Rayon { min_nodes: usize, min_light: usize },
}

impl Default for Par {
    /// [`Par::rayon`].
    fn default() -> Par {
        Par::rayon()
    }
}

impl Par {
    /// The rayon pool for the loops long enough to gain from it
    /// ([`PAR_MIN_NODES`], [`PAR_MIN_LIGHT`]).
    pub const fn rayon() -> Par {
        Par::Rayon {
            min_nodes: PAR_MIN_NODES,
            min_light: PAR_MIN_LIGHT,
        }
    }
    /// Every loop split over the rayon pool however short: the parallel
    /// paths on any grid (what the tests compare with [`Par::Seq`]).
    pub const fn always() -> Par {
        Par::Rayon {
            min_nodes: 0,
            min_light: 0,
        }
    }
    /// A loop over `len` nodes is split.
    pub fn nodes(self, len: usize) -> bool {
        match self {
            Par::Seq => false,
            Par::Rayon { min_nodes, .. } => len >= min_nodes,
        }
    }
    /// A loop over `count` items of many nodes each (sub-lines, columns)
    /// is split: from `min` items on, or however few under
    /// [`Par::always`].
    pub fn items(self, count: usize, min: usize) -> bool {
        match self {
            Par::Seq => false,
            Par::Rayon { min_nodes, .. } => count >= min.min(min_nodes),
        }
    }
    /// A light pass over `len` nodes is split.
    pub fn light(self, len: usize) -> bool {
        match self {
            Par::Seq => false,
            Par::Rayon { min_light, .. } => len >= min_light,
        }
    }
}

/// Nodes per parallel work item.
pub(super) const PAR_CHUNK: usize = 2048;

/// `out[idx] = f(idx)` for every node, split as `par` says.
pub fn fill_nodes(par: Par, out: &mut [f64], f: impl Fn(usize) -> f64 + Sync) {
    if par.nodes(out.len()) {
        out.par_chunks_mut(PAR_CHUNK)
            .enumerate()
            .for_each(|(c, ch)| {
                for (i, o) in ch.iter_mut().enumerate() {
                    *o = f(c * PAR_CHUNK + i);
                }
            });
    } else {
        for (i, o) in out.iter_mut().enumerate() {
            *o = f(i);
        }
    }
}

/// `outs[f][idx] = f(idx)[f]` for every node and each of F tables.
pub fn fill_nodes_many<const F: usize>(
    par: Par,
    outs: [&mut [f64]; F],
    f: impl Fn(usize) -> [f64; F] + Sync,
) {
    let total = outs[0].len();
    let run = |start: usize, chunk: &mut [&mut [f64]; F]| {
        for i in 0..chunk[0].len() {
            let v = f(start + i);
            for (o, x) in chunk.iter_mut().zip(v) {
                o[i] = x;
            }
        }
    };
    let mut chunks: Vec<(usize, [&mut [f64]; F])> = Vec::new();
    let mut rest = outs;
    let mut start = 0;
    let step = if par.nodes(total) {
        PAR_CHUNK
    } else {
        total.max(1)
    };
    while start < total {
        let len = step.min(total - start);
        let mut head: [&mut [f64]; F] = std::array::from_fn(|_| &mut [][..]);
        let mut tail: [&mut [f64]; F] = std::array::from_fn(|_| &mut [][..]);
        for (j, r) in rest.into_iter().enumerate() {
            let (h, t) = r.split_at_mut(len);
            head[j] = h;
            tail[j] = t;
        }
        chunks.push((start, head));
        rest = tail;
        start += len;
    }
    if chunks.len() > 1 {
        chunks.par_iter_mut().for_each(|(s, c)| run(*s, c));
    } else {
        chunks.iter_mut().for_each(|(s, c)| run(*s, c));
    }
}

/// Runs `f(index, chunk)` over consecutive chunks of `len` elements,
/// split as `par` says (and when there is more than one chunk).
pub(crate) fn for_chunks<T: Send>(
    par: Par,
    data: &mut [T],
    len: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    if par.nodes(data.len()) && data.len() > len {
        data.par_chunks_mut(len)
            .enumerate()
            .for_each(|(i, c)| f(i, c));
    } else {
        data.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
    }
}
