//! Unknowns as per-node blocks (alpha, beta | u, v | u_z, v_z | s, t), some of them fixed.

/// A named block of `dim` unknowns per node. Global index = offset + node * dim + comp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    pub id: usize,
    pub dim: usize,
    pub offset: usize,
    pub n_nodes: usize,
}

impl Block {
    /// Global variable index of component `comp` at `node`.
    #[inline]
    pub fn index(&self, node: u32, comp: usize) -> u32 {
        debug_assert!(comp < self.dim && (node as usize) < self.n_nodes);
        (self.offset + node as usize * self.dim + comp) as u32
    }
    /// Range of this block in the global vector.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.dim * self.n_nodes
    }
}

/// The variable layout of a model, the current values and which variables are fixed.
#[derive(Debug, Clone, Default)]
pub struct Variables {
    n_nodes: usize,
    names: Vec<String>,
    blocks: Vec<Block>,
    /// Current values of all variables (fixed ones included).
    pub values: Vec<f64>,
    fixed: Vec<bool>,
}

impl Variables {
    /// An empty layout over `n_nodes` nodes.
    pub fn new(n_nodes: usize) -> Self {
        Variables {
            n_nodes,
            ..Default::default()
        }
    }

    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }

    /// Adds a block of `dim` unknowns per node, initialised to zero.
    pub fn add_block(&mut self, name: &str, dim: usize) -> Block {
        let block = Block {
            id: self.blocks.len(),
            dim,
            offset: self.values.len(),
            n_nodes: self.n_nodes,
        };
        self.names.push(name.to_string());
        self.blocks.push(block);
        self.values
            .resize(self.values.len() + dim * self.n_nodes, 0.0);
        self.fixed.resize(self.values.len(), false);
        block
    }

    /// The block called `name`, if any.
    pub fn block(&self, name: &str) -> Option<Block> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.blocks[i])
    }

    pub fn blocks(&self) -> impl Iterator<Item = (&str, Block)> {
        self.names
            .iter()
            .map(String::as_str)
            .zip(self.blocks.iter().copied())
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Fixes (or frees) one variable: a fixed variable keeps its value and is no unknown.
    pub fn set_fixed(&mut self, var: u32, fixed: bool) {
        self.fixed[var as usize] = fixed;
    }

    /// Fixes or frees a whole block (e.g. freeze v while solving for u).
    pub fn set_block_fixed(&mut self, block: Block, fixed: bool) {
        self.fixed[block.range()]
            .iter_mut()
            .for_each(|f| *f = fixed);
    }

    pub fn is_fixed(&self, var: u32) -> bool {
        self.fixed[var as usize]
    }

    pub fn fixed_flags(&self) -> &[bool] {
        &self.fixed
    }

    /// The node a variable belongs to.
    pub fn node_of(&self, var: u32) -> u32 {
        let v = var as usize;
        let b = self
            .blocks
            .iter()
            .rev()
            .find(|b| b.offset <= v)
            .expect("variable index in range");
        ((v - b.offset) / b.dim) as u32
    }

    /// A small integer telling apart the variables of one node: block id * 16 + component.
    pub fn class_of(&self, var: u32) -> u32 {
        let v = var as usize;
        let b = self
            .blocks
            .iter()
            .rev()
            .find(|b| b.offset <= v)
            .expect("variable index in range");
        (b.id * 16 + (v - b.offset) % b.dim) as u32
    }

    /// Values of one block.
    pub fn block_values(&self, block: Block) -> &[f64] {
        &self.values[block.range()]
    }

    pub fn block_values_mut(&mut self, block: Block) -> &mut [f64] {
        &mut self.values[block.range()]
    }
}

/// The pixel and class of every unknown of an assembled system, for the nested-dissection
/// ordering of the sparse Cholesky solver.
pub fn unknown_pixels(
    graph: &crate::domain::PixelGraph,
    vars: &Variables,
    free_vars: &[u32],
) -> (Vec<[f32; 2]>, Vec<u32>) {
    let coords = free_vars
        .iter()
        .map(|&v| {
            let [c, r] = graph.pixel(vars.node_of(v));
            [c as f32, r as f32]
        })
        .collect();
    (
        coords,
        free_vars.iter().map(|&v| vars.class_of(v)).collect(),
    )
}
