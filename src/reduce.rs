//! Deterministic parallel reductions: work is cut into fixed-size chunks independent of the
//! thread count, each chunk summed in order, then the chunk sums added in order. The same
//! inputs give the same bits with 1 or 2 (or 64) threads.

use rayon::prelude::*;

/// Elements per chunk of a deterministic reduction.
pub const CHUNK: usize = 4096;

/// sum_{k < n} f(k), deterministically.
pub fn sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync,
{
    let n_chunks = n.div_ceil(CHUNK);
    let partial: Vec<f64> = (0..n_chunks)
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    partial.iter().sum()
}

/// Dot product a . b, deterministically.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum())
        .collect();
    partial.iter().sum()
}
