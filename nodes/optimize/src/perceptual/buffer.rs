//! Scratch rows for the passes' tasks: each thread keeps the buffers of its finished tasks for the next ones.

use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

thread_local! {
    /// Buffers of finished tasks, for the next tasks on this thread.
    static SPARE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// The first `len` values of a vector taken from this thread's spares and given back when dropped (no
/// allocation, no zeroing once warm). Its contents are whatever an earlier task left: every user writes it
/// before reading it.
pub(super) struct Buffer {
    values: Vec<f32>,
    len: usize,
}

impl Buffer {
    pub(super) fn new(len: usize) -> Self {
        // The smallest spare long enough, else the longest (it grows).
        let pick = |s: &mut Vec<Vec<f32>>| {
            let fits = (0..s.len()).filter(|&i| s[i].len() >= len).min_by_key(|&i| s[i].len());
            let k = fits.or_else(|| (0..s.len()).max_by_key(|&i| s[i].len()))?;
            Some(s.swap_remove(k))
        };
        let spare = SPARE.try_with(|s| s.try_borrow_mut().ok().and_then(|mut s| pick(&mut s))).ok().flatten();
        let mut values = spare.unwrap_or_default();
        if values.len() < len {
            values.resize(len, 0.0);
        }
        Self { values, len }
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.values);
        let _ = SPARE.try_with(|s| {
            if let Ok(mut s) = s.try_borrow_mut()
                && s.len() < 16
            {
                s.push(v);
            }
        });
    }
}

impl Deref for Buffer {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.values[..self.len]
    }
}

impl DerefMut for Buffer {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.values[..self.len]
    }
}
