//! The tissue: one layer per smooth-muscle syncytium on the surface grid, each with its cell
//! model, its propagation operator and its pacemakers; and the splitting stepper.
//!
//! **State layout.** φ of each layer is one plain slice (what diffusion, outputs and the
//! coupling read); the other state variables are stored ring by ring, variable-major within a
//! ring (`other[(j·(n−1) + v−1)·n1 + i]`), so the reaction loop runs in parallel over rings on
//! contiguous slices with no allocation.
//!
//! **Splitting (Godunov, first order).** One step of `dt`: (1) the stimulus of every active
//! pacemaker is set on its nodes; (2) reaction: every node's cell advances by `dt` with
//! [`CellModel::step`] (Rush–Larsen gates) and its stimulus; (3) propagation: `n_sub` explicit
//! Euler sub-steps `φ += (dt/n_sub)/C_m · I_m(φ)`, where `n_sub` keeps each sub-step below
//! `safety` × the explicit limit `2 C_m / ρ(L)` (ρ bounded by Gershgorin) — multirate, so the
//! reaction step is chosen for accuracy only; (4) activation times (first upward crossing of
//! the threshold) are recorded.
//!
//! **Super-time-stepping ([`PropagationScheme::Rkl1`]).** Instead of n explicit Euler
//! sub-steps, one Runge–Kutta–Legendre step of s stages (Meyer, Balsara & Aslam 2012, RKL1):
//! `Y₀ = φ`, `Y₁ = Y₀ + w h L Y₀`, `Y_j = μ_j Y_{j−1} + ν_j Y_{j−2} + μ_j w h L Y_{j−1}`,
//! `μ_j = (2j−1)/j`, `ν_j = (1−j)/j`, `w = 2/(s² + s)`, `h = dt/C_m`. Its stability polynomial
//! is the Legendre polynomial `P_s(1 + w z)`, bounded by 1 for `z ∈ [−(s² + s), 0]`, so s
//! stages cover `(s² + s)/2` Euler sub-steps: O(√n) operator applications instead of O(n).
//! First order, like the splitting; conservative (every stage adds operator images only).

use super::cell::{CellModel, MAX_STATE};
use super::coupling::LayerCoupling;
use super::diffusion::SurfaceDiffusion;
use super::implicit::ThetaStep;
use super::nonlocal::NonlocalOperator;
use crate::grid::Grid;
use crate::krylov::{KrylovError, Tolerance};
use crate::state::{State, StateError};
use rayon::prelude::*;

/// The transmembrane current operator of a layer.
pub enum Propagation {
    /// `I_m = L_eff φ`, a local surface diffusion (eq 14, and eq 10 with equal anisotropy
    /// ratios).
    Local(SurfaceDiffusion),
    /// The reduced bidomain of eqs 10–11: `ψ = L_0 φ` (interstitial conductivity, variable
    /// coefficients, current metric), then `I_m = c ψ + N ψ` with the local coefficient `c`
    /// and the nonlocal remainder `N` (frozen coefficients; FFT around, DCT-I along).
    Bidomain {
        /// `L_0` on the current surface.
        l0: SurfaceDiffusion,
        /// The nonlocal operator.
        nonlocal: Box<NonlocalOperator>,
        /// Scratch for ψ.
        psi: Vec<f64>,
        /// Scratch for N ψ.
        npsi: Vec<f64>,
    },
}

impl std::fmt::Debug for Propagation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Propagation::Local(_) => write!(f, "Propagation::Local"),
            Propagation::Bidomain { nonlocal, .. } => {
                write!(
                    f,
                    "Propagation::Bidomain {{ c = {} }}",
                    nonlocal.local_coefficient()
                )
            }
        }
    }
}

impl Propagation {
    /// `out = I_m(φ)` (µA/cm²).
    #[inline]
    pub fn apply(&mut self, phi: &[f64], out: &mut [f64]) {
        match self {
            Propagation::Local(op) => op.apply(phi, out),
            Propagation::Bidomain {
                l0,
                nonlocal,
                psi,
                npsi,
            } => {
                l0.apply(phi, psi);
                nonlocal.apply_nonlocal(psi, npsi);
                let c = nonlocal.local_coefficient();
                out.par_iter_mut()
                    .zip(psi.par_iter().zip(npsi.par_iter()))
                    .for_each(|(o, (p, n))| *o = c * p + n);
            }
        }
    }
    /// Re-assemble the local operators on new positions `x` (cm): the surface deformed by the
    /// mechanics. The nonlocal remainder of the bidomain keeps its frozen coefficients.
    pub fn update_geometry(&mut self, x: &[crate::vec3::V3]) {
        match self {
            Propagation::Local(op) => op.update(x),
            Propagation::Bidomain { l0, .. } => l0.update(x),
        }
    }

    /// Bound of the spectral radius of the operator (mS/cm² per unit φ). For the bidomain
    /// the multiplier lies between `1/(1+μ1)` and `1/(1+μ2)`, both below 1, so `ρ(L_0)` bounds it.
    pub fn spectral_bound(&self) -> f64 {
        match self {
            Propagation::Local(op) => op.spectral_bound(),
            Propagation::Bidomain { l0, .. } => l0.spectral_bound(),
        }
    }
}

