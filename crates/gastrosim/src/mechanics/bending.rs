//! The bending stiffness of the wall: a Koiter-type bending energy restricted to the fibre
//! (grid) directions, the physics the pure membrane of the paper drops.
//!
//! The gastric wall is 3–5 mm thick; a homogeneous wall of thickness `h` whose in-plane
//! (membrane) stiffness is `Y` has the bending stiffness `D = Y h² / (12 (1 − ν²))`. The
//! membrane's fibre stiffnesses at the reference, `Y_α = ∂T_α/∂λ_α` at `λ = 1` (from the
//! material law itself), give `D_c` and `D_l` (incompressible wall, `ν = ½`), so the one
//! new parameter is the thickness (`material.wall_thickness_cm`, 0 = off).
//!
//! At every interior node `k` (not on an end ring), with its neighbours `E, W` around and
//! `N, S` along, the unit normal `n = m/|m|`, `m = (x_E − x_W) × (x_N − x_S)`, and the
//! convected curvatures of the two grid lines
//!
//! ```text
//! κ_c = n · (x_E − 2x_k + x_W) / L_c²,    κ_l = n · (x_N − 2x_k + x_S) / L_l²,
//! ```
//!
//! (`L_α` the mean reference edge lengths at `k`: the second fundamental form's diagonal
//! components `b_αα` in the reference parametrisation, by central differences). The energy is
//!
//! ```text
//! E_b = Σ_k ½ A_k [D_c (κ_c − κ⁰_c)² + D_l (κ_l − κ⁰_l)²],
//! ```
//!
//! `A_k` the nodal reference area and `κ⁰` the curvatures of the reference surface: zero at
//! the reference, invariant under rigid motions, and its forces are its exact gradient
//! (tested against central differences). The twist `b_12` and the Poisson coupling of the
//! two curvatures are omitted: the term is there to give the wall its resistance to folding
//! at a scale of its thickness (the tension-field membrane has none, so a contracting wall
//! can fold at the grid scale), not to model plate bending in detail.
//!
//! Evaluation: a parallel pass over the nodes computes each centre's coefficients, a
//! parallel gather sums the five contributions to each node in a fixed order (bitwise
//! independent of the thread count); no allocation after the first call.

use super::{Law, MembraneLaw};
use crate::geometry::ReferenceSurface;
use crate::grid::Grid;
use crate::vec3::{add, axpy, cross, dot, norm, scale, sub, V3};
use rayon::prelude::*;

/// Poisson ratio of the wall (incompressible tissue).
pub const POISSON: f64 = 0.5;

/// The bending operator: reference curvatures and stiffnesses per node.
#[derive(Debug, Clone)]
pub struct Bending {
    grid: Grid,
    /// Bending stiffnesses `[D_c, D_l]` (mN·cm).
    stiffness: [f64; 2],
    /// The wall thickness it was built from (cm).
    thickness: f64,
    /// Per node: `[A_k, 1/L_c², 1/L_l², κ⁰_c, κ⁰_l]` (zero area off the centres).
    node: Vec<[f64; 5]>,
}

/// What a bending centre contributes to its stencil (workspace entry).
#[derive(Debug, Clone, Copy, Default)]
pub struct BendCentre {
    n: V3,
    gc: f64,
    gl: f64,
    cu: V3,
    ua: V3,
    energy: f64,
}

/// The small-strain fibre stiffnesses `[Y_c, Y_l] = ∂T_α/∂λ_α` at the reference (mN/cm),
/// by a forward difference of the law's fibre tensions (forward: a tension-field law is
/// slack below λ = 1).
pub fn fibre_stiffness(law: &Law) -> [f64; 2] {
    let h = 1e-6;
    let (tc, _) = law.fibre_tensions(1.0 + h, 1.0);
    let (_, tl) = law.fibre_tensions(1.0, 1.0 + h);
    let (tc0, tl0) = law.fibre_tensions(1.0, 1.0);
    [(tc - tc0) / h, (tl - tl0) / h]
}

impl Bending {
    /// The bending of a wall of thickness `h` (cm) whose membrane law is `law`, on the
    /// reference surface `surf`; `None` for `h = 0`.
    pub fn new(surf: &ReferenceSurface, law: &Law, h: f64) -> Option<Self> {
        if h <= 0.0 {
            return None;
        }
        let y = fibre_stiffness(law);
        let f = h * h / (12.0 * (1.0 - POISSON * POISSON));
        Some(Self::with_stiffness(surf, [y[0] * f, y[1] * f], h))
    }

