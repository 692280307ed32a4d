//! A geometric multigrid V-cycle for symmetric positive definite 9-point operators on the
//! tube grid: the preconditioner of the implicit propagation step whose iteration count does
//! not grow with the grid.
//!
//! **Hierarchy.** Level 0 is the operator itself (rows `A_k[slot]`, slot `(di+1) + 3(dj+1)`
//! the coefficient of node `(i+di, j+dj)`, `i` periodic around, `j` bounded along). Each
//! coarser level keeps every second node in both directions: along, the nodes `0, 2, 4, …`
//! and always the last ring (so an even ring count leaves one interval of length 1); around,
//! the nodes `0, 2, 4, …` (an odd count leaves one interval of length 1 across the seam). A
//! fine node between two coarse ones takes their mean, so the prolongation `P` is bilinear in
//! the grid indices and the restriction is `Pᵀ`. The coarse operators are Galerkin's,
//! `A_{l+1} = Pᵀ A_l P`, computed row by row in gather form; with bilinear `P` and a coarse
//! offset of at most one node they stay 9-point. Coarsening around stops at 3 nodes, along at
//! 2 rings; the coarsest level (at most [`COARSEST`] nodes) is solved exactly by a dense
//! Cholesky factorisation (faer).
//!
//! **Smoother.** Alternating zebra line Gauss–Seidel: the rings (periodic tridiagonal solves,
//! Sherman–Morrison on a Thomas factorisation) of one parity, then of the other, then the
//! columns along the tube (tridiagonal, Thomas) in the same way. Line relaxation in both
//! directions makes the cycle robust to the two anisotropies of the stomach: the 10:1
//! conductivity of the longitudinal layer along its fibres and the short rings near the
//! cardia and the pylorus. The post-smoother visits the same lines in the reverse order, so
//! the V-cycle is a symmetric positive definite operator, as conjugate gradients need.
//! BiCGSTAB may take the cheaper V(0,1) cycle ([`Multigrid::set_symmetric`]).
//!
//! **Cost and determinism.** One V(1,1) cycle costs about 12 operator applications' worth of
//! flops at the finest level and 4/3 of that in all; the setup (Galerkin products, line
//! factorisations) is O(N) and is redone when the operator is re-assembled. Lines of one
//! colour are independent and run in parallel above [`crate::krylov::BLOCK`] nodes, each line
//! by the same serial code: the same bits for any number of threads. No allocation after
//! [`Multigrid::new`]. Written here because no crate offers structured-grid multigrid on a
//! periodic tube (the algebraic multigrid libraries are C++).

use crate::grid::Grid;
use crate::krylov::BLOCK;
use rayon::prelude::*;

/// Largest coarsest level, solved by a dense factorisation.
pub const COARSEST: usize = 64;

/// One direction's coarsening: every second node, the ends kept.
#[derive(Debug, Clone)]
struct Coarsen1d {
    fine: usize,
    coarse: usize,
    periodic: bool,
    /// Per fine node: its coarse parents and weights (the second weight 0 for a coarse node).
    parents: Vec<[(u32, f64); 2]>,
    /// Per coarse node: the fine nodes that interpolate from it, with their weights (padded
    /// with weight 0).
    children: Vec<[(u32, f64); 3]>,
}

impl Coarsen1d {
    /// The coarsening of `n` nodes, or None when the coarse line would be too short (below 3
    /// nodes around, 2 along).
    fn new(n: usize, periodic: bool) -> Option<Self> {
        let coarse = if periodic { n.div_ceil(2) } else { n / 2 + 1 };
        let too_short = if periodic {
            coarse < 3
        } else {
            coarse < 2 || n < 3
        };
        if too_short || coarse >= n {
            return None;
        }
        let mut parents = vec![[(0u32, 0.0); 2]; n];
        for (f, p) in parents.iter_mut().enumerate() {
            *p = if f % 2 == 0 {
                [((f / 2) as u32, 1.0), (0, 0.0)]
            } else if !periodic && f == n - 1 {
                [((coarse - 1) as u32, 1.0), (0, 0.0)]
            } else {
                let right = f.div_ceil(2) % coarse;
                [(((f - 1) / 2) as u32, 0.5), (right as u32, 0.5)]
            };
        }
        let mut children = vec![[(0u32, 0.0); 3]; coarse];
        let mut count = vec![0usize; coarse];
        for (f, p) in parents.iter().enumerate() {
            for &(c, w) in p {
                if w != 0.0 {
                    let c = c as usize;
                    children[c][count[c]] = (f as u32, w);
                    count[c] += 1;
                }
            }
        }
        Some(Self {
            fine: n,
            coarse,
            periodic,
            parents,
            children,
        })
    }