/// How the propagation part of a step is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PropagationScheme {
    /// Explicit Euler sub-steps below the explicit limit (n operator applications).
    #[default]
    Euler,
    /// One first-order Runge–Kutta–Legendre super-step (s operator applications with
    /// `(s² + s)/2 ≥ n`).
    Rkl1,
    /// The implicit θ-scheme with θ = ½ (second order, A-stable): one linear solve per step
    /// ([`super::implicit`]), no stability limit.
    CrankNicolson,
    /// The implicit θ-scheme with θ = 1 (first order, L-stable).
    BackwardEuler,
}

impl PropagationScheme {
    /// Operator applications per step that cover `n_euler` explicit Euler sub-steps (0 for
    /// the implicit schemes, whose count is measured per solve).
    pub fn applications(self, n_euler: usize) -> usize {
        match self {
            Self::Euler => n_euler.max(1),
            Self::Rkl1 => {
                let mut s = 1;
                while s * (s + 1) / 2 < n_euler {
                    s += 1;
                }
                s
            }
            Self::CrankNicolson | Self::BackwardEuler => 0,
        }
    }

    /// θ of an implicit scheme.
    pub fn theta(self) -> Option<f64> {
        match self {
            Self::CrankNicolson => Some(0.5),
            Self::BackwardEuler => Some(1.0),
            Self::Euler | Self::Rkl1 => None,
        }
    }

    /// The scenario's name of the scheme.
    pub fn name(self) -> &'static str {
        match self {
            Self::Euler => "euler",
            Self::Rkl1 => "rkl1",
            Self::CrankNicolson => "crank-nicolson",
            Self::BackwardEuler => "backward-euler",
        }
    }
}

/// How reaction and propagation are composed within a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Splitting {
    /// Reaction over `dt`, then propagation over `dt` (Lie–Godunov, first order).
    #[default]
    Godunov,
    /// Reaction over `dt/2`, propagation over `dt`, reaction over `dt/2` (Strang, second
    /// order when both parts are; one more reaction pass per step).
    Strang,
}

/// Which layer: the identity of a layer everywhere (fibre direction, output suffix, names in
/// files).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayerKind {
    /// Circular muscle: fibres around (s̃1), eq 14; drives the circumferential active force.
    Circular,
    /// Longitudinal muscle: fibres along (s̃2), eqs 10–11; drives the longitudinal force.
    Longitudinal,
    /// The network of interstitial cells of Cajal (the pacemaker of the slow waves): an
    /// isotropic syncytium coupled to each muscle layer by a conductance per node
    /// ([`LayerCoupling`]); it drives no force.
    Icc,
}

impl LayerKind {
    /// The two smooth-muscle layers (those that drive a force), circular first.
    pub const MUSCLE: [LayerKind; 2] = [LayerKind::Circular, LayerKind::Longitudinal];

    /// `circular`, `longitudinal` or `icc`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Circular => "circular",
            Self::Longitudinal => "longitudinal",
            Self::Icc => "icc",
        }
    }
    /// Output suffix `c`, `l` or `icc` (`phi_c`, `Ta_l`, `phi_icc`, …).
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Circular => "c",
            Self::Longitudinal => "l",
            Self::Icc => "icc",
        }
    }
    /// Index of the fibre force it drives: 0 = circumferential, 1 = longitudinal; `None` for
    /// the ICC network.
    pub fn slot(self) -> Option<usize> {
        match self {
            Self::Circular => Some(0),
            Self::Longitudinal => Some(1),
            Self::Icc => None,
        }
    }
    /// Fibre direction on the grid (the ICC network is isotropic: its conductivity is the
    /// same along and across, and `Around` only names the frame).
    pub fn fibre(self) -> super::diffusion::FibreDirection {
        match self {
            Self::Circular | Self::Icc => super::diffusion::FibreDirection::Around,
            Self::Longitudinal => super::diffusion::FibreDirection::Along,
        }
    }
}

impl std::fmt::Display for LayerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One smooth-muscle layer: its cell model, state and propagation operator.
#[derive(Debug)]
pub struct Layer<M: CellModel> {
    kind: LayerKind,
    model: M,
    /// Membrane potential φ (mV), one entry per node.
    phi: Vec<f64>,
    /// Applied stimulus current density per node (µA/cm²).
    stim: Vec<f64>,
    /// Activation time per node (ms); NaN until φ first crosses the threshold upwards.
    act: Vec<f64>,
    /// Activations per node so far: the first, then every upward crossing of the threshold.
    count: Vec<u32>,
    /// Time of the latest activation per node (ms); NaN before the first.
    last: Vec<f64>,
    /// Time of the activation before the latest per node (ms); NaN before the second.
    before_last: Vec<f64>,
    /// The rate factor of the cell kinetics per node (1 when empty): a node with factor r
    /// advances its cell by `r·dt` per step, with the applied current divided by r — every
    /// rate of its kinetics × r, an exact rescaling of its time (an oscillating cell's
    /// intrinsic frequency × r). Factor 0 marks an absent node: its cell does not step.
    rate: Vec<f64>,
    other: Vec<f64>,
    prop: Propagation,
    current: Vec<f64>,
    prev: Vec<f64>,
    /// Y_{j−2} of the Runge–Kutta–Legendre stages.
    stage: Vec<f64>,
    /// The implicit scheme's solver (implicit schemes only).
    implicit: Option<ThetaStep>,
    grid: Grid,
}

