//! The implicit propagation step: the θ-scheme for `C_m ∂φ/∂t = I_m(φ)` over one reaction
//! step, for both layers (the local surface diffusion and the reduced bidomain with its
//! nonlocal term).
//!
//! With `h = dt/C_m` and the increment `δ = φⁿ⁺¹ − φⁿ`, the scheme
//! `φⁿ⁺¹ = φⁿ + h [θ I_m(φⁿ⁺¹) + (1−θ) I_m(φⁿ)]` reads
//!
//! `M (δ − θ h B δ) = h M B φⁿ`,
//!
//! where `B` is the layer's operator (`I_m = B φ`) and `M` the nodal areas. θ = ½ is
//! Crank–Nicolson (second order, A-stable), θ = 1 backward Euler (first order, L-stable). For
//! the local operator `B = L = −M⁻¹K` with `K` symmetric, so `M − θ h M L = M + θ h K` is
//! symmetric positive definite and the solve is preconditioned conjugate gradients. For the
//! bidomain `B = (c + N) L_0` is not symmetric in any inner product the grid offers (the
//! frozen-coefficient multiplier and the variable-metric `L_0` do not commute), so the solve
//! is BiCGSTAB preconditioned on the right. In both, the preconditioner approximates the
//! inverse of `M + θ h c K` (`c = 1` for the local layer, the bidomain's local coefficient
//! otherwise), by one of two [`Preconditioner`]s: a geometric [`Multigrid`] V-cycle (the
//! default: its iteration count does not grow with the grid) or the [`RingSolver`] of the
//! ring average (exact on a uniform surface of revolution with the local operator, but its
//! iteration count grows with the grid on the deformed stomach).
//!
//! Solving for the increment makes the relative tolerance act on the change of the step, so a
//! resting tissue costs no iteration and the stopping rule is independent of the resting
//! potential. The solve stops at `‖r‖₂ ≤ tol ‖b‖₂` of the `M`-scaled system; a solve that does
//! not converge within the iteration limit is an error, never a silent result.

use super::multigrid::Multigrid;
use super::ring_solver::RingSolver;
use super::tissue::Propagation;
use crate::grid::Grid;
use crate::krylov::{self, KrylovError, Solved, Tolerance, Workspace};

/// The preconditioner of the implicit solves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preconditioner {
    /// One geometric multigrid V(1,1) cycle with alternating zebra line Gauss–Seidel
    /// ([`super::multigrid`]).
    #[default]
    Multigrid,
    /// The exact solve of the ring-averaged operator by FFT around and Thomas along
    /// ([`super::ring_solver`]).
    Ring,
}

impl Preconditioner {
    /// The scenario's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Multigrid => "multigrid",
            Self::Ring => "ring",
        }
    }
}

/// A preconditioner's factorised state.
#[derive(Debug)]
enum Factored {
    Multigrid(Multigrid),
    Ring(RingSolver),
}

impl Factored {
    fn new(kind: Preconditioner, grid: Grid) -> Self {
        match kind {
            Preconditioner::Multigrid => Self::Multigrid(Multigrid::new(grid)),
            Preconditioner::Ring => Self::Ring(RingSolver::new(grid)),
        }
    }

    fn factor(&mut self, row: impl Fn(usize) -> [f64; 9] + Sync) {
        match self {
            Self::Multigrid(m) => m.factor(row),
            Self::Ring(r) => r.factor(row),
        }
    }

    fn solve(&mut self, r: &[f64], z: &mut [f64]) {
        match self {
            Self::Multigrid(m) => m.solve(r, z),
            Self::Ring(s) => s.solve(r, z),
        }
    }

    fn bytes(&self) -> usize {
        match self {
            Self::Multigrid(m) => m.bytes(),
            Self::Ring(r) => r.bytes(),
        }
    }
}

/// The θ-scheme's solver state of one layer.
#[derive(Debug)]
pub struct ThetaStep {
    theta: f64,
    tol: Tolerance,
    kind: Preconditioner,
    grid: Grid,
    /// The preconditioner's factorised state.
    pre: Factored,
    ws: Workspace,
    /// Nodal areas of the operator the preconditioner was factorised for.
    mass: Vec<f64>,
    rhs: Vec<f64>,
    delta: Vec<f64>,
    /// `θ h c` of the current factorisation (None: re-factorise before the next solve).
    factored: Option<f64>,
    /// Solves and operator applications so far.
    solves: u64,
    applications: u64,
    max_iterations_seen: usize,
}