    /// Offset `-1, 0, 1` from coarse node `from` to `to` (periodic around).
    #[inline]
    fn offset(&self, from: usize, to: usize) -> usize {
        if self.periodic {
            if to == from {
                1
            } else if to == from + 1 || to + self.coarse == from + 1 {
                2
            } else {
                debug_assert!(to + 1 == from || to + 1 == from + self.coarse);
                0
            }
        } else {
            debug_assert!(to + 1 >= from && to <= from + 1);
            to + 1 - from
        }
    }
}

/// Apply `f(line, entries)` to the consecutive lines of `len` entries of `v`: in parallel over
/// blocks of about [`BLOCK`] entries when `par`, each block serially (the same bits for any
/// number of threads, and no task per line).
fn for_lines<T: Send>(v: &mut [T], len: usize, par: bool, f: impl Fn(usize, &mut [T]) + Sync) {
    let per = (BLOCK / len).max(1);
    let block = |(b, chunk): (usize, &mut [T])| {
        for (d, line) in chunk.chunks_mut(len).enumerate() {
            f(b * per + d, line);
        }
    };
    if par {
        v.par_chunks_mut(per * len).enumerate().for_each(block);
    } else {
        v.chunks_mut(per * len).enumerate().for_each(block);
    }
}

/// One level: its operator, line factorisations and work vectors.
#[derive(Debug)]
struct Level {
    n1: usize,
    n2: usize,
    rows: Vec<[f64; 9]>,
    /// Ring lines, per node: the Thomas factors of the corner-modified tridiagonal `T`
    /// (`c'`, `1/den`) and the Sherman–Morrison vector `q = T⁻¹u`; per ring
    /// `[l_0/γ, 1/(1 + vᵀq)]`.
    ring_f: Vec<[f64; 3]>,
    ring_sm: Vec<[f64; 2]>,
    /// Column lines (layout `[i][j]`): the Thomas factors `c'`, `1/den`.
    col_f: Vec<[f64; 2]>,
    x: Vec<f64>,
    b: Vec<f64>,
    /// Scratch: new ring values (layout `[j][i]`), column values (layout `[block][j][i]`)
    /// or the residual.
    tmp: Vec<f64>,
    /// To the next coarser level (None on the coarsest).
    around: Option<Coarsen1d>,
    along: Option<Coarsen1d>,
    parallel: bool,
}

impl Level {
    fn new(n1: usize, n2: usize) -> Self {
        let n = n1 * n2;
        Self {
            n1,
            n2,
            rows: vec![[0.0; 9]; n],
            ring_f: vec![[0.0; 3]; n],
            ring_sm: vec![[0.0; 2]; n2],
            col_f: vec![[0.0; 2]; n],
            x: vec![0.0; n],
            b: vec![0.0; n],
            tmp: vec![0.0; n],
            around: None,
            along: None,
            parallel: n > BLOCK,
        }
    }

    fn nodes(&self) -> usize {
        self.n1 * self.n2
    }

    fn bytes(&self) -> usize {
        8 * (9 + 3 + 2 + 3) * self.nodes() + 16 * self.n2
    }

    /// Ring `j` of `y = A x` at this level.
    fn apply(rows: &[[f64; 9]], n1: usize, n2: usize, x: &[f64], j: usize, yring: &mut [f64]) {
        for (i, y) in yring.iter_mut().enumerate() {
            let r = &rows[i + n1 * j];
            let im = if i == 0 { n1 - 1 } else { i - 1 };
            let ip = if i + 1 == n1 { 0 } else { i + 1 };
            let mut s = r[3] * x[im + n1 * j] + r[4] * x[i + n1 * j] + r[5] * x[ip + n1 * j];
            if j > 0 {
                let o = n1 * (j - 1);
                s += r[0] * x[im + o] + r[1] * x[i + o] + r[2] * x[ip + o];
            }
            if j + 1 < n2 {
                let o = n1 * (j + 1);
                s += r[6] * x[im + o] + r[7] * x[i + o] + r[8] * x[ip + o];
            }
            *y = s;
        }
    }

