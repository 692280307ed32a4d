//! The tube grid: `n1` nodes around (coordinate s̃1, circular-muscle direction, periodic) and
//! `n2` nodes along (coordinate s̃2, longitudinal-muscle direction, cardia → pylorus,
//! bounded). Node `(i, j)` has index `i + n1·j`. Cell `(i, j)` has corners `(i, j)`,
//! `(i+1, j)`, `(i, j+1)`, `(i+1, j+1)` with `i+1` taken modulo `n1`; there are `n1·(n2−1)`
//! cells. The rings `j = 0` and `j = n2−1` are the two ends of the tube.

use serde::Serialize;

/// Structured tube grid, periodic around, bounded along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Grid {
    /// Nodes around (periodic).
    pub n1: usize,
    /// Nodes along (bounded; rings 0 and n2−1 are the ends).
    pub n2: usize,
}

impl Grid {
    /// Smallest grid the discretisation accepts.
    pub const MIN_AROUND: usize = 8;
    /// Smallest number of rings.
    pub const MIN_ALONG: usize = 3;

    /// A grid of `n1 × n2` nodes (sizes are validated by the scenario layer).
    pub fn new(n1: usize, n2: usize) -> Self {
        Self { n1, n2 }
    }
    /// Number of nodes.
    #[inline]
    pub fn nodes(&self) -> usize {
        self.n1 * self.n2
    }
    /// Number of cells.
    #[inline]
    pub fn cells(&self) -> usize {
        self.n1 * (self.n2 - 1)
    }
    /// Node index of `(i, j)`; `i` is wrapped around.
    #[inline(always)]
    pub fn idx(&self, i: usize, j: usize) -> usize {
        (i % self.n1) + self.n1 * j
    }
    /// `(i, j)` of a node index.
    #[inline]
    pub fn ij(&self, k: usize) -> (usize, usize) {
        (k % self.n1, k / self.n1)
    }
    /// Is node `k` on one of the two end rings?
    #[inline]
    pub fn on_end_ring(&self, k: usize) -> bool {
        let j = k / self.n1;
        j == 0 || j == self.n2 - 1
    }
    /// The four node indices of cell `(i, j)` in the order p00, p10, p01, p11.
    #[inline(always)]
    pub fn cell_nodes(&self, i: usize, j: usize) -> [usize; 4] {
        let i1 = if i + 1 == self.n1 { 0 } else { i + 1 };
        let r0 = self.n1 * j;
        let r1 = r0 + self.n1;
        [r0 + i, r0 + i1, r1 + i, r1 + i1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn indexing_wraps_and_round_trips() {
        let g = Grid::new(5, 4);
        assert_eq!(g.nodes(), 20);
        assert_eq!(g.cells(), 15);
        for k in 0..g.nodes() {
            let (i, j) = g.ij(k);
            assert_eq!(g.idx(i, j), k);
        }
        assert_eq!(g.cell_nodes(4, 1), [9, 5, 14, 10]);
        assert!(g.on_end_ring(3) && g.on_end_ring(17) && !g.on_end_ring(7));
    }
}
