//! The orthogonal counterpart of a 2D cross (Fig. 23 (b), "orthogonal quads"): each cross
//! (u, v) is replaced by the orthogonal cross closest to it, the one symmetric about the
//! bisector of u and v, keeping the lengths |u| and |v| (so foreshortening stays in the
//! lengths, the convention of the parametrization).
//!
//! With b the unit bisector of u/|u| and v/|v| and sigma = sign det [u v] (which way v turns
//! from u), u' = |u| R(-sigma 45 deg) b and v' = |v| R(+sigma 45 deg) b. The map commutes with
//! the transitions T_p (e.g. T_1 (u, v) = (v, -u) has the bisector b turned by 90 degrees,
//! so its image is T_1 (u', v')): the combed charts and the cut of the field stay valid.
//! A cross whose two vectors are parallel or vanish has no bisector and is kept.

/// Below this |det| of the unit vectors (sin of the angle between u and v) a cross counts
/// as degenerate and is kept as it is.
pub const MIN_SIN_ANGLE: f64 = 1e-9;

/// The orthogonal cross closest to (u, v) (see the module docs).
pub fn orthogonal_cross(u: [f64; 2], v: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let (lu, lv) = (u[0].hypot(u[1]), v[0].hypot(v[1]));
    if !(lu > 0.0 && lv > 0.0) {
        return (u, v);
    }
    let (a, b) = ([u[0] / lu, u[1] / lu], [v[0] / lv, v[1] / lv]);
    let det = a[0] * b[1] - a[1] * b[0];
    if !(det.abs() > MIN_SIN_ANGLE) {
        return (u, v);
    }
    let m = [a[0] + b[0], a[1] + b[1]];
    let lm = m[0].hypot(m[1]);
    let bis = [m[0] / lm, m[1] / lm];
    let sigma = det.signum();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    // R(phi) b for phi = -+sigma 45 deg.
    let turn = |s: f64| [h * (bis[0] - s * bis[1]), h * (s * bis[0] + bis[1])];
    let (nu, nv) = (turn(-sigma), turn(sigma));
    ([lu * nu[0], lu * nu[1]], [lv * nv[0], lv * nv[1]])
}

/// [`orthogonal_cross`] of every node's cross, flat (x, y) per node.
pub fn orthogonal_field(u: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (mut ou, mut ov) = (Vec::with_capacity(u.len()), Vec::with_capacity(v.len()));
    for (a, b) in u.chunks(2).zip(v.chunks(2)) {
        let (x, y) = orthogonal_cross([a[0], a[1]], [b[0], b[1]]);
        ou.extend(x);
        ov.extend(y);
    }
    (ou, ov)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cross::transition::permute;

    fn angle(a: [f64; 2]) -> f64 {
        a[1].atan2(a[0]).to_degrees()
    }

    #[test]
    fn a_sixty_degree_cross_becomes_symmetric_about_its_bisector() {
        let u = [2.0, 0.0];
        let v = [0.5, 3f64.sqrt() / 2.0]; // 60 degrees, length 1
        let (a, b) = orthogonal_cross(u, v);
        assert!((angle(a) - -15.0).abs() < 1e-12 && (angle(b) - 75.0).abs() < 1e-12);
        assert!((a[0].hypot(a[1]) - 2.0).abs() < 1e-12 && (b[0].hypot(b[1]) - 1.0).abs() < 1e-12);
        // Clockwise crosses stay clockwise.
        let (a, b) = orthogonal_cross(v, u);
        assert!((angle(a) - 75.0).abs() < 1e-12 && (angle(b) - -15.0).abs() < 1e-12);
        // An orthogonal cross is its own counterpart; parallel vectors are kept.
        let (a, b) = orthogonal_cross([0.0, 1.0], [-1.0, 0.0]);
        assert!((a[0]).abs() < 1e-15 && (a[1] - 1.0).abs() < 1e-15 && (b[0] + 1.0).abs() < 1e-15);
        assert_eq!(
            orthogonal_cross([1.0, 0.0], [2.0, 0.0]),
            ([1.0, 0.0], [2.0, 0.0])
        );
    }

    #[test]
    fn it_commutes_with_the_transitions() {
        let (u, v) = ([1.3, 0.2], [-0.4, 0.9]);
        for p in 0..4 {
            let (pu, pv) = permute(p, u, v);
            let (x, y) = orthogonal_cross(pu, pv);
            let (ou, ov) = orthogonal_cross(u, v);
            let (qx, qy) = permute(p, ou, ov);
            for k in 0..2 {
                assert!(
                    (x[k] - qx[k]).abs() < 1e-12 && (y[k] - qy[k]).abs() < 1e-12,
                    "p = {p}"
                );
            }
        }
    }
}
