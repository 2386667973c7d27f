//! Robust search for the first root of a smooth function on an interval: the ray caster
//! uses it to find the surface hit nearest the viewer along a view ray.
//!
//! Given bounds `L1 >= sup |f'|` and `L2 >= sup |f''|`, the interval is subdivided near-half
//! first. A piece `[a, b]` is discarded when `|f(a)| + |f(b)| > L1 (b - a)` (then `f` cannot
//! reach zero on it). When `|f'(a)| + |f'(b)| > L2 (b - a)`, `f'` keeps its sign, so `f` is
//! monotonic there: the piece holds a root exactly when its end values differ in sign, and
//! that root is bisected to machine precision. Only pieces near a tangency (where `f` and
//! `f'` both nearly vanish) keep splitting, down to [`MIN_WIDTH`]: a grazing touch narrower
//! than that is ignored, and two roots closer than that may be confused.

/// Pieces shorter than this are decided by the sign of their end values.
pub const MIN_WIDTH: f64 = 1e-10;
/// Bisection stops after this many halvings (well below f64 resolution for any bracket).
const MAX_BISECTIONS: usize = 80;
/// Relative slack on the derivative bounds, against rounding in the tests above.
const BOUND_SLACK: f64 = 1e-9;

/// Smallest `s` in `[s0, s1]` with `f(s) = 0`, where `fd(s) = (f(s), f'(s))`,
/// `lip1 >= sup |f'|` and `lip2 >= sup |f''|` on the interval.
pub fn first_root<F: Fn(f64) -> (f64, f64)>(
    fd: F,
    s0: f64,
    s1: f64,
    lip1: f64,
    lip2: f64,
) -> Option<f64> {
    if s0.is_nan() || s1.is_nan() || s1 < s0 {
        return None;
    }
    let l1 = lip1.max(0.0) * (1.0 + BOUND_SLACK) + f64::MIN_POSITIVE;
    let l2 = lip2.max(0.0) * (1.0 + BOUND_SLACK) + f64::MIN_POSITIVE;
    // Stack of pieces (a, f(a), f'(a), b, f(b), f'(b)); the nearest piece is on top.
    let (f0, d0) = fd(s0);
    let (f1, d1) = fd(s1);
    let mut stack = vec![(s0, f0, d0, s1, f1, d1)];
    while let Some((a, fa, da, b, fb, db)) = stack.pop() {
        if fa == 0.0 {
            return Some(a);
        }
        let w = b - a;
        if fa.abs() + fb.abs() > l1 * w {
            continue; // f cannot reach zero here
        }
        let brackets = fa.signum() != fb.signum();
        let monotonic = da.abs() + db.abs() > l2 * w;
        if monotonic || w <= MIN_WIDTH {
            if brackets {
                return Some(bisect(&fd, a, fa, b));
            }
            continue;
        }
        let m = 0.5 * (a + b);
        let (fm, dm) = fd(m);
        stack.push((m, fm, dm, b, fb, db));
        stack.push((a, fa, da, m, fm, dm));
    }
    None
}

/// Bisection on a bracket `[a, b]` with `f(a) = fa != 0` and a sign change (or zero) at `b`.
fn bisect<F: Fn(f64) -> (f64, f64)>(fd: &F, mut a: f64, mut fa: f64, mut b: f64) -> f64 {
    for _ in 0..MAX_BISECTIONS {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = fd(m).0;
        if fm == 0.0 {
            return m;
        }
        if fm.signum() == fa.signum() {
            a = m;
            fa = fm;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_first_of_several_roots() {
        // sin has roots at k pi; on [1, 10] the first is pi.
        let r = first_root(|s: f64| (s.sin(), s.cos()), 1.0, 10.0, 1.0, 1.0).unwrap();
        assert!((r - std::f64::consts::PI).abs() < 1e-14);
    }

    #[test]
    fn no_root_is_none() {
        assert!(first_root(|s| (s * s + 0.1, 2.0 * s), -1.0, 1.0, 2.0, 2.0).is_none());
    }

    #[test]
    fn a_near_tangency_is_cheap_and_the_root_after_it_is_found() {
        // (s - 1)^2 + 1e-12 touches zero near s = 1 without crossing; the first root is
        // where the function turns negative after s = 3.
        let calls = std::cell::Cell::new(0);
        let f = |s: f64| {
            calls.set(calls.get() + 1);
            if s < 2.0 {
                ((s - 1.0).powi(2) + 1e-12, 2.0 * (s - 1.0))
            } else {
                (1.0 + 1e-12 - (s - 2.0).powi(2), -2.0 * (s - 2.0))
            }
        };
        let r = first_root(f, 0.0, 4.0, 4.0, 2.0).unwrap();
        assert!((r - (3.0 + 5e-13)).abs() < 1e-9, "{r}");
        assert!(calls.get() < 2000, "{} evaluations", calls.get());
    }
}
