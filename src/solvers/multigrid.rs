//! Geometric multigrid on the pixel graph's [`Hierarchy`] as a CG preconditioner for the
//! coupled systems of the bend2d stage, (u, v), of the bend3d stage, (u_z, v_z), and of
//! the cross_field stage, (alpha, beta) (issue 12, `linear = "multigrid"`).
//!
//! **Unknowns.** B per node, the two vectors' components in the node's own chart:
//! B = 4, (u_x, u_y, v_x, v_y), for bend2d; B = 2, (u_z, v_z), for bend3d (a transition
//! acts on the z parts as on whole vectors); or B = 2, the changes of the angles
//! (alpha, beta) of Eq. 5 in the cross_field stage's final solves, on which a transition q
//! acts by keeping alpha and negating beta on odd q ([`TransitionAction::Angles`]).
//! Level 0 uses the caller's numbering of the unknowns
//! ([`MultigridGeometry::node_unknowns`]); every coarse level numbers them node-major,
//! B k + c.
//!
//! **Prolongation.** P_l is the matrix of
//! [`Aggregation::prolongate`](crate::domain::hierarchy::Aggregation::prolongate): the
//! block of fine node k and coarse node c is the sum over k's stencil entries on c of
//! w T_q, T_q the BxB signed permutation of
//! [`crate::cross::transition::permute`] acting on whole vectors (u, v) (for the angles:
//! the sign of beta). Fine nodes with no stencil have a zero row (the coarse correction
//! leaves them to the smoother).
//! [`Transfer::matrix`] writes P out; tests compare it with the hierarchy's map.
//!
//! **Coarse operators.** Galerkin, A_{l+1} = P^T A_l P, computed row by row of the coarse
//! level in parallel: each coarse row I sums w_i w_j T_{q_i}^T A_ij T_{q_j} over the fine
//! nodes i that I prolongates to and their neighbours j, first over i per column j
//! (T_j = sum_i w_i T_{q_i}^T A_ij), then T_j T_{q_j} once per j and coarse neighbour J;
//! signed permutations make each block product 16 multiply-adds. The cell-centred
//! bilinear stencil widens the 3x3-block fine stencil to 5x5 blocks on level 1 and 7x7
//! below.
//!
//! **Storage.** The coarse levels are node-major BxB blocks stored as f32 (arithmetic in
//! f64): the cycle is memory-bound, and CG multiplies with the system's own matrix, so
//! only the preconditioner is perturbed (relatively ~1e-7). Level 0 of a system assembled
//! in node blocks ([`crate::sparse::BlockPattern`], the bend2d stage) is read in place with
//! no copy, in the precision the assembler stored it ([`crate::sparse::Values`]: f32 by
//! default in bend2d, `matrix_precision`; [`MultigridParams::level0_copy`] copies it to
//! f32 blocks instead); a scalar [`Pattern`] system is copied into f32 blocks.
//!
//! **Smoother.** Block Gauss-Seidel over the BxB node blocks (forward sweeps before the
//! coarse correction, backward after; the first forward sweep skips the blocks right of
//! the diagonal, which multiply zeros). The default runs it in bands of nodes swept in
//! parallel (hybrid Gauss-Seidel: Jacobi across the cuts, bands fixed by the level's size,
//! so the bits do not depend on the threads); a plain sequential sweep, a multicolour
//! variant whose colours are updated in parallel, and damped block Jacobi are options. The
//! inverse diagonal blocks are computed at each setup. **Coarsest level**: sparse
//! Cholesky ([`SparseCholesky`], AMD), symbolic phase once. **Cycle**: a V(nu, nu) cycle
//! from x = 0; it is a symmetric positive definite operator, so CG may use it.
//!
//! **Reuse.** The hierarchy (aggregates, stencils, transposes) depends only on the graph
//! and is built once per pattern, and so are all block structures; every new set of values
//! (each Levenberg-Marquardt step) refills level 0 and recomputes the Galerkin products,
//! the diagonal blocks and the coarsest factorization ([`MultigridParams::keep_coarse`]
//! keeps earlier coarse operators while CG does not slow down: measured a wash on vacuum
//! l1, docs/bend2d_solvers.md).
//!
//! Measured on vacuum l1 (822,680 unknowns, 5 levels, 1.92x the blocks of level 0 in all):
//! 56 CG iterations to 1e-8 over the stage's 6 LM steps, Galerkin products ~0.5 s per
//! step, one CG iteration ~0.21 s (docs/bend2d_solvers.md, 2026-12-22).

use super::cholesky::SparseCholesky;
use super::pcg::{BlockMatrix, PatternMatrix, Pcg, PcgReport, Preconditioner, RowOperator};
use crate::domain::{Coarsening, Hierarchy, PixelGraph, StrokeConstraint};
use crate::error::{Error, Result};
use crate::sparse::{split_at_offsets, BlockPattern, Entry, Pattern, StructureRef, Values};
use rayon::prelude::*;
use std::time::Instant;

/// Unknowns per node of the bend2d systems: (u_x, u_y, v_x, v_y).
pub const BS: usize = 4;
/// Unknowns per node of the bend3d systems: (u_z, v_z).
pub const BS_Z: usize = 2;
/// Coarsening stops at this many nodes (4x as many unknowns) or fewer: the coarsest level
/// is factorized directly.
pub const COARSEST_NODES: usize = 1000;
/// The most levels, level 0 included.
pub const MAX_LEVELS: usize = 10;

/// The smoother of the V-cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoother {
    /// Forward block Gauss-Seidel before the coarse correction, backward after.
    SymmetricGaussSeidel,
    /// The same with the nodes in colours (pixel column and row modulo the stencil's
    /// reach + 1): the nodes of one colour are not coupled, so each colour is updated in
    /// parallel; forward colours before the coarse correction, backward after.
    MulticolorGaussSeidel,
    /// x += damping D^-1 (b - A x), D the node blocks.
    Jacobi { damping: f64 },
    /// Hybrid Gauss-Seidel: the nodes cut into contiguous bands of at least `band_nodes`
    /// nodes, at most [`GS_MAX_BANDS`] (their number fixed by the level's size, not by the
    /// threads), block Gauss-Seidel inside each band, the bands swept in parallel, each reading its
    /// neighbours' values as they were before the sweep (Jacobi across the cuts). Forward
    /// before the coarse correction, backward after, with the same bands: the cycle stays
    /// symmetric. The default ([`GS_BAND_NODES`]); measured on vacuum l1 in
    /// docs/bend2d_solvers.md.
    BandedGaussSeidel { band_nodes: usize },
}

/// Fewest nodes of one band of the default [`Smoother::BandedGaussSeidel`]: smaller levels
/// are swept as one band (plain Gauss-Seidel).
pub const GS_BAND_NODES: usize = 4_096;
/// Most bands of [`Smoother::BandedGaussSeidel`] on one level.
pub const GS_MAX_BANDS: usize = 16;

/// Settings of the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultigridParams {
    pub smoother: Smoother,
    /// Smoothing sweeps before and after each coarse correction.
    pub sweeps: usize,
    pub coarsest_nodes: usize,
    pub max_levels: usize,
    /// `Some(f)`: keep the coarse operators of an earlier set of values (refill level 0
    /// only) while the last solve took at most f times the CG iterations of the first
    /// solve after the last rebuild; `None`: rebuild them for every new set of values.
    pub keep_coarse: Option<f64>,
    /// For a [`BlockPattern`] system: copy level 0 into f32 blocks as the coarse levels are
    /// (half the memory traffic of its sweeps) rather than read the system's f64 values in
    /// place (no copy).
    pub level0_copy: bool,
}

impl Default for MultigridParams {
    fn default() -> Self {
        MultigridParams {
            smoother: Smoother::BandedGaussSeidel {
                band_nodes: GS_BAND_NODES,
            },
            sweeps: 1,
            coarsest_nodes: COARSEST_NODES,
            max_levels: MAX_LEVELS,
            keep_coarse: None,
            level0_copy: false,
        }
    }
}

/// What the multigrid needs to know about the system: the hierarchy of its pixel graph and
/// where each node's B unknowns are in the system's numbering.
#[derive(Debug, Clone)]
pub struct MultigridGeometry {
    pub hierarchy: Hierarchy,
    /// Unknown index of component c of node k at `B k + c` (B = [`BS`] or [`BS_Z`], the
    /// length over the nodes).
    pub node_unknowns: Vec<u32>,
    /// Empty: the coarse operators are Galerkin products. Otherwise, per coarse level
    /// l = 1, 2, ..., the same numbering for the system that the caller assembles on that
    /// level's graph ([`Multigrid::refresh_with`]: rediscretized coarse operators).
    pub coarse_node_unknowns: Vec<Vec<u32>>,
    /// How a transition acts on a node's unknowns (and so on the transfers).
    pub action: TransitionAction,
}

