//! Element sets: the pixel stencils a term reads (a node, an edge, a node with its forward
//! neighbours), as flat node lists so hot loops need no graph traversal.

use crate::domain::{PixelGraph, NONE};

/// A list of elements, each made of `width` nodes, plus an id per element (the node or
/// edge it came from) so terms can look up per-element data.
#[derive(Debug, Clone, Default)]
pub struct Stencils {
    width: usize,
    nodes: Vec<u32>,
    ids: Vec<u32>,
}

impl Stencils {
    /// Elements of `width` nodes from a flat list (`nodes.len()` = width * ids.len()).
    pub fn from_flat(width: usize, nodes: Vec<u32>, ids: Vec<u32>) -> Self {
        assert_eq!(nodes.len(), width * ids.len(), "stencil buffer size");
        Stencils { width, nodes, ids }
    }

    /// One element per node: [i]; id = node.
    pub fn nodes(graph: &PixelGraph) -> Self {
        let n = graph.n_nodes() as u32;
        Stencils {
            width: 1,
            nodes: (0..n).collect(),
            ids: (0..n).collect(),
        }
    }

    /// One element per listed node: [i]; id = index in the list.
    pub fn node_list(list: &[u32]) -> Self {
        Stencils {
            width: 1,
            nodes: list.to_vec(),
            ids: (0..list.len() as u32).collect(),
        }
    }

    /// One element per edge: [i, j] with j the right or upper neighbour of i; id = edge.
    pub fn edges(graph: &PixelGraph) -> Self {
        let nodes = graph.edges().iter().flat_map(|e| *e).collect();
        Stencils {
            width: 2,
            nodes,
            ids: (0..graph.n_edges() as u32).collect(),
        }
    }

    /// One element per node that has both a right and an upper neighbour:
    /// [i, right(i), up(i)], the forward-difference cell of the finite differences; id = i.
    pub fn forward_cells(graph: &PixelGraph) -> Self {
        let mut nodes = Vec::new();
        let mut ids = Vec::new();
        for (i, nb) in graph.neighbours().iter().enumerate() {
            if nb[0] != NONE && nb[1] != NONE {
                nodes.extend_from_slice(&[i as u32, nb[0], nb[1]]);
                ids.push(i as u32);
            }
        }
        Stencils {
            width: 3,
            nodes,
            ids,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
    /// Nodes of element `e`.
    #[inline]
    pub fn element(&self, e: usize) -> &[u32] {
        &self.nodes[e * self.width..(e + 1) * self.width]
    }
    /// The node or edge element `e` was built from.
    #[inline]
    pub fn id(&self, e: usize) -> u32 {
        self.ids[e]
    }
}
