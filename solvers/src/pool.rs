//! Table storage that is reused across solves instead of being handed
//! back to the system allocator after every solve.
//!
//! A solve needs one block for its value tables (sized by the `tables`
//! term of [`crate::dp::memory_needed`], allocated once, not stage by
//! stage) and a few node-sized work arrays. They come from the caller's
//! [`Workspace`] ([`crate::SolveParams::workspace`]): when a [`Buffer`] is
//! dropped its storage returns to the workspace it came from, and the next
//! request of at most its size takes it back. A sweep over θ, grids or
//! cells that shares one workspace (every clone of one `SolveOptions`
//! does) then allocates (and page-faults) its tables once, not once per
//! solve. A workspace keeps at most its `max_bytes` ([`MAX_POOLED`] by
//! default); [`Workspace::release`] empties it, and dropping the last
//! handle frees it. Nothing is process-global.
//!
//! This replaces the process-wide allocator tuning (`mallopt`) that the
//! binaries used to call: it changes no number, only where the memory comes
//! from.

use crate::SolverError;
use std::ops::{Deref, DerefMut};
use std::sync::{Arc, Mutex};

/// The most bytes a default [`Workspace`] keeps for reuse (larger blocks
/// are freed).
pub const MAX_POOLED: usize = 1 << 30;

/// Storage the caller owns and lends to its solves: the blocks their
/// [`Buffer`]s return on drop, at most `max_bytes` of them. Clones share
/// the storage (a handle); the default is an empty workspace of
/// [`MAX_POOLED`] bytes.
#[derive(Clone)]
pub struct Workspace(Arc<Pool>);

struct Pool {
    blocks: Mutex<Vec<Vec<f64>>>,
    max_bytes: usize,
}

impl Default for Workspace {
    fn default() -> Workspace {
        Workspace::new(MAX_POOLED)
    }
}

impl std::fmt::Debug for Workspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workspace")
            .field("max_bytes", &self.0.max_bytes)
            .field("pooled_bytes", &self.pooled_bytes())
            .finish()
    }
}

impl Workspace {
    /// An empty workspace that keeps at most `max_bytes` for reuse.
    pub fn new(max_bytes: usize) -> Workspace {
        Workspace(Arc::new(Pool {
            blocks: Mutex::new(Vec::new()),
            max_bytes,
        }))
    }
    /// `len` zeros, in pooled storage when a large enough block is free
    /// (the smallest such), else freshly allocated.
    pub fn zeros(&self, len: usize) -> Buffer {
        let data = match self.take(len) {
            Some(mut v) => {
                v.clear();
                v.resize(len, 0.0);
                v
            }
            None => vec![0.0; len],
        };
        self.buffer(data)
    }
    /// [`Workspace::reused`], or [`SolverError::OutOfMemory`] (for `what`)
    /// when the allocator refuses a fresh block, instead of aborting: for
    /// the large tables of a solve.
    pub fn try_reused(&self, len: usize, what: &'static str) -> Result<Buffer, SolverError> {
        let data = match self.take(len) {
            Some(v) => fit(v, len),
            None => try_zeroed(len).ok_or_else(|| SolverError::out_of_memory(len, 8, what))?,
        };
        Ok(self.buffer(data))
    }
    /// `len` values for an array that is written before it is read: a
    /// pooled block keeps its old contents (only a part beyond its old
    /// length is zeroed), so taking it back costs no pass over memory; a
    /// fresh block is zeros.
    pub fn reused(&self, len: usize) -> Buffer {
        let data = match self.take(len) {
            Some(v) => fit(v, len),
            None => vec![0.0; len],
        };
        self.buffer(data)
    }
    /// Frees every block the workspace holds (for a long-lived caller that
    /// is done solving for now).
    pub fn release(&self) {
        self.lock().clear();
    }
    /// Bytes the workspace holds for reuse now.
    pub fn pooled_bytes(&self) -> usize {
        self.lock().iter().map(|v| v.capacity() * 8).sum()
    }
    fn buffer(&self, data: Vec<f64>) -> Buffer {
        Buffer {
            data,
            home: Some(self.clone()),
        }
    }
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Vec<f64>>> {
        self.0.blocks.lock().unwrap_or_else(|e| e.into_inner())
    }
    /// The smallest pooled block of capacity at least `len`, taken out.
    fn take(&self, len: usize) -> Option<Vec<f64>> {
        let mut pool = self.lock();
        let best = pool
            .iter()
            .enumerate()
            .filter(|(_, v)| v.capacity() >= len)
            .min_by_key(|(_, v)| v.capacity())
            .map(|(i, _)| i);
        best.map(|i| pool.swap_remove(i))
    }
    /// Takes `v` back, freeing the smallest blocks first when over the
    /// limit (the large ones are the expensive ones to fault in again).
    fn give(&self, v: Vec<f64>) {
        let max = self.0.max_bytes;
        let bytes = v.capacity() * std::mem::size_of::<f64>();
        if bytes == 0 || bytes > max {
            return;
        }
        let mut pool = self.lock();
        pool.push(v);
        let mut held: usize = pool.iter().map(|v| v.capacity() * 8).sum();
        while held > max {
            let i = (0..pool.len())
                .min_by_key(|&i| pool[i].capacity())
                .expect("non-empty");
            held -= pool.swap_remove(i).capacity() * 8;
        }
    }
}