/// How a transition of q quarter turns maps a node's unknowns into a neighbour's chart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TransitionAction {
    /// The unknowns are components of the two cross vectors (u, v) (B = 4, bend2d) or their
    /// z parts (B = 2, bend3d): T_q permutes and negates them as whole vectors
    /// ([`crate::cross::transition::permute`]).
    #[default]
    Vectors,
    /// The unknowns are changes of a cross's angles (alpha, beta) (B = 2, the
    /// cross_field stage's Eq. 5): transporting a cross by q adds q pi/2 to alpha and
    /// multiplies beta by (-1)^q ([`crate::cross::Cross::transported`]), so a change keeps
    /// its alpha part and flips its beta part on odd q.
    Angles,
}

impl MultigridGeometry {
    /// The hierarchy of `graph` for the cycle's `params` (`strokes` only choose the roots
    /// of the aggregates).
    pub fn new(
        graph: &PixelGraph,
        strokes: &[StrokeConstraint],
        node_unknowns: Vec<u32>,
        params: &MultigridParams,
    ) -> Self {
        let coarsening = Coarsening {
            max_levels: params.max_levels.max(1),
            min_nodes: params.coarsest_nodes,
        };
        MultigridGeometry {
            hierarchy: Hierarchy::build(graph, strokes, coarsening),
            node_unknowns,
            coarse_node_unknowns: Vec::new(),
            action: TransitionAction::Vectors,
        }
    }

    /// [`Self::new`] for the angle system of Eq. 5: `node_unknowns` lists (alpha, beta) of
    /// each node, and the transitions act as [`TransitionAction::Angles`] says.
    pub fn for_angles(
        graph: &PixelGraph,
        node_unknowns: Vec<u32>,
        params: &MultigridParams,
    ) -> Self {
        MultigridGeometry {
            action: TransitionAction::Angles,
            ..Self::new(graph, &[], node_unknowns, params)
        }
    }
}

/// Source component and sign of each fine component under T_q (q mod 4): fine (u, v) =
/// permute(q, U, V), so with d = B / 2 components per vector, fine component f = d a + x
/// reads coarse component d src[a] + x, sign[a] (T_1: (U, V) -> (V, -U)).
type Perm<const B: usize> = ([usize; B], [f64; B]);

/// For [`TransitionAction::Angles`] (B = 2) each component stays in place and beta is
/// negated on odd q.
fn perm_table_for<const B: usize>(action: TransitionAction) -> [Perm<B>; 4] {
    if action == TransitionAction::Angles {
        return std::array::from_fn(|q| {
            let beta_sign = if q % 2 == 0 { 1.0 } else { -1.0 };
            (
                std::array::from_fn(|f| f),
                std::array::from_fn(|f| if f == 0 { 1.0 } else { beta_sign }),
            )
        });
    }
    let d = B / 2;
    std::array::from_fn(|q| {
        let (src, sign) = match q {
            0 => ([0, 1], [1.0, 1.0]),
            1 => ([1, 0], [1.0, -1.0]),
            2 => ([0, 1], [-1.0, -1.0]),
            _ => ([1, 0], [-1.0, 1.0]),
        };
        (
            std::array::from_fn(|f| d * src[f / d] + f % d),
            std::array::from_fn(|f| sign[f / d]),
        )
    })
}

/// P between one level and the next, by fine rows and by coarse columns.
#[derive(Debug, Clone)]
pub struct Transfer {
    n_fine: usize,
    n_coarse: usize,
    f_ptr: Vec<u32>,
    f_coarse: Vec<u32>,
    f_w: Vec<f64>,
    f_q: Vec<u8>,
    c_ptr: Vec<u32>,
    c_fine: Vec<u32>,
    c_w: Vec<f64>,
    c_q: Vec<u8>,
}

impl Transfer {
    /// P of one aggregation of the hierarchy.
    pub fn new(agg: &crate::domain::hierarchy::Aggregation) -> Self {
        let (n_fine, n_coarse) = (agg.n_fine(), agg.n_coarse());
        let mut f_ptr = vec![0u32];
        let (mut f_coarse, mut f_w, mut f_q) = (Vec::new(), Vec::new(), Vec::new());
        let mut count = vec![0u32; n_coarse + 1];
        for s in &agg.stencils {
            for (c, w, q) in s.entries() {
                f_coarse.push(c);
                f_w.push(w);
                f_q.push(q.rem_euclid(4) as u8);
                count[c as usize + 1] += 1;
            }
            f_ptr.push(f_coarse.len() as u32);
        }
        for c in 0..n_coarse {
            count[c + 1] += count[c];
        }
        let c_ptr = count.clone();
        let mut fill = count;
        let nnz = f_coarse.len();
        let (mut c_fine, mut c_w, mut c_q) = (vec![0u32; nnz], vec![0.0; nnz], vec![0u8; nnz]);
        for k in 0..n_fine {
            for s in f_ptr[k] as usize..f_ptr[k + 1] as usize {
                let c = f_coarse[s] as usize;
                let at = fill[c] as usize;
                c_fine[at] = k as u32;
                c_w[at] = f_w[s];
                c_q[at] = f_q[s];
                fill[c] += 1;
            }
        }
        Transfer {
            n_fine,
            n_coarse,
            f_ptr,
            f_coarse,
            f_w,
            f_q,
            c_ptr,
            c_fine,
            c_w,
            c_q,
        }
    }

    /// P of the bend2d systems as triplets (fine unknown 4 k + c, coarse unknown 4 K + d,
    /// value), node-major on both levels.
    pub fn matrix(&self) -> Vec<(usize, usize, f64)> {
        self.matrix_for::<BS>()
    }

    /// P for B unknowns per node (triplets as [`Self::matrix`]).
    pub fn matrix_for<const B: usize>(&self) -> Vec<(usize, usize, f64)> {
        let table = perm_table_for::<B>(TransitionAction::Vectors);
        let mut out = Vec::new();
        for k in 0..self.n_fine {
            for s in self.f_ptr[k] as usize..self.f_ptr[k + 1] as usize {
                let (perm, sign) = table[self.f_q[s] as usize];
                let c = self.f_coarse[s] as usize;
                for f in 0..B {
                    out.push((B * k + f, B * c + perm[f], self.f_w[s] * sign[f]));
                }
            }
        }
        out
    }

    pub fn n_fine(&self) -> usize {
        self.n_fine
    }
    pub fn n_coarse(&self) -> usize {
        self.n_coarse
    }
}

type Block<const B: usize> = [[f64; B]; B];
/// Stored blocks: f32 halves the memory traffic of the cycle, which is what it is bound
/// by; all arithmetic is f64, and CG multiplies with the exact f64 matrix, so only the
/// preconditioner is perturbed (relatively ~1e-7).
type Stored<const B: usize> = [[f32; B]; B];

fn store<const B: usize>(b: &Block<B>) -> Stored<B> {
    b.map(|row| row.map(|v| v as f32))
}

fn load<const B: usize>(b: &Stored<B>) -> Block<B> {
    b.map(|row| row.map(f64::from))
}

/// Node-major block CSR (BxB blocks, both triangles, block columns sorted per row).
#[derive(Debug, Clone, Default)]
struct Bsr<const B: usize> {
    ptr: Vec<usize>,
    col: Vec<u32>,
    blk: Vec<Stored<B>>,
}

/// Node-major block rows (both triangles, block columns ascending per row), read by the
/// cycle: the stored f32 levels ([`Bsr`]) or a block system's own f64 or f32 values
/// ([`BlockView`]).
trait Rows<const B: usize>: Sync {
    fn ptr(&self) -> &[usize];
    fn col(&self) -> &[u32];
    /// Block s in f64.
    fn block(&self, s: usize) -> Block<B>;
    /// Row f of block s times xj, left to right.
    fn dot(&self, s: usize, f: usize, xj: &[f64; B]) -> f64;

    fn n_nodes(&self) -> usize {
        self.ptr().len().saturating_sub(1)
    }

    /// (A x)_k for node k.
    #[inline]
    fn row_times(&self, k: usize, x: &[f64]) -> [f64; B] {
        self.row_times_range(k, x, self.ptr()[k + 1])
    }

