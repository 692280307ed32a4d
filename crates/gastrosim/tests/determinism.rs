//! Serial equals parallel: the same run with 1 and 2 rayon threads is bitwise identical.

mod common;
use gastrosim::run::setup;
use gastrosim::scenario::Scenario;

fn steps(scn: &Scenario, n: usize, threads: usize) -> (Vec<[f64; 3]>, Vec<[f64; 3]>, f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let (_, _, mut sim) = setup(scn).unwrap();
        for _ in 0..n {
            sim.step().unwrap();
        }
        sim.update_residual();
        (sim.x.clone(), sim.v.clone(), sim.residual)
    })
}

#[test]
fn one_and_two_threads_give_identical_results() {
    let relax = Scenario::builtin(
        "inflation",
        &["grid.around=24".into(), "grid.along=22".into()],
    )
    .unwrap();
    let dynamic = common::cylinder(&["time.mode=dynamic", "grid.around=16", "grid.along=30"]);
    for (scn, n) in [(relax, 400), (dynamic, 50)] {
        let a = steps(&scn, n, 1);
        let b = steps(&scn, n, 2);
        assert!(
            a.0 == b.0 && a.1 == b.1 && a.2.to_bits() == b.2.to_bits(),
            "{}: results differ between 1 and 2 threads",
            scn.name
        );
        // The run actually moved.
        let (_, surf, _) = setup(&scn).unwrap();
        assert!(a.0.iter().zip(&surf.x).any(|(p, q)| p != q));
    }
}
