//! An imported mesh inflates as the built-in surface it tessellates: a cylinder and a surface
//! of revolution, each written as a jittered triangulation to a PLY file, read by the
//! scenario (`geometry.kind = "mesh"`), relaxed to equilibrium under pressure, and compared
//! node by node with the built-in surface on the same grid. The difference must fall at
//! second order in the mesh size (linear triangles on a curved surface).
//!
//! The shear constant is 10 mN/cm here, not the shipped 0.5: with 0.5 (and up to about 5)
//! the axisymmetric inflated tube is unstable to torsion. A perturbation of the reference
//! of 1e-6 cm lets the relaxation find a twisted equilibrium (24.6° at the middle ring,
//! λ_l 1.087 against 1.038), so every jittered mesh lands on it while the exact grid, by
//! symmetry, stays on the axisymmetric state: a comparison of the two would measure the
//! bifurcation, not the import. The surface of revolution, with its neck, needs 40 mN/cm
//! at 0.05 kPa for the same reason.

use gastrosim::geometry::mesh::{tessellate, Tessellation};
use gastrosim::geometry::{Cylinder, Revolution, SurfaceMap};
use gastrosim::run::{relax, setup, Silent};
use gastrosim::scenario::Scenario;

/// Inflated stretches and forces at every node: (λ_c, λ_l, T_c, T_l).
fn inflate(scn: &Scenario) -> [Vec<f64>; 4] {
    let (_, surf, stepper) = setup(scn).unwrap();
    let model = relax(stepper, surf.x.clone(), 1e-7, 200_000, &mut Silent, "test").unwrap();
    assert!(model.stepper().residual() <= 1e-7, "not relaxed");
    let f = model.stepper().node_fields();
    [f.lambda_c, f.lambda_l, f.t_nom_c, f.t_nom_l]
}

/// Largest difference of each field, relative to its largest value (rings 2..n2−2: the
/// clamped rings themselves hold no membrane force to compare).
fn difference(a: &[Vec<f64>; 4], b: &[Vec<f64>; 4], n1: usize) -> [f64; 4] {
    let mut out = [0.0; 4];
    for f in 0..4 {
        let n = a[f].len();
        let scale = a[f].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        out[f] = (2 * n1..n - 2 * n1)
            .map(|k| (a[f][k] - b[f][k]).abs() / scale)
            .fold(0.0, f64::max);
    }
    out
}

fn compare<M: SurfaceMap>(base: &str, sets: &[&str], map: &M, origin: &str) -> Vec<[f64; 4]> {
    let dir = tempfile::tempdir().unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let exact = inflate(&Scenario::from_toml(base, None, &sets).unwrap());
    let n1: usize = 16;
    let mut diffs = Vec::new();
    for (k, (around, along)) in [(24, 25), (48, 49), (96, 97)].into_iter().enumerate() {
        let mesh = tessellate(
            map,
            Tessellation {
                around,
                along,
                jitter: 0.3,
                seed: 40 + k as u64,
            },
        );
        let path = dir.path().join(format!("mesh-{k}.ply"));
        gastrosim::meshfile::write_ply(&mut std::fs::File::create(&path).unwrap(), &mesh, 10.0)
            .unwrap();
        let mut with = sets.clone();
        with.extend([
            "geometry.kind=\"mesh\"".to_string(),
            format!("geometry.file=\"{}\"", path.display()),
            "geometry.units=\"mm\"".to_string(),
            format!("geometry.angle_origin_cm={origin}"),
            "geometry.anatomy=false".to_string(),
        ]);
        let text = base
            .lines()
            .filter(|l| {
                !l.starts_with("radius_cm")
                    && !l.starts_with("length_cm")
                    && !l.starts_with("profile_cm")
            })
            .collect::<Vec<_>>()
            .join("\n");
        let si = Scenario::from_toml(&text, None, &with).unwrap();
        let imported = inflate(&si);
        diffs.push(difference(&exact, &imported, n1));
    }
    diffs
}

fn show(d: &[[f64; 4]]) -> String {
    d.iter()
        .map(|r| format!("[{}]", r.map(|x| format!("{x:.2e}")).join(", ")))
        .collect::<Vec<_>>()
        .join(" ")
}

fn orders(d: &[[f64; 4]]) -> Vec<[f64; 4]> {
    d.windows(2)
        .map(|w| std::array::from_fn(|f| (w[0][f] / w[1][f]).log2()))
        .collect()
}

const CYLINDER: &str = r#"
name = "imported-cylinder"
[geometry]
kind = "cylinder"
radius_cm = 2.0
length_cm = 9.0
[grid]
around = 16
along = 13
[material]
law = "miftahof"
c1 = 5.0
c2 = 10.0
c3 = 1.0
c4 = 1.5
c5 = 4.0
c6 = 0.3
c14 = 18.85
c_shear = 10.0
mu_h = 10.0
wrinkling = "tension-field"
rho0_g_per_cm2 = 0.3
k_mN_s_per_cm = 20.0
[pressure]
law = "constant"
p_kPa = 0.1
gamma = 1.41
ramp_s = 0.2
[boundary]
start = "clamped"
end = "clamped"
[time]
mode = "relax"
safety = 0.5
t_end_s = 120.0
max_steps = 2000000
tolerance = 1e-8
"#;

#[test]
fn an_imported_cylinder_inflates_as_the_cylinder() {
    let d = compare(CYLINDER, &[], &Cylinder::new(2.0, 9.0), "[10.0, 0.0, 4.5]");
    let o = orders(&d);
    eprintln!(
        "cylinder: differences (λ_c, λ_l, T_c, T_l) {}, orders {o:.2?}",
        show(&d)
    );
    // λ_c, λ_l, T_c, T_l within 1 % on the finest mesh, falling at about second order.
    assert!(d[2].iter().all(|&e| e < 1e-2), "{d:?}");
    assert!(o.iter().flatten().all(|&x| x > 1.5), "{o:?}");
}

#[test]
fn an_imported_surface_of_revolution_inflates_as_the_surface() {
    let profile: Vec<[f64; 2]> = (0..=200)
        .map(|k| {
            let z = 8.0 * k as f64 / 200.0;
            [z, 1.5 + 0.6 * (0.8 * z).sin()]
        })
        .collect();
    let rev = Revolution::new(profile.iter().map(|p| (p[0], p[1])).collect()).unwrap();
    let text = CYLINDER
        .replace("kind = \"cylinder\"", "kind = \"revolution\"")
        .replace("length_cm = 9.0", &format!("profile_cm = {profile:?}"))
        .replace("radius_cm = 2.0\n", "")
        .replace("along = 13", "along = 17")
        .replace("c_shear = 10.0", "c_shear = 40.0")
        .replace("p_kPa = 0.1", "p_kPa = 0.05");
    let d = compare(&text, &[], &rev, "[10.0, 0.0, 4.0]");
    let o = orders(&d);
    eprintln!(
        "revolution: differences (λ_c, λ_l, T_c, T_l) {}, orders {o:.2?}",
        show(&d)
    );
    assert!(d[2].iter().all(|&e| e < 2e-2), "{d:?}");
    assert!(o.iter().flatten().all(|&x| x > 1.5), "{o:?}");
}
