//! The pixel graph (paper Sec. 6): nodes are the masked pixels, edges join each pixel to its
//! right and upper neighbour and carry the transition function p_ij of the cross field.

use super::{Lattice, Mask};
use petgraph::graph::{EdgeIndex, NodeIndex, UnGraph};
use petgraph::unionfind::UnionFind;

/// Index of a node (a masked, not excluded pixel).
pub type NodeId = u32;
/// Marks "no node / no edge" in the flat index arrays.
pub const NONE: u32 = u32::MAX;

/// Which neighbour an edge leads to, seen from its first node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeDir {
    /// To the pixel at [col + 1, row].
    Right,
    /// To the pixel at [col, row - 1] (up in the image, +y in the field frame).
    Up,
}

/// The transition function of an edge i -> j: the cross at i, expressed in chart j, is
/// permuted `p` times (Sec. 6, Fig. 9): the angle offset is p pi/2 and [w0, w1] becomes
/// [w_p, w_{p+1}] with w_{k+2} = -w_k, so only p mod 4 matters for vectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Transition {
    pub p: i32,
    /// Whether p is known (activated by the greedy solver, or set by the user).
    pub fixed: bool,
}

/// What a petgraph edge stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EdgeData {
    pub dir: EdgeDir,
    pub transition: Transition,
}

/// Nodes, edges and their flat index tables. Directions index the `[u32; 4]` tables as
/// 0 = right, 1 = up, 2 = left, 3 = down.
#[derive(Debug, Clone)]
pub struct PixelGraph {
    pub width: usize,
    pub height: usize,
    pub lattice: Lattice,
    graph: UnGraph<u32, EdgeData, u32>,
    node_of_pixel: Vec<u32>,
    pixel_of_node: Vec<[u32; 2]>,
    neighbours: Vec<[u32; 4]>,
    node_edges: Vec<[u32; 4]>,
    edges: Vec<[u32; 2]>,
    edge_dirs: Vec<EdgeDir>,
    csr_offsets: Vec<u32>,
    csr_nodes: Vec<u32>,
    csr_edges: Vec<u32>,
    component: Vec<u32>,
    component_sizes: Vec<usize>,
}

impl PixelGraph {
    /// Graph over the mask on the unit lattice.
    pub fn new(mask: &Mask) -> Self {
        Self::build(mask, None, Lattice::default())
    }

    /// Graph over `mask` without the pixels flagged in `excluded` (e.g. discontinuity
    /// strokes), sampling `lattice`.
    ///
    /// # Panics
    /// If `excluded` has another size than the mask (a programming error).
    pub fn build(mask: &Mask, excluded: Option<&[bool]>, lattice: Lattice) -> Self {
        Self::build_filtered(mask, excluded, lattice, &|_, _| true)
    }

    /// Graph over `mask` on `lattice` with only the edges that `keep` accepts: it is given
    /// the first end's pixel [col, row] and the edge's direction. The coarse levels of
    /// [`super::hierarchy`] use it, where two neighbouring coarse pixels are joined only
    /// if a fine edge joins their aggregates.
    pub fn with_edges(
        mask: &Mask,
        lattice: Lattice,
        keep: &dyn Fn([u32; 2], EdgeDir) -> bool,
    ) -> Self {
        Self::build_filtered(mask, None, lattice, keep)
    }

