//! Transfers between the mechanics grid and an electrical grid of its own: the same
//! parametrisation refined by an integer factor `r` in both directions.
//!
//! **Grids.** The coarse (mechanics) grid has `n1 × n2` nodes; the fine (electrical) grid
//! `r·n1 × (r·(n2 − 1) + 1)`, so that coarse node `(i, j)` is fine node `(r·i, r·j)` (the
//! surface builders place rings at equal fractions of the meridian length and columns at
//! equal angles, so the two grids' common nodes are the same points).
//!
//! **Prolongation** `P` (coarse → fine): bilinear in the grid indices, periodic around. A
//! fine node `(r·i + a, r·j + b)`, `0 ≤ a, b < r`, takes
//! `(1−α)(1−β) u(i,j) + α(1−β) u(i+1,j) + (1−α)β u(i,j+1) + αβ u(i+1,j+1)` with `α = a/r`,
//! `β = b/r`. Positions are prolonged as displacements, `x_f = X_f + P(x_c − X_c)`, so the
//! undeformed electrical surface is the exact reference surface sampled at its own nodes,
//! and a rigid translation is reproduced exactly.
//!
//! **Restriction** `R` (fine → coarse), area-weighted full weighting:
//! `(R v)_c = (Pᵀ A_f v)_c / a_c` with `A_f` the fine nodal reference areas and
//! `a_c = (Pᵀ A_f 1)_c`. Because every row of `P` sums to 1, `Σ_c a_c (R v)_c = Σ_f A_f v_f`:
//! the area integral of the restricted field equals the fine field's, and `R 1 = 1`. In
//! gather form `(Pᵀ A_f v)_c = Σ_{|a|,|b| < r} w(a) w(b) A_f v_f(r·i + a, r·j + b)` with
//! `w(a) = 1 − |a|/r` (offsets beyond the end rings dropped).
//!
//! **Injection** (fine → coarse for outputs): the value at the common node.

use crate::grid::Grid;
use crate::vec3::V3;
use rayon::prelude::*;

/// The electrical layers' own grid: its reference surface and the transfers to and from the
/// mechanics grid.
#[derive(Debug, Clone)]
pub struct ElectroGrid {
    /// The reference surface on the refined grid.
    pub surface: crate::geometry::ReferenceSurface,
    /// Mechanics grid ↔ electrical grid.
    pub transfer: GridTransfer,
}

/// A value that can be blended bilinearly.
pub trait Blend: Copy + Send + Sync {
    /// `Σ w_k v_k`.
    fn blend(v: [Self; 4], w: [f64; 4]) -> Self;
}

impl Blend for f64 {
    #[inline(always)]
    fn blend(v: [f64; 4], w: [f64; 4]) -> f64 {
        w[0] * v[0] + w[1] * v[1] + w[2] * v[2] + w[3] * v[3]
    }
}

impl Blend for V3 {
    #[inline(always)]
    fn blend(v: [V3; 4], w: [f64; 4]) -> V3 {
        std::array::from_fn(|d| w[0] * v[0][d] + w[1] * v[1][d] + w[2] * v[2][d] + w[3] * v[3][d])
    }
}

/// The transfers between a grid and its refinement by `r`.
#[derive(Debug, Clone)]
pub struct GridTransfer {
    coarse: Grid,
    fine: Grid,
    r: usize,
    /// Fine nodal reference areas (cm²).
    fine_area: Vec<f64>,
    /// `a_c = (Pᵀ A_f 1)_c` (cm²).
    coarse_weight: Vec<f64>,
}

impl GridTransfer {
    /// The refinement of `coarse` by `r` (`r ≥ 1`).
    pub fn refine(coarse: Grid, r: usize) -> Grid {
        Grid::new(coarse.n1 * r, (coarse.n2 - 1) * r + 1)
    }

