//! The coupling of the layers at a node: gap junctions between the network of interstitial
//! cells of Cajal and each smooth-muscle layer (`docs/model.md`, "The ICC network and its
//! coupling").
//!
//! At every node the layers exchange the currents of conductances `g_ab` (mS/cm²) between
//! layers a and b:
//!
//! ```text
//! C_a dφ_a/dt = Σ_b g_ab (φ_b − φ_a)        (µA/cm²)
//! ```
//!
//! the same conductance in the equation of each of the two layers (equal membrane area per
//! unit surface). It is linear with constant coefficients, so the tissue stepper solves it
//! exactly as a sub-flow of its splitting: `φ(t + h) = E(h) φ(t)` per node with
//! `E(h) = exp(h A)`, `A = −C⁻¹ G` (G the weighted graph Laplacian of the links). The
//! charge `Σ_a C_a φ_a` is conserved and the differences decay; nothing limits `h`.
//! `E` is computed once per step length by scaling and squaring a Taylor series (a 3 × 3
//! matrix at most; written by hand: no crate is needed for it).

use rayon::prelude::*;

/// The conductances between the layers of a tissue and the propagators of its steps.
#[derive(Debug, Clone)]
pub struct LayerCoupling {
    n: usize,
    /// The generator `A = −C⁻¹ G` (1/ms), row-major `n × n`.
    generator: Vec<f64>,
    /// `(h, E(h))` for the step lengths prepared.
    propagators: Vec<(f64, Vec<f64>)>,
    /// φ of every layer at the start of a sub-step, layer-major.
    scratch: Vec<f64>,
    /// Nodes without coupling (true), where a layer of the links is absent; empty: none.
    cut: Vec<bool>,
}

impl LayerCoupling {
    /// The coupling of `c_m.len()` layers (capacitances in µF/cm², > 0) by `links`
    /// `(a, b, g)`: layer indices and a conductance in mS/cm² (≥ 0).
    pub fn new(c_m: &[f64], links: &[(usize, usize, f64)]) -> Self {
        let n = c_m.len();
        let mut generator = vec![0.0; n * n];
        for &(a, b, g) in links {
            for (p, q) in [(a, b), (b, a)] {
                generator[p * n + q] += g / c_m[p];
                generator[p * n + p] -= g / c_m[p];
            }
        }
        Self {
            n,
            generator,
            propagators: Vec::new(),
            scratch: Vec::new(),
            cut: Vec::new(),
        }
    }

    /// Cut the coupling at `nodes` of grids of `n_nodes` nodes: there the layers exchange
    /// no current (a node where a coupled layer is absent).
    pub fn with_cut(mut self, n_nodes: usize, nodes: &[usize]) -> Self {
        if !nodes.is_empty() {
            self.cut.resize(n_nodes, false);
            for &k in nodes {
                self.cut[k] = true;
            }
        }
        self
    }

    /// The nodes without coupling (true), empty when there are none.
    pub fn cut(&self) -> &[bool] {
        &self.cut
    }

    /// The generator `A` (1/ms), row-major.
    pub fn generator(&self) -> &[f64] {
        &self.generator
    }

    /// Compute and keep `E(h)` for a step of `h` ms.
    pub fn prepare(&mut self, h: f64) {
        if self.propagator(h).is_none() {
            let e = expm(&self.generator, self.n, h);
            self.propagators.push((h, e));
        }
    }

    /// `E(h)`, if prepared.
    pub fn propagator(&self, h: f64) -> Option<&[f64]> {
        self.propagators
            .iter()
            .find(|(s, _)| *s == h)
            .map(|(_, e)| e.as_slice())
    }

    /// Advance the coupling over `h` ms: `φ ← E(h) φ` at every node of the layers `phis`
    /// (one slice per layer, all of one length). `h` must have been prepared.
    pub fn apply(&mut self, h: f64, phis: &mut [&mut [f64]]) {
        let n = self.n;
        let Some(k) = self.propagators.iter().position(|(s, _)| *s == h) else {
            panic!("LayerCoupling::apply: step {h} ms not prepared");
        };
        let nodes = phis.first().map_or(0, |p| p.len());
        self.scratch.resize(n * nodes, 0.0);
        for (a, p) in phis.iter().enumerate() {
            self.scratch[a * nodes..(a + 1) * nodes].copy_from_slice(p);
        }
        let (e, old, cut) = (&self.propagators[k].1, &self.scratch, &self.cut);
        for (a, p) in phis.iter_mut().enumerate() {
            let row = &e[a * n..(a + 1) * n];
            if row.iter().enumerate().all(|(b, &v)| v == f64::from(a == b)) {
                continue;
            }
            p.par_iter_mut().enumerate().for_each(|(i, x)| {
                if !cut.is_empty() && cut[i] {
                    return;
                }
                let mut s = 0.0;
                for (b, &w) in row.iter().enumerate() {
                    s += w * old[b * nodes + i];
                }
                *x = s;
            });
        }
    }
}