    /// Factorise the line solvers of the current rows.
    fn factor_lines(&mut self) {
        let (n1, n2, par) = (self.n1, self.n2, self.parallel);
        let rows = &self.rows;
        // Rings: periodic tridiagonal (l_i, d_i, u_i) = slots (3, 4, 5). With γ = −d_0,
        // A = T + u vᵀ, u = (γ, 0…, u_{n−1}), v = (1, 0…, l_0/γ), T = A with d_0 − γ and
        // d_{n−1} − u_{n−1} l_0/γ and no corners.
        for_lines(&mut self.ring_f, n1, par, |j, f| {
            let row = |i: usize| &rows[i + n1 * j];
            let gamma = -row(0)[4];
            let (l0, un) = (row(0)[3], row(n1 - 1)[5]);
            let mut prev = 0.0;
            let mut prevq = 0.0;
            for (i, fi) in f.iter_mut().enumerate() {
                let r = row(i);
                let mut d = r[4];
                let mut u = 0.0;
                if i == 0 {
                    d -= gamma;
                    u = gamma;
                }
                if i == n1 - 1 {
                    d -= un * l0 / gamma;
                    u = un;
                }
                let l = if i == 0 { 0.0 } else { r[3] };
                let inv = 1.0 / (d - l * prev);
                let cp = if i + 1 < n1 { r[5] * inv } else { 0.0 };
                let q = (u - l * prevq) * inv;
                *fi = [cp, inv, q];
                prev = cp;
                prevq = q;
            }
            for i in (0..n1 - 1).rev() {
                f[i][2] -= f[i][0] * f[i + 1][2];
            }
        });
        for (j, sm) in self.ring_sm.iter_mut().enumerate() {
            let o = n1 * j;
            let v_last = rows[o][3] / -rows[o][4];
            let vq = self.ring_f[o][2] + v_last * self.ring_f[o + n1 - 1][2];
            *sm = [v_last, 1.0 / (1.0 + vq)];
        }
        // Columns: tridiagonal (slots 1, 4, 7), factors stored by node; the elimination
        // runs down all columns at once, ring by ring (a streaming pass).
        for j in 0..n2 {
            for i in 0..n1 {
                let k = i + n1 * j;
                let r = &rows[k];
                let (l, prev) = if j == 0 {
                    (0.0, 0.0)
                } else {
                    (r[1], self.col_f[k - n1][0])
                };
                let inv = 1.0 / (r[4] - l * prev);
                let cp = if j + 1 < n2 { r[7] * inv } else { 0.0 };
                self.col_f[k] = [cp, inv];
            }
        }
    }

    /// Relax the rings of parity `colour` (0 or 1): each ring solved exactly with its
    /// neighbours fixed.
    fn ring_sweep(&mut self, colour: usize) {
        let (n1, n2, par) = (self.n1, self.n2, self.parallel);
        let (rows, rf, sm, b) = (&self.rows, &self.ring_f, &self.ring_sm, &self.b);
        let xr = &self.x;
        for_lines(&mut self.tmp, n1, par, |j, t| {
            if j % 2 != colour {
                return;
            }
            let o = n1 * j;
            let (rows, rf, b) = (&rows[o..o + n1], &rf[o..o + n1], &b[o..o + n1]);
            let below = (j > 0).then(|| &xr[o - n1..o]);
            let above = (j + 1 < n2).then(|| &xr[o + n1..o + 2 * n1]);
            // Right-hand side with the neighbouring rings fixed, and T y = rhs forward.
            let mut prev = 0.0;
            for i in 0..n1 {
                let r = &rows[i];
                let im = if i == 0 { n1 - 1 } else { i - 1 };
                let ip = if i + 1 == n1 { 0 } else { i + 1 };
                let mut s = b[i];
                if let Some(x) = below {
                    s -= r[0] * x[im] + r[1] * x[i] + r[2] * x[ip];
                }
                if let Some(x) = above {
                    s -= r[6] * x[im] + r[7] * x[i] + r[8] * x[ip];
                }
                let l = if i == 0 { 0.0 } else { r[3] };
                prev = (s - l * prev) * rf[i][1];
                t[i] = prev;
            }
            for i in (0..n1 - 1).rev() {
                t[i] -= rf[i][0] * t[i + 1];
            }
            // x = y − (vᵀy / (1 + vᵀq)) q.
            let [v_last, f] = sm[j];
            let c = (t[0] + v_last * t[n1 - 1]) * f;
            for (ti, fi) in t.iter_mut().zip(rf) {
                *ti -= c * fi[2];
            }
        });
        let tmp = &self.tmp;
        for_lines(&mut self.x, n1, par, |j, xv| {
            if j % 2 == colour {
                xv.copy_from_slice(&tmp[n1 * j..n1 * (j + 1)]);
            }
        });
    }

