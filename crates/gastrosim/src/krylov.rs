//! Preconditioned Krylov solvers on plain slices: conjugate gradients for symmetric positive
//! definite systems and BiCGSTAB (right-preconditioned) for the others, with the operator and
//! the preconditioner given as closures.
//!
//! Written here rather than taken from faer (whose `matrix_free` module has both) for three
//! reasons that matter to the time loop: faer's solvers take the operator by shared reference
//! (ours own FFT scratch), its conjugate gradients are the block variant with a pivoted
//! Cholesky factorisation per iteration, and its parallel reductions are not bitwise identical
//! across thread counts. Here every reduction sums fixed blocks of [`BLOCK`] entries, each
//! serially, then the block sums in order: the same bits for any number of threads. Nothing
//! allocates after [`Workspace::new`].

use rayon::prelude::*;

/// Entries per reduction block; also the size below which vector kernels run on one thread.
pub const BLOCK: usize = 4096;

/// Why a solve stopped without converging.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum KrylovError {
    /// The iteration limit was reached.
    #[error("no convergence in {iterations} iterations (relative residual {residual:.3e})")]
    NoConvergence {
        /// Iterations taken.
        iterations: usize,
        /// Relative residual ‖r‖/‖b‖ at the end.
        residual: f64,
    },
    /// A breakdown (a zero or non-finite inner product).
    #[error("breakdown after {iterations} iterations (a zero or non-finite inner product)")]
    Breakdown {
        /// Iterations taken.
        iterations: usize,
    },
}

/// Result of a converged solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solved {
    /// Iterations taken.
    pub iterations: usize,
    /// Operator applications.
    pub applications: usize,
    /// Relative residual ‖b − A x‖/‖b‖ of the recurrence.
    pub residual: f64,
}

/// Stopping rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Relative residual ‖r‖₂/‖b‖₂ to reach.
    pub relative: f64,
    /// Iteration limit.
    pub max_iterations: usize,
}

/// `Σ a_k b_k`, deterministic for any number of threads.
pub fn dot(a: &[f64], b: &[f64], partials: &mut [f64]) -> f64 {
    let serial = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    if a.len() <= BLOCK {
        return serial(a, b);
    }
    let nb = a.len().div_ceil(BLOCK);
    partials[..nb]
        .par_iter_mut()
        .zip(a.par_chunks(BLOCK).zip(b.par_chunks(BLOCK)))
        .for_each(|(p, (x, y))| *p = serial(x, y));
    partials[..nb].iter().sum()
}

/// `f(k, &mut y[k])` for every entry, in parallel blocks above [`BLOCK`] entries and on one
/// thread below (elementwise, so the same bits for any number of threads).
pub fn map1(y: &mut [f64], f: impl Fn(usize, &mut f64) + Sync) {
    if y.len() <= BLOCK {
        y.iter_mut().enumerate().for_each(|(k, v)| f(k, v));
    } else {
        y.par_chunks_mut(BLOCK).enumerate().for_each(|(c, ch)| {
            let o = c * BLOCK;
            ch.iter_mut().enumerate().for_each(|(k, v)| f(o + k, v));
        });
    }
}

/// Work vectors of a solve of size `n`.
#[derive(Debug, Clone)]
pub struct Workspace {
    v: [Vec<f64>; 6],
    partials: Vec<f64>,
}

impl Workspace {
    /// Vectors for a system of `n` unknowns.
    pub fn new(n: usize) -> Self {
        Self {
            v: std::array::from_fn(|_| vec![0.0; n]),
            partials: vec![0.0; n.div_ceil(BLOCK).max(1)],
        }
    }
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        8 * (self.v.iter().map(Vec::len).sum::<usize>() + self.partials.len())
    }
}

/// Zero `x` and return ‖b‖₂, or `None` for `b = 0` (then `x = 0` is the solution).
fn start(b: &[f64], x: &mut [f64], part: &mut [f64]) -> Option<f64> {
    x.fill(0.0);
    let bb = dot(b, b, part).sqrt();
    (bb != 0.0).then_some(bb)
}