/// `exp(h A)` of an `n × n` row-major matrix: scaling so that the ∞-norm of the scaled
/// matrix is ≤ 1/2, a Taylor series to round-off, and squaring back.
fn expm(a: &[f64], n: usize, h: f64) -> Vec<f64> {
    let norm = (0..n)
        .map(|r| (0..n).map(|c| (h * a[r * n + c]).abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    while norm / f64::powi(2.0, squarings) > 0.5 {
        squarings += 1;
    }
    let scale = h / f64::powi(2.0, squarings);
    let m: Vec<f64> = a.iter().map(|v| v * scale).collect();
    let mul = |x: &[f64], y: &[f64]| {
        let mut z = vec![0.0; n * n];
        for r in 0..n {
            for c in 0..n {
                z[r * n + c] = (0..n).map(|k| x[r * n + k] * y[k * n + c]).sum();
            }
        }
        z
    };
    let mut e = vec![0.0; n * n];
    let mut term = vec![0.0; n * n];
    for d in 0..n {
        e[d * n + d] = 1.0;
        term[d * n + d] = 1.0;
    }
    // ‖M‖ ≤ 1/2: the 20th term is below 2⁻²⁰/20! ≈ 4e-25.
    for k in 1..=20 {
        term = mul(&term, &m).iter().map(|v| v / k as f64).collect();
        for (x, t) in e.iter_mut().zip(&term) {
            *x += t;
        }
    }
    for _ in 0..squarings {
        e = mul(&e, &e);
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two layers of capacitances C_a, C_b: the difference decays as exp(−g (1/C_a + 1/C_b) t)
    /// and the charge is conserved; a third layer linked to neither is left alone.
    #[test]
    fn two_coupled_layers_relax_exactly_and_keep_their_charge() {
        let (ca, cb, g) = (1.0, 2.5, 0.3);
        let mut c = LayerCoupling::new(&[ca, cb, 1.0], &[(0, 1, g)]);
        let h = 0.7;
        c.prepare(h);
        let mut a = vec![-70.0, 10.0, 3.0];
        let mut b = vec![-20.0, 10.0, -4.0];
        let mut z = vec![5.0, 6.0, 7.0];
        let (a0, b0) = (a.clone(), b.clone());
        for _ in 0..10 {
            c.apply(h, &mut [&mut a, &mut b, &mut z]);
        }
        let rate = g * (1.0 / ca + 1.0 / cb);
        for i in 0..3 {
            let q0 = ca * a0[i] + cb * b0[i];
            let q = ca * a[i] + cb * b[i];
            assert!(
                (q - q0).abs() < 1e-12 * q0.abs().max(1.0),
                "charge {q} vs {q0}"
            );
            let d = (a0[i] - b0[i]) * (-rate * 10.0 * h).exp();
            assert!(
                (a[i] - b[i] - d).abs() < 1e-12,
                "difference {} vs {d}",
                a[i] - b[i]
            );
        }
        assert_eq!(z, vec![5.0, 6.0, 7.0]);
        // Cut at node 1: it keeps its potentials, the others relax as before.
        let mut c = LayerCoupling::new(&[ca, cb], &[(0, 1, g)]).with_cut(3, &[1]);
        c.prepare(h);
        let (mut a, mut b) = (a0.clone(), b0.clone());
        c.apply(h, &mut [&mut a, &mut b]);
        assert_eq!((a[1], b[1]), (a0[1], b0[1]));
        let d = (a0[0] - b0[0]) * (-rate * h).exp();
        assert!((a[0] - b[0] - d).abs() < 1e-12);
        assert_eq!(c.cut(), &[false, true, false]);
    }

    /// The ICC linked to two muscle layers (a path c – icc – l): E(h) E(h) = E(2h), rows sum
    /// to 1 (a uniform potential is kept), and the Taylor propagator of a large step agrees
    /// with many small ones.
    #[test]
    fn the_propagator_is_a_semigroup_and_keeps_a_uniform_potential() {
        let mut c = LayerCoupling::new(&[1.0, 1.0, 2.0], &[(0, 2, 0.05), (1, 2, 0.2)]);
        for h in [3.0, 6.0, 600.0, 6.0 / 64.0] {
            c.prepare(h);
        }
        let (e3, e6) = (c.propagator(3.0).unwrap(), c.propagator(6.0).unwrap());
        for r in 0..3 {
            assert!((e6[r * 3..r * 3 + 3].iter().sum::<f64>() - 1.0).abs() < 1e-14);
            for col in 0..3 {
                let sq: f64 = (0..3).map(|k| e3[r * 3 + k] * e3[k * 3 + col]).sum();
                assert!(
                    (sq - e6[r * 3 + col]).abs() < 1e-14,
                    "E(3)² ≠ E(6) at {r},{col}"
                );
            }
        }
        // 64 small steps against one: the same flow.
        let mut x = [vec![1.0], vec![-2.0], vec![4.0]];
        let mut y = x.clone();
        for _ in 0..64 {
            let [p, q, r] = &mut x;
            c.apply(6.0 / 64.0, &mut [p, q, r]);
        }
        let [p, q, r] = &mut y;
        c.apply(6.0, &mut [p, q, r]);
        for (u, v) in x.iter().zip(&y) {
            assert!((u[0] - v[0]).abs() < 1e-13, "{} vs {}", u[0], v[0]);
        }
        // A long step: everything at the charge-weighted mean (1·1 − 2·1 + 4·2)/4 = 1.75.
        let mut z = [vec![1.0], vec![-2.0], vec![4.0]];
        let [p, q, r] = &mut z;
        c.apply(600.0, &mut [p, q, r]);
        for v in &z {
            assert!((v[0] - 1.75).abs() < 1e-9, "{}", v[0]);
        }
    }
}