    /// Colour of column `i`: its parity, and a third colour for the last column of an odd
    /// ring (it neighbours column 0 across the seam).
    #[inline]
    fn column_colour(n1: usize, i: usize) -> usize {
        if n1 % 2 == 1 && i == n1 - 1 {
            2
        } else {
            i % 2
        }
    }

    /// Columns per block of the column sweeps (about [`BLOCK`] nodes per block).
    fn column_block(&self) -> usize {
        (BLOCK / self.n2).clamp(1, self.n1)
    }

    /// Relax the columns of colour `colour` (0, 1 or 2). The columns are taken in blocks of
    /// [`Self::column_block`]; each block eliminates down its columns ring by ring into its
    /// own part of the scratch (layout `[block][j][i]`), so that every pass reads the
    /// operator ring by ring.
    fn column_sweep(&mut self, colour: usize) {
        let (n1, n2, par) = (self.n1, self.n2, self.parallel);
        if colour == 2 && n1 % 2 == 0 {
            return;
        }
        let cw = self.column_block();
        let (start, step) = if colour == 2 {
            (n1 - 1, n1)
        } else {
            (colour, 2)
        };
        let (rows, cf, b, xr) = (&self.rows, &self.col_f, &self.b, &self.x);
        let colour_in = |i0: usize, i1: usize| {
            // The columns of this colour in [i0, i1).
            let first = if i0 <= start {
                start
            } else {
                start + (i0 - start).div_ceil(step) * step
            };
            (first..i1)
                .step_by(step)
                .filter(move |&i| Self::column_colour(n1, i) == colour)
        };
        for_lines(&mut self.tmp, cw * n2, par, |blk, t| {
            let i0 = blk * cw;
            let i1 = (i0 + cw).min(n1);
            let w = i1 - i0;
            for j in 0..n2 {
                let o = n1 * j;
                for i in colour_in(i0, i1) {
                    let im = if i == 0 { n1 - 1 } else { i - 1 };
                    let ip = if i + 1 == n1 { 0 } else { i + 1 };
                    let k = i + o;
                    let r = &rows[k];
                    let mut s = b[k] - r[3] * xr[im + o] - r[5] * xr[ip + o];
                    let mut prev = 0.0;
                    if j > 0 {
                        let p = o - n1;
                        s -= r[0] * xr[im + p] + r[2] * xr[ip + p];
                        prev = r[1] * t[(j - 1) * w + i - i0];
                    }
                    if j + 1 < n2 {
                        let p = o + n1;
                        s -= r[6] * xr[im + p] + r[8] * xr[ip + p];
                    }
                    t[j * w + i - i0] = (s - prev) * cf[k][1];
                }
            }
            for j in (0..n2 - 1).rev() {
                for i in colour_in(i0, i1) {
                    let next = t[(j + 1) * w + i - i0];
                    t[j * w + i - i0] -= cf[i + n1 * j][0] * next;
                }
            }
        });
        let tmp = &self.tmp;
        for_lines(&mut self.x, n1, par, |j, xv| {
            for blk in 0..n1.div_ceil(cw) {
                let i0 = blk * cw;
                let i1 = (i0 + cw).min(n1);
                let w = i1 - i0;
                let base = i0 * n2 + j * w;
                for i in colour_in(i0, i1) {
                    xv[i] = tmp[base + i - i0];
                }
            }
        });
    }

    /// The pre-smoother: rings 0, 1, then columns 0, 1, 2.
    fn pre_smooth(&mut self) {
        self.ring_sweep(0);
        self.ring_sweep(1);
        for c in 0..3 {
            self.column_sweep(c);
        }
    }

    /// The post-smoother, the adjoint of [`Self::pre_smooth`]: columns 2, 1, 0, rings 1, 0.
    fn post_smooth(&mut self) {
        for c in (0..3).rev() {
            self.column_sweep(c);
        }
        self.ring_sweep(1);
        self.ring_sweep(0);
    }

