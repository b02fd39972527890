//! Table storage that is reused across solves instead of being handed
//! back to the system allocator after every solve.
//!
//! A solve needs one block for its value tables (sized by the `tables`
//! term of [`crate::dp::memory_needed`], allocated once, not stage by
//! stage) and a few node-sized work arrays. When a [`Buffer`] is dropped
//! its storage returns to a small pool of this crate, and the next request
//! of at most its size takes it back: a sweep over θ, grids or cells then
//! allocates (and page-faults) its tables once, not once per solve. The
//! pool keeps at most [`MAX_POOLED`] bytes; [`release`] empties it.
//!
//! This replaces the process-wide allocator tuning (`mallopt`) that the
//! binaries used to call: it changes no number, only where the memory comes
//! from.

use crate::SolverError;
use std::ops::{Deref, DerefMut};
use std::sync::Mutex;

/// The most bytes the pool keeps for reuse (larger blocks are freed).
pub const MAX_POOLED: usize = 1 << 30;

static POOL: Mutex<Vec<Vec<f64>>> = Mutex::new(Vec::new());

/// A zero-filled array of f64 whose storage returns to the pool on drop.
#[derive(Debug, Default)]
pub struct Buffer {
    data: Vec<f64>,
}

impl Buffer {
    /// `len` zeros, in pooled storage when a large enough block is free
    /// (the smallest such), else freshly allocated.
    pub fn zeros(len: usize) -> Buffer {
        let data = match take_pooled(len) {
            Some(mut v) => {
                v.clear();
                v.resize(len, 0.0);
                v
            }
            None => vec![0.0; len],
        };
        Buffer { data }
    }
    /// [`Buffer::reused`], or [`SolverError::OutOfMemory`] (for `what`)
    /// when the allocator refuses a fresh block, instead of aborting: for
    /// the large tables of a solve.
    pub fn try_reused(len: usize, what: &'static str) -> Result<Buffer, SolverError> {
        let data = match take_pooled(len) {
            Some(v) => fit(v, len),
            None => try_zeroed(len).ok_or_else(|| SolverError::out_of_memory(len, 8, what))?,
        };
        Ok(Buffer { data })
    }
    /// `len` values for an array that is written before it is read: a
    /// pooled block keeps its old contents (only a part beyond its old
    /// length is zeroed), so taking it back costs no pass over memory; a
    /// fresh block is zeros.
    pub fn reused(len: usize) -> Buffer {
        let data = match take_pooled(len) {
            Some(v) => fit(v, len),
            None => vec![0.0; len],
        };
        Buffer { data }
    }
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

/// The smallest pooled block of capacity at least `len`, taken out of the
/// pool.
fn take_pooled(len: usize) -> Option<Vec<f64>> {
    let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
    let best = pool
        .iter()
        .enumerate()
        .filter(|(_, v)| v.capacity() >= len)
        .min_by_key(|(_, v)| v.capacity())
        .map(|(i, _)| i);
    best.map(|i| pool.swap_remove(i))
}

impl Drop for Buffer {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.data);
        let bytes = v.capacity() * std::mem::size_of::<f64>();
        if bytes == 0 || bytes > MAX_POOLED {
            return;
        }
        let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
        pool.push(v);
        // Over the limit: free the smallest blocks first (the large ones
        // are the expensive ones to fault in again).
        let mut held: usize = pool.iter().map(|v| v.capacity() * 8).sum();
        while held > MAX_POOLED {
            let i = (0..pool.len())
                .min_by_key(|&i| pool[i].capacity())
                .expect("non-empty");
            held -= pool.swap_remove(i).capacity() * 8;
        }
    }
}

impl Clone for Buffer {
    fn clone(&self) -> Buffer {
        let mut b = Buffer::zeros(self.data.len());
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

/// Frees every block the pool holds (for a long-lived process that is done
/// solving).
pub fn release() {
    POOL.lock().unwrap_or_else(|e| e.into_inner()).clear();
}

/// Bytes the pool holds now.
pub fn pooled_bytes() -> usize {
    let pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
    pool.iter().map(|v| v.capacity() * 8).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reused_storage_is_zeroed_and_sized() {
        let mut a = Buffer::zeros(1000);
        a.iter_mut().for_each(|x| *x = 7.0);
        drop(a);
        let b = Buffer::zeros(600);
        assert_eq!(b.len(), 600);
        assert!(b.iter().all(|&x| x == 0.0));
        let c = Buffer::zeros(2000);
        assert!(c.iter().all(|&x| x == 0.0) && c.len() == 2000);
    }

    #[test]
    fn a_reused_block_keeps_its_values_and_zeroes_the_rest() {
        let v = vec![7.0; 10];
        assert_eq!(fit(v.clone(), 4), vec![7.0; 4]);
        let w = fit(v, 15);
        assert_eq!(w.len(), 15);
        assert!(w[..10].iter().all(|&x| x == 7.0) && w[10..].iter().all(|&x| x == 0.0));
        // Whatever the pool holds (the tests share it): the length asked.
        for len in [0, 100, 5000] {
            assert_eq!(Buffer::reused(len).len(), len);
        }
    }
}