    /// (A x)_k where x is zero from node k on (a forward sweep from x = 0): only the
    /// blocks left of the diagonal.
    #[inline]
    fn row_times_lower(&self, k: usize, x: &[f64]) -> [f64; B] {
        let ptr = self.ptr();
        let cols = &self.col()[ptr[k]..ptr[k + 1]];
        let end = ptr[k] + cols.partition_point(|&c| (c as usize) < k);
        self.row_times_range(k, x, end)
    }

    /// (A x)_k over the blocks [ptr_k, end) with x read from `local` (nodes lo.., a band's
    /// own values) inside [lo, hi) and from `outside` elsewhere.
    #[inline]
    fn row_times_split(
        &self,
        k: usize,
        end: usize,
        (lo, hi): (usize, usize),
        local: &[f64],
        outside: &[f64],
    ) -> [f64; B] {
        let mut out = [0.0; B];
        let col = self.col();
        for s in self.ptr()[k]..end {
            let c = col[s] as usize;
            let xj: [f64; B] = if (lo..hi).contains(&c) {
                std::array::from_fn(|g| local[B * (c - lo) + g])
            } else {
                std::array::from_fn(|g| outside[B * c + g])
            };
            for f in 0..B {
                out[f] += self.dot(s, f, &xj);
            }
        }
        out
    }

    #[inline]
    fn row_times_range(&self, k: usize, x: &[f64], end: usize) -> [f64; B] {
        let mut out = [0.0; B];
        let col = self.col();
        for s in self.ptr()[k]..end {
            let j = B * col[s] as usize;
            let xj: [f64; B] = std::array::from_fn(|g| x[j + g]);
            for f in 0..B {
                out[f] += self.dot(s, f, &xj);
            }
        }
        out
    }
}

impl<const B: usize> Rows<B> for Bsr<B> {
    #[inline]
    fn ptr(&self) -> &[usize] {
        &self.ptr
    }
    #[inline]
    fn col(&self) -> &[u32] {
        &self.col
    }
    #[inline]
    fn block(&self, s: usize) -> Block<B> {
        load(&self.blk[s])
    }
    #[inline]
    fn dot(&self, s: usize, f: usize, xj: &[f64; B]) -> f64 {
        row_dot(&self.blk[s][f], xj)
    }
}

/// A [`BlockPattern`] system's values (f64 or f32) read in place as level 0 (no copy).
struct BlockView<'a, const B: usize, T: Entry> {
    pattern: &'a BlockPattern,
    blocks: &'a [[[T; B]; B]],
}

impl<'a, const B: usize, T: Entry> BlockView<'a, B, T> {
    fn new(pattern: &'a BlockPattern, values: &'a [T]) -> Self {
        BlockView {
            pattern,
            blocks: pattern.blocks::<B, T>(values),
        }
    }
}

impl<const B: usize, T: Entry> Rows<B> for BlockView<'_, B, T> {
    #[inline]
    fn ptr(&self) -> &[usize] {
        &self.pattern.ptr
    }
    #[inline]
    fn col(&self) -> &[u32] {
        &self.pattern.col
    }
    #[inline]
    fn block(&self, s: usize) -> Block<B> {
        self.blocks[s].map(|row| row.map(T::to_f64))
    }
    #[inline]
    fn dot(&self, s: usize, f: usize, xj: &[f64; B]) -> f64 {
        row_dot(&self.blocks[s][f], xj)
    }
}

/// Level 0 read in place: the block system's f64 or f32 values.
enum Level0<'a, const B: usize> {
    F64(BlockView<'a, B, f64>),
    F32(BlockView<'a, B, f32>),
}

impl<'a, const B: usize> Level0<'a, B> {
    fn new(pattern: &'a BlockPattern, values: Values<'a>) -> Self {
        match values {
            Values::F64(v) => Level0::F64(BlockView::new(pattern, v)),
            Values::F32(v) => Level0::F32(BlockView::new(pattern, v)),
        }
    }
    fn pattern(&self) -> &'a BlockPattern {
        match self {
            Level0::F64(v) => v.pattern,
            Level0::F32(v) => v.pattern,
        }
    }
}

/// `$body` with `$v` bound to the view inside a [`Level0`] (monomorphized per type).
macro_rules! with_level0 {
    ($level0:expr, |$v:ident| $body:expr) => {
        match $level0 {
            Level0::F64($v) => $body,
            Level0::F32($v) => $body,
        }
    };
}

