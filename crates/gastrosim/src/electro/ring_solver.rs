//! A direct solver for the ring-averaged (circulant around, tridiagonal along) part of a
//! 9-point operator on the tube grid: the preconditioner of the implicit propagation step.
//!
//! Given the rows `A_k[slot]` of a symmetric positive definite 9-point matrix (slot
//! `(di+1) + 3(dj+1)` is the coefficient of node `(i+di, j+dj)`), the preconditioner is the
//! average of `A` over the rotations of the tube, `P = (1/n1) Σ_s R_sᵀ A R_s`. It is symmetric
//! positive definite (an average of such matrices), circulant around, and its coefficients
//! are the ring means `ā_j[slot] = (1/n1) Σ_i A_(i,j)[slot]`. A real FFT around each ring turns
//! it into one Hermitian tridiagonal system along the tube per wavenumber `q = 0 … n1/2`,
//!
//! `l_j(q) X_{j−1} + d_j(q) X_j + u_j(q) X_{j+1} = R_j`,
//! `l_j = Σ_di ā_j[(di+1)] e^{iω di}`, `d_j = Σ_di ā_j[(di+1)+3] e^{iω di}`,
//! `u_j = Σ_di ā_j[(di+1)+6] e^{iω di}`, `ω = 2πq/n1`,
//!
//! solved by the Thomas algorithm (stable without pivoting for a Hermitian positive definite
//! matrix). On a surface of revolution with a uniform grid around, `A` is itself circulant
//! and the solver is exact; on the stomach it captures the variation along the tube (the
//! radius, the spacing) exactly and the variation around on average.
//!
//! Cost per solve: two real FFTs of length n1 per ring and two sweeps per wavenumber, O(N log
//! n1); the factorisation is O(N) and is redone when the operator is re-assembled. Parallel
//! over blocks of rings and of wavenumbers above [`crate::krylov::BLOCK`] nodes, each block
//! computed by the same serial code: the same bits for any number of threads. No allocation
//! after [`RingSolver::new`].

use crate::grid::Grid;
use crate::krylov::BLOCK;
use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use std::sync::Arc;

type C64 = Complex<f64>;
/// A block index with its slices, as the parallel stages receive them.
type Block3<'a, A, B, C> = (usize, ((&'a mut [A], &'a mut [B]), &'a mut [C]));
type FwdBlock<'a> = (
    usize,
    ((&'a [f64], &'a mut [f64]), (&'a mut [C64], &'a mut [C64])),
);

/// The factorised ring-averaged operator and its work arrays.
pub struct RingSolver {
    n1: usize,
    n2: usize,
    nq: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    /// Rings per block of the FFT stages; wavenumbers per block of the sweeps.
    ring_block: usize,
    q_block: usize,
    parallel: bool,
    /// Ring means of the rows of the scaled matrix, `n2 × 9`.
    mean: Vec<[f64; 9]>,
    /// `1/√A_kk`: the symmetric diagonal scaling applied before the ring average.
    scale: Vec<f64>,
    /// Thomas factors, layout `[q][j]`: the lower coefficient, `c'_j`, `1/den_j`.
    lower: Vec<C64>,
    cp: Vec<C64>,
    inv: Vec<C64>,
    /// Spectra by ring `[j][q]` and by wavenumber `[q][j]`.
    rows: Vec<C64>,
    cols: Vec<C64>,
    /// Real copy of the input (the forward FFT consumes its input).
    buf: Vec<f64>,
    /// FFT scratch, one slice per ring block.
    scratch: Vec<C64>,
    slen: usize,
}

impl std::fmt::Debug for RingSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RingSolver {{ n1: {}, n2: {} }}", self.n1, self.n2)
    }
}