impl<M: CellModel> Layer<M> {
    /// A layer at rest.
    pub fn new(kind: LayerKind, grid: Grid, model: M, prop: Propagation) -> Self {
        let n = grid.nodes();
        let ns = model.n_state();
        let rest = model.resting_state();
        let mut other = vec![0.0; n * (ns - 1)];
        for j in 0..grid.n2 {
            for (v, &r) in rest.iter().enumerate().take(ns).skip(1) {
                let base = (j * (ns - 1) + v - 1) * grid.n1;
                other[base..base + grid.n1].fill(r);
            }
        }
        Self {
            kind,
            phi: vec![rest[0]; n],
            stim: vec![0.0; n],
            act: vec![f64::NAN; n],
            count: vec![0; n],
            last: vec![f64::NAN; n],
            before_last: vec![f64::NAN; n],
            rate: Vec::new(),
            other,
            prop,
            current: vec![0.0; n],
            prev: vec![rest[0]; n],
            stage: vec![0.0; n],
            implicit: None,
            grid,
            model,
        }
    }

    /// The layer's grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }
    /// Which layer.
    pub fn kind(&self) -> LayerKind {
        self.kind
    }
    /// The cell model.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// Membrane potential φ per node (mV).
    pub fn phi(&self) -> &[f64] {
        &self.phi
    }
    /// Activation time per node (ms), NaN where the layer has not activated.
    pub fn activation_times(&self) -> &[f64] {
        &self.act
    }
    /// Activations per node so far (the first, then every upward crossing of the threshold).
    pub fn activation_counts(&self) -> &[u32] {
        &self.count
    }
    /// Time of the latest activation per node (ms), NaN where the layer has not activated.
    pub fn last_activation_times(&self) -> &[f64] {
        &self.last
    }
    /// The mean interval (ms) between the first and the latest activation of node `k`, when
    /// it has activated at least twice.
    pub fn mean_period(&self, k: usize) -> Option<f64> {
        (self.count[k] >= 2).then(|| (self.last[k] - self.act[k]) / (self.count[k] - 1) as f64)
    }
    /// The interval (ms) between the latest two activations of node `k`, when it has
    /// activated at least twice: its current cycle length.
    pub fn latest_period(&self, k: usize) -> Option<f64> {
        (self.count[k] >= 2).then(|| self.last[k] - self.before_last[k])
    }
    /// Set the rate factor of the cell kinetics (> 0, validated by the caller; 0 for a node
    /// where the layer is absent, whose cell then keeps its state) at `nodes`; the others
    /// keep theirs (1 by default).
    pub fn set_rate(&mut self, nodes: &[usize], rate: f64) {
        if self.rate.is_empty() {
            self.rate = vec![1.0; self.grid.nodes()];
        }
        for &k in nodes {
            self.rate[k] = rate;
        }
    }
    /// The rate factor of the cell kinetics per node (empty: 1 everywhere).
    pub fn rates(&self) -> &[f64] {
        &self.rate
    }
    /// Set the whole cell state `y` at every node (the initial state of a layer).
    pub fn set_state_everywhere(&mut self, y: &[f64; MAX_STATE]) {
        let (n1, ns) = (self.grid.n1, self.model.n_state());
        self.phi.fill(y[0]);
        self.prev.fill(y[0]);
        for j in 0..self.grid.n2 {
            for (v, &r) in y.iter().enumerate().take(ns).skip(1) {
                let base = (j * (ns - 1) + v - 1) * n1;
                self.other[base..base + n1].fill(r);
            }
        }
    }
    /// Set φ at every node (mV), e.g. an initial condition of a verification case.
    pub(crate) fn set_phi(&mut self, phi: &[f64]) {
        self.phi.copy_from_slice(phi);
    }
    /// Apply the propagation operator: `out = I_m(φ)` (µA/cm²).
    pub fn transmembrane_current(&mut self, phi: &[f64], out: &mut [f64]) {
        self.prop.apply(phi, out);
    }
    /// The propagation operator on the layer's own φ: `out = I_m(φ)` (µA/cm²), the net
    /// outward membrane current but for what the other layers' coupling brings.
    pub fn membrane_current(&mut self, out: &mut [f64]) {
        self.prop.apply(&self.phi, out);
    }

