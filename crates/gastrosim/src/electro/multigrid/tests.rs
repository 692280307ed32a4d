use super::test_ops::{add_edge, apply};
use super::*;
use crate::krylov::{self, Tolerance, Workspace};

/// Rows of `M + τ K` for a symmetric 9-point `K` with edge weights that vary around and along,
/// an anisotropy `aniso` (along : around) and rings that shrink towards both ends as on the
/// stomach (the around weight grows as the ring's circumference falls).
fn model_rows(grid: Grid, tau: f64, aniso: f64) -> Vec<[f64; 9]> {
    let (n1, n2) = (grid.n1, grid.n2);
    let s = |j: usize| {
        let t = j as f64 / (n2 - 1) as f64;
        0.15 + (std::f64::consts::PI * t).sin()
    };
    let vary = |i: usize, j: usize| {
        1.0 + 0.4 * (2.0 * std::f64::consts::PI * i as f64 / n1 as f64 + 0.3 * j as f64).sin()
    };
    let h1 = |j: usize| s(j) / n1 as f64; // around spacing
    let h2 = 1.0 / (n2 - 1) as f64; // along spacing
    let mut rows = vec![[0.0; 9]; n1 * n2];
    let mut add = |p, q, w| add_edge(&mut rows, n1, p, q, w);
    for j in 0..n2 {
        for i in 0..n1 {
            let i1 = (i + 1) % n1;
            let area = h1(j) * h2;
            add((i, j), (i1, j), tau * vary(i, j) * area / (h1(j) * h1(j)));
            if j + 1 < n2 {
                add(
                    (i, j),
                    (i, j + 1),
                    tau * aniso * vary(i, j) * area / (h2 * h2),
                );
                // Skewed cells: a small diagonal coupling.
                add((i, j), (i1, j + 1), 0.05 * tau * area / (h1(j) * h2));
            }
        }
    }
    for (k, r) in rows.iter_mut().enumerate() {
        r[4] += h1(k / n1) * h2;
    }
    rows
}

fn dense_of(grid: Grid, rows: &[[f64; 9]]) -> Vec<Vec<f64>> {
    let n = grid.nodes();
    let mut a = vec![vec![0.0; n]; n];
    for (c, col) in (0..n).map(|c| {
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        let mut y = vec![0.0; n];
        apply(grid, rows, &e, &mut y);
        (c, y)
    }) {
        for r in 0..n {
            a[r][c] = col[r];
        }
    }
    a
}

#[test]
fn the_transfers_keep_constants_and_restriction_is_the_transpose() {
    for (n, periodic) in [
        (8, true),
        (9, true),
        (7, true),
        (9, false),
        (10, false),
        (3, false),
    ] {
        let c = Coarsen1d::new(n, periodic).expect("coarsens");
        for p in &c.parents {
            let s: f64 = p.iter().map(|q| q.1).sum();
            assert_eq!(s, 1.0, "n {n} periodic {periodic}");
        }
        // children == transpose of parents.
        for f in 0..n {
            for &(cc, w) in &c.parents[f] {
                if w == 0.0 {
                    continue;
                }
                assert!(c.children[cc as usize].contains(&(f as u32, w)));
            }
        }
        let nch: usize = c
            .children
            .iter()
            .map(|ch| ch.iter().filter(|q| q.1 != 0.0).count())
            .sum();
        let npar: usize = c
            .parents
            .iter()
            .map(|p| p.iter().filter(|q| q.1 != 0.0).count())
            .sum();
        assert_eq!(nch, npar);
    }
    assert!(Coarsen1d::new(4, true).is_none() || Coarsen1d::new(4, true).unwrap().coarse >= 3);
    assert!(Coarsen1d::new(2, false).is_none());
}