    /// The transfers for `coarse` refined by `r ≥ 1`; `fine_area` are the fine grid's nodal
    /// reference areas (cm², [`crate::surface::nodal_areas`] of the fine reference surface).
    pub fn new(coarse: Grid, r: usize, fine_area: Vec<f64>) -> Self {
        assert!(r >= 1, "refinement factor {r}");
        let fine = Self::refine(coarse, r);
        assert_eq!(fine_area.len(), fine.nodes(), "fine areas");
        let mut t = Self {
            coarse,
            fine,
            r,
            fine_area,
            coarse_weight: Vec::new(),
        };
        let mut w = vec![0.0; coarse.nodes()];
        t.gather(None, &mut w);
        t.coarse_weight = w;
        t
    }

    /// The refinement factor.
    pub fn factor(&self) -> usize {
        self.r
    }

    /// The mechanics grid.
    pub fn coarse(&self) -> Grid {
        self.coarse
    }

    /// The electrical grid.
    pub fn fine(&self) -> Grid {
        self.fine
    }

    /// The coarse weights `a_c = (Pᵀ A_f 1)_c` (cm²): the area each coarse node stands for.
    pub fn coarse_weights(&self) -> &[f64] {
        &self.coarse_weight
    }

    /// The fine node that coincides with coarse node `k`.
    #[inline]
    pub fn fine_of(&self, k: usize) -> usize {
        let (i, j) = self.coarse.ij(k);
        self.fine.idx(i * self.r, j * self.r)
    }

    /// The coarse node nearest to fine node `k` (for reports: a fine node named by the
    /// mechanics node whose area it belongs to).
    pub fn nearest_coarse(&self, k: usize) -> usize {
        let (i, j) = self.fine.ij(k);
        let round = |v: usize| (v + self.r / 2) / self.r;
        self.coarse
            .idx(round(i) % self.coarse.n1, round(j).min(self.coarse.n2 - 1))
    }

    /// `fine = P coarse` (bilinear).
    pub fn prolong<T: Blend>(&self, coarse: &[T], fine: &mut [T]) {
        assert_eq!(coarse.len(), self.coarse.nodes());
        assert_eq!(fine.len(), self.fine.nodes());
        let (r, c, f) = (self.r, self.coarse, self.fine);
        fine.par_chunks_mut(f.n1)
            .enumerate()
            .for_each(|(jf, ring)| {
                let (j, b) = (jf / r, jf % r);
                let beta = b as f64 / r as f64;
                // The last ring (b = 0) needs no ring above it.
                let j1 = if b == 0 { j } else { j + 1 };
                for (ifi, out) in ring.iter_mut().enumerate() {
                    let (i, a) = (ifi / r, ifi % r);
                    let alpha = a as f64 / r as f64;
                    let v = [
                        coarse[c.idx(i, j)],
                        coarse[c.idx(i + 1, j)],
                        coarse[c.idx(i, j1)],
                        coarse[c.idx(i + 1, j1)],
                    ];
                    let w = [
                        (1.0 - alpha) * (1.0 - beta),
                        alpha * (1.0 - beta),
                        (1.0 - alpha) * beta,
                        alpha * beta,
                    ];
                    *out = T::blend(v, w);
                }
            });
    }

    /// `x_f = X_f + P(x_c − X_c)`: the electrical surface of the deformed mechanics surface
    /// `x_c`, given both grids' reference positions (cm); `scratch` holds the coarse
    /// displacement.
    pub fn prolong_positions(
        &self,
        x_c: &[V3],
        ref_c: &[V3],
        ref_f: &[V3],
        scratch: &mut Vec<V3>,
        x_f: &mut Vec<V3>,
    ) {
        scratch.clear();
        scratch.extend(x_c.iter().zip(ref_c).map(|(x, r)| crate::vec3::sub(*x, *r)));
        x_f.resize(self.fine.nodes(), [0.0; 3]);
        self.prolong(scratch, x_f);
        x_f.par_iter_mut()
            .zip(ref_f.par_iter())
            .for_each(|(x, r)| *x = crate::vec3::add(*x, *r));
    }

    /// `out = R fine`: the area-weighted full-weighting average.
    pub fn restrict(&self, fine: &[f64], out: &mut [f64]) {
        assert_eq!(fine.len(), self.fine.nodes());
        self.gather(Some(fine), out);
        out.par_iter_mut()
            .zip(self.coarse_weight.par_iter())
            .for_each(|(o, w)| *o /= w);
    }