    /// The bending with the stiffnesses `[D_c, D_l]` (mN·cm) on `surf`.
    pub fn with_stiffness(surf: &ReferenceSurface, stiffness: [f64; 2], thickness: f64) -> Self {
        let g = surf.grid;
        let area = crate::surface::nodal_areas(g, &surf.x);
        let x = &surf.x;
        let node = (0..g.nodes())
            .map(|k| {
                let (i, j) = g.ij(k);
                if j == 0 || j + 1 >= g.n2 {
                    return [0.0; 5];
                }
                let s = Stencil::at(g, x, i, j);
                let lc = 0.5 * (norm(sub(s.e, s.x)) + norm(sub(s.x, s.w)));
                let ll = 0.5 * (norm(sub(s.nn, s.x)) + norm(sub(s.x, s.s)));
                let (ic, il) = (1.0 / (lc * lc), 1.0 / (ll * ll));
                let n = s.normal();
                [area[k], ic, il, dot(n, s.bc()) * ic, dot(n, s.bl()) * il]
            })
            .collect();
        Self {
            grid: g,
            stiffness,
            thickness,
            node,
        }
    }

    /// `[D_c, D_l]` (mN·cm).
    pub fn stiffness(&self) -> [f64; 2] {
        self.stiffness
    }

    /// The wall thickness (cm).
    pub fn thickness(&self) -> f64 {
        self.thickness
    }

    /// The bending energy at `x` (mN·cm), serially.
    pub fn energy(&self, x: &[V3]) -> f64 {
        (0..self.grid.nodes())
            .map(|k| self.centre(x, k).energy)
            .sum()
    }

    /// The coefficients of centre `k` at `x` (zero off the centres).
    #[inline]
    fn centre(&self, x: &[V3], k: usize) -> BendCentre {
        let [a, ic, il, k0c, k0l] = self.node[k];
        if a == 0.0 {
            return BendCentre::default();
        }
        let (i, j) = self.grid.ij(k);
        let s = Stencil::at(self.grid, x, i, j);
        let (av, cv) = (sub(s.e, s.w), sub(s.nn, s.s));
        let m = cross(av, cv);
        let mn = norm(m);
        let n = scale(1.0 / mn, m);
        let (bc, bl) = (s.bc(), s.bl());
        let (dc, dl) = (dot(n, bc) * ic - k0c, dot(n, bl) * il - k0l);
        let [d_c, d_l] = self.stiffness;
        let gc = a * d_c * dc * ic;
        let gl = a * d_l * dl * il;
        let b = add(scale(gc, bc), scale(gl, bl));
        let u = scale(1.0 / mn, axpy(b, -dot(n, b), n));
        BendCentre {
            n,
            gc,
            gl,
            cu: cross(cv, u),
            ua: cross(u, av),
            energy: 0.5 * a * (d_c * dc * dc + d_l * dl * dl),
        }
    }

    /// Add the bending forces `−∂E_b/∂x` at `x` into `force` and return the bending energy.
    /// `scratch` holds the centres (resized on the first call only).
    pub fn add_forces(&self, x: &[V3], force: &mut [V3], scratch: &mut Vec<BendCentre>) -> f64 {
        let g = self.grid;
        let n = g.nodes();
        if scratch.len() != n {
            scratch.resize(n, BendCentre::default());
        }
        scratch
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, c)| *c = self.centre(x, k));
        let cs = &scratch[..];
        force.par_iter_mut().enumerate().for_each(|(k, f)| {
            let (i, j) = g.ij(k);
            // dE/dx_k from the centres whose stencil holds k, in a fixed order.
            let own = cs[k];
            let mut d = scale(-2.0 * (own.gc + own.gl), own.n);
            let w = cs[g.idx(i + g.n1 - 1, j)]; // k is the E neighbour of W
            d = add(d, add(scale(w.gc, w.n), w.cu));
            let e = cs[g.idx(i + 1, j)]; // k is the W neighbour of E
            d = add(d, sub(scale(e.gc, e.n), e.cu));
            if j > 0 {
                let s = cs[g.idx(i, j - 1)]; // k is the N neighbour of S
                d = add(d, add(scale(s.gl, s.n), s.ua));
            }
            if j + 1 < g.n2 {
                let nn = cs[g.idx(i, j + 1)]; // k is the S neighbour of N
                d = add(d, sub(scale(nn.gl, nn.n), nn.ua));
            }
            *f = sub(*f, d);
        });
        cs.iter().map(|c| c.energy).sum()
    }
}

/// A node and its four neighbours.
struct Stencil {
    x: V3,
    e: V3,
    w: V3,
    nn: V3,
    s: V3,
}