impl RingSolver {
    /// Work arrays for `grid` (factorise with [`Self::factor`] before solving).
    pub fn new(grid: Grid) -> Self {
        let (n1, n2) = (grid.n1, grid.n2);
        let nq = n1 / 2 + 1;
        let mut planner = RealFftPlanner::<f64>::new();
        let r2c = planner.plan_fft_forward(n1);
        let c2r = planner.plan_fft_inverse(n1);
        let slen = r2c.get_scratch_len().max(c2r.get_scratch_len()).max(1);
        let ring_block = (BLOCK / n1).max(1);
        let q_block = (BLOCK / n2).max(1);
        let nblocks = n2.div_ceil(ring_block);
        Self {
            n1,
            n2,
            nq,
            r2c,
            c2r,
            ring_block,
            q_block,
            parallel: n1 * n2 > BLOCK,
            mean: vec![[0.0; 9]; n2],
            scale: vec![0.0; n1 * n2],
            lower: vec![C64::default(); nq * n2],
            cp: vec![C64::default(); nq * n2],
            inv: vec![C64::default(); nq * n2],
            rows: vec![C64::default(); nq * n2],
            cols: vec![C64::default(); nq * n2],
            buf: vec![0.0; n1 * n2],
            scratch: vec![C64::default(); slen * nblocks],
            slen,
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        16 * (self.lower.len() * 5 + self.scratch.len()) + 16 * self.buf.len() + 72 * self.n2
    }

    /// Factorise the ring average of the diagonally scaled matrix `D^{-1/2} A D^{-1/2}`
    /// (`D` = diag A) whose row `k` is `row(k)`; [`Self::solve`] applies
    /// `D^{-1/2} P⁻¹ D^{-1/2}`. The scaling takes out the variation of the node areas and
    /// conductances around a ring before averaging (measured on the default stomach: 20
    /// conjugate-gradient iterations per solve unscaled, below 10 scaled).
    pub fn factor(&mut self, row: impl Fn(usize) -> [f64; 9] + Sync) {
        let (n1, n2, nq) = (self.n1, self.n2, self.nq);
        for (k, d) in self.scale.iter_mut().enumerate() {
            *d = 1.0 / row(k)[4].sqrt();
        }
        let sc = &self.scale;
        for (j, m) in self.mean.iter_mut().enumerate() {
            let mut s = [0.0; 9];
            for i in 0..n1 {
                let k = i + n1 * j;
                let r = row(k);
                for (slot, (a, b)) in s.iter_mut().zip(r).enumerate() {
                    if b == 0.0 {
                        continue;
                    }
                    let (di, dj) = (slot % 3, slot / 3);
                    let ii = (i + n1 + di - 1) % n1;
                    let jj = j + dj - 1;
                    *a += b * sc[k] * sc[ii + n1 * jj];
                }
            }
            *m = s.map(|v| v / n1 as f64);
        }
        let mean = &self.mean;
        let qb = self.q_block;
        let body = |(b, ((lo, cp), inv)): Block3<C64, C64, C64>| {
            for (dq, ((lo, cp), inv)) in lo
                .chunks_mut(n2)
                .zip(cp.chunks_mut(n2))
                .zip(inv.chunks_mut(n2))
                .enumerate()
            {
                let q = b * qb + dq;
                let w = 2.0 * std::f64::consts::PI * q as f64 / n1 as f64;
                let e = [
                    C64::from_polar(1.0, -w),
                    C64::new(1.0, 0.0),
                    C64::from_polar(1.0, w),
                ];
                let sym =
                    |a: &[f64; 9], base: usize| -> C64 { (0..3).map(|d| e[d] * a[base + d]).sum() };
                let mut prev = C64::default();
                for j in 0..n2 {
                    let (l, d, u) = (sym(&mean[j], 0), sym(&mean[j], 3), sym(&mean[j], 6));
                    let den = if j == 0 { d } else { d - l * prev };
                    let iv = 1.0 / den;
                    lo[j] = l;
                    inv[j] = iv;
                    cp[j] = u * iv;
                    prev = cp[j];
                }
            }
        };
        let chunk = qb * n2;
        if self.parallel {
            self.lower
                .par_chunks_mut(chunk)
                .zip(self.cp.par_chunks_mut(chunk))
                .zip(self.inv.par_chunks_mut(chunk))
                .enumerate()
                .for_each(body);
        } else {
            self.lower
                .chunks_mut(chunk)
                .zip(self.cp.chunks_mut(chunk))
                .zip(self.inv.chunks_mut(chunk))
                .enumerate()
                .for_each(body);
        }
        debug_assert_eq!(nq * n2, self.lower.len());
    }

    /// `z = P⁻¹ r`.
    pub fn solve(&mut self, r: &[f64], z: &mut [f64]) {
        let (n1, n2, nq) = (self.n1, self.n2, self.nq);
        let (rb, qb, slen, par) = (self.ring_block, self.q_block, self.slen, self.parallel);
        let even = n1 % 2 == 0;
        let Self {
            r2c,
            c2r,
            scale,
            lower,
            cp,
            inv,
            rows,
            cols,
            buf,
            scratch,
            ..
        } = self;
        let (r2c, c2r): (&dyn RealToComplex<f64>, &dyn ComplexToReal<f64>) = (&**r2c, &**c2r);
        // 1. FFT around, ring by ring.
        let scale: &[f64] = scale;
        let fwd = |(b, ((rin, bb), (sb, scr))): FwdBlock| {
            let o = b * rb * n1;
            for (k, (v, r)) in bb.iter_mut().zip(rin).enumerate() {
                *v = r * scale[o + k];
            }
            for (brow, srow) in bb.chunks_mut(n1).zip(sb.chunks_mut(nq)) {
                r2c.process_with_scratch(brow, srow, scr)
                    .expect("r2c length");
            }
        };
        if par {
            r.par_chunks(rb * n1)
                .zip(buf.par_chunks_mut(rb * n1))
                .zip(
                    rows.par_chunks_mut(rb * nq)
                        .zip(scratch.par_chunks_mut(slen)),
                )
                .enumerate()
                .for_each(fwd);
        } else {
            r.chunks(rb * n1)
                .zip(buf.chunks_mut(rb * n1))
                .zip(rows.chunks_mut(rb * nq).zip(scratch.chunks_mut(slen)))
                .enumerate()
                .for_each(fwd);
        }
        // 2. Transpose to [q][j] and sweep each wavenumber.
        {
            let rows: &[C64] = rows;
            let (lower, cp, inv): (&[C64], &[C64], &[C64]) = (lower, cp, inv);
            let sweep = |(b, cb): (usize, &mut [C64])| {
                for (dq, col) in cb.chunks_mut(n2).enumerate() {
                    let q = b * qb + dq;
                    let o = q * n2;
                    for (j, c) in col.iter_mut().enumerate() {
                        *c = rows[j * nq + q];
                    }
                    col[0] *= inv[o];
                    for j in 1..n2 {
                        col[j] = (col[j] - lower[o + j] * col[j - 1]) * inv[o + j];
                    }
                    for j in (0..n2 - 1).rev() {
                        let next = col[j + 1];
                        col[j] -= cp[o + j] * next;
                    }
                }
            };
            if par {
                cols.par_chunks_mut(qb * n2).enumerate().for_each(sweep);
            } else {
                cols.chunks_mut(qb * n2).enumerate().for_each(sweep);
            }
        }
        // 3. Back to [j][q] and the inverse FFT, scaled by 1/n1.
        {
            let cols: &[C64] = cols;
            let inv_n1 = 1.0 / n1 as f64;
            let back = |(b, ((zb, sb), scr)): Block3<f64, C64, C64>| {
                let j0 = b * rb;
                for (dj, (zrow, srow)) in zb.chunks_mut(n1).zip(sb.chunks_mut(nq)).enumerate() {
                    let j = j0 + dj;
                    for (q, s) in srow.iter_mut().enumerate() {
                        *s = cols[q * n2 + j];
                    }
                    srow[0].im = 0.0;
                    if even {
                        srow[nq - 1].im = 0.0;
                    }
                    c2r.process_with_scratch(srow, zrow, scr)
                        .expect("c2r length");
                    let o = j * n1;
                    for (i, v) in zrow.iter_mut().enumerate() {
                        *v *= inv_n1 * scale[o + i];
                    }
                }
            };
            if par {
                z.par_chunks_mut(rb * n1)
                    .zip(rows.par_chunks_mut(rb * nq))
                    .zip(scratch.par_chunks_mut(slen))
                    .enumerate()
                    .for_each(back);
            } else {
                z.chunks_mut(rb * n1)
                    .zip(rows.chunks_mut(rb * nq))
                    .zip(scratch.chunks_mut(slen))
                    .enumerate()
                    .for_each(back);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::electro::multigrid::test_ops::{add_edge, apply};

    /// Rows of `I + K` for a symmetric 9-point `K` with coefficients varying along `j` only
    /// (circulant around) and cross terms.
    fn circulant_rows(grid: Grid) -> Vec<[f64; 9]> {
        let (n1, n2) = (grid.n1, grid.n2);
        // Edge weights between (i,j)–(i+1,j): a_j; (i,j)–(i,j+1): b_j; (i,j)–(i+1,j+1): c_j;
        // (i+1,j)–(i,j+1): e_j. K = Σ w (x_p − x_q)² / 2 over edges.
        let a = |j: usize| 1.0 + 0.3 * (j as f64).sin();
        let b = |j: usize| 2.0 + 0.5 * (0.7 * j as f64).cos();
        let c = |j: usize| 0.2 + 0.1 * (j as f64 * 0.3).sin();
        let e = |j: usize| 0.05 + 0.02 * (j as f64).cos();
        let mut rows = vec![[0.0; 9]; n1 * n2];
        let mut add = |p, q, w| add_edge(&mut rows, n1, p, q, w);
        for j in 0..n2 {
            for i in 0..n1 {
                let i1 = (i + 1) % n1;
                add((i, j), (i1, j), a(j));
                if j + 1 < n2 {
                    add((i, j), (i, j + 1), b(j));
                    add((i, j), (i1, j + 1), c(j));
                    add((i1, j), (i, j + 1), e(j));
                }
            }
        }
        for r in &mut rows {
            r[4] += 1.0;
        }
        rows
    }

    #[test]
    fn exact_on_a_circulant_operator_with_cross_terms() {
        for (n1, n2) in [(8, 9), (13, 20), (64, 80)] {
            let grid = Grid::new(n1, n2);
            let rows = circulant_rows(grid);
            let mut s = RingSolver::new(grid);
            s.factor(|k| rows[k]);
            let x: Vec<f64> = (0..grid.nodes()).map(|k| (k as f64 * 0.61).sin()).collect();
            let mut b = vec![0.0; grid.nodes()];
            apply(grid, &rows, &x, &mut b);
            let mut z = vec![0.0; grid.nodes()];
            s.solve(&b, &mut z);
            let err = x
                .iter()
                .zip(&z)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-12, "{n1}×{n2}: max error {err:e}");
        }
    }

    #[test]
    fn parallel_equals_serial_bitwise() {
        let grid = Grid::new(96, 97);
        let rows = circulant_rows(grid);
        let b: Vec<f64> = (0..grid.nodes()).map(|k| (k as f64 * 0.13).cos()).collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut s = RingSolver::new(grid);
                // Not circulant: a row-dependent perturbation around.
                s.factor(|k| {
                    let mut r = rows[k];
                    r[4] += 0.1 * (k as f64).sin().abs();
                    r
                });
                let mut z = vec![0.0; grid.nodes()];
                s.solve(&b, &mut z);
                z
            })
        };
        assert_eq!(run(1), run(2));
    }
}