    /// The values of state variable `v` (0 = φ) at every node (a copy, for outputs).
    pub fn variable(&self, v: usize) -> Vec<f64> {
        if v == 0 {
            return self.phi.clone();
        }
        let (n1, ns) = (self.grid.n1, self.model.n_state());
        let mut out = vec![0.0; self.grid.nodes()];
        for j in 0..self.grid.n2 {
            let base = (j * (ns - 1) + v - 1) * n1;
            out[j * n1..(j + 1) * n1].copy_from_slice(&self.other[base..base + n1]);
        }
        out
    }

    /// State variable `v` (0 = φ) at node `k` (no copy).
    #[inline]
    pub fn state_at(&self, v: usize, k: usize) -> f64 {
        if v == 0 {
            return self.phi[k];
        }
        let (n1, ns) = (self.grid.n1, self.model.n_state());
        let (i, j) = (k % n1, k / n1);
        self.other[(j * (ns - 1) + v - 1) * n1 + i]
    }

    /// Number of state variables of the layer's cell model.
    pub fn model_state_count(&self) -> usize {
        self.model.n_state()
    }

    /// Index of the state variable called `name`, if the model has one.
    pub fn variable_index(&self, name: &str) -> Option<usize> {
        self.model.state_names().iter().position(|n| *n == name)
    }

    /// The full state of node `k`.
    pub fn node_state(&self, k: usize) -> [f64; MAX_STATE] {
        let (n1, ns) = (self.grid.n1, self.model.n_state());
        let (i, j) = self.grid.ij(k);
        let mut y = [0.0; MAX_STATE];
        y[0] = self.phi[k];
        for (v, yv) in y.iter_mut().enumerate().take(ns).skip(1) {
            *yv = self.other[(j * (ns - 1) + v - 1) * n1 + i];
        }
        y
    }

    /// The error of a non-finite φ at node `k` in the step that ended at `t` (ms) and lasted
    /// `dt`.
    fn non_finite(&self, k: usize, t: f64, dt: f64) -> ElectroError {
        let (i, j) = self.grid.ij(k);
        ElectroError::NonFinite {
            layer: self.kind,
            t,
            node: k,
            i,
            j,
            dt,
        }
    }

    /// Keep φ at the start of a step for the activation-time interpolation.
    fn begin_step(&mut self) {
        self.prev.copy_from_slice(&self.phi);
    }

    /// Reaction sub-step of `dt` (ms) at every node.
    pub fn reaction(&mut self, dt: f64) {
        self.reaction_with(dt, false)
    }

    /// Reaction sub-step of `dt` (ms) with [`CellModel::step_adjoint`] (the second half of a
    /// Strang step).
    pub fn reaction_adjoint(&mut self, dt: f64) {
        self.reaction_with(dt, true)
    }

    fn reaction_with(&mut self, dt: f64, adjoint: bool) {
        let (n1, ns) = (self.grid.n1, self.model.n_state());
        let model = &self.model;
        let stim = &self.stim;
        let rate = &self.rate;
        // The step and the applied current of node k: `r·dt` and `i/r` with its rate factor.
        let h = |k: usize| {
            if rate.is_empty() {
                (dt, stim[k])
            } else if rate[k] == 0.0 {
                (0.0, 0.0)
            } else {
                (dt * rate[k], stim[k] / rate[k])
            }
        };
        let w = (ns - 1) * n1;
        let body = |(j, (phi, oth)): (usize, (&mut [f64], &mut [f64]))| {
            for i in 0..n1 {
                let mut y = [0.0; MAX_STATE];
                y[0] = phi[i];
                for v in 1..ns {
                    y[v] = oth[(v - 1) * n1 + i];
                }
                let (dt, i_stim) = h(i + n1 * j);
                if dt == 0.0 {
                    continue; // an absent node (rate 0) keeps its state
                }
                if adjoint {
                    model.step_adjoint(&mut y, dt, i_stim);
                } else {
                    model.step(&mut y, dt, i_stim);
                }
                phi[i] = y[0];
                for v in 1..ns {
                    oth[(v - 1) * n1 + i] = y[v];
                }
            }
        };
        if w == 0 {
            self.phi
                .par_chunks_mut(n1)
                .enumerate()
                .for_each(|(j, phi)| {
                    for (i, p) in phi.iter_mut().enumerate() {
                        let mut y = [0.0; MAX_STATE];
                        y[0] = *p;
                        let (dt, i_stim) = h(i + n1 * j);
                        if dt == 0.0 {
                            continue;
                        }
                        if adjoint {
                            model.step_adjoint(&mut y, dt, i_stim);
                        } else {
                            model.step(&mut y, dt, i_stim);
                        }
                        *p = y[0];
                    }
                });
        } else {
            self.phi
                .par_chunks_mut(n1)
                .zip(self.other.par_chunks_mut(w))
                .enumerate()
                .for_each(body);
        }
    }

    /// Propagation over `dt` (ms) in `n_sub` explicit sub-steps.
    pub fn propagate(&mut self, dt: f64, n_sub: usize) {
        let h = dt / n_sub as f64 / self.model.c_m();
        for _ in 0..n_sub {
            self.prop.apply(&self.phi, &mut self.current);
            let cur = &self.current;
            self.phi
                .par_iter_mut()
                .zip(cur.par_iter())
                .for_each(|(p, c)| *p += h * c);
        }
    }