impl<const B: usize> Bsr<B> {
    /// The node blocks of a scalar matrix whose node k's component c is unknown
    /// `node_unk[B k + c]` (`unk_node`, `unk_comp` the inverse), rows in parallel.
    fn from_scalar(
        pattern: &Pattern,
        values: &[f64],
        numbering: &Numbering,
        structure: Option<Bsr<B>>,
    ) -> Bsr<B> {
        let (node_unk, unk_node, unk_comp) = (
            &numbering.node_unk,
            &numbering.unk_node,
            &numbering.unk_comp,
        );
        let n = node_unk.len() / B;
        // Block columns of each row, and the storage of the blocks, reused when the
        // structure is known (each LM step refills the same pattern).
        let (ptr, col, mut blk) = match structure {
            Some(s) => (s.ptr, s.col, s.blk),
            None => {
                let cols: Vec<Vec<u32>> = (0..n)
                    .into_par_iter()
                    .with_min_len(1024)
                    .map(|k| {
                        let mut c: Vec<u32> = Vec::with_capacity(64);
                        for f in 0..B {
                            let i = node_unk[B * k + f] as usize;
                            // A node's unknowns are neighbours in a column: skip repeats.
                            let mut last = u32::MAX;
                            for &j in &pattern.row_idx[pattern.col_ptr[i]..pattern.col_ptr[i + 1]] {
                                let node = unk_node[j as usize];
                                if node != last {
                                    c.push(node);
                                    last = node;
                                }
                            }
                        }
                        c.sort_unstable();
                        c.dedup();
                        c
                    })
                    .collect();
                let mut ptr = Vec::with_capacity(n + 1);
                ptr.push(0);
                for c in &cols {
                    ptr.push(ptr.last().unwrap() + c.len());
                }
                (ptr, cols.concat(), Vec::new())
            }
        };
        blk.resize(col.len(), [[0.0; B]; B]);
        split_at_offsets(&mut blk, &ptr)
            .into_par_iter()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(k, row)| {
                let cols = &col[ptr[k]..ptr[k + 1]];
                row.iter_mut().for_each(|b| *b = [[0.0; B]; B]);
                for f in 0..B {
                    let i = node_unk[B * k + f] as usize;
                    for p in pattern.col_ptr[i]..pattern.col_ptr[i + 1] {
                        let j = pattern.row_idx[p] as usize;
                        let s = cols
                            .iter()
                            .position(|&c| c == unk_node[j])
                            .expect("block column present");
                        row[s][f][unk_comp[j] as usize] = values[p] as f32;
                    }
                }
            });
        Bsr { ptr, col, blk }
    }

    /// The blocks of a node-major [`BlockPattern`] system (the same block structure), as
    /// stored blocks; `structure`'s storage is reused.
    fn from_blocks(pattern: &BlockPattern, values: &[f64], structure: Option<Bsr<B>>) -> Bsr<B> {
        let (ptr, col, mut blk) = match structure {
            Some(s) if s.col.len() == pattern.col.len() => (s.ptr, s.col, s.blk),
            _ => (pattern.ptr.clone(), pattern.col.clone(), Vec::new()),
        };
        blk.resize(col.len(), [[0.0; B]; B]);
        blk.par_iter_mut()
            .zip(values.par_chunks_exact(B * B))
            .with_min_len(4096)
            .for_each(|(out, v)| {
                *out = std::array::from_fn(|f| std::array::from_fn(|g| v[B * f + g] as f32))
            });
        Bsr { ptr, col, blk }
    }

    /// Scalar pattern (node-major) of this block matrix, for the coarsest Cholesky.
    fn scalar_pattern(&self) -> Option<Pattern> {
        let n = self.n_nodes();
        let mut col_ptr = vec![0usize];
        let mut row_idx = Vec::with_capacity(B * B * self.col.len());
        for k in 0..n {
            for _f in 0..B {
                for s in self.ptr[k]..self.ptr[k + 1] {
                    for g in 0..B {
                        row_idx.push(B as u32 * self.col[s] + g as u32);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        Pattern::from_symmetric(B * n, col_ptr, row_idx)
    }

    /// Values in the order of [`Self::scalar_pattern`].
    fn scalar_values(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(B * B * self.col.len());
        for k in 0..self.n_nodes() {
            for f in 0..B {
                for s in self.ptr[k]..self.ptr[k + 1] {
                    out.extend(self.blk[s][f].iter().map(|&v| f64::from(v)));
                }
            }
        }
        out
    }
}

/// sum_g a_g x_g, left to right.
#[inline]
fn row_dot<const B: usize, T: Entry>(a: &[T; B], x: &[f64; B]) -> f64 {
    let mut acc = a[0].to_f64() * x[0];
    for g in 1..B {
        acc += a[g].to_f64() * x[g];
    }
    acc
}

/// Where each node's unknowns are in the level-0 system.
#[derive(Debug, Clone)]
struct Numbering {
    node_unk: Vec<u32>,
    unk_node: Vec<u32>,
    unk_comp: Vec<u8>,
}

impl Numbering {
    fn new(node_unk: Vec<u32>, n_unknowns: usize, per_node: usize) -> Result<Self> {
        let mut unk_node = vec![u32::MAX; n_unknowns];
        let mut unk_comp = vec![0u8; n_unknowns];
        for (s, &u) in node_unk.iter().enumerate() {
            let u = u as usize;
            if u >= n_unknowns || unk_node[u] != u32::MAX {
                return Err(Error::solver(
                    "multigrid",
                    "the node unknowns are not a numbering of the system's unknowns",
                ));
            }
            unk_node[u] = (s / per_node) as u32;
            unk_comp[u] = (s % per_node) as u8;
        }
        if unk_node.contains(&u32::MAX) {
            return Err(Error::solver(
                "multigrid",
                format!(
                    "an unknown of the system belongs to no node ({per_node} per node expected)"
                ),
            ));
        }
        Ok(Numbering {
            node_unk,
            unk_node,
            unk_comp,
        })
    }
}

/// One level of the cycle: its operator (node-major blocks) and inverse diagonal blocks.
#[derive(Default)]
struct LevelOp<const B: usize> {
    a: Bsr<B>,
    dinv: Vec<Block<B>>,
    /// Nodes by colour ([`Smoother::MulticolorGaussSeidel`]), set at the first setup.
    colors: Vec<Vec<u32>>,
}

/// Colours for a block matrix whose node k sits at `pixels[k]`: (column mod m, row mod
/// m) with m one more than the largest pixel distance of a coupling.
fn colors<const B: usize>(a: &impl Rows<B>, pixels: &[[u32; 2]]) -> Vec<Vec<u32>> {
    let mut reach = 0u32;
    let (ptr, col) = (a.ptr(), a.col());
    for k in 0..a.n_nodes() {
        for &j in &col[ptr[k]..ptr[k + 1]] {
            let (p, q) = (pixels[k], pixels[j as usize]);
            reach = reach.max(p[0].abs_diff(q[0])).max(p[1].abs_diff(q[1]));
        }
    }
    let m = reach + 1;
    let mut out = vec![Vec::new(); (m * m) as usize];
    for (k, p) in pixels.iter().enumerate() {
        out[((p[1] % m) * m + p[0] % m) as usize].push(k as u32);
    }
    out.retain(|c| !c.is_empty());
    out
}

/// Setup and cycle counts, for reports.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct MultigridStats {
    pub levels: usize,
    /// Nonzeros of all operators (level 0 included) over those of level 0.
    pub operator_complexity: f64,
    pub setups: usize,
    /// Setups that rebuilt the coarse operators (all of them unless `keep_coarse`).
    pub coarse_setups: usize,
    pub coarsest_unknowns: usize,
    /// Seconds of the last setup: level 0 into blocks, Galerkin products (with the
    /// diagonal inverses), coarsest factorization.
    pub fill_seconds: f64,
    pub galerkin_seconds: f64,
    pub coarsest_seconds: f64,
}

/// The multigrid preconditioner of one system pattern, for 4 ([`BS`], bend2d) or 2
/// ([`BS_Z`], bend3d) unknowns per node, as [`MultigridGeometry::node_unknowns`] says.
pub struct Multigrid(Sized_);

enum Sized_ {
    Vectors(Levels<BS>),
    /// bend3d's (u_z, v_z) or the angle system's (alpha, beta).
    Pairs(Levels<BS_Z>),
}

impl Multigrid {
    /// The hierarchy part (no values yet): reused for every set of values on `pattern`.
    pub fn new(
        pattern: &Pattern,
        geometry: &MultigridGeometry,
        params: &MultigridParams,
    ) -> Result<Self> {
        Self::for_structure(pattern.n, pattern.id, geometry, params)
    }

    /// [`Self::new`] for a system of `n` unknowns on the structure with id `id` (a scalar
    /// [`Pattern`] or a [`BlockPattern`], whose node-major numbering must then be the
    /// geometry's).
    pub fn for_structure(
        n: usize,
        id: u64,
        geometry: &MultigridGeometry,
        params: &MultigridParams,
    ) -> Result<Self> {
        let nodes = geometry.hierarchy.levels[0].graph.n_nodes();
        let per_node = match nodes {
            0 => BS,
            n => geometry.node_unknowns.len() / n,
        };
        if geometry.action == TransitionAction::Angles && per_node != BS_Z {
            return Err(Error::solver(
                "multigrid",
                "the angle system has 2 unknowns (alpha, beta) per node of the pixel graph",
            ));
        }
        Ok(Multigrid(match per_node {
            BS if geometry.node_unknowns.len() == BS * nodes => {
                Sized_::Vectors(Levels::new(n, id, geometry, params)?)
            }
            BS_Z if geometry.node_unknowns.len() == BS_Z * nodes => {
                Sized_::Pairs(Levels::new(n, id, geometry, params)?)
            }
            _ => {
                return Err(Error::solver(
                    "multigrid",
                    "4 (bend2d) or 2 (bend3d, cross_field) unknowns per node of the pixel graph expected",
                ))
            }
        }))
    }

    pub fn is_for(&self, pattern: &Pattern) -> bool {
        self.is_for_id(pattern.id)
    }

    /// Whether this multigrid was built for the structure with id `id`.
    pub fn is_for_id(&self, id: u64) -> bool {
        match &self.0 {
            Sized_::Vectors(m) => m.pattern_id == id,
            Sized_::Pairs(m) => m.pattern_id == id,
        }
    }

    /// Galerkin operators, diagonal blocks and coarsest factorization for new values.
    pub fn refresh(&mut self, pattern: &Pattern, values: &[f64]) -> Result<()> {
        self.refresh_with(pattern, values, None)
    }

    /// [`Self::refresh`] with the coarse levels' operators given (`Some`: one (pattern,
    /// values) per coarse level, numbered as [`MultigridGeometry::coarse_node_unknowns`]
    /// says) instead of Galerkin products.
    pub fn refresh_with(
        &mut self,
        pattern: &Pattern,
        values: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<()> {
        self.refresh_structure(StructureRef::Scalar(pattern), values, coarse)
    }

    /// [`Self::refresh_with`] for a system on a scalar pattern or in node blocks; a
    /// [`BlockPattern`] system (numbered node-major as the geometry's nodes) becomes
    /// level 0 as it is, read in place by the cycle, or copied to f32 with
    /// [`MultigridParams::level0_copy`].
    pub fn refresh_structure(
        &mut self,
        structure: StructureRef<'_>,
        values: &[f64],
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<()> {
        self.refresh_values(structure, Values::F64(values), coarse)
    }

    /// [`Self::refresh_structure`] with values stored as f64 or f32 (f32 only on a
    /// [`BlockPattern`]).
    pub fn refresh_values(
        &mut self,
        structure: StructureRef<'_>,
        values: Values<'_>,
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<()> {
        match &mut self.0 {
            Sized_::Vectors(m) => m.refresh(structure, values, coarse),
            Sized_::Pairs(m) => m.refresh(structure, values, coarse),
        }
    }

    /// PCG on A x = b (A on a scalar pattern or in node blocks, as refreshed) preconditioned
    /// by one V-cycle, from the given x.
    pub fn solve_structure(
        &mut self,
        pcg: &Pcg,
        structure: StructureRef<'_>,
        values: &[f64],
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        self.solve_values(pcg, structure, Values::F64(values), b, x)
    }

    /// [`Self::solve_structure`] with values stored as f64 or f32 (as refreshed).
    ///
    /// # Panics
    /// On f32 values of a scalar pattern ([`Self::refresh_values`] refuses them).
    pub fn solve_values(
        &mut self,
        pcg: &Pcg,
        structure: StructureRef<'_>,
        values: Values<'_>,
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        match structure {
            StructureRef::Scalar(pattern) => {
                let Values::F64(values) = values else {
                    panic!("f32 values are for block systems");
                };
                self.solve(pcg, pattern, values, b, x)
            }
            StructureRef::Blocks(pattern) => match &mut self.0 {
                Sized_::Vectors(m) => m.solve_blocks(pcg, pattern, values, b, x),
                Sized_::Pairs(m) => m.solve_blocks(pcg, pattern, values, b, x),
            },
        }
    }

    /// PCG on A x = b preconditioned by one V-cycle, from the given x.
    pub fn solve(
        &mut self,
        pcg: &Pcg,
        pattern: &Pattern,
        values: &[f64],
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        match &mut self.0 {
            Sized_::Vectors(m) => m.solve(pcg, pattern, values, b, x),
            Sized_::Pairs(m) => m.solve(pcg, pattern, values, b, x),
        }
    }

    /// One V-cycle z = M^-1 r (after [`Self::refresh`]), in the system's numbering.
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        match &self.0 {
            Sized_::Vectors(m) => Cycle { mg: m, a0: None }.vcycle0(r, z),
            Sized_::Pairs(m) => Cycle { mg: m, a0: None }.vcycle0(r, z),
        }
    }

    /// Setup and cycle counts.
    pub fn stats(&self) -> MultigridStats {
        match &self.0 {
            Sized_::Vectors(m) => m.stats,
            Sized_::Pairs(m) => m.stats,
        }
    }
}

/// The levels of a [`Multigrid`] with B unknowns per node.
struct Levels<const B: usize> {
    pattern_id: u64,
    params: MultigridParams,
    fine: Numbering,
    /// The numberings of the caller's coarse systems (rediscretized operators); empty for
    /// Galerkin products.
    coarse_numberings: Vec<Numbering>,
    transfers: Vec<Transfer>,
    perm: [Perm<B>; 4],
    /// levels[0] is the system itself in node-major blocks.
    levels: Vec<LevelOp<B>>,
    /// Pixel of each node, per level (for the colours).
    pixels: Vec<Vec<[u32; 2]>>,
    coarsest_pattern: Option<Pattern>,
    cholesky: SparseCholesky,
    /// Level 0 is the block system's own values, read in place by the cycle (the last
    /// refresh had a [`BlockPattern`] and no `level0_copy`); `levels[0]` then holds only
    /// its inverse diagonal blocks.
    level0_in_place: bool,
    level0_blocks: usize,
    /// The level-0 numbering is node-major (B k + c): a block system may be level 0.
    fine_is_node_major: bool,
    /// CG iterations of the last solve, and of the first solve after the last rebuild of
    /// the coarse operators.
    last_iterations: Option<usize>,
    baseline_iterations: Option<usize>,
    stats: MultigridStats,
}

impl<const B: usize> Levels<B> {
    fn new(
        n: usize,
        pattern_id: u64,
        geometry: &MultigridGeometry,
        params: &MultigridParams,
    ) -> Result<Self> {
        let h = &geometry.hierarchy;
        let fine = Numbering::new(geometry.node_unknowns.clone(), n, B)?;
        let fine_is_node_major = fine
            .node_unk
            .iter()
            .enumerate()
            .all(|(i, &u)| u as usize == i);
        let transfers: Vec<Transfer> = h.aggregations.iter().map(Transfer::new).collect();
        if !geometry.coarse_node_unknowns.is_empty()
            && geometry.coarse_node_unknowns.len() != transfers.len()
        {
            return Err(Error::solver(
                "multigrid",
                format!(
                    "{} coarse numberings for {} coarse levels",
                    geometry.coarse_node_unknowns.len(),
                    transfers.len()
                ),
            ));
        }
        let coarse_numberings = geometry
            .coarse_node_unknowns
            .iter()
            .map(|nu| Numbering::new(nu.clone(), nu.len(), B))
            .collect::<Result<Vec<_>>>()?;
        let levels = (0..=transfers.len()).map(|_| LevelOp::default()).collect();
        Ok(Levels {
            pattern_id,
            params: *params,
            fine,
            coarse_numberings,
            transfers,
            perm: perm_table_for::<B>(geometry.action),
            levels,
            pixels: h.levels.iter().map(|l| l.graph.pixels().to_vec()).collect(),
            coarsest_pattern: None,
            cholesky: SparseCholesky::new(),
            level0_in_place: false,
            level0_blocks: 0,
            fine_is_node_major,
            last_iterations: None,
            baseline_iterations: None,
            stats: MultigridStats {
                levels: h.n_levels(),
                ..Default::default()
            },
        })
    }

    fn refresh(
        &mut self,
        level0: StructureRef<'_>,
        values: Values<'_>,
        coarse: Option<&[(&Pattern, &[f64])]>,
    ) -> Result<()> {
        let t = Instant::now();
        if let (StructureRef::Scalar(_), Values::F32(_)) = (level0, values) {
            return Err(Error::solver(
                "multigrid",
                "f32 values are for systems assembled in node blocks",
            ));
        }
        let old = std::mem::take(&mut self.levels[0].a);
        let structure = (old.n_nodes() > 0).then_some(old);
        if let StructureRef::Blocks(pattern) = level0 {
            if !self.fine_is_node_major || pattern.b != B || values.len() != pattern.nnz() {
                return Err(Error::solver(
                    "multigrid",
                    "the block system is not numbered node-major as the hierarchy's nodes",
                ));
            }
        }
        // Level 0 read in place: a block system with coarse levels, unless copied.
        let in_place = match level0 {
            StructureRef::Blocks(pattern)
                if !self.params.level0_copy && !self.transfers.is_empty() =>
            {
                Some(Level0::<B>::new(pattern, values))
            }
            _ => None,
        };
        match (&in_place, level0) {
            (Some(view), _) => {
                self.level0_blocks = view.pattern().col.len();
                let multicolor = self.params.smoother == Smoother::MulticolorGaussSeidel;
                let op = &mut self.levels[0];
                op.dinv = with_level0!(view, |v| block_diagonal_inverses(v));
                if multicolor && op.colors.is_empty() {
                    op.colors = with_level0!(view, |v| colors(v, &self.pixels[0]));
                }
            }
            (None, level0) => {
                let values = values.to_f64();
                let a0 = match level0 {
                    StructureRef::Scalar(pattern) => {
                        Bsr::from_scalar(pattern, &values, &self.fine, structure)
                    }
                    StructureRef::Blocks(pattern) => Bsr::from_blocks(pattern, &values, structure),
                };
                self.level0_blocks = a0.col.len();
                self.install(0, a0);
            }
        }
        self.level0_in_place = in_place.is_some();
        self.stats.fill_seconds = t.elapsed().as_secs_f64();
        self.stats.setups += 1;
        if let Some(coarse) = coarse {
            return self.set_coarse(coarse);
        }
        let keep = match (
            self.params.keep_coarse,
            self.last_iterations,
            self.baseline_iterations,
        ) {
            (Some(f), Some(last), Some(base)) => {
                self.stats.coarse_setups > 0 && last as f64 <= f * base as f64
            }
            _ => false,
        };
        if keep {
            if std::env::var_os("BENDFIELD_MULTIGRID_TRACE").is_some() {
                eprintln!("multigrid setup (coarse kept): {:?}", self.stats);
            }
            return Ok(());
        }
        self.baseline_iterations = None;
        self.stats.coarse_setups += 1;
        let t = Instant::now();
        let mut blocks = self.level0_blocks;
        for l in 0..self.transfers.len() {
            let old = std::mem::take(&mut self.levels[l + 1].a);
            let a = match (l, &in_place) {
                (0, Some(view)) => {
                    with_level0!(view, |v| galerkin(v, &self.transfers[0], &self.perm, old))
                }
                _ => galerkin(&self.levels[l].a, &self.transfers[l], &self.perm, old),
            };
            blocks += a.col.len();
            self.install(l + 1, a);
        }
        self.stats.galerkin_seconds = t.elapsed().as_secs_f64();
        self.stats.operator_complexity = blocks as f64 / self.level0_blocks.max(1) as f64;
        self.factorize_coarsest()
    }

    /// The caller's operators of the coarse levels (one per level, in the numberings of
    /// [`MultigridGeometry::coarse_node_unknowns`]) in place of Galerkin products.
    fn set_coarse(&mut self, coarse: &[(&Pattern, &[f64])]) -> Result<()> {
        if coarse.len() != self.transfers.len() || self.coarse_numberings.len() != coarse.len() {
            return Err(Error::solver(
                "multigrid",
                format!(
                    "{} coarse operators for {} coarse levels ({} numberings)",
                    coarse.len(),
                    self.transfers.len(),
                    self.coarse_numberings.len()
                ),
            ));
        }
        self.stats.coarse_setups += 1;
        let t = Instant::now();
        let mut blocks = self.level0_blocks;
        for (l, &(pattern, values)) in coarse.iter().enumerate() {
            let numbering = &self.coarse_numberings[l];
            if pattern.n != numbering.node_unk.len() || values.len() != pattern.nnz() {
                return Err(Error::solver(
                    "multigrid",
                    format!(
                        "coarse level {}: the operator does not fit its numbering",
                        l + 1
                    ),
                ));
            }
            let next = &mut self.levels[l + 1];
            let old = std::mem::take(&mut next.a);
            let structure = (old.n_nodes() > 0).then_some(old);
            let a = Bsr::from_scalar(pattern, values, numbering, structure);
            blocks += a.col.len();
            self.install(l + 1, a);
        }
        self.stats.galerkin_seconds = t.elapsed().as_secs_f64();
        self.stats.operator_complexity = blocks as f64 / self.level0_blocks.max(1) as f64;
        self.factorize_coarsest()
    }

    /// Makes `a` the operator of `level`, with its inverse diagonal blocks (and colours,
    /// once, for the multicolour smoother).
    fn install(&mut self, level: usize, a: Bsr<B>) {
        let op = &mut self.levels[level];
        op.dinv = block_diagonal_inverses(&a);
        if self.params.smoother == Smoother::MulticolorGaussSeidel && op.colors.is_empty() {
            op.colors = colors(&a, &self.pixels[level]);
        }
        op.a = a;
    }

    /// Sparse Cholesky of the coarsest operator (symbolic phase once per pattern).
    fn factorize_coarsest(&mut self) -> Result<()> {
        let t = Instant::now();
        let coarsest = &self.levels.last().expect("level 0").a;
        // The block structure of every level is fixed by level 0's pattern and the
        // transfers: the coarsest pattern (and its symbolic factorization) is built once.
        if self.coarsest_pattern.is_none() {
            self.coarsest_pattern = Some(coarsest.scalar_pattern().ok_or_else(|| {
                Error::solver("multigrid", "coarsest operator has no diagonal entry")
            })?);
        }
        let p = self.coarsest_pattern.as_ref().expect("set above");
        if let Err(e) = self.cholesky.factorize(p, &coarsest.scalar_values()) {
            // The pivot's coarse node, traced down the aggregations to a pixel of the
            // image: the user can look there, and `in_patch` names its patch.
            let place = self
                .cholesky
                .failed_unknown
                .and_then(|unknown| self.pixel_of_coarsest_node(unknown / B))
                .map(|[c, r]| format!("the coarse node at pixel [{c}, {r}]"));
            return Err(match place {
                Some(place) => Error::solver(
                    "multigrid",
                    format!(
                        "coarsest level ({} unknowns): {}",
                        p.n,
                        super::cholesky::not_determined(&place)
                    ),
                ),
                None => Error::solver("multigrid", format!("coarsest level: {e}")),
            });
        }
        self.stats.coarsest_unknowns = p.n;
        self.stats.coarsest_seconds = t.elapsed().as_secs_f64();
        if std::env::var_os("BENDFIELD_MULTIGRID_TRACE").is_some() {
            eprintln!("multigrid setup: {:?}", self.stats);
        }
        Ok(())
    }

    /// A fine pixel of the coarsest level's node `node`: its first member on each finer
    /// level down to level 0.
    fn pixel_of_coarsest_node(&self, node: usize) -> Option<[u32; 2]> {
        let mut node = node;
        for t in self.transfers.iter().rev() {
            let first = *t.c_ptr.get(node)? as usize;
            if first >= *t.c_ptr.get(node + 1)? as usize {
                return None;
            }
            node = *t.c_fine.get(first)? as usize;
        }
        self.pixels.first()?.get(node).copied()
    }

    fn solve(
        &mut self,
        pcg: &Pcg,
        pattern: &Pattern,
        values: &[f64],
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        self.solve_operator(pcg, &PatternMatrix { pattern, values }, None, b, x)
    }

    /// PCG with the cycle, level 0 read from `a0` where given (else the stored copy).
    fn solve_operator<A: RowOperator>(
        &mut self,
        pcg: &Pcg,
        a: &A,
        a0: Option<Level0<'_, B>>,
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        let r = pcg.solve_with(a, b, x, &mut Cycle { mg: self, a0 });
        self.last_iterations = Some(r.iterations);
        self.baseline_iterations.get_or_insert(r.iterations.max(1));
        r
    }

    /// [`Self::solve_operator`] on a block system, whose values the last refresh read in
    /// place as level 0 (or copied).
    fn solve_blocks(
        &mut self,
        pcg: &Pcg,
        pattern: &BlockPattern,
        values: Values<'_>,
        b: &[f64],
        x: &mut [f64],
    ) -> PcgReport {
        let a0 = self.level0_in_place.then(|| Level0::new(pattern, values));
        match values {
            Values::F64(v) => {
                let a = BlockMatrix::<B, f64> {
                    pattern,
                    blocks: pattern.blocks::<B, f64>(v),
                };
                self.solve_operator(pcg, &a, a0, b, x)
            }
            Values::F32(v) => {
                let a = BlockMatrix::<B, f32> {
                    pattern,
                    blocks: pattern.blocks::<B, f32>(v),
                };
                self.solve_operator(pcg, &a, a0, b, x)
            }
        }
    }
}

struct Cycle<'a, const B: usize> {
    mg: &'a Levels<B>,
    /// Level 0 read in place from the block system (else `mg.levels[0]`'s copy).
    a0: Option<Level0<'a, B>>,
}

impl<const B: usize> Preconditioner for Cycle<'_, B> {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        self.vcycle0(r, z);
    }
}

impl<const B: usize> Cycle<'_, B> {
    fn vcycle0(&self, r: &[f64], z: &mut [f64]) {
        let mg = self.mg;
        let map = &mg.fine.node_unk;
        let b: Vec<f64> = map.iter().map(|&u| r[u as usize]).collect();
        let mut x = vec![0.0; b.len()];
        self.level(0, &b, &mut x);
        for (&u, xv) in map.iter().zip(&x) {
            z[u as usize] = *xv;
        }
    }

    /// The V-cycle from level `l` down (node-major vectors).
    fn level(&self, l: usize, b: &[f64], x: &mut [f64]) {
        let mg = self.mg;
        if l + 1 == mg.levels.len() {
            x.copy_from_slice(b);
            let _ = mg.cholesky.solve_in_place(x);
            return;
        }
        match (l, &self.a0) {
            (0, Some(a0)) => with_level0!(a0, |v| self.smooth_and_correct(l, v, b, x)),
            _ => self.smooth_and_correct(l, &mg.levels[l].a, b, x),
        }
    }

    /// Level `l` of the cycle, its operator `a`: pre-smoothing, coarse correction,
    /// post-smoothing.
    fn smooth_and_correct(&self, l: usize, a: &impl Rows<B>, b: &[f64], x: &mut [f64]) {
        let mg = self.mg;
        let op = &mg.levels[l];
        let (sweeps, smoother) = (mg.params.sweeps, mg.params.smoother);
        x.iter_mut().for_each(|v| *v = 0.0);
        for sweep in 0..sweeps {
            smooth(op, a, b, x, smoother, true, sweep == 0);
        }
        let mut r = vec![0.0; b.len()];
        r.par_chunks_mut(B)
            .enumerate()
            .with_min_len(1024)
            .for_each(|(k, rk)| {
                let ax = a.row_times(k, x);
                for f in 0..B {
                    rk[f] = b[B * k + f] - ax[f];
                }
            });
        let t = &mg.transfers[l];
        let bc = restrict(t, &mg.perm, &r);
        let mut xc = vec![0.0; bc.len()];
        self.level(l + 1, &bc, &mut xc);
        prolongate_add(t, &mg.perm, &xc, x);
        for _ in 0..sweeps {
            smooth(op, a, b, x, smoother, false, false);
        }
    }
}