/// Solve `A x = b` for symmetric positive definite `A` by conjugate gradients preconditioned
/// with the symmetric positive definite `P⁻¹` (`precond(r, z)`: `z = P⁻¹ r`), from `x = 0`.
pub fn pcg(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    mut precond: impl FnMut(&[f64], &mut [f64]),
    b: &[f64],
    x: &mut [f64],
    tol: Tolerance,
    ws: &mut Workspace,
) -> Result<Solved, KrylovError> {
    let [r, z, p, q, ..] = &mut ws.v;
    let part = &mut ws.partials;
    let Some(bb) = start(b, x, part) else {
        return Ok(Solved {
            iterations: 0,
            applications: 0,
            residual: 0.0,
        });
    };
    r.copy_from_slice(b);
    precond(r, z);
    p.copy_from_slice(z);
    let mut rz = dot(r, z, part);
    let mut it = 0;
    loop {
        apply(p, q);
        let pq = dot(p, q, part);
        if !(pq.is_finite() && pq > 0.0) {
            return Err(KrylovError::Breakdown { iterations: it });
        }
        let alpha = rz / pq;
        map1(x, |k, v| *v += alpha * p[k]);
        map1(r, |k, v| *v -= alpha * q[k]);
        it += 1;
        let res = dot(r, r, part).sqrt() / bb;
        if res <= tol.relative {
            return Ok(Solved {
                iterations: it,
                applications: it,
                residual: res,
            });
        }
        if it >= tol.max_iterations || !res.is_finite() {
            return Err(KrylovError::NoConvergence {
                iterations: it,
                residual: res,
            });
        }
        precond(r, z);
        let rz_new = dot(r, z, part);
        let beta = rz_new / rz;
        rz = rz_new;
        map1(p, |k, v| *v = z[k] + beta * *v);
    }
}