impl Stencil {
    #[inline(always)]
    fn at(g: Grid, x: &[V3], i: usize, j: usize) -> Self {
        Self {
            x: x[g.idx(i, j)],
            e: x[g.idx(i + 1, j)],
            w: x[g.idx(i + g.n1 - 1, j)],
            nn: x[g.idx(i, j + 1)],
            s: x[g.idx(i, j - 1)],
        }
    }
    #[inline(always)]
    fn normal(&self) -> V3 {
        let m = cross(sub(self.e, self.w), sub(self.nn, self.s));
        scale(1.0 / norm(m), m)
    }
    #[inline(always)]
    fn bc(&self) -> V3 {
        add(sub(self.e, scale(2.0, self.x)), self.w)
    }
    #[inline(always)]
    fn bl(&self) -> V3 {
        add(sub(self.nn, scale(2.0, self.x)), self.s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Cylinder, Sphere, SurfaceMap};

    /// Zero energy and force at the reference; invariant under a rigid rotation; the
    /// forces are minus the gradient of the energy (central differences) on a perturbed
    /// sphere; a ring expansion of a cylinder from R to R' costs exactly
    /// `½ D_c ((R' − R)/R²)² Σ A_k` (the discrete ring curvature is exact).
    #[test]
    fn bending_energy_and_forces() {
        let g = Grid::new(12, 9);
        let surf = Sphere::new(3.0, 1.2).surface(g).unwrap();
        let b = Bending::with_stiffness(&surf, [2.0, 1.0], 0.4);
        let mut f = vec![[0.0; 3]; g.nodes()];
        let mut scratch = Vec::new();
        assert!(b.add_forces(&surf.x, &mut f, &mut scratch).abs() < 1e-12);
        assert!(f.iter().all(|v| norm(*v) < 1e-10));
        let x: Vec<V3> = surf
            .x
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let (s, c) = ((k as f64 * 0.731).sin(), (k as f64 * 1.37).cos());
                [
                    p[0] * (1.0 + 0.1 * s),
                    p[1] * (1.0 + 0.1 * c),
                    p[2] + 0.1 * (s - c),
                ]
            })
            .collect();
        let e = b.energy(&x);
        assert!(e > 0.0);
        let (ca, sa) = (0.6f64.cos(), 0.6f64.sin());
        let rot: Vec<V3> = x
            .iter()
            .map(|p| [ca * p[0] - sa * p[2], p[1] + 1.0, sa * p[0] + ca * p[2]])
            .collect();
        assert!((b.energy(&rot) - e).abs() < 1e-12 * e);
        let mut f = vec![[0.0; 3]; g.nodes()];
        assert!((b.add_forces(&x, &mut f, &mut scratch) - e).abs() < 1e-12 * e);
        let fmax = f
            .iter()
            .flat_map(|v| v.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let h = 1e-6;
        let mut worst = 0.0f64;
        for k in 0..g.nodes() {
            for d in 0..3 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k][d] += h;
                xm[k][d] -= h;
                let fd = -(b.energy(&xp) - b.energy(&xm)) / (2.0 * h);
                worst = worst.max((f[k][d] - fd).abs() / fmax);
            }
        }
        assert!(worst < 1e-7, "max relative |f + dE/dx| = {worst:e}");
        // The ring expansion of a cylinder.
        let g = Grid::new(24, 11);
        let surf = Cylinder::new(2.0, 6.0).surface(g).unwrap();
        let b = Bending::with_stiffness(&surf, [2.0, 1.0], 0.4);
        let x: Vec<V3> = surf
            .x
            .iter()
            .map(|p| [1.1 * p[0], 1.1 * p[1], p[2]])
            .collect();
        let area = crate::surface::nodal_areas(g, &surf.x);
        let inner: f64 = (0..g.nodes())
            .filter(|&k| (1..g.n2 - 1).contains(&g.ij(k).1))
            .map(|k| area[k])
            .sum();
        let expect = 0.5 * 2.0 * (0.2f64 / 4.0).powi(2) * inner;
        let got = b.energy(&x);
        assert!((got - expect).abs() < 1e-10 * expect, "{got} vs {expect}");
    }

    /// The stiffnesses follow from the law and the thickness: `D = Y h²/9` for ν = ½, with
    /// the small-strain fibre stiffnesses of eq 6, `Y_c = c2 + c14 c5`, `Y_l = c1 + c14 c4`.
    #[test]
    fn stiffness_from_the_law_and_the_thickness() {
        let m = crate::mechanics::MaterialParams::default();
        let law = m.law();
        let y = fibre_stiffness(&law);
        let exact = [m.c2 + m.c14 * m.c5, m.c1 + m.c14 * m.c4];
        for (a, b) in y.iter().zip(exact) {
            assert!((a - b).abs() < 1e-4 * b, "{y:?} vs {exact:?}");
        }
        let g = Grid::new(12, 9);
        let surf = Cylinder::new(2.0, 6.0).surface(g).unwrap();
        let b = Bending::new(&surf, &law, 0.3).unwrap();
        for (d, y) in b.stiffness().iter().zip(y) {
            assert!((d - y * 0.09 / 9.0).abs() < 1e-9 * y);
            assert!(y > 0.0);
        }
        assert!(Bending::new(&surf, &law, 0.0).is_none());
    }
}