/// b_c = P^T r (node-major on both levels).
fn restrict<const B: usize>(t: &Transfer, table: &[Perm<B>; 4], r: &[f64]) -> Vec<f64> {
    let mut bc = vec![0.0; B * t.n_coarse];
    bc.par_chunks_mut(B)
        .enumerate()
        .with_min_len(256)
        .for_each(|(c, out)| {
            for s in t.c_ptr[c] as usize..t.c_ptr[c + 1] as usize {
                let k = t.c_fine[s] as usize;
                let (perm, sign) = table[t.c_q[s] as usize];
                let w = t.c_w[s];
                for f in 0..B {
                    out[perm[f]] += w * sign[f] * r[B * k + f];
                }
            }
        });
    bc
}

/// x += P x_c.
fn prolongate_add<const B: usize>(t: &Transfer, table: &[Perm<B>; 4], xc: &[f64], x: &mut [f64]) {
    x.par_chunks_mut(B)
        .enumerate()
        .with_min_len(1024)
        .for_each(|(k, out)| {
            for s in t.f_ptr[k] as usize..t.f_ptr[k + 1] as usize {
                let c = t.f_coarse[s] as usize;
                let (perm, sign) = table[t.f_q[s] as usize];
                let w = t.f_w[s];
                for f in 0..B {
                    out[f] += w * sign[f] * xc[B * c + perm[f]];
                }
            }
        });
}