/// Solve `A x = b` by BiCGSTAB (van der Vorst 1992) preconditioned on the right with `P⁻¹`
/// (`precond(r, z)`: `z = P⁻¹ r`), from `x = 0`. Two operator applications per iteration.
pub fn bicgstab(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    mut precond: impl FnMut(&[f64], &mut [f64]),
    b: &[f64],
    x: &mut [f64],
    tol: Tolerance,
    ws: &mut Workspace,
) -> Result<Solved, KrylovError> {
    let [r, rhat, p, v, y, t] = &mut ws.v;
    let part = &mut ws.partials;
    let Some(bb) = start(b, x, part) else {
        return Ok(Solved {
            iterations: 0,
            applications: 0,
            residual: 0.0,
        });
    };
    r.copy_from_slice(b);
    rhat.copy_from_slice(b);
    p.fill(0.0);
    v.fill(0.0);
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut it = 0;
    let bad = |x: f64| !x.is_finite() || x == 0.0;
    loop {
        let rho_new = dot(rhat, r, part);
        if bad(rho_new) || bad(omega) {
            return Err(KrylovError::Breakdown { iterations: it });
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        map1(p, |k, pk| *pk = r[k] + beta * (*pk - omega * v[k]));
        precond(p, y);
        apply(y, v);
        let rv = dot(rhat, v, part);
        if bad(rv) {
            return Err(KrylovError::Breakdown { iterations: it });
        }
        alpha = rho / rv;
        // x += α y, s = r − α v (in r).
        map1(x, |k, xk| *xk += alpha * y[k]);
        map1(r, |k, rk| *rk -= alpha * v[k]);
        it += 1;
        let res = dot(r, r, part).sqrt() / bb;
        if res <= tol.relative {
            return Ok(Solved {
                iterations: it,
                applications: 2 * it - 1,
                residual: res,
            });
        }
        // z = P⁻¹ s (in y), t = A z.
        precond(r, y);
        apply(y, t);
        let tt = dot(t, t, part);
        if bad(tt) {
            return Err(KrylovError::Breakdown { iterations: it });
        }
        omega = dot(t, r, part) / tt;
        map1(x, |k, xk| *xk += omega * y[k]);
        map1(r, |k, rk| *rk -= omega * t[k]);
        let res = dot(r, r, part).sqrt() / bb;
        if res <= tol.relative {
            return Ok(Solved {
                iterations: it,
                applications: 2 * it,
                residual: res,
            });
        }
        if it >= tol.max_iterations || !res.is_finite() {
            return Err(KrylovError::NoConvergence {
                iterations: it,
                residual: res,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1D Laplacian plus a shift, periodic (so that the skewed, convection-like operator is
    /// normal and its Krylov behaviour is that of its eigenvalues), with an optional skew.
    fn op(n: usize, shift: f64, skew: f64) -> impl Fn(&[f64], &mut [f64]) {
        move |x: &[f64], y: &mut [f64]| {
            for k in 0..n {
                let l = x[(k + n - 1) % n];
                let r = x[(k + 1) % n];
                y[k] = (2.0 + shift) * x[k] - (1.0 + skew) * l - (1.0 - skew) * r;
            }
        }
    }

    fn residual(a: &impl Fn(&[f64], &mut [f64]), x: &[f64], b: &[f64]) -> f64 {
        let mut y = vec![0.0; x.len()];
        a(x, &mut y);
        let r: f64 = y.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum();
        r.sqrt() / b.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    #[test]
    fn cg_and_bicgstab_solve_to_the_tolerance_and_are_thread_count_invariant() {
        // Large enough for the blocked (parallel) reductions.
        let n = 3 * BLOCK + 17;
        let b: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin() + 0.1).collect();
        let tol = Tolerance {
            relative: 1e-10,
            max_iterations: 5000,
        };
        let jacobi = |s: f64| {
            move |r: &[f64], z: &mut [f64]| z.iter_mut().zip(r).for_each(|(z, r)| *z = r / s)
        };
        let spd = op(n, 0.01, 0.0);
        let shift_of = |skew: f64| if skew == 0.0 { 0.01 } else { 0.5 };
        let run = |threads: usize, skew: f64| -> (Vec<f64>, Solved) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut ws = Workspace::new(n);
                let mut x = vec![0.0; n];
                let s = if skew == 0.0 {
                    pcg(&spd, jacobi(2.01), &b, &mut x, tol, &mut ws).unwrap()
                } else {
                    let a = op(n, shift_of(skew), skew);
                    bicgstab(&a, jacobi(2.0 + shift_of(skew)), &b, &mut x, tol, &mut ws).unwrap()
                };
                (x, s)
            })
        };
        for skew in [0.0, 0.3] {
            let (x1, s1) = run(1, skew);
            let (x2, s2) = run(2, skew);
            assert_eq!(x1, x2, "skew {skew}: bits differ between 1 and 2 threads");
            assert_eq!(s1, s2);
            let a = op(n, shift_of(skew), skew);
            let res = residual(&a, &x1, &b);
            assert!(res < 2e-10, "skew {skew}: true residual {res:e} ({s1:?})");
            assert!(s1.iterations > 5);
        }
    }

    #[test]
    fn an_exact_preconditioner_converges_in_one_iteration_and_limits_are_reported() {
        // A diagonal system with the exact inverse as the preconditioner.
        let n = 100;
        let d: Vec<f64> = (0..n).map(|k| 1.0 + k as f64).collect();
        let b = vec![1.0; n];
        let a = |x: &[f64], y: &mut [f64]| {
            y.iter_mut()
                .zip(x.iter().zip(&d))
                .for_each(|(y, (x, d))| *y = d * x)
        };
        let inv = |r: &[f64], z: &mut [f64]| {
            z.iter_mut()
                .zip(r.iter().zip(&d))
                .for_each(|(z, (r, d))| *z = r / d)
        };
        let mut ws = Workspace::new(n);
        let mut x = vec![0.0; n];
        let tol = Tolerance {
            relative: 1e-12,
            max_iterations: 10,
        };
        let s = pcg(a, inv, &b, &mut x, tol, &mut ws).unwrap();
        assert_eq!(s.iterations, 1);
        assert!((x[9] - 0.1).abs() < 1e-15);
        let s = bicgstab(a, inv, &b, &mut x, tol, &mut ws).unwrap();
        assert_eq!(s.iterations, 1);
        // Unpreconditioned with a cap of 3 iterations: reported, not silent.
        let id = |r: &[f64], z: &mut [f64]| z.copy_from_slice(r);
        let tol = Tolerance {
            relative: 1e-12,
            max_iterations: 3,
        };
        assert!(matches!(
            pcg(a, id, &b, &mut x, tol, &mut ws),
            Err(KrylovError::NoConvergence { iterations: 3, .. })
        ));
        // An indefinite operator breaks CG down instead of returning garbage.
        let neg = |x: &[f64], y: &mut [f64]| y.iter_mut().zip(x).for_each(|(y, x)| *y = -x);
        assert!(matches!(
            pcg(neg, id, &b, &mut x, tol, &mut ws),
            Err(KrylovError::Breakdown { .. })
        ));
    }
}
