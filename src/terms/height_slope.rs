//! The normal-integration energy of the height fields of Fig. 22 (after Nehab et al. 2005):
//! E_z = sum over graph edges (i, j) of (z_j - z_i - g_ij)^2, the 4-neighbour least-squares
//! discretization of int |grad z - g|^2 dA, where g = (-n_x / n_z, -n_y / n_z) is the
//! gradient of the depth z(x, y) that the normals imply and g_ij its value along the edge
//! (see [`edge_slopes`]). Affine in z.

use crate::domain::{EdgeDir, PixelGraph};
use crate::error::{Error, Result};
use crate::term::Scalar;
use crate::term::{HandJacobian, Residual};
use crate::term_kind::{SimpleKind, WeightScale};
use crate::variables::Block;

/// Smallest n_z used for a slope: |grad z| <= sqrt(1 - n_z^2) / n_z < 1 / MIN_NORMAL_Z.
pub const MIN_NORMAL_Z: f64 = 0.05;

/// The depth gradient a unit normal implies, with n_z clamped to [`MIN_NORMAL_Z`].
/// Returns the gradient and whether it was clamped; `None` for a non-finite or zero normal.
pub fn normal_slope(n: [f64; 3]) -> Option<([f64; 2], bool)> {
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(len.is_finite() && len > 1e-12) {
        return None;
    }
    let n = n.map(|c| c / len);
    let clamped = n[2] < MIN_NORMAL_Z;
    let nz = n[2].max(MIN_NORMAL_Z);
    // Keep the clamped normal on the unit sphere: shrink its image-plane part so that
    // |(n_x, n_y)| = sqrt(1 - nz^2); the slope direction is kept.
    let (mut nx, mut ny) = (n[0], n[1]);
    if clamped {
        let planar = (nx * nx + ny * ny).sqrt().max(1e-300);
        let k = (1.0 - nz * nz).sqrt() / planar;
        nx *= k;
        ny *= k;
    }
    Some(([-nx / nz, -ny / nz], clamped))
}

/// g_ij per graph edge: the mean of the two nodes' implied gradients dotted with the edge's
/// lattice step (a1 for `Right`, a2 for `Up`): the trapezoid rule for int_i^j grad z . dl.
/// Also returns the number of clamped nodes. Errors on a node without a usable normal.
pub fn edge_slopes(graph: &PixelGraph, normals: &[[f64; 3]]) -> Result<(Vec<f64>, usize)> {
    if normals.len() != graph.n_nodes() {
        return Err(Error::input(format!(
            "height field: {} normals for {} nodes",
            normals.len(),
            graph.n_nodes()
        )));
    }
    let mut grads = Vec::with_capacity(normals.len());
    let mut clamped = 0;
    for (k, &n) in normals.iter().enumerate() {
        let (g, c) = normal_slope(n).ok_or_else(|| {
            let [col, row] = graph.pixel(k as u32);
            Error::input(format!(
                "height field: the normal at pixel [{col}, {row}] is not finite or zero"
            ))
        })?;
        clamped += c as usize;
        grads.push(g);
    }
    let slopes = graph
        .edges()
        .iter()
        .enumerate()
        .map(|(e, &[i, j])| {
            let d = match graph.edge_dir(e as u32) {
                EdgeDir::Right => graph.lattice.a1,
                EdgeDir::Up => graph.lattice.a2,
            };
            let (gi, gj) = (grads[i as usize], grads[j as usize]);
            0.5 * ((gi[0] + gj[0]) * d[0] + (gi[1] + gj[1]) * d[1])
        })
        .collect();
    Ok((slopes, clamped))
}

/// One element per edge [i, j] (j the right or upper neighbour of i), residual
/// z_j - z_i - g_ij.
#[derive(Debug, Clone)]
pub struct HeightSlope {
    block: Block,
    edges: Vec<[u32; 2]>,
    slopes: Vec<f64>,
    /// Per-edge factor on the residual (empty: 1 for every edge).
    confidence: Vec<f64>,
}