#[inline]
fn block_times<const B: usize>(d: &Block<B>, r: &[f64; B]) -> [f64; B] {
    std::array::from_fn(|f| {
        let mut acc = d[f][0] * r[0];
        for g in 1..B {
            acc += d[f][g] * r[g];
        }
        acc
    })
}

/// b_k - (A x)_k over `ax`.
#[inline]
fn residual_at<const B: usize>(b: &[f64], k: usize, ax: &[f64; B]) -> [f64; B] {
    std::array::from_fn(|f| b[B * k + f] - ax[f])
}

/// One sweep of the smoother (forward or backward for Gauss-Seidel); `from_zero`: x is
/// zero on entry.
fn smooth<const B: usize>(
    op: &LevelOp<B>,
    a: &impl Rows<B>,
    b: &[f64],
    x: &mut [f64],
    smoother: Smoother,
    forward: bool,
    from_zero: bool,
) {
    let n = a.n_nodes();
    match smoother {
        Smoother::SymmetricGaussSeidel => {
            let step = |k: usize, x: &mut [f64]| {
                let ax = if from_zero && forward {
                    a.row_times_lower(k, x)
                } else {
                    a.row_times(k, x)
                };
                let dx = block_times(&op.dinv[k], &residual_at(b, k, &ax));
                for f in 0..B {
                    x[B * k + f] += dx[f];
                }
            };
            if forward {
                for k in 0..n {
                    step(k, x);
                }
            } else {
                for k in (0..n).rev() {
                    step(k, x);
                }
            }
        }
        Smoother::MulticolorGaussSeidel => {
            let mut dx: Vec<[f64; B]> = Vec::new();
            let mut sweep = |color: &[u32], x: &mut [f64]| {
                let xr: &[f64] = x;
                color
                    .par_iter()
                    .with_min_len(512)
                    .map(|&k| {
                        let k = k as usize;
                        let ax = a.row_times(k, xr);
                        block_times(&op.dinv[k], &residual_at(b, k, &ax))
                    })
                    .collect_into_vec(&mut dx);
                for (&k, d) in color.iter().zip(&dx) {
                    for f in 0..B {
                        x[B * k as usize + f] += d[f];
                    }
                }
            };
            if forward {
                for c in &op.colors {
                    sweep(c, x);
                }
            } else {
                for c in op.colors.iter().rev() {
                    sweep(c, x);
                }
            }
        }
        Smoother::BandedGaussSeidel { band_nodes } => {
            let bands = (n / band_nodes.max(1)).clamp(1, GS_MAX_BANDS);
            if bands == 1 {
                return smooth(
                    op,
                    a,
                    b,
                    x,
                    Smoother::SymmetricGaussSeidel,
                    forward,
                    from_zero,
                );
            }
            let before = x.to_vec();
            let bounds: Vec<usize> = (0..=bands).map(|p| p * n / bands).collect();
            let offsets: Vec<usize> = bounds.iter().map(|&k| B * k).collect();
            let parts = split_at_offsets(x, &offsets);
            parts.into_par_iter().enumerate().for_each(|(p, xs)| {
                let (lo, hi) = (bounds[p], bounds[p + 1]);
                let mut step = |k: usize| {
                    let (ptr, col) = (a.ptr(), a.col());
                    let cols = &col[ptr[k]..ptr[k + 1]];
                    // From x = 0 forward: the blocks right of the diagonal multiply zeros
                    // (later nodes of the band, and every other band before its sweep).
                    let end = if from_zero && forward {
                        ptr[k] + cols.partition_point(|&c| (c as usize) < k)
                    } else {
                        ptr[k + 1]
                    };
                    let ax = a.row_times_split(k, end, (lo, hi), xs, &before);
                    let dx = block_times(&op.dinv[k], &residual_at(b, k, &ax));
                    for f in 0..B {
                        xs[B * (k - lo) + f] += dx[f];
                    }
                };
                if forward {
                    (lo..hi).for_each(&mut step);
                } else {
                    (lo..hi).rev().for_each(&mut step);
                }
            });
        }
        Smoother::Jacobi { damping } => {
            let xr: &[f64] = x;
            let dx: Vec<[f64; B]> = (0..n)
                .into_par_iter()
                .with_min_len(1024)
                .map(|k| {
                    let ax = a.row_times(k, xr);
                    block_times(&op.dinv[k], &residual_at(b, k, &ax)).map(|v| damping * v)
                })
                .collect();
            for (k, d) in dx.iter().enumerate() {
                for f in 0..B {
                    x[B * k + f] += d[f];
                }
            }
        }
    }
}