impl ThetaStep {
    /// Solver state for a layer on `grid` with weight `theta` ∈ [½, 1], stopping rule `tol`
    /// and the default preconditioner.
    pub fn new(grid: Grid, theta: f64, tol: Tolerance) -> Self {
        let n = grid.nodes();
        let kind = Preconditioner::default();
        Self {
            theta,
            tol,
            kind,
            grid,
            pre: Factored::new(kind, grid),
            ws: Workspace::new(n),
            mass: vec![0.0; n],
            rhs: vec![0.0; n],
            delta: vec![0.0; n],
            factored: None,
            solves: 0,
            applications: 0,
            max_iterations_seen: 0,
        }
    }

    /// The operator changed (re-assembled on a deformed surface): re-factorise before the next
    /// solve.
    pub fn invalidate(&mut self) {
        self.factored = None;
    }

    /// Use the preconditioner `kind` (re-factorised before the next solve).
    pub fn set_preconditioner(&mut self, kind: Preconditioner) {
        if kind != self.kind {
            self.kind = kind;
            self.pre = Factored::new(kind, self.grid);
            self.factored = None;
        }
    }

    /// The preconditioner.
    pub fn preconditioner(&self) -> Preconditioner {
        self.kind
    }

    /// θ.
    pub fn theta(&self) -> f64 {
        self.theta
    }

    /// Mean operator applications per solve so far (0 before the first).
    pub fn mean_applications(&self) -> f64 {
        if self.solves == 0 {
            0.0
        } else {
            self.applications as f64 / self.solves as f64
        }
    }

    /// The statistics counters `[solves, operator applications, most iterations of one
    /// solve]` (for a snapshot).
    pub fn counters(&self) -> [u64; 3] {
        [
            self.solves,
            self.applications,
            self.max_iterations_seen as u64,
        ]
    }

    /// Set the statistics counters (from a snapshot; [`Self::counters`]).
    pub fn set_counters(&mut self, c: [u64; 3]) {
        self.solves = c[0];
        self.applications = c[1];
        self.max_iterations_seen = c[2] as usize;
    }

    /// Most Krylov iterations of one solve so far.
    pub fn max_iterations(&self) -> usize {
        self.max_iterations_seen
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.pre.bytes() + self.ws.bytes() + 8 * 3 * self.mass.len()
    }

    /// Advance `phi` by one θ-step of `h = dt/C_m` (ms per µF/cm²) under `prop`.
    pub fn step(
        &mut self,
        prop: &mut Propagation,
        phi: &mut [f64],
        h: f64,
    ) -> Result<Solved, KrylovError> {
        let (op, c, symmetric) = match prop {
            Propagation::Local(op) => (&*op, 1.0, true),
            Propagation::Bidomain { l0, nonlocal, .. } => {
                (&*l0, nonlocal.local_coefficient(), false)
            }
        };
        let th = self.theta * h;
        if self.factored != Some(th * c) {
            self.mass.copy_from_slice(op.areas());
            let (st, m) = (op.stencil(), &self.mass);
            self.pre.factor(|k| {
                let mut r = st[k].map(|s| -th * c * m[k] * s);
                r[4] += m[k];
                r
            });
            self.factored = Some(th * c);
        }
        let Self {
            pre: factored,
            ws,
            rhs,
            delta,
            tol,
            mass,
            ..
        } = self;
        let m: &[f64] = mass;
        // b = h M B φⁿ.
        prop.apply(phi, delta);
        {
            let d: &[f64] = delta;
            krylov::map1(rhs, |k, b| *b = h * m[k] * d[k]);
        }
        let apply = |x: &[f64], y: &mut [f64]| {
            prop.apply(x, y);
            krylov::map1(y, |k, v| *v = m[k] * (x[k] - th * *v));
        };
        // Conjugate gradients need the symmetric V(1,1) cycle; BiCGSTAB takes as many
        // iterations with V(0,1) (measured on the stomach: 7 / 8 applications per solve at
        // 128² / 256² with either), at half the smoothing.
        if let Factored::Multigrid(mg) = factored {
            mg.set_symmetric(symmetric);
        }
        let pre = |r: &[f64], z: &mut [f64]| factored.solve(r, z);
        let s = if symmetric {
            krylov::pcg(apply, pre, rhs, delta, *tol, ws)?
        } else {
            krylov::bicgstab(apply, pre, rhs, delta, *tol, ws)?
        };
        {
            let d: &[f64] = delta;
            krylov::map1(phi, |k, p| *p += d[k]);
        }
        self.solves += 1;
        self.applications += s.applications as u64 + 1;
        self.max_iterations_seen = self.max_iterations_seen.max(s.iterations);
        Ok(s)
    }
}