    fn build_filtered(
        mask: &Mask,
        excluded: Option<&[bool]>,
        lattice: Lattice,
        keep: &dyn Fn([u32; 2], EdgeDir) -> bool,
    ) -> Self {
        let (w, h) = (mask.width, mask.height);
        if let Some(ex) = excluded {
            assert_eq!(ex.len(), w * h, "excluded buffer size");
        }
        let is_node = |p: usize| mask.inside[p] && !excluded.is_some_and(|ex| ex[p]);
        let mut node_of_pixel = vec![NONE; w * h];
        let mut pixel_of_node = Vec::new();
        for row in 0..h {
            for col in 0..w {
                let p = row * w + col;
                if is_node(p) {
                    node_of_pixel[p] = pixel_of_node.len() as u32;
                    pixel_of_node.push([col as u32, row as u32]);
                }
            }
        }
        let n = pixel_of_node.len();
        let mut graph = UnGraph::<u32, EdgeData, u32>::with_capacity(n, 2 * n);
        for (i, px) in pixel_of_node.iter().enumerate() {
            let idx = graph.add_node(px[1] * w as u32 + px[0]);
            debug_assert_eq!(idx.index(), i);
        }
        let mut neighbours = vec![[NONE; 4]; n];
        let mut node_edges = vec![[NONE; 4]; n];
        let mut edges = Vec::with_capacity(2 * n);
        let mut edge_dirs = Vec::with_capacity(2 * n);
        for i in 0..n {
            let [col, row] = pixel_of_node[i].map(|v| v as usize);
            let right = (col + 1 < w).then(|| node_of_pixel[row * w + col + 1]);
            let up = (row > 0).then(|| node_of_pixel[(row - 1) * w + col]);
            for (dir, other) in [(EdgeDir::Right, right), (EdgeDir::Up, up)] {
                let Some(j) = other.filter(|&j| j != NONE) else {
                    continue;
                };
                if !keep(pixel_of_node[i], dir) {
                    continue;
                }
                let e = edges.len() as u32;
                graph.add_edge(
                    NodeIndex::new(i),
                    NodeIndex::new(j as usize),
                    EdgeData {
                        dir,
                        transition: Transition::default(),
                    },
                );
                edges.push([i as u32, j]);
                edge_dirs.push(dir);
                let (fwd, back) = if dir == EdgeDir::Right {
                    (0, 2)
                } else {
                    (1, 3)
                };
                neighbours[i][fwd] = j;
                neighbours[j as usize][back] = i as u32;
                node_edges[i][fwd] = e;
                node_edges[j as usize][back] = e;
            }
        }
        let mut csr_offsets = Vec::with_capacity(n + 1);
        let mut csr_nodes = Vec::with_capacity(2 * edges.len());
        let mut csr_edges = Vec::with_capacity(2 * edges.len());
        csr_offsets.push(0);
        for i in 0..n {
            for d in 0..4 {
                if neighbours[i][d] != NONE {
                    csr_nodes.push(neighbours[i][d]);
                    csr_edges.push(node_edges[i][d]);
                }
            }
            csr_offsets.push(csr_nodes.len() as u32);
        }
        let mut uf = UnionFind::<u32>::new(n);
        for &[a, b] in &edges {
            uf.union(a, b);
        }
        // Label components in the order of their first pixel (top-left first): stable output.
        let mut label_of_root = vec![NONE; n];
        let mut component = vec![0u32; n];
        let mut component_sizes = Vec::new();
        for i in 0..n {
            let root = uf.find(i as u32) as usize;
            if label_of_root[root] == NONE {
                label_of_root[root] = component_sizes.len() as u32;
                component_sizes.push(0);
            }
            component[i] = label_of_root[root];
            component_sizes[component[i] as usize] += 1;
        }
        PixelGraph {
            width: w,
            height: h,
            lattice,
            graph,
            node_of_pixel,
            pixel_of_node,
            neighbours,
            node_edges,
            edges,
            edge_dirs,
            csr_offsets,
            csr_nodes,
            csr_edges,
            component,
            component_sizes,
        }
    }

    pub fn n_nodes(&self) -> usize {
        self.pixel_of_node.len()
    }
    pub fn n_edges(&self) -> usize {
        self.edges.len()
    }
    /// The petgraph graph; node weights are pixel indices (row * width + col).
    pub fn graph(&self) -> &UnGraph<u32, EdgeData, u32> {
        &self.graph
    }
    /// Node at pixel [col, row], or `None` outside the mask / excluded.
    pub fn node_at(&self, col: usize, row: usize) -> Option<NodeId> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let n = self.node_of_pixel[row * self.width + col];
        (n != NONE).then_some(n)
    }
    /// Per pixel (row-major): its node or [`NONE`].
    pub fn node_of_pixel(&self) -> &[u32] {
        &self.node_of_pixel
    }
    /// Pixel [col, row] of a node.
    pub fn pixel(&self, node: NodeId) -> [u32; 2] {
        self.pixel_of_node[node as usize]
    }
    pub fn pixels(&self) -> &[[u32; 2]] {
        &self.pixel_of_node
    }
    /// Neighbour nodes [right, up, left, down], [`NONE`] where absent.
    pub fn neighbours(&self) -> &[[u32; 4]] {
        &self.neighbours
    }
    /// Edge ids [right, up, left, down] at each node, [`NONE`] where absent.
    pub fn node_edges(&self) -> &[[u32; 4]] {
        &self.node_edges
    }
    /// Edge endpoints [i, j]: j is the right or upper neighbour of i.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }
    pub fn edge_dir(&self, e: u32) -> EdgeDir {
        self.edge_dirs[e as usize]
    }
    /// Compressed adjacency: neighbours of node i are `csr_nodes[csr_offsets[i]..csr_offsets[i+1]]`.
    pub fn csr(&self) -> (&[u32], &[u32], &[u32]) {
        (&self.csr_offsets, &self.csr_nodes, &self.csr_edges)
    }
    /// Connected component (patch) label of each node; labels follow the first pixel of
    /// each patch in row-major order.
    pub fn components(&self) -> &[u32] {
        &self.component
    }
    pub fn n_components(&self) -> usize {
        self.component_sizes.len()
    }
    pub fn component_sizes(&self) -> &[usize] {
        &self.component_sizes
    }
    pub fn transition(&self, e: u32) -> Transition {
        self.graph[EdgeIndex::new(e as usize)].transition
    }
    pub fn set_transition(&mut self, e: u32, t: Transition) {
        self.graph[EdgeIndex::new(e as usize)].transition = t;
    }
    /// All p_ij in edge order (a flat copy for hot loops).
    pub fn transitions(&self) -> Vec<i32> {
        self.graph.edge_weights().map(|d| d.transition.p).collect()
    }
}
