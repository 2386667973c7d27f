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
    sum_with(n, || (), |_, k| f(k))
}

/// [`sum`] with a scratch value made once per chunk (by `init`) instead of once per
/// term: the same chunks and order, so the same bits.
pub fn sum_with<S, I, F>(n: usize, init: I, f: F) -> f64
where
    I: Fn() -> S + Sync,
    F: Fn(&mut S, usize) -> f64 + Sync,
{
    let n_chunks = n.div_ceil(CHUNK);
    let partial: Vec<f64> = (0..n_chunks)
        .into_par_iter()
        .map(|c| {
            let mut scratch = init();
            (c * CHUNK..((c + 1) * CHUNK).min(n))
                .map(|k| f(&mut scratch, k))
                .sum()
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    /// [`sum`] (the scratch variant without scratch) gives the bits of the chunked serial
    /// sum whatever the thread count, and each chunk of [`sum_with`] starts from a fresh
    /// scratch.
    #[test]
    fn sum_with_gives_the_bits_of_sum() {
        let n = 3 * CHUNK + 17;
        let term = |k: usize| ((k as f64) * 0.37).sin() / (1.0 + k as f64);
        let plain = sum(n, term);
        let with = sum_with(
            n,
            || 0usize,
            |calls: &mut usize, k| {
                *calls += 1;
                assert!(*calls <= CHUNK, "scratch shared across chunks");
                term(k)
            },
        );
        assert_eq!(plain.to_bits(), with.to_bits());
        let serial: f64 = (0..n.div_ceil(CHUNK))
            .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(term).sum::<f64>())
            .sum();
        assert_eq!(plain.to_bits(), serial.to_bits());
        assert_ne!(plain, 0.0);
    }
}