#[test]
fn the_coarse_operator_is_the_galerkin_product() {
    for (n1, n2) in [(8, 9), (7, 10), (12, 8)] {
        let grid = Grid::new(n1, n2);
        let rows = model_rows(grid, 0.3, 3.0);
        let mut fine = Level::new(n1, n2);
        fine.rows.copy_from_slice(&rows);
        fine.around = Coarsen1d::new(n1, true);
        fine.along = Coarsen1d::new(n2, false);
        let (c1, c2) = (
            fine.around.as_ref().unwrap().coarse,
            fine.along.as_ref().unwrap().coarse,
        );
        let mut coarse = Level::new(c1, c2);
        galerkin(&fine, &mut coarse);
        // Dense P (fine × coarse) and Pᵀ A P.
        let (nf, nc) = (n1 * n2, c1 * c2);
        let mut p = vec![vec![0.0; nc]; nf];
        let (a1, a2) = (fine.around.as_ref().unwrap(), fine.along.as_ref().unwrap());
        for j in 0..n2 {
            for i in 0..n1 {
                for &(jc, wj) in &a2.parents[j] {
                    for &(ic, wi) in &a1.parents[i] {
                        if wi * wj != 0.0 {
                            p[i + n1 * j][ic as usize + c1 * jc as usize] += wi * wj;
                        }
                    }
                }
            }
        }
        let a = dense_of(grid, &rows);
        let ac = dense_of(Grid::new(c1, c2), &coarse.rows);
        let mut err: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for r in 0..nc {
            for c in 0..nc {
                let mut s = 0.0;
                for f in 0..nf {
                    if p[f][r] == 0.0 {
                        continue;
                    }
                    for g in 0..nf {
                        s += p[f][r] * a[f][g] * p[g][c];
                    }
                }
                err = err.max((s - ac[r][c]).abs());
                scale = scale.max(s.abs());
            }
        }
        assert!(err <= 1e-13 * scale, "{n1}×{n2}: {err:e} of {scale:e}");
    }
}

#[test]
fn one_level_is_an_exact_solve_and_the_cycle_is_symmetric() {
    // 8 × 8 = 64 nodes: the coarsest level is the operator itself.
    let grid = Grid::new(8, 8);
    let rows = model_rows(grid, 1.0, 10.0);
    let mut mg = Multigrid::new(grid);
    assert_eq!(mg.levels(), 1);
    mg.factor(|k| rows[k]);
    let x: Vec<f64> = (0..64).map(|k| (k as f64 * 0.37).sin()).collect();
    let mut b = vec![0.0; 64];
    apply(grid, &rows, &x, &mut b);
    let mut z = vec![0.0; 64];
    mg.solve(&b, &mut z);
    let err = x
        .iter()
        .zip(&z)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "{err:e}");

    for (n1, n2) in [(32, 33), (31, 40), (24, 17)] {
        let grid = Grid::new(n1, n2);
        let rows = model_rows(grid, 1.0, 10.0);
        let mut mg = Multigrid::new(grid);
        assert!(mg.levels() > 2, "{:?}", mg.level_sizes());
        mg.factor(|k| rows[k]);
        let n = grid.nodes();
        let r1: Vec<f64> = (0..n).map(|k| (k as f64 * 0.61).sin()).collect();
        let r2: Vec<f64> = (0..n).map(|k| (k as f64 * 0.23).cos()).collect();
        let (mut z1, mut z2) = (vec![0.0; n], vec![0.0; n]);
        mg.solve(&r1, &mut z1);
        mg.solve(&r2, &mut z2);
        let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
        let (a, b) = (d(&z1, &r2), d(&r1, &z2));
        assert!(
            (a - b).abs() <= 1e-12 * a.abs().max(b.abs()),
            "{n1}×{n2}: {a} vs {b}"
        );
        assert!(d(&z1, &r1) > 0.0);
    }
}

/// Iterations to 1e-8 on the model operator: conjugate gradients with the V(1,1) cycle, or
/// (`cg = false`) BiCGSTAB with the V(0,1) cycle.
fn iterations(n1: usize, n2: usize, tau: f64, aniso: f64, cg: bool) -> usize {
    let grid = Grid::new(n1, n2);
    let rows = model_rows(grid, tau, aniso);
    let mut mg = Multigrid::new(grid);
    mg.factor(|k| rows[k]);
    mg.set_symmetric(cg);
    let n = grid.nodes();
    let b: Vec<f64> = (0..n)
        .map(|k| ((k % n1) as f64 * 0.7).sin() + (k as f64 * 0.013).cos())
        .collect();
    let mut x = vec![0.0; n];
    let mut ws = Workspace::new(n);
    let tol = Tolerance {
        relative: 1e-8,
        max_iterations: 200,
    };
    let a = |x: &[f64], y: &mut [f64]| apply(grid, &rows, x, y);
    let pre = |r: &[f64], z: &mut [f64]| mg.solve(r, z);
    let s = if cg {
        krylov::pcg(a, pre, &b, &mut x, tol, &mut ws)
    } else {
        krylov::bicgstab(a, pre, &b, &mut x, tol, &mut ws)
    };
    s.expect("converges").iterations
}