    /// Propagation over `dt` (ms) in one Runge–Kutta–Legendre (RKL1) step of `s` stages
    /// (module docs): stable for `dt` up to `(s² + s)/2` times the explicit Euler limit.
    pub fn propagate_rkl1(&mut self, dt: f64, s: usize) {
        let s = s.max(1);
        let h = dt / self.model.c_m();
        let w = 2.0 / (s * s + s) as f64;
        self.stage.copy_from_slice(&self.phi);
        self.prop.apply(&self.phi, &mut self.current);
        let cur = &self.current;
        self.phi
            .par_iter_mut()
            .zip(cur.par_iter())
            .for_each(|(p, c)| *p += w * h * c);
        for j in 2..=s {
            let jf = j as f64;
            let mu = (2.0 * jf - 1.0) / jf;
            let nu = (1.0 - jf) / jf;
            let muw = mu * w * h;
            self.prop.apply(&self.phi, &mut self.current);
            let (phi, cur) = (&self.phi, &self.current);
            self.stage
                .par_iter_mut()
                .zip(phi.par_iter().zip(cur.par_iter()))
                .for_each(|(a, (p, c))| *a = mu * p + nu * *a + muw * c);
            std::mem::swap(&mut self.stage, &mut self.phi);
        }
    }

    /// Propagation over `dt` (ms) by one implicit θ-step ([`super::implicit`]); a layer
    /// without a solver (an explicit scheme) is left unchanged.
    pub fn propagate_implicit(&mut self, dt: f64) -> Result<(), KrylovError> {
        let h = dt / self.model.c_m();
        if let Some(s) = self.implicit.as_mut() {
            s.step(&mut self.prop, &mut self.phi, h)?;
        }
        Ok(())
    }

    /// The implicit scheme's solver, if the layer has one.
    pub fn implicit(&self) -> Option<&ThetaStep> {
        self.implicit.as_ref()
    }

    /// Re-assemble the propagation operator on the deformed surface `x` (cm).
    pub fn update_geometry(&mut self, x: &[crate::vec3::V3]) {
        self.prop.update_geometry(x);
        if let Some(s) = self.implicit.as_mut() {
            s.invalidate();
        }
    }

    /// Largest stable explicit propagation sub-step (ms).
    pub fn propagation_dt_limit(&self) -> f64 {
        let b = self.prop.spectral_bound();
        if b > 0.0 {
            2.0 * self.model.c_m() / b
        } else {
            f64::INFINITY
        }
    }

    /// Record activation times for the step that ended at `t` (ms) and lasted `dt`: the
    /// first time φ is at or above `threshold` (the activation time), and every upward
    /// crossing of it (the count and the latest time), linearly interpolated within the
    /// step. Returns the index of a non-finite node, if any.
    pub fn record_activation(&mut self, t: f64, dt: f64, threshold: f64) -> Option<usize> {
        let bad = self.phi.par_iter().position_first(|p| !p.is_finite());
        let (phi, prev) = (&self.phi, &self.prev);
        self.act
            .par_iter_mut()
            .zip(self.count.par_iter_mut().zip(self.last.par_iter_mut()))
            .zip(self.before_last.par_iter_mut())
            .enumerate()
            .for_each(|(k, ((a, (c, l)), b))| {
                let (p, q) = (phi[k], prev[k]);
                let first = a.is_nan() && p >= threshold;
                let up = q < threshold && p >= threshold;
                if first || up {
                    let f = if p > q && q < threshold {
                        (threshold - q) / (p - q)
                    } else {
                        1.0
                    };
                    let tc = t - dt + f * dt;
                    if first {
                        *a = tc;
                    }
                    *c += 1;
                    *b = *l;
                    *l = tc;
                }
            });
        bad
    }
}

/// A pacemaker: a stimulus train applied to a patch of nodes of one layer.
#[derive(Debug, Clone)]
pub struct Pacemaker {
    /// Index of the layer.
    pub layer: usize,
    /// Stimulated nodes.
    pub nodes: Vec<usize>,
    /// The train.
    pub train: super::single_cell::StimulusTrain,
}

/// Errors of the electrical stepper (times in ms; the driver adds the scenario keys).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ElectroError {
    /// φ went non-finite.
    #[error("non-finite phi in the {layer} layer at t = {t:.4} ms at node (i = {i}, j = {j}) (reaction step {dt} ms)")]
    NonFinite {
        /// The layer.
        layer: LayerKind,
        /// Time (ms).
        t: f64,
        /// Node index.
        node: usize,
        /// Node around.
        i: usize,
        /// Ring.
        j: usize,
        /// Reaction step (ms).
        dt: f64,
    },
    /// The linear solve of an implicit propagation step failed.
    #[error(
        "the implicit propagation solve of the {layer} layer failed at t = {t:.4} ms: {source}"
    )]
    Solve {
        /// The layer.
        layer: LayerKind,
        /// Time (ms) at the start of the step.
        t: f64,
        /// What the solver reported.
        source: KrylovError,
    },
}

