//! Parallel loops over the nodes of a stage: split over the rayon pool on
//! large grids, one thread on small ones, the same arithmetic either way.

use rayon::prelude::*;

/// Grids of at least this many nodes split each stage's node loops and
/// blur lines over the rayon pool; smaller ones (the default 65² grid,
/// solved many θ at a time) stay on one thread. Every node's arithmetic
/// is the same either way, so results do not depend on the split.
pub const PAR_MIN_NODES: usize = 1 << 14;

/// Light passes over a table (a few operations a node: mirroring, send
/// flags, the no-send support, the crossings of the greedy decision) split
/// over the pool only on grids of at least this many nodes: a parallel
/// region costs the order of 10 µs, such a pass over 2^16 nodes some
/// 30 µs. (On 129² nodes, splitting them made a stage 25 % slower.)
pub const PAR_MIN_LIGHT: usize = 1 << 16;

/// Nodes per parallel work item.
pub(super) const PAR_CHUNK: usize = 2048;

/// `out[idx] = f(idx)` for every node, in parallel on large grids.
pub fn fill_nodes(out: &mut [f64], f: impl Fn(usize) -> f64 + Sync) {
    if out.len() >= PAR_MIN_NODES {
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
    let step = if total >= PAR_MIN_NODES {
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

/// Runs `f(index, chunk)` over consecutive chunks of `len` elements, in
/// parallel when the array is large.
pub(crate) fn for_chunks<T: Send>(data: &mut [T], len: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    if data.len() >= PAR_MIN_NODES && data.len() > len {
        data.par_chunks_mut(len)
            .enumerate()
            .for_each(|(i, c)| f(i, c));
    } else {
        data.chunks_mut(len).enumerate().for_each(|(i, c)| f(i, c));
    }
}