#[test]
fn conjugate_gradients_take_as_many_iterations_on_every_grid() {
    // τ large: the stiffness dominates the mass on every grid (the hard case).
    for aniso in [1.0, 10.0, 0.1] {
        let its: Vec<usize> = [(32, 33), (64, 65), (128, 129), (256, 255)]
            .iter()
            .map(|&(n1, n2)| iterations(n1, n2, 100.0, aniso, true))
            .collect();
        eprintln!("anisotropy {aniso}: {its:?}");
        assert!(its.iter().all(|&k| k <= 12), "anisotropy {aniso}: {its:?}");
        assert!(its[3] <= its[0] + 3, "anisotropy {aniso}: {its:?}");
    }
}

#[test]
fn bicgstab_with_the_one_sided_cycle_takes_as_many_iterations_on_every_grid() {
    let counts: Vec<usize> = [(32, 33), (64, 65), (128, 129), (256, 255)]
        .iter()
        .map(|&(n1, n2)| iterations(n1, n2, 100.0, 10.0, false))
        .collect();
    eprintln!("BiCGSTAB with V(0,1): {counts:?}");
    assert!(counts.iter().all(|&k| k <= 8), "{counts:?}");
    assert!(counts[3] <= counts[0] + 2, "{counts:?}");
}

#[test]
fn parallel_equals_serial_bitwise() {
    let grid = Grid::new(128, 127);
    let rows = model_rows(grid, 10.0, 10.0);
    let b: Vec<f64> = (0..grid.nodes()).map(|k| (k as f64 * 0.13).cos()).collect();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut mg = Multigrid::new(grid);
            mg.factor(|k| rows[k]);
            let mut z = vec![0.0; grid.nodes()];
            mg.solve(&b, &mut z);
            z
        })
    };
    assert_eq!(run(1), run(2));
}

/// Wall time of one V-cycle, one ring solve and one operator application (a measurement:
/// `cargo test --release -p gastrosim --lib -- --ignored --nocapture v_cycle_wall_time`).
#[test]
#[ignore = "a measurement"]
fn v_cycle_wall_time() {
    use crate::electro::ring_solver::RingSolver;
    for (n1, n2) in [(128, 127), (256, 253), (512, 509)] {
        let grid = Grid::new(n1, n2);
        let rows = model_rows(grid, 100.0, 10.0);
        let n = grid.nodes();
        let b: Vec<f64> = (0..n).map(|k| (k as f64 * 0.13).cos()).collect();
        let mut z = vec![0.0; n];
        let mut mg = Multigrid::new(grid);
        let t = std::time::Instant::now();
        mg.factor(|k| rows[k]);
        let tf = t.elapsed().as_secs_f64();
        let reps = 50;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            mg.solve(&b, &mut z);
        }
        let tv = t.elapsed().as_secs_f64() / reps as f64;
        let mut ring = RingSolver::new(grid);
        ring.factor(|k| rows[k]);
        let t = std::time::Instant::now();
        for _ in 0..reps {
            ring.solve(&b, &mut z);
        }
        let tr = t.elapsed().as_secs_f64() / reps as f64;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            apply(grid, &rows, &b, &mut z);
        }
        let ta = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{n1}×{n2}: factor {:.2} ms, V-cycle {:.3} ms ({:.0} ns/node), ring {:.3} ms, apply {:.3} ms",
            1e3 * tf,
            1e3 * tv,
            1e9 * tv / n as f64,
            1e3 * tr,
            1e3 * ta
        );
    }
}
