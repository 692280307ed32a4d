//! Well-posedness of the contracting membrane: a banded contraction of a tube refined in
//! space converges with the force–length relation and has no equilibrium without it. (The
//! eigen-analysis of the stomach is `examples/contraction_spectrum.rs`.)

use crate::mechanics::stiffness::settle;
use crate::mechanics::ForceLength;

/// A closed tube (R = 1 cm, 12 cm, sliding ends, 0.1 kPa) with the force–length relation
/// `fl` and the wall thickness `thickness` (cm), inflated, then contracted by a
/// non-axisymmetric circular band `T^a_c = A e^{−((z − 6)/1.5)²} (1 + ½ cos θ)` (mN/cm) to
/// static equilibrium on an `n1 × n2` grid: `[volume (cm³), mean λ_c of the mid ring, min λ_c
/// of the mid ring]`, or `None` when the band has no equilibrium (it collapses).
fn banded_tube(
    n1: usize,
    n2: usize,
    fl: ForceLength,
    thickness: f64,
    amp: f64,
) -> Option<[f64; 3]> {
    let o = [
        format!("grid.around={n1}"),
        format!("grid.along={n2}"),
        format!("material.wall_thickness_cm={thickness}"),
        "boundary.start=\"slide\"".to_string(),
        "boundary.end=\"slide\"".to_string(),
    ];
    let o: Vec<&str> = o.iter().map(String::as_str).collect();
    let scn = crate::verify::fixtures::scenario(crate::verify::fixtures::TUBE, &o).unwrap();
    let mut s = crate::verify::fixtures::relax(&scn).unwrap();
    s.set_force_length(fl);
    let g = s.membrane().grid;
    let x0 = crate::run::setup(&scn).unwrap().1.x;
    let ta: Vec<[f64; 2]> = x0
        .iter()
        .map(|p| {
            let band = (-((p[2] - 6.0) / 1.5).powi(2)).exp();
            let theta = p[1].atan2(p[0]);
            [amp * band * (1.0 + 0.5 * theta.cos()), 0.0]
        })
        .collect();
    settle(&mut s, &ta, 1e-9, 400_000)?;
    let nf = s.node_fields();
    let mid = g.n2 / 2;
    let ring = (0..g.n1).map(|i| nf.lambda_c[g.idx(i, mid)]);
    let mean = ring.clone().sum::<f64>() / g.n1 as f64;
    let min = ring.fold(f64::INFINITY, f64::min);
    Some([s.info().volume, mean, min])
}

/// The refinement guard of the contracting wall, with the mechanics of the default scenario
/// (its force–length relation and wall thickness): a banded contraction well above the hoop
/// tension (A = 6 mN/cm; p R ≈ 11 mN/cm at the inflated radius), refined 16 × 16 → 24 × 24 → 36 × 36,
/// converges at an observed order above 1.5 with a GCI below 2 % (volume and mid-ring
/// stretch). The paper's pure membrane with a length-independent force has no equilibrium
/// under the same band.
#[test]
fn a_contracting_tube_converges_under_refinement_with_the_default_mechanics() {
    use crate::converge::gci::{estimate, Behaviour};
    const AMP: f64 = 6.0;
    let default = crate::scenario::Scenario::builtin("electromechanical", &[]).unwrap();
    let (fl, h) = (
        default.active.force_length(),
        default.material.wall_thickness_cm,
    );
    assert!(
        fl.is_on() && h > 0.0,
        "the default mechanics must be the well-posed one"
    );
    let levels = [16, 24, 36];
    let hs: Vec<f64> = levels.iter().rev().map(|&n| 1.0 / n as f64).collect();
    let sol: Vec<[f64; 3]> = levels
        .iter()
        .rev()
        .map(|&n| banded_tube(n, n, fl, h, AMP).expect("an equilibrium with the default mechanics"))
        .collect();
    for (k, name) in ["volume", "mid-ring mean λ_c", "mid-ring min λ_c"]
        .iter()
        .enumerate()
    {
        let phi: Vec<f64> = sol.iter().map(|v| v[k]).collect();
        let e = estimate(&hs, &phi, 2.0).unwrap();
        println!("{name}: fine → coarse {phi:?}: {e:?}");
        if k < 2 {
            assert!(
                matches!(e.behaviour, Behaviour::Monotone | Behaviour::Oscillatory),
                "{name}: {e:?}"
            );
            assert!(e.order.unwrap() > 1.5, "{name}: {e:?}");
            assert!(e.gci.unwrap() < 0.02, "{name}: {e:?}");
        }
    }
    let paper = banded_tube(36, 36, ForceLength::OFF, 0.0, AMP);
    println!("the paper's pure membrane: {paper:?}");
    assert!(
        paper.is_none(),
        "the paper's membrane must not hold the band: {paper:?}"
    );
}
