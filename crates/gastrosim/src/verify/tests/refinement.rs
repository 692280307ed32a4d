//! The electrical grid of its own (`grid.electro_refinement`): a coupled run whose electrical
//! layers live on the mechanics grid refined by 2.

use crate::model::{Electromechanics, Model};
use crate::verify::fixtures::{max_dx, run_coupled, small_coupled};

/// The default scenario's electrical setting (the 8×-slowed cell, its conductivities, one
/// 40 ms pulse) on the small tube, for 1 s: a wave that spreads over a third of the tube.
const TISSUE_SETTING: &[&str] = &[
    "electro.smooth_muscle.time_scale=8",
    "electro.smooth_muscle.k_ca_in=2.1e-5",
    "electro.dt_ms=0.4",
    "electro.propagation_scheme=crank-nicolson",
    "electro.splitting=strang",
    "electro.circular.sigma_i_along_mS=0.24",
    "electro.circular.sigma_i_across_mS=0.24",
    "electro.circular.sigma_o_along_mS=0.24",
    "electro.circular.sigma_o_across_mS=0.24",
    "electro.longitudinal.sigma_i_along_mS=0.24",
    "electro.longitudinal.sigma_i_across_mS=0.024",
    "electro.longitudinal.sigma_o_along_mS=0.24",
    "electro.longitudinal.sigma_o_across_mS=0.06",
    "electro.longitudinal.nonlocal=true",
    "pacemaker.0.amplitude_uA_per_cm2=3.75",
    "pacemaker.1.amplitude_uA_per_cm2=3.75",
    "pacemaker.0.duration_ms=40",
    "pacemaker.1.duration_ms=40",
    "pacemaker.0.count=1",
    "pacemaker.1.count=1",
    "pacemaker.0.radius_cm=1.2",
    "pacemaker.1.radius_cm=1.2",
    "time.t_end_s=1.0",
];

fn run(extra: &[&str]) -> Electromechanics {
    run_coupled(&small_coupled(extra).unwrap()).unwrap()
}

/// The first activation time (ms) of layer `l` at every mechanics node.
fn activation(em: &Electromechanics, l: usize) -> Vec<f64> {
    let f = em
        .fields()
        .into_iter()
        .find(|f| f.name == ["act_c", "act_l"][l])
        .unwrap();
    f.values.iter().map(|s| s * 1e3).collect()
}

#[test]
fn a_uniform_contraction_is_the_same_on_a_refined_electrical_grid() {
    // Every node stimulated at once: the calcium is uniform, so T^a is, and the restriction
    // of a constant is that constant; the mechanics must not see the electrical grid.
    let all = [
        "pacemaker.0.radius_cm=100",
        "pacemaker.1.radius_cm=100",
        "time.t_end_s=0.15",
    ];
    let one = run(&all);
    let two = run(&[&all[..], &["grid.electro_refinement=2"]].concat());
    assert_eq!(two.tissue().layers()[0].phi().len(), 32 * 61);
    let scale = one
        .positions()
        .iter()
        .zip(one.reference())
        .map(|(x, r)| crate::vec3::norm(crate::vec3::sub(*x, *r)))
        .fold(0.0, f64::max);
    let d = max_dx(one.positions(), two.positions());
    let ta = (one.max_active()[0] - two.max_active()[0]).abs();
    println!(
        "max displacement {scale:.4e} cm, difference {d:.3e} cm; max T^a_c {:?} vs {:?}",
        one.max_active(),
        two.max_active()
    );
    assert!(
        one.max_active()[0] > 1.0,
        "no contraction: {:?}",
        one.max_active()
    );
    assert!(d < 1e-9 * scale, "{d:e} vs {scale:e}");
    assert!(ta < 1e-9 * one.max_active()[0]);
}

#[test]
#[ignore = "slow in debug (20–36 s): release-mode target"]
fn a_refined_electrical_grid_carries_the_wave_of_the_finer_grid() {
    // The wave's activation times at the mechanics nodes: with the electrical grid refined by
    // 2, a 16 × 31 run must be much closer to the 32 × 61 run than the plain 16 × 31 run is
    // (what is left is the mechanics grid's share, through the stretch feedback).
    let wave = TISSUE_SETTING;
    let coarse = run(wave);
    let refined = run(&[wave, &["grid.electro_refinement=2"]].concat());
    let fine = run(&[wave, &["grid.around=32", "grid.along=61"]].concat());
    let fg = fine.stepper().membrane().grid;
    let cg = coarse.stepper().membrane().grid;
    for l in 0..2 {
        let (a, b, c) = (
            activation(&coarse, l),
            activation(&refined, l),
            activation(&fine, l),
        );
        let on_fine = |k: usize| {
            let (i, j) = cg.ij(k);
            c[fg.idx(2 * i, 2 * j)]
        };
        let diff = |v: &[f64]| {
            (0..v.len())
                .filter(|&k| v[k].is_finite() && on_fine(k).is_finite())
                .map(|k| (v[k] - on_fine(k)).abs())
                .fold(0.0, f64::max)
        };
        let activated = |v: &[f64]| v.iter().filter(|t| t.is_finite()).count();
        let n_fine = (0..cg.nodes()).filter(|&k| on_fine(k).is_finite()).count();
        let (e_coarse, e_refined) = (diff(&a), diff(&b));
        println!(
            "layer {l}: activated plain {} / refined {} / 32 × 61 {n_fine} of {} nodes; max |Δ act| vs 32 × 61: plain {e_coarse:.3} ms, refined {e_refined:.3} ms",
            activated(&a),
            activated(&b),
            cg.nodes()
        );
        assert!(activated(&b) > cg.nodes() / 4, "layer {l}: no wave");
        assert!(
            activated(&b).abs_diff(n_fine) <= activated(&a).abs_diff(n_fine),
            "layer {l}: the refined run's activated nodes are not nearer the fine run's"
        );
        assert!(
            e_refined < 0.3 * e_coarse,
            "layer {l}: refined {e_refined} ms vs plain {e_coarse} ms"
        );
    }
}
