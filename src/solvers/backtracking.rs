//! Shortening a step that raised the energy (a backtracking line search, Nocedal & Wright,
//! Sec. 3.5). Levenberg-Marquardt ([`super::gauss_newton`]) and branch Newton
//! ([`super::branch_newton`]) try it before they raise the damping and solve again: an
//! energy evaluation costs a fraction of a fill and a factorization.
//!
//! Along a step dx from x the energy E = r^T W r is e(a) = E(x + a dx), with slope
//! e'(0) = 2 (J^T W r) . dx = -2 p, p = rhs . dx the decrease the linear model predicts
//! (rhs = -J^T W r). Each trial length minimizes the quadratic through e(0), that slope and
//! the last trial e(a_last), a = p a_last^2 / (e(a_last) - e(0) + 2 p a_last), kept within
//! [0.1, 0.5] a_last so that the trials shrink, but not too fast.

/// The next trial length after the trial at `last` (1 for the full step) gave `e_last`,
/// for a step from energy `e0` whose linear model predicted the decrease `predicted`.
pub fn next_trial_length(e0: f64, predicted: f64, last: f64, e_last: f64) -> f64 {
    let k = (e_last - e0 + 2.0 * predicted * last) / (last * last);
    let a = if k > 0.0 { predicted / k } else { 0.5 * last };
    a.clamp(0.1 * last, 0.5 * last)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_trial_minimizes_the_fitted_quadratic_within_its_bounds() {
        // e(a) = 1 - 2 a + 4 a^2 (slope -2: predicted 1), minimum at a = 1/4; e(1) = 3.
        let a = next_trial_length(1.0, 1.0, 1.0, 3.0);
        assert!((a - 0.25).abs() < 1e-15, "{a}");
        // e(a) = 1 - 2 a + 2.2 a^2: the minimum 1 / 2.2 lies inside [0.1, 0.5].
        assert_eq!(next_trial_length(1.0, 1.0, 1.0, 1.2), 1.0 / 2.2);
        // A minimum below 0.1 of the last length is clamped to it, one above 0.5 too.
        assert_eq!(next_trial_length(1.0, 1.0, 1.0, 100.0), 0.1);
        assert_eq!(next_trial_length(1.0, 1.0, 1.0, 0.9), 0.5);
        // No curvature to fit: halve.
        assert_eq!(next_trial_length(1.0, 1.0, 0.5, 0.0), 0.25);
    }
}