impl HeightSlope {
    /// `edges` and `slopes` have one entry per element; `block` has one component.
    pub fn new(block: Block, edges: Vec<[u32; 2]>, slopes: Vec<f64>) -> Self {
        debug_assert_eq!(edges.len(), slopes.len());
        debug_assert_eq!(block.dim, 1);
        HeightSlope {
            block,
            edges,
            slopes,
            confidence: Vec::new(),
        }
    }

    /// Multiplies each element's residual by `confidence[e]` (one entry per element).
    pub fn with_confidence(mut self, confidence: Vec<f64>) -> Self {
        debug_assert_eq!(confidence.len(), self.edges.len());
        self.confidence = confidence;
        self
    }

    fn factor(&self, e: usize) -> f64 {
        self.confidence.get(e).copied().unwrap_or(1.0)
    }
}

/// The confidence of each edge's slope: the mean n_z^2 of its two normals (n_z clamped at
/// [`MIN_NORMAL_Z`]). The slope g = -n_xy / n_z moves by about |dn| / n_z^2 under a normal
/// error dn, so n_z^2 is the inverse of its standard deviation: the weighted least squares
/// trusts the slopes of frontal normals and lets grazing ones follow their neighbours.
pub fn slope_confidence(graph: &PixelGraph, normals: &[[f64; 3]]) -> Vec<f64> {
    let nz = |n: [f64; 3]| {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if len.is_finite() && len > 1e-12 {
            (n[2] / len).max(MIN_NORMAL_Z)
        } else {
            MIN_NORMAL_Z
        }
    };
    graph
        .edges()
        .iter()
        .map(|&[i, j]| {
            let m = 0.5 * (nz(normals[i as usize]) + nz(normals[j as usize]));
            m * m
        })
        .collect()
}

impl Residual for HeightSlope {
    fn name(&self) -> &str {
        "height_slope"
    }
    fn n_elements(&self) -> usize {
        self.edges.len()
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        let [i, j] = self.edges[e];
        out[0] = self.block.index(i, 0);
        out[1] = self.block.index(j, 0);
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        r[0] = (x[1] - x[0] - self.slopes[e]) * self.factor(e);
    }
    fn is_linear(&self) -> bool {
        true
    }
}

impl HandJacobian for HeightSlope {
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        let c = self.factor(e);
        r[0] = (x[1] - x[0] - self.slopes[e]) * c;
        jac[0] = -c;
        jac[1] = c;
    }
}

/// The spec's `height_slope`: E_z of the height field of Fig. 22, slopes from the normals.
pub const KIND: SimpleKind = SimpleKind {
    kind: "height_slope",
    equation: "Fig. 22 (E_z, after Nehab et al. 2005)",
    doc: "(z_j - z_i - g_ij)^2 per edge, g_ij the depth slope the normals imply (n_z clamped at 0.05)",
    stages: &["height", "integrate"],
    variables: &["depth"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        let (slopes, _) = edge_slopes(ctx.graph, ctx.normals)?;
        Ok(Box::new(HeightSlope::new(
            ctx.block("depth")?,
            ctx.graph.edges().to_vec(),
            slopes,
        )))
    },
};

/// The spec's `confident_slope`: E_z with each edge's residual times its slope's
/// confidence ([`slope_confidence`], the mean n_z^2): the integrable surface closest to the
/// normals where they are reliable (the `integrate` stage).
pub const CONFIDENT_KIND: SimpleKind = SimpleKind {
    kind: "confident_slope",
    equation: "Fig. 22 (E_z) weighted by the slope's confidence",
    doc: "(n_z^2 (z_j - z_i - g_ij))^2 per edge, n_z^2 the mean of the edge's two normals (clamped at 0.05): inverse-variance weights, since a normal error dn moves the slope by about dn / n_z^2",
    stages: &["height", "integrate"],
    variables: &["depth"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        let (slopes, _) = edge_slopes(ctx.graph, ctx.normals)?;
        Ok(Box::new(
            HeightSlope::new(ctx.block("depth")?, ctx.graph.edges().to_vec(), slopes)
                .with_confidence(slope_confidence(ctx.graph, ctx.normals)),
        ))
    },
};