/// Explicit Euler sub-steps of `dt` that keep each below `safety` × the layer's limit.
fn euler_substeps<M: CellModel>(dt: f64, safety: f64, layer: &Layer<M>) -> usize {
    ((dt / (safety * layer.propagation_dt_limit())).ceil() as usize).max(1)
}

/// The layers, pacemakers and clock of the electrical model.
#[derive(Debug)]
pub struct Tissue<M: CellModel> {
    layers: Vec<Layer<M>>,
    pacemakers: Vec<Pacemaker>,
    /// Time (ms).
    t: f64,
    /// Reaction step (ms).
    dt: f64,
    /// Propagation operator applications per step, per layer.
    n_sub: Vec<usize>,
    /// Activation threshold (mV) of the tissue: every layer's unless set per layer.
    threshold: f64,
    /// Activation threshold (mV) per layer.
    thresholds: Vec<f64>,
    /// The gap-junction coupling between the layers at a node, if any.
    coupling: Option<LayerCoupling>,
    steps: u64,
    /// Fraction of the explicit propagation limit used by each sub-step.
    safety: f64,
    scheme: PropagationScheme,
    splitting: Splitting,
}

impl<M: CellModel> Tissue<M> {
    /// Build (or not) lookup tables of every layer's cell step for the reaction steps this
    /// tissue takes (`dt` and `dt/2`; [`super::lut`]).
    pub fn with_lookup_tables(mut self, on: bool) -> Self {
        if on {
            let dts = [self.dt, 0.5 * self.dt];
            for l in &mut self.layers {
                l.model.prepare_step_tables(&dts);
            }
        }
        self
    }

    /// Precondition the implicit solves with `kind` (no effect on the explicit schemes).
    pub fn with_preconditioner(mut self, kind: super::implicit::Preconditioner) -> Self {
        for l in &mut self.layers {
            if let Some(s) = &mut l.implicit {
                s.set_preconditioner(kind);
            }
        }
        self
    }

    /// Compose reaction and propagation by `splitting`.
    pub fn with_splitting(mut self, splitting: Splitting) -> Self {
        self.splitting = splitting;
        self
    }

    /// How reaction and propagation are composed.
    pub fn splitting(&self) -> Splitting {
        self.splitting
    }

    /// Re-assemble every layer's propagation operator on the deformed surface `x` (cm) and
    /// re-choose the sub-step counts for the new explicit limits.
    pub fn update_geometry(&mut self, x: &[crate::vec3::V3]) {
        for (l, layer) in self.layers.iter_mut().enumerate() {
            layer.update_geometry(x);
            // The implicit schemes' count is measured per solve (Tissue::step).
            if self.scheme.theta().is_none() {
                self.n_sub[l] =
                    self.scheme
                        .applications(euler_substeps(self.dt, self.safety, layer));
            }
        }
    }

    /// Use `scheme` for the propagation (re-chooses the applications per step; an implicit
    /// scheme gets a solver per layer with [`Tissue::DEFAULT_TOLERANCE`]).
    pub fn with_scheme(self, scheme: PropagationScheme) -> Self {
        self.with_scheme_and_tolerance(scheme, Self::DEFAULT_TOLERANCE)
    }

    /// The implicit solves' default stopping rule (the scenario's `electro.implicit_tolerance`
    /// and `electro.implicit_max_iterations` defaults): relative residual 1e-6 of the increment
    /// system, at most 200 iterations.
    pub const DEFAULT_TOLERANCE: Tolerance = Tolerance {
        relative: 1e-6,
        max_iterations: 200,
    };

    /// Use `scheme`, and `tol` for the linear solves of an implicit scheme.
    pub fn with_scheme_and_tolerance(mut self, scheme: PropagationScheme, tol: Tolerance) -> Self {
        self.scheme = scheme;
        for l in &mut self.layers {
            l.implicit = scheme.theta().map(|th| ThetaStep::new(l.grid, th, tol));
        }
        self.n_sub = self
            .layers
            .iter()
            .map(|l| scheme.applications(euler_substeps(self.dt, self.safety, l)))
            .collect();
        self
    }

    /// Assemble; `safety` ∈ (0, 1] is the fraction of the explicit propagation limit used by
    /// each sub-step.
    pub fn new(
        layers: Vec<Layer<M>>,
        pacemakers: Vec<Pacemaker>,
        dt: f64,
        safety: f64,
        threshold: f64,
    ) -> Self {
        let n_sub = layers
            .iter()
            .map(|l| euler_substeps(dt, safety, l))
            .collect();
        let layers_len = layers.len();
        Self {
            layers,
            pacemakers,
            t: 0.0,
            dt,
            n_sub,
            threshold,
            thresholds: vec![threshold; layers_len],
            coupling: None,
            steps: 0,
            safety,
            scheme: PropagationScheme::Euler,
            splitting: Splitting::Godunov,
        }
    }