    /// The residual `b − A x`, into the scratch (which [`restrict`] reads).
    fn residual(&mut self) {
        let (n1, n2, par) = (self.n1, self.n2, self.parallel);
        let (rows, x, b) = (&self.rows, &self.x, &self.b);
        for_lines(&mut self.tmp, n1, par, |j, r| {
            Self::apply(rows, n1, n2, x, j, r);
            for (v, bi) in r.iter_mut().zip(&b[n1 * j..n1 * (j + 1)]) {
                *v = bi - *v;
            }
        });
    }
}

/// The multigrid hierarchy of one operator.
pub struct Multigrid {
    levels: Vec<Level>,
    /// The coarsest operator, then its dense Cholesky factor (lower triangle).
    coarse: faer::Mat<f64>,
    coarse_scratch: faer::dyn_stack::MemBuffer,
    /// The coarsest factorisation succeeded (otherwise `coarse`'s diagonal holds √A_kk).
    coarse_ok: bool,
    /// V(1,1) (true) or V(0,1).
    symmetric: bool,
}

impl std::fmt::Debug for Multigrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Multigrid {{ levels: {:?} }}", self.level_sizes())
    }
}

impl Multigrid {
    /// The hierarchy's work arrays for `grid` (factorise with [`Self::factor`] before
    /// solving).
    pub fn new(grid: Grid) -> Self {
        let mut levels = vec![Level::new(grid.n1, grid.n2)];
        loop {
            let last = levels.last_mut().expect("level 0");
            if last.nodes() <= COARSEST {
                break;
            }
            let around = Coarsen1d::new(last.n1, true);
            let along = Coarsen1d::new(last.n2, false);
            if around.is_none() && along.is_none() {
                break;
            }
            // A direction that cannot coarsen keeps its nodes (identity transfer).
            let around = around.unwrap_or_else(|| Coarsen1d::identity(last.n1, true));
            let along = along.unwrap_or_else(|| Coarsen1d::identity(last.n2, false));
            let (c1, c2) = (around.coarse, along.coarse);
            last.around = Some(around);
            last.along = Some(along);
            levels.push(Level::new(c1, c2));
        }
        let nc = levels.last().expect("a level").nodes();
        let scratch = faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
            nc,
            faer::Par::Seq,
            Default::default(),
        )
        .or(
            faer::linalg::cholesky::llt::solve::solve_in_place_scratch::<f64>(
                nc,
                1,
                faer::Par::Seq,
            ),
        );
        Self {
            levels,
            coarse: faer::Mat::zeros(nc, nc),
            coarse_scratch: faer::dyn_stack::MemBuffer::new(scratch),
            coarse_ok: false,
            symmetric: true,
        }
    }

    /// Number of levels (1: the operator alone, solved directly).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Nodes of each level, finest first.
    pub fn level_sizes(&self) -> Vec<(usize, usize)> {
        self.levels.iter().map(|l| (l.n1, l.n2)).collect()
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(Level::bytes).sum::<usize>()
            + 8 * self.coarse.nrows() * self.coarse.ncols()
    }

    /// Build the hierarchy of the symmetric positive definite matrix whose row `k` is
    /// `row(k)`: the Galerkin coarse operators, the line factorisations and the coarsest
    /// factor.
    pub fn factor(&mut self, row: impl Fn(usize) -> [f64; 9] + Sync) {
        {
            let l0 = &mut self.levels[0];
            if l0.parallel {
                l0.rows
                    .par_iter_mut()
                    .enumerate()
                    .for_each(|(k, r)| *r = row(k));
            } else {
                for (k, r) in l0.rows.iter_mut().enumerate() {
                    *r = row(k);
                }
            }
        }
        for l in 0..self.levels.len() - 1 {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&fine[l], &mut coarse[0]);
            galerkin(f, c);
        }
        for level in &mut self.levels {
            level.factor_lines();
        }
        self.factor_coarsest();
    }

    fn factor_coarsest(&mut self) {
        let last = self.levels.last().expect("a level");
        let (n1, n2) = (last.n1, last.n2);
        let n = n1 * n2;
        let a = &mut self.coarse;
        a.fill(0.0);
        for j in 0..n2 {
            for i in 0..n1 {
                let k = i + n1 * j;
                for (slot, &v) in last.rows[k].iter().enumerate() {
                    let (di, dj) = (slot % 3, slot / 3);
                    if v == 0.0 || j + dj < 1 || j + dj > n2 {
                        continue;
                    }
                    let (ii, jj) = ((i + n1 + di - 1) % n1, j + dj - 1);
                    a[(k, ii + n1 * jj)] += v;
                }
            }
        }
        // Symmetrise (the Galerkin product is symmetric up to rounding).
        for r in 0..n {
            for c in 0..r {
                let m = 0.5 * (a[(r, c)] + a[(c, r)]);
                a[(r, c)] = m;
                a[(c, r)] = m;
            }
        }
        let stack = faer::dyn_stack::MemStack::new(&mut self.coarse_scratch);
        let ok = faer::linalg::cholesky::llt::factor::cholesky_in_place(
            a.as_mut(),
            Default::default(),
            faer::Par::Seq,
            stack,
            Default::default(),
        )
        .is_ok();
        self.coarse_ok = ok;
        if !ok {
            // Not positive definite (it is, for a positive definite fine operator): the
            // diagonal instead, which keeps the cycle a valid, weaker preconditioner.
            for k in 0..n {
                let d: f64 = last.rows[k][4];
                a[(k, k)] = d.abs().max(f64::MIN_POSITIVE).sqrt();
            }
        }
    }

    /// Use the symmetric V(1,1) cycle (`true`, the default; conjugate gradients need it) or
    /// the V(0,1) cycle without pre-smoothing (`false`: half the smoothing, for BiCGSTAB).
    pub fn set_symmetric(&mut self, symmetric: bool) {
        self.symmetric = symmetric;
    }

    /// `z ≈ A⁻¹ r` by one V(1,1) cycle from zero (V(0,1) when not [`Self::set_symmetric`]).
    pub fn solve(&mut self, r: &[f64], z: &mut [f64]) {
        let nl = self.levels.len();
        self.levels[0].b.copy_from_slice(r);
        for l in 0..nl - 1 {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&mut fine[l], &mut coarse[0]);
            f.x.iter_mut().for_each(|v| *v = 0.0);
            if self.symmetric {
                f.pre_smooth();
                f.residual();
            } else {
                f.tmp.copy_from_slice(&f.b);
            }
            restrict(f, c);
        }
        // Coarsest: L Lᵀ x = b.
        {
            let last = self.levels.last_mut().expect("a level");
            let n = last.nodes();
            last.x.copy_from_slice(&last.b);
            let x = faer::MatMut::from_column_major_slice_mut(&mut last.x, n, 1);
            if self.coarse_ok {
                let stack = faer::dyn_stack::MemStack::new(&mut self.coarse_scratch);
                faer::linalg::cholesky::llt::solve::solve_in_place(
                    self.coarse.as_ref(),
                    x,
                    faer::Par::Seq,
                    stack,
                );
            } else {
                for (k, v) in last.x.iter_mut().enumerate() {
                    let d = self.coarse[(k, k)];
                    *v /= d * d;
                }
            }
        }
        for l in (0..nl - 1).rev() {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&mut fine[l], &coarse[0]);
            prolong_add(c, f);
            f.post_smooth();
        }
        z.copy_from_slice(&self.levels[0].x);
    }
}

