//! A growable buffer of network scalars whose first element sits on a cache-line (64-byte)
//! boundary.
//!
//! The kernels load B (the weights, and the backward pass's dZ and W copies) 32 bytes at a
//! time. A `Vec<f32>` from the system allocator starts 16 bytes past a line for a large block
//! (glibc's mmap'd chunks), so every other such load straddled two lines. The Panda
//! generator's one-row forward went from 7.3 to 5.9 µs median with its buffers aligned (same
//! bits); a standalone copy of the one-row loop on weights of its shape, 6.15 µs against
//! 4.53 µs (median of 40 interleaved rounds, this 2-core Xeon). Every layer of a network whose
//! widths are multiples of 16 then starts on a line too.
//!
//! Safe code only: the buffer over-allocates one line and keeps the offset of its first
//! aligned element (recomputed whenever the storage moves).

use std::ops::{Deref, DerefMut};

const LINE: usize = 64;

pub(crate) struct Aligned<T> {
    buf: Vec<T>,
    off: usize,
    len: usize,
}

impl<T: Clone> Aligned<T> {
    /// `v`, then `extra` copies of `fill`, starting on a line.
    fn build(v: &[T], extra: usize, fill: T) -> Self {
        let len = v.len() + extra;
        // One line of slack (a `T` is at least 4 bytes and divides the line, so the gap to
        // the next line is a whole number of elements); the storage never reallocates below.
        let size = std::mem::size_of::<T>().max(1);
        let mut buf = Vec::with_capacity(len + LINE / size);
        let off = (LINE - buf.as_ptr() as usize % LINE) % LINE / size;
        buf.resize(off, fill.clone());
        buf.extend_from_slice(v);
        buf.resize(off + len, fill);
        debug_assert!((buf[off..].as_ptr() as usize).is_multiple_of(LINE));
        Aligned { buf, off, len }
    }
}

impl<T: Clone + Default> Aligned<T> {
    /// `len` zeros (`T::default()`).
    pub(crate) fn zeros(len: usize) -> Self {
        Self::build(&[], len, T::default())
    }

    /// Lengthens the buffer to at least `len` elements, new ones `T::default()` (zero); the
    /// values kept.
    pub(crate) fn grow(&mut self, len: usize) {
        if len > self.len {
            *self = Self::build(self, len - self.len, T::default());
        }
    }
}

impl<T> Deref for Aligned<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.buf[self.off..self.off + self.len]
    }
}

impl<T> DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.off..self.off + self.len]
    }
}

impl<T: Clone> Clone for Aligned<T> {
    /// A new allocation, aligned afresh (a copy of the Vec would keep the old offset).
    fn clone(&self) -> Self {
        match self.first() {
            Some(f) => Self::build(self, 0, f.clone()),
            None => Self::default(),
        }
    }
}

impl<T> Default for Aligned<T> {
    fn default() -> Self {
        Aligned { buf: Vec::new(), off: 0, len: 0 }
    }
}

impl<T: PartialEq> PartialEq for Aligned<T> {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl<T: std::fmt::Debug> std::fmt::Debug for Aligned<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_on_a_line_and_keeps_values_when_grown_or_cloned() {
        let mut a = Aligned::<f32>::zeros(3);
        a.copy_from_slice(&[1.0, 2.0, 3.0]);
        assert!((a.as_ptr() as usize).is_multiple_of(LINE));
        assert_eq!(&a[..], &[1.0, 2.0, 3.0]);
        a.grow(100_000); // a large block: the allocator's mmap path
        assert!((a.as_ptr() as usize).is_multiple_of(LINE));
        assert_eq!(a.len(), 100_000);
        assert_eq!(&a[..4], &[1.0, 2.0, 3.0, 0.0]);
        assert!(a[3..].iter().all(|&x| x == 0.0));
        a.grow(10); // never shrinks
        assert_eq!(a.len(), 100_000);
        let b = a.clone();
        assert!((b.as_ptr() as usize).is_multiple_of(LINE));
        assert_eq!(a, b);
        let c = Aligned::<f64>::zeros(7);
        assert!((c.as_ptr() as usize).is_multiple_of(LINE));
        assert_eq!(c.len(), 7);
        assert!(Aligned::<f64>::default().is_empty());
    }
}