    /// `out = Pᵀ A_f v` (`v = 1` when `None`).
    fn gather(&self, v: Option<&[f64]>, out: &mut [f64]) {
        assert_eq!(out.len(), self.coarse.nodes());
        let (r, c, f) = (self.r as isize, self.coarse, self.fine);
        let area = &self.fine_area;
        out.par_chunks_mut(c.n1).enumerate().for_each(|(j, ring)| {
            for (i, o) in ring.iter_mut().enumerate() {
                let mut s = 0.0;
                for b in (1 - r)..r {
                    let jf = (j as isize) * r + b;
                    if jf < 0 || jf >= f.n2 as isize {
                        continue;
                    }
                    let wb = 1.0 - (b.abs() as f64) / r as f64;
                    for a in (1 - r)..r {
                        let ifi = ((i as isize) * r + a).rem_euclid(f.n1 as isize) as usize;
                        let k = f.idx(ifi, jf as usize);
                        let wa = 1.0 - (a.abs() as f64) / r as f64;
                        s += wa * wb * area[k] * v.map_or(1.0, |v| v[k]);
                    }
                }
                *o = s;
            }
        });
    }

    /// `out[k] = fine[fine_of(k)]` for every coarse node.
    pub fn inject<T: Copy>(&self, fine: &[T], out: &mut Vec<T>) {
        out.clear();
        out.extend((0..self.coarse.nodes()).map(|k| fine[self.fine_of(k)]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{self, Cylinder, Sides};

    fn transfer(n1: usize, n2: usize, r: usize) -> (GridTransfer, Vec<V3>, Vec<V3>) {
        let shape = Cylinder {
            radius: 1.3,
            length: 4.0,
        };
        let c =
            geometry::build(&shape, Grid::new(n1, n2), &geometry::thirds(), Sides::None).unwrap();
        let f = geometry::build(
            &shape,
            GridTransfer::refine(c.grid, r),
            &geometry::thirds(),
            Sides::None,
        )
        .unwrap();
        (GridTransfer::new(c.grid, r, f.nodal_areas()), c.x, f.x)
    }

    #[test]
    fn common_nodes_are_the_same_points() {
        for r in [1, 2, 3] {
            let (t, xc, xf) = transfer(12, 7, r);
            for (k, x) in xc.iter().enumerate() {
                let d = crate::vec3::norm(crate::vec3::sub(*x, xf[t.fine_of(k)]));
                assert!(d < 1e-12, "r = {r}, node {k}: {d}");
            }
        }
    }

    #[test]
    fn a_fine_node_is_reported_by_the_nearest_coarse_node() {
        let (t, _, _) = transfer(12, 7, 4);
        let (c, f) = (t.coarse(), t.fine());
        assert_eq!(t.nearest_coarse(f.idx(5, 9)), c.idx(1, 2));
        assert_eq!(t.nearest_coarse(f.idx(6, 10)), c.idx(2, 3));
        // Around the seam, and on the last ring.
        assert_eq!(t.nearest_coarse(f.idx(47, 24)), c.idx(0, 6));
        for k in 0..c.nodes() {
            assert_eq!(t.nearest_coarse(t.fine_of(k)), k);
        }
    }

    #[test]
    fn transfers_preserve_constants_and_integrals() {
        for r in [1, 2, 3, 4] {
            let (t, _, xf) = transfer(16, 9, r);
            let (nc, nf) = (t.coarse().nodes(), t.fine().nodes());
            // Constants, both ways.
            let mut fine = vec![0.0; nf];
            t.prolong(&vec![2.5; nc], &mut fine);
            assert!(fine.iter().all(|v| (v - 2.5).abs() < 1e-14), "r = {r}");
            let mut coarse = vec![0.0; nc];
            t.restrict(&vec![-1.75; nf], &mut coarse);
            assert!(coarse.iter().all(|v| (v + 1.75).abs() < 1e-14), "r = {r}");
            // The area integral of a non-smooth fine field (a front along a helix).
            let v: Vec<f64> = xf
                .iter()
                .map(|x| {
                    if x[0] + 0.3 * x[2] > 0.2 {
                        1.0 + x[1] * x[1]
                    } else {
                        -x[2]
                    }
                })
                .collect();
            t.restrict(&v, &mut coarse);
            let fine_int: f64 = v.iter().zip(&t.fine_area).map(|(v, a)| v * a).sum();
            let coarse_int: f64 = coarse
                .iter()
                .zip(t.coarse_weights())
                .map(|(v, a)| v * a)
                .sum();
            assert!(
                (fine_int - coarse_int).abs() < 1e-12 * fine_int.abs(),
                "r = {r}: {fine_int} vs {coarse_int}"
            );
            // The coarse weights tile the surface.
            let total_f: f64 = t.fine_area.iter().sum();
            let total_c: f64 = t.coarse_weights().iter().sum();
            assert!((total_f - total_c).abs() < 1e-12 * total_f);
        }
    }

    #[test]
    fn prolongation_is_exact_for_bilinear_fields_and_a_rigid_translation() {
        let (t, xc, xf) = transfer(10, 6, 3);
        let (c, f) = (t.coarse(), t.fine());
        // A field linear along and constant around (a periodic field linear around does
        // not exist) is reproduced exactly.
        let coarse: Vec<f64> = (0..c.nodes())
            .map(|k| 1.0 + 2.0 * c.ij(k).1 as f64)
            .collect();
        let mut fine = vec![0.0; f.nodes()];
        t.prolong(&coarse, &mut fine);
        for (k, v) in fine.iter().enumerate() {
            let jf = f.ij(k).1 as f64;
            assert!((v - (1.0 + 2.0 * jf / 3.0)).abs() < 1e-13);
        }
        // x_c = X_c + d ⇒ x_f = X_f + d.
        let d = [0.3, -1.2, 0.07];
        let moved: Vec<V3> = xc.iter().map(|x| crate::vec3::add(*x, d)).collect();
        let (mut s, mut out) = (Vec::new(), Vec::new());
        t.prolong_positions(&moved, &xc, &xf, &mut s, &mut out);
        for (a, b) in out.iter().zip(&xf) {
            assert!(crate::vec3::norm(crate::vec3::sub(*a, crate::vec3::add(*b, d))) < 1e-13);
        }
    }

    #[test]
    fn restriction_is_second_order_for_smooth_fields() {
        // R (f sampled on the fine grid) − f sampled on the coarse grid = O(h²).
        let err = |n: usize| {
            let (t, xc, xf) = transfer(n, n / 2 + 1, 2);
            let f = |x: &V3| (1.7 * x[0]).sin() * (0.8 * x[2]).cos() + x[1];
            let fine: Vec<f64> = xf.iter().map(f).collect();
            let mut coarse = vec![0.0; xc.len()];
            t.restrict(&fine, &mut coarse);
            // Interior rings only: at the end rings the one-sided weights are first order.
            let g = t.coarse();
            (0..g.nodes())
                .filter(|&k| !g.on_end_ring(k))
                .map(|k| (coarse[k] - f(&xc[k])).abs())
                .fold(0.0, f64::max)
        };
        let (e1, e2) = (err(16), err(32));
        let order = (e1 / e2).log2();
        assert!(
            order > 1.8 && order < 2.3,
            "order {order} ({e1:.3e}, {e2:.3e})"
        );
    }

    #[test]
    fn transfers_are_the_same_on_any_thread_count() {
        let (t, _, xf) = transfer(24, 13, 2);
        let v: Vec<f64> = xf.iter().map(|x| x[0].sin() + x[2]).collect();
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut c = vec![0.0; t.coarse().nodes()];
                t.restrict(&v, &mut c);
                let mut f = vec![0.0; t.fine().nodes()];
                t.prolong(&c, &mut f);
                (c, f)
            })
        };
        assert_eq!(run(1), run(2));
    }
}