    fn set_stimuli(&mut self) {
        let t = self.t;
        for p in &self.pacemakers {
            for &k in &p.nodes {
                self.layers[p.layer].stim[k] = 0.0;
            }
        }
        for p in &self.pacemakers {
            // The mean current over the step, so that a pulse shorter than dt or off the step
            // grid delivers its exact charge.
            let c = p.train.mean_current(t, t + self.dt);
            for &k in &p.nodes {
                self.layers[p.layer].stim[k] += c;
            }
        }
    }

    /// The layers.
    pub fn layers(&self) -> &[Layer<M>] {
        &self.layers
    }
    /// The layers, mutable (kernel benchmarks drive their parts one by one).
    pub fn layers_mut(&mut self) -> &mut [Layer<M>] {
        &mut self.layers
    }
    /// The layer of `kind`, if simulated.
    pub fn layer(&self, kind: LayerKind) -> Option<&Layer<M>> {
        self.layers.iter().find(|l| l.kind == kind)
    }
    /// The pacemakers.
    pub fn pacemakers(&self) -> &[Pacemaker] {
        &self.pacemakers
    }
    /// Time (ms).
    pub fn time(&self) -> f64 {
        self.t
    }
    /// Reaction step (ms).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Activation threshold (mV, or 1 for Nagumo) of the tissue (that of every layer whose
    /// own is not set).
    pub fn threshold(&self) -> f64 {
        self.threshold
    }
    /// Activation threshold (mV) of layer `l`.
    pub fn layer_threshold(&self, l: usize) -> f64 {
        self.thresholds[l]
    }
    /// Set the activation threshold (mV) of layer `l`.
    pub fn with_layer_threshold(mut self, l: usize, threshold: f64) -> Self {
        self.thresholds[l] = threshold;
        self
    }
    /// Couple the layers at every node by `links` `(a, b, g)`: layer indices and a
    /// conductance (mS/cm², ≥ 0) ([`LayerCoupling`]); the propagators of the step lengths the
    /// splitting uses are computed here.
    pub fn with_coupling(mut self, links: &[(usize, usize, f64)]) -> Self {
        if links.is_empty() {
            self.coupling = None;
            return self;
        }
        let c_m: Vec<f64> = self.layers.iter().map(|l| l.model.c_m()).collect();
        let mut c = LayerCoupling::new(&c_m, links);
        c.prepare(self.dt);
        c.prepare(0.5 * self.dt);
        self.coupling = Some(c);
        self
    }
    /// Cut the coupling at `nodes` (where a coupled layer is absent): there the layers
    /// exchange no current ([`LayerCoupling::with_cut`]). Call after [`Self::with_coupling`].
    pub fn with_uncoupled_nodes(mut self, nodes: &[usize]) -> Self {
        let n = self.layers.first().map_or(0, |l| l.grid.nodes());
        self.coupling = self.coupling.map(|c| c.with_cut(n, nodes));
        self
    }
    /// The coupling between the layers, if any.
    pub fn coupling(&self) -> Option<&LayerCoupling> {
        self.coupling.as_ref()
    }

    /// The net outward membrane current of all layers at every node, `Σ_layers I_m`
    /// (µA/cm²), into `out` (`scratch`: one more array of the grid's size): the sources of
    /// the extracellular potential ([`super::extracellular`]); the coupling currents between
    /// the layers cancel in the sum.
    pub fn membrane_current(&mut self, out: &mut [f64], scratch: &mut [f64]) {
        out.fill(0.0);
        for layer in &mut self.layers {
            layer.membrane_current(scratch);
            for (o, s) in out.iter_mut().zip(scratch.iter()) {
                *o += s;
            }
        }
    }

    /// The coupling sub-flow over `h` ms (nothing without a coupling).
    fn couple(&mut self, h: f64) {
        if let Some(c) = self.coupling.as_mut() {
            let mut phis: Vec<&mut [f64]> = self
                .layers
                .iter_mut()
                .map(|l| l.phi.as_mut_slice())
                .collect();
            c.apply(h, &mut phis);
        }
    }
    /// How propagation is integrated.
    pub fn scheme(&self) -> PropagationScheme {
        self.scheme
    }
    /// Propagation operator applications per step, per layer (Euler sub-steps or RKL1
    /// stages).
    pub fn applications(&self) -> &[usize] {
        &self.n_sub
    }

    /// Write the electrical state (clock, operator applications per step, and per layer φ,
    /// the other state variables, the activation times and the implicit solver's
    /// statistics) into `out` under `prefix`. The propagation operators are not written:
    /// they follow from the surface they were assembled on.
    pub fn save_state(&self, prefix: &str, out: &mut State) {
        out.put_f64(&format!("{prefix}.t"), &[self.t]);
        out.put_u64(&format!("{prefix}.steps"), &[self.steps]);
        let n_sub: Vec<u64> = self.n_sub.iter().map(|&n| n as u64).collect();
        out.put_u64(&format!("{prefix}.applications"), &n_sub);
        for l in &self.layers {
            let key = |k: &str| format!("{prefix}.{}.{k}", l.kind.name());
            out.put_f64(&key("phi"), &l.phi);
            out.put_f64(&key("other"), &l.other);
            out.put_f64(&key("act"), &l.act);
            let count: Vec<u64> = l.count.iter().map(|&c| u64::from(c)).collect();
            out.put_u64(&key("count"), &count);
            out.put_f64(&key("last"), &l.last);
            out.put_f64(&key("before_last"), &l.before_last);
            let solver = l.implicit.as_ref().map(|s| s.counters());
            out.put_u64(&key("solver"), solver.as_ref().map_or(&[], |c| &c[..]));
        }
    }