/// An array of f64 whose storage returns to its [`Workspace`] on drop.
#[derive(Debug, Default)]
pub struct Buffer {
    data: Vec<f64>,
    home: Option<Workspace>,
}

/// `len` zeros from the allocator (zeroed pages, as `vec![0.0; len]`), or
/// `None` when it refuses.
pub fn try_zeroed(len: usize) -> Option<Vec<f64>> {
    if len == 0 {
        return Some(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f64>(len).ok()?;
    // SAFETY: the layout has non-zero size; a non-null block of it is
    // `len` zero-initialised f64 (all-zero bits are 0.0) allocated by the
    // global allocator with f64's alignment, which is what
    // `Vec::from_raw_parts` requires for length and capacity `len`.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout) as *mut f64;
        if ptr.is_null() {
            return None;
        }
        Some(Vec::from_raw_parts(ptr, len, len))
    }
}

/// `v` at length `len`: its first values kept, any new ones zero.
fn fit(mut v: Vec<f64>, len: usize) -> Vec<f64> {
    if v.len() >= len {
        v.truncate(len);
    } else {
        v.resize(len, 0.0);
    }
    v
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if let Some(home) = self.home.take() {
            home.give(std::mem::take(&mut self.data));
        }
    }
}

impl Clone for Buffer {
    /// A copy in storage of the same workspace.
    fn clone(&self) -> Buffer {
        let mut b = match &self.home {
            Some(home) => home.zeros(self.data.len()),
            None => Buffer {
                data: vec![0.0; self.data.len()],
                home: None,
            },
        };
        b.data.copy_from_slice(&self.data);
        b
    }
}

impl Deref for Buffer {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.data
    }
}

impl DerefMut for Buffer {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.data
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reused_storage_is_zeroed_and_sized() {
        let ws = Workspace::default();
        let mut a = ws.zeros(1000);
        a.iter_mut().for_each(|x| *x = 7.0);
        drop(a);
        assert_eq!(ws.pooled_bytes(), 8000);
        let b = ws.zeros(600);
        assert_eq!(b.len(), 600);
        assert!(b.iter().all(|&x| x == 0.0));
        assert_eq!(ws.pooled_bytes(), 0, "the block was taken back");
        let c = ws.zeros(2000);
        assert!(c.iter().all(|&x| x == 0.0) && c.len() == 2000);
        drop((b, c));
        assert_eq!(ws.pooled_bytes(), 8000 + 16000);
        ws.release();
        assert_eq!(ws.pooled_bytes(), 0);
    }

    #[test]
    fn a_workspace_keeps_at_most_its_limit_and_workspaces_are_apart() {
        let (small, other) = (Workspace::new(10_000), Workspace::default());
        drop(small.zeros(1000));
        drop(small.zeros(1100));
        // 8000 + 8800 bytes is over the limit: the smaller block is freed.
        assert_eq!(small.pooled_bytes(), 8800);
        drop(small.zeros(2000));
        assert_eq!(
            small.pooled_bytes(),
            8800,
            "a block above the limit is not kept"
        );
        assert_eq!(other.pooled_bytes(), 0);
    }

    #[test]
    fn a_reused_block_keeps_its_values_and_zeroes_the_rest() {
        let v = vec![7.0; 10];
        assert_eq!(fit(v.clone(), 4), vec![7.0; 4]);
        let w = fit(v, 15);
        assert_eq!(w.len(), 15);
        assert!(w[..10].iter().all(|&x| x == 7.0) && w[10..].iter().all(|&x| x == 0.0));
        let ws = Workspace::default();
        drop(ws.zeros(300));
        for len in [0, 100, 5000] {
            assert_eq!(ws.reused(len).len(), len);
        }
    }
}