/// The inverse of each node's diagonal block (by Cholesky; where a block is not
/// positive definite, the inverse of its diagonal, a still-symmetric fallback).
fn block_diagonal_inverses<const B: usize>(a: &impl Rows<B>) -> Vec<Block<B>> {
    let (ptr, col) = (a.ptr(), a.col());
    (0..a.n_nodes())
        .into_par_iter()
        .with_min_len(1024)
        .map(|k| {
            let s = (ptr[k]..ptr[k + 1]).find(|&s| col[s] as usize == k);
            let d = s.map(|s| a.block(s)).unwrap_or([[0.0; B]; B]);
            spd_inverse(&d).unwrap_or_else(|| {
                let mut inv = [[0.0; B]; B];
                for f in 0..B {
                    let v = d[f][f].abs();
                    inv[f][f] = if v > 0.0 { 1.0 / v } else { 0.0 };
                }
                inv
            })
        })
        .collect()
}

/// Inverse of a symmetric positive definite BxB matrix, `None` if it is not one.
fn spd_inverse<const B: usize>(a: &Block<B>) -> Option<Block<B>> {
    // a = L L^T
    let mut l = [[0.0; B]; B];
    for i in 0..B {
        for j in 0..=i {
            let mut s = 0.5 * (a[i][j] + a[j][i]);
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    // Columns of the inverse: solve L L^T x = e_c.
    let mut inv = [[0.0; B]; B];
    for c in 0..B {
        let mut y = [0.0; B];
        for i in 0..B {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for i in (0..B).rev() {
            let mut s = y[i];
            for k in i + 1..B {
                s -= l[k][i] * y[k];
            }
            y[i] = s / l[i][i];
        }
        for i in 0..B {
            inv[i][c] = y[i];
        }
    }
    Some(inv)
}

/// A_c = P^T A P (module docs), coarse rows in parallel, in two passes per coarse row I:
/// first T_j = sum_i P_iI^T A_ij over the fine columns j that row reaches (each block
/// permuted on the left once), then A_IJ += T_j P_jJ once per column j and coarse node J of
/// its stencil. Applying P on the right per column j rather than per product A_ij halves
/// the block operations of the bilinear transfers (each fine column is reached from
/// several fine rows of one aggregate's support). `previous` is the coarse matrix of the
/// last set of values (empty at the first): its storage is refilled when the structure is
/// the same.
fn galerkin<const B: usize>(
    a: &impl Rows<B>,
    t: &Transfer,
    table: &[Perm<B>; 4],
    previous: Bsr<B>,
) -> Bsr<B> {
    let (nc, nf) = (t.n_coarse, t.n_fine);
    let markers = || (vec![u32::MAX; nc], vec![u32::MAX; nf]);
    // The block structure depends only on A's structure and the transfer: it is built once
    // (without the block products, so the first product does not hold every row's blocks
    // in f64 beside the stored result), and every set of values refills it in place.
    let mut out = if previous.ptr.len() == nc + 1 {
        previous
    } else {
        let (ptr, col) = galerkin_structure(a, t);
        let blk = vec![[[0.0; B]; B]; col.len()];
        Bsr { ptr, col, blk }
    };
    let mismatch = std::sync::atomic::AtomicBool::new(false);
    {
        let (ptr, col) = (&out.ptr, &out.col);
        split_at_offsets(&mut out.blk, ptr)
            .into_par_iter()
            .enumerate()
            .with_min_len(64)
            .for_each_init(markers, |(coarse_slot, fine_slot), (ci, row)| {
                let acc = galerkin_row(a, t, table, coarse_slot, fine_slot, ci);
                let cols = &col[ptr[ci]..ptr[ci + 1]];
                if acc.len() != cols.len() || acc.iter().zip(cols).any(|(e, &c)| e.0 != c) {
                    mismatch.store(true, std::sync::atomic::Ordering::Relaxed);
                    return;
                }
                for (slot, (_, b)) in row.iter_mut().zip(&acc) {
                    *slot = store(b);
                }
            });
    }
    if !mismatch.into_inner() {
        return out;
    }
    // A previous structure that does not fit (another operator's): built with the rows.
    drop(out);
    galerkin_collect(a, t, table)
}

/// [`galerkin`] row by row into new storage.
fn galerkin_collect<const B: usize>(
    a: &impl Rows<B>,
    t: &Transfer,
    table: &[Perm<B>; 4],
) -> Bsr<B> {
    let (nc, nf) = (t.n_coarse, t.n_fine);
    let markers = || (vec![u32::MAX; nc], vec![u32::MAX; nf]);
    let rows: Vec<Vec<(u32, Stored<B>)>> = (0..nc)
        .into_par_iter()
        .with_min_len(64)
        .map_init(markers, |(coarse_slot, fine_slot), ci| {
            let row = galerkin_row(a, t, table, coarse_slot, fine_slot, ci);
            row.iter().map(|(c, b)| (*c, store(b))).collect()
        })
        .collect();
    let mut out = Bsr::default();
    out.ptr.push(0);
    for row in rows {
        for (c, b) in row {
            out.col.push(c);
            out.blk.push(b);
        }
        out.ptr.push(out.col.len());
    }
    out
}

/// The block structure of P^T A P ([`galerkin`]): per coarse row, the coarse nodes of the
/// stencils of every fine column its fine rows reach, ascending.
fn galerkin_structure<const B: usize>(a: &impl Rows<B>, t: &Transfer) -> (Vec<usize>, Vec<u32>) {
    let (nc, nf) = (t.n_coarse, t.n_fine);
    let (ptr, col) = (a.ptr(), a.col());
    let rows: Vec<Vec<u32>> = (0..nc)
        .into_par_iter()
        .with_min_len(64)
        .map_init(
            || (vec![false; nc], vec![false; nf], Vec::new()),
            |(coarse_seen, fine_seen, fine), ci| {
                fine.clear();
                for s in t.c_ptr[ci] as usize..t.c_ptr[ci + 1] as usize {
                    let i = t.c_fine[s] as usize;
                    for &j in &col[ptr[i]..ptr[i + 1]] {
                        if !fine_seen[j as usize] {
                            fine_seen[j as usize] = true;
                            fine.push(j);
                        }
                    }
                }
                let mut out = Vec::with_capacity(49);
                for &j in fine.iter() {
                    fine_seen[j as usize] = false;
                    for sj in t.f_ptr[j as usize] as usize..t.f_ptr[j as usize + 1] as usize {
                        let cj = t.f_coarse[sj];
                        if !coarse_seen[cj as usize] {
                            coarse_seen[cj as usize] = true;
                            out.push(cj);
                        }
                    }
                }
                for &cj in &out {
                    coarse_seen[cj as usize] = false;
                }
                out.sort_unstable();
                out
            },
        )
        .collect();
    let mut ptr = Vec::with_capacity(nc + 1);
    ptr.push(0);
    for r in &rows {
        ptr.push(ptr.last().expect("pushed above") + r.len());
    }
    (ptr, rows.concat())
}

/// Row `ci` of P^T A P ([`galerkin`]), its blocks sorted by column; `coarse_slot` and
/// `fine_slot` are all `u32::MAX` on entry and on return.
fn galerkin_row<const B: usize>(
    a: &impl Rows<B>,
    t: &Transfer,
    table: &[Perm<B>; 4],
    coarse_slot: &mut [u32],
    fine_slot: &mut [u32],
    ci: usize,
) -> Vec<(u32, Block<B>)> {
    // Pass 1: T_j[pi[f]][g] += wi si[f] A_ij[f][g].
    let mut partial: Vec<(u32, Block<B>)> = Vec::with_capacity(64);
    for s in t.c_ptr[ci] as usize..t.c_ptr[ci + 1] as usize {
        let i = t.c_fine[s] as usize;
        let (pi, si) = table[t.c_q[s] as usize];
        let wi = t.c_w[s];
        let (ptr, col) = (a.ptr(), a.col());
        for p in ptr[i]..ptr[i + 1] {
            let j = col[p] as usize;
            let blk = a.block(p);
            let mut m = fine_slot[j];
            if m == u32::MAX {
                m = partial.len() as u32;
                fine_slot[j] = m;
                partial.push((j as u32, [[0.0; B]; B]));
            }
            let out = &mut partial[m as usize].1;
            for f in 0..B {
                let w = wi * si[f];
                for g in 0..B {
                    out[pi[f]][g] += w * blk[f][g];
                }
            }
        }
    }
    // Pass 2: A_IJ[f][pj[g]] += wj sgn[g] T_j[f][g].
    let mut acc: Vec<(u32, Block<B>)> = Vec::with_capacity(49);
    for (j, tj) in &partial {
        let j = *j as usize;
        fine_slot[j] = u32::MAX;
        for sj in t.f_ptr[j] as usize..t.f_ptr[j + 1] as usize {
            let cj = t.f_coarse[sj];
            let (pj, sgn) = table[t.f_q[sj] as usize];
            let wj = t.f_w[sj];
            let mut m = coarse_slot[cj as usize];
            if m == u32::MAX {
                m = acc.len() as u32;
                coarse_slot[cj as usize] = m;
                acc.push((cj, [[0.0; B]; B]));
            }
            let out = &mut acc[m as usize].1;
            let ws: [f64; B] = std::array::from_fn(|g| wj * sgn[g]);
            for f in 0..B {
                for g in 0..B {
                    out[f][pj[g]] += ws[g] * tj[f][g];
                }
            }
        }
    }
    for (cj, _) in &acc {
        coarse_slot[*cj as usize] = u32::MAX;
    }
    acc.sort_unstable_by_key(|e| e.0);
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spd_inverse_inverts() {
        let a = [
            [4.0, 1.0, 0.5, 0.0],
            [1.0, 3.0, 0.2, 0.1],
            [0.5, 0.2, 2.0, 0.3],
            [0.0, 0.1, 0.3, 1.5],
        ];
        let inv = spd_inverse(&a).unwrap();
        for i in 0..BS {
            for j in 0..BS {
                let s: f64 = (0..BS).map(|k| a[i][k] * inv[k][j]).sum();
                assert!((s - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn perm_is_permute() {
        for q in 0..4 {
            let (u, v) = crate::cross::transition::permute(q, [1.0, 2.0], [3.0, 4.0]);
            let c = [1.0, 2.0, 3.0, 4.0];
            let fine = [u[0], u[1], v[0], v[1]];
            let (perm, sign) = perm_table_for::<BS>(TransitionAction::Vectors)[q as usize];
            for f in 0..BS {
                assert_eq!(fine[f], sign[f] * c[perm[f]]);
            }
            // The z parts (u_z, v_z) move as the whole vectors do.
            let (uz, vz) = crate::cross::transition::permute(q, [1.0], [3.0]);
            let (perm, sign) = perm_table_for::<BS_Z>(TransitionAction::Vectors)[q as usize];
            let (cz, fz) = ([1.0, 3.0], [uz[0], vz[0]]);
            for f in 0..BS_Z {
                assert_eq!(fz[f], sign[f] * cz[perm[f]]);
            }
        }
    }

    #[test]
    fn the_angle_action_is_the_change_of_a_transported_cross() {
        use crate::cross::Cross;
        let (c, dc) = ([0.3, -0.2], [0.01, 0.02]);
        for q in -3..5 {
            let at = |a: f64, b: f64| Cross { alpha: a, beta: b }.transported(q);
            let (c0, c1) = (at(c[0], c[1]), at(c[0] + dc[0], c[1] + dc[1]));
            let fine = [c1.alpha - c0.alpha, c1.beta - c0.beta];
            let (perm, sign) =
                perm_table_for::<BS_Z>(TransitionAction::Angles)[q.rem_euclid(4) as usize];
            for f in 0..BS_Z {
                assert!((fine[f] - sign[f] * dc[perm[f]]).abs() < 1e-15, "q {q}");
            }
        }
    }
}