    /// Read back what [`Self::save_state`] wrote (same scenario and grid).
    pub fn restore_state(&mut self, prefix: &str, s: &State) -> Result<(), StateError> {
        self.t = s.f64s_exact(&format!("{prefix}.t"), 1)?[0];
        self.steps = s.u64s_exact(&format!("{prefix}.steps"), 1)?[0];
        let n_sub = s.u64s_exact(&format!("{prefix}.applications"), self.n_sub.len())?;
        for (n, &m) in self.n_sub.iter_mut().zip(n_sub) {
            *n = m as usize;
        }
        for l in &mut self.layers {
            let key = |k: &str| format!("{prefix}.{}.{k}", l.kind.name());
            s.read_f64(&key("phi"), &mut l.phi)?;
            s.read_f64(&key("other"), &mut l.other)?;
            s.read_f64(&key("act"), &mut l.act)?;
            if s.has(&key("count")) {
                let count = s.u64s_exact(&key("count"), l.count.len())?;
                for (c, &v) in l.count.iter_mut().zip(count) {
                    *c = v as u32;
                }
                s.read_f64(&key("last"), &mut l.last)?;
                s.read_f64(&key("before_last"), &mut l.before_last)?;
            } else {
                // A checkpoint written before the repeated activations: the first activation
                // is the only one it knows.
                for ((c, last), (&a, b)) in l
                    .count
                    .iter_mut()
                    .zip(l.last.iter_mut())
                    .zip(l.act.iter().zip(l.before_last.iter_mut()))
                {
                    *c = u32::from(!a.is_nan());
                    *last = a;
                    *b = f64::NAN;
                }
            }
            let want = if l.implicit.is_some() { 3 } else { 0 };
            let c = s.u64s_exact(&key("solver"), want)?;
            if let Some(solver) = l.implicit.as_mut() {
                solver.set_counters([c[0], c[1], c[2]]);
            }
        }
        Ok(())
    }

    /// Advance one step: Godunov `R(dt) C(dt) P(dt)`, Strang `R(dt/2) C(dt/2) P(dt) C(dt/2)
    /// R*(dt/2)` (R the reaction of every layer, R* its adjoint, C the coupling between the
    /// layers, exact; P the propagation of every layer). Without a coupling each layer's
    /// sequence is that of a layer alone.
    pub fn step(&mut self) -> Result<(), ElectroError> {
        self.set_stimuli();
        let dt = self.dt;
        let t_new = self.t + dt;
        let strang = self.splitting == Splitting::Strang;
        let h = if strang { 0.5 * dt } else { dt };
        for layer in &mut self.layers {
            layer.begin_step();
            layer.reaction(h);
        }
        self.couple(h);
        for (l, layer) in self.layers.iter_mut().enumerate() {
            match self.scheme {
                PropagationScheme::Euler => layer.propagate(dt, self.n_sub[l]),
                PropagationScheme::Rkl1 => layer.propagate_rkl1(dt, self.n_sub[l]),
                PropagationScheme::CrankNicolson | PropagationScheme::BackwardEuler => {
                    if let Err(source) = layer.propagate_implicit(dt) {
                        // A non-finite φ from the reaction, or one so large that the solve's
                        // first inner products overflow, breaks the solve down: name the node.
                        let overflow = matches!(source, KrylovError::Breakdown { iterations: 0 });
                        let bad = layer.phi.iter().position(|p| !p.is_finite()).or_else(|| {
                            overflow.then(|| {
                                (0..layer.phi.len())
                                    .max_by(|&a, &b| {
                                        layer.phi[a].abs().total_cmp(&layer.phi[b].abs())
                                    })
                                    .unwrap_or(0)
                            })
                        });
                        if let Some(k) = bad {
                            return Err(layer.non_finite(k, t_new, dt));
                        }
                        return Err(ElectroError::Solve {
                            layer: layer.kind,
                            t: self.t,
                            source,
                        });
                    }
                    if let Some(s) = layer.implicit() {
                        self.n_sub[l] = s.mean_applications().ceil() as usize;
                    }
                }
            }
        }
        if strang {
            self.couple(h);
            for layer in &mut self.layers {
                layer.reaction_adjoint(h);
            }
        }
        for (l, layer) in self.layers.iter_mut().enumerate() {
            if let Some(k) = layer.record_activation(t_new, dt, self.thresholds[l]) {
                return Err(layer.non_finite(k, t_new, dt));
            }
        }
        self.t = t_new;
        self.steps += 1;
        Ok(())
    }
}
