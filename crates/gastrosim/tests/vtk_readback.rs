//! The VTK files read back with the real VTK library (Python `vtk` package) equal the
//! in-memory state. CI installs `vtk` and sets GASTROSIM_REQUIRE_VTK=1, which turns a missing
//! package into a failure; elsewhere the test says it was skipped.

mod common;
use gastrosim::run::{run, Silent};
use std::process::Command;

fn read_vtk(path: &std::path::Path) -> Option<serde_json::Value> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/python/read_vtk.py"
    );
    let o = Command::new("python3")
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 runs");
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        if std::env::var("GASTROSIM_REQUIRE_VTK").as_deref() == Ok("1") || !err.contains("vtk") {
            panic!("read_vtk.py failed: {err}");
        }
        eprintln!("SKIPPED: python vtk package not installed ({err}); run `pip install vtk numpy`");
        return None;
    }
    Some(serde_json::from_slice(&o.stdout).expect("json"))
}

#[test]
#[ignore = "slow in debug (43 s): release-mode target"]
fn vtk_frames_read_back_equal_the_state() {
    let scn = common::cylinder(&[
        "grid.around=12",
        "grid.along=21",
        "geometry.radius_cm=1",
        "geometry.length_cm=12",
        "output.vtk=true",
        "output.every_s=0.05",
        "time.tolerance=1e-6",
    ]);
    let dir = tempfile::tempdir().unwrap();
    let out = run(&scn, dir.path(), &mut Silent).expect("run");
    let Some(pvd) = read_vtk(&dir.path().join("fields.pvd")) else {
        return;
    };
    let frames = pvd["frames"].as_array().unwrap();
    assert!(frames.len() >= 3);
    let times: Vec<f64> = frames.iter().map(|f| f["time"].as_f64().unwrap()).collect();
    assert!(
        times.windows(2).all(|w| w[1] > w[0]),
        "times increase: {times:?}"
    );
    assert!((times.last().unwrap() - out.summary.t_end).abs() < 1e-12);
    let last = dir
        .path()
        .join(frames.last().unwrap()["file"].as_str().unwrap());
    let v = read_vtk(&last).unwrap();
    assert_eq!(
        v["time"].as_f64(),
        Some(out.summary.t_end),
        "TimeValue field data"
    );
    let g = out.surface.grid;
    assert_eq!(v["dims"], serde_json::json!([g.n1 + 1, g.n2, 1]));
    let pts = v["points"].as_array().unwrap();
    for j in 0..g.n2 {
        for i in 0..=g.n1 {
            let k = g.idx(i % g.n1, j);
            let p = &pts[i + (g.n1 + 1) * j];
            for d in 0..3 {
                assert_eq!(p[d].as_f64().unwrap(), out.x[k][d], "point ({i},{j})");
            }
        }
    }
    for f in &out.fields {
        if f.name == "displacement" {
            continue; // a vector in the VTK file
        }
        let arr = v["arrays"][f.name]
            .as_array()
            .unwrap_or_else(|| panic!("array {} missing", f.name));
        for j in 0..g.n2 {
            for i in 0..=g.n1 {
                let got = arr[i + (g.n1 + 1) * j].as_f64().unwrap();
                assert_eq!(got, f.values[g.idx(i % g.n1, j)], "{} at ({i},{j})", f.name);
            }
        }
    }
    let region = v["arrays"]["region"].as_array().unwrap();
    assert_eq!(
        region[(g.n1 + 1) * (g.n2 / 2)].as_i64().unwrap() as u16,
        out.surface.region[g.idx(0, g.n2 / 2)]
    );
}