impl Coarsen1d {
    /// The identity transfer (a direction that does not coarsen).
    fn identity(n: usize, periodic: bool) -> Self {
        Self {
            fine: n,
            coarse: n,
            periodic,
            parents: (0..n).map(|f| [(f as u32, 1.0), (0, 0.0)]).collect(),
            children: (0..n)
                .map(|c| [(c as u32, 1.0), (0, 0.0), (0, 0.0)])
                .collect(),
        }
    }
}

/// `A_c = Pᵀ A_f P`, row by row in gather form.
fn galerkin(f: &Level, c: &mut Level) {
    let (a1, a2) = (
        f.around.as_ref().expect("a coarser level"),
        f.along.as_ref().expect("a coarser level"),
    );
    let (n1, nc1) = (f.n1, c.n1);
    let rows = &f.rows;
    let coarse_ring = |jc: usize, out: &mut [[f64; 9]]| {
        for (ic, o) in out.iter_mut().enumerate() {
            let mut acc = [0.0; 9];
            for &(jf, wj) in &a2.children[jc] {
                if wj == 0.0 {
                    continue;
                }
                let jf = jf as usize;
                for &(i_f, wi) in &a1.children[ic] {
                    if wi == 0.0 {
                        continue;
                    }
                    let i_f = i_f as usize;
                    let w = wi * wj;
                    let r = &rows[i_f + n1 * jf];
                    for (slot, &v) in r.iter().enumerate() {
                        if v == 0.0 {
                            continue;
                        }
                        let (di, dj) = (slot % 3, slot / 3);
                        let jn = jf + dj - 1;
                        let in_ = match di {
                            0 if i_f == 0 => n1 - 1,
                            0 => i_f - 1,
                            1 => i_f,
                            _ if i_f + 1 == n1 => 0,
                            _ => i_f + 1,
                        };
                        let wv = w * v;
                        for &(jc2, wj2) in &a2.parents[jn] {
                            if wj2 == 0.0 {
                                continue;
                            }
                            let sj = a2.offset(jc, jc2 as usize);
                            for &(ic2, wi2) in &a1.parents[in_] {
                                if wi2 == 0.0 {
                                    continue;
                                }
                                let si = a1.offset(ic, ic2 as usize);
                                acc[si + 3 * sj] += wv * wj2 * wi2;
                            }
                        }
                    }
                }
            }
            *o = acc;
        }
    };
    for_lines(&mut c.rows, nc1, f.parallel, coarse_ring);
    debug_assert_eq!(a1.fine, f.n1);
}

/// `c.b = Pᵀ r`, `r` the fine level's residual in its scratch.
fn restrict(f: &Level, c: &mut Level) {
    let (a1, a2) = (
        f.around.as_ref().expect("a coarser level"),
        f.along.as_ref().expect("a coarser level"),
    );
    let (n1, nc1) = (f.n1, c.n1);
    let res = &f.tmp;
    let ring = |jc: usize, out: &mut [f64]| {
        for (ic, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for &(jf, wj) in &a2.children[jc] {
                if wj == 0.0 {
                    continue;
                }
                for &(i_f, wi) in &a1.children[ic] {
                    if wi != 0.0 {
                        s += wi * wj * res[i_f as usize + n1 * jf as usize];
                    }
                }
            }
            *o = s;
        }
    };
    for_lines(&mut c.b, nc1, f.parallel, ring);
}

/// `f.x += P c.x`.
fn prolong_add(c: &Level, f: &mut Level) {
    let (a1, a2) = (
        f.around.as_ref().expect("a coarser level"),
        f.along.as_ref().expect("a coarser level"),
    );
    let (n1, nc1) = (f.n1, c.n1);
    let xc = &c.x;
    let ring = |jf: usize, out: &mut [f64]| {
        for (i_f, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for &(jc, wj) in &a2.parents[jf] {
                if wj == 0.0 {
                    continue;
                }
                for &(ic, wi) in &a1.parents[i_f] {
                    if wi != 0.0 {
                        s += wi * wj * xc[ic as usize + nc1 * jc as usize];
                    }
                }
            }
            *o += s;
        }
    };
    for_lines(&mut f.x, n1, f.parallel, ring);
}

/// Helpers of the tests of the tube-grid solvers: 9-point rows built edge by edge.
#[cfg(test)]
pub(crate) mod test_ops {
    use super::{Grid, Level};

    /// `y = A x` for 9-point rows on `grid`.
    pub fn apply(grid: Grid, rows: &[[f64; 9]], x: &[f64], y: &mut [f64]) {
        for (j, yr) in y.chunks_mut(grid.n1).enumerate() {
            Level::apply(rows, grid.n1, grid.n2, x, j, yr);
        }
    }

    /// Add the edge energy `w (x_p − x_q)² / 2` between nodes `p = (i, j)` and `q` to the rows
    /// (periodic around `n1`).
    pub fn add_edge(
        rows: &mut [[f64; 9]],
        n1: usize,
        p: (usize, usize),
        q: (usize, usize),
        w: f64,
    ) {
        let (kp, kq) = (p.0 + n1 * p.1, q.0 + n1 * q.1);
        let slot = |from: (usize, usize), to: (usize, usize)| {
            let mut di = to.0 as i64 - from.0 as i64;
            if di > 1 {
                di -= n1 as i64;
            }
            if di < -1 {
                di += n1 as i64;
            }
            let dj = to.1 as i64 - from.1 as i64;
            ((di + 1) + 3 * (dj + 1)) as usize
        };
        rows[kp][4] += w;
        rows[kq][4] += w;
        rows[kp][slot(p, q)] -= w;
        rows[kq][slot(q, p)] -= w;
    }
}

#[cfg(test)]
mod tests;
