//! End-to-end tests of the `gastrosim` binary: outputs, listing, checking, and every kind of
//! bad input giving a one-line error with the right exit code.

use std::path::Path;
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gastrosim"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The last line of stderr is the error; it must be one line starting with "error:".
fn error_line(o: &Output) -> String {
    let e = stderr(o);
    let last = e.lines().last().unwrap_or("").to_string();
    assert!(last.starts_with("error: "), "stderr: {e}");
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "panic: {e}"
    );
    last
}

/// `args` followed by `--set s` for each of `sets`.
fn with_sets<'a>(args: &[&'a str], sets: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in sets {
        v.extend(["--set", s]);
    }
    v
}

/// `summary.json` of an output folder.
fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `gastrosim run` of `args` exits with code 1, its one-line error mentions every needle, and
/// `summary.json` in `out` says `failed` for a non-finite value.
fn expect_failed_run(args: &[&str], out: &Path, needles: &[&str]) {
    let o = run(args);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let line = error_line(&o);
    for n in needles {
        assert!(line.contains(n), "'{line}' does not mention '{n}'");
    }
    let s = summary(out);
    assert_eq!(s["status"], "failed");
    assert!(s["reason"].as_str().unwrap().contains("non-finite"));
}

/// The command fails with exit code 2 and a one-line error that mentions `needle`.
fn expect_bad_input(args: &[&str], needle: &str) {
    let o = run(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let line = error_line(&o);
    assert!(
        line.contains(needle),
        "{args:?}: '{line}' does not mention '{needle}'"
    );
}

/// `gastrosim run --scenario <scenario> --out <out> <base…> <extra…>` for each case fails
/// with exit code 2 and an error that mentions the case's needle.
fn expect_bad_runs(scenario: &str, out: &Path, base: &[&str], cases: &[(&[&str], &str)]) {
    for (extra, needle) in cases {
        let mut args = vec![
            "run",
            "--scenario",
            scenario,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(base);
        args.extend_from_slice(extra);
        expect_bad_input(&args, needle);
    }
}

const SMALL: &[&str] = &[
    "--set",
    "grid.around=16",
    "--set",
    "grid.along=25",
    "--set",
    "geometry.length_cm=8",
    "--set",
    "time.tolerance=1e-6",
];

#[test]
fn run_cylinder_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("res");
    let mut args = vec![
        "run",
        "--scenario",
        "cylinder",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "output.every_s=0.05",
    ];
    args.extend_from_slice(SMALL);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("status      complete"), "{stdout}");
    for f in [
        "scenario.toml",
        "summary.json",
        "regions.csv",
        "fields.pvd",
        "maps/lambda_c.png",
        "maps/T_c.png",
        "maps/wrinkled.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let s = summary(&out);
    assert_eq!(s["status"], "complete");
    for key in [
        "scenario",
        "t_end_s",
        "steps",
        "wall_s",
        "node_steps_per_s",
        "pressure_kPa",
        "volume_mL",
        "wrinkled_fraction",
        "equilibrium_residual",
        "fields",
        "regions",
    ] {
        assert!(!s[key].is_null(), "summary.json lacks {key}");
    }
    assert!(s["equilibrium_residual"].as_f64().unwrap() < 1e-6);
    assert!((s["pressure_kPa"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    for field in [
        "lambda_c", "lambda_l", "T_c", "T_l", "Tcur_c", "Tcur_l", "wrinkled",
    ] {
        let st = &s["fields"][field];
        assert!(
            st["min"].as_f64().unwrap() <= st["mean"].as_f64().unwrap()
                && st["mean"].as_f64().unwrap() <= st["max"].as_f64().unwrap(),
            "{field}: {st}"
        );
    }
    assert!(s["regions"]["middle"]["lambda_c"]["mean"].as_f64().unwrap() > 1.05);
    let frames = std::fs::read_dir(out.join("fields")).unwrap().count();
    let pvd = std::fs::read_to_string(out.join("fields.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), frames);
    assert!(frames >= 3, "expected several frames, got {frames}");
    let csv = std::fs::read_to_string(out.join("regions.csv")).unwrap();
    assert!(csv.starts_with("region,field,unit,min,mean,max\n"));
    assert_eq!(csv.lines().count(), 1 + 3 * 8);
    // The resolved scenario is itself a valid scenario.
    let c = run(&["check", out.join("scenario.toml").to_str().unwrap()]);
    assert!(c.status.success(), "{}", stderr(&c));
}

#[test]
fn scenarios_and_check() {
    let o = run(&["scenarios"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("inflation") && s.contains("cylinder"), "{s}");
    let o = run(&[
        "check",
        "--scenario",
        "inflation",
        "--set",
        "pressure.p_kPa=0.3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("p_kPa = 0.3") && s.contains("# ok: 64 × 64 grid"),
        "{s}"
    );
    // Every built-in scenario checks, the frozen-surface ones (no mechanics) included, and
    // the check builds what the run would: a pacemaker off the surface is refused.
    for name in [
        "electromechanical",
        "inflation",
        "cylinder",
        "cable-hh1952",
        "waves",
    ] {
        let o = run(&["check", "--scenario", name]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let s = String::from_utf8_lossy(&o.stdout);
        assert!(s.contains("# ok: "), "{name}: {s}");
    }
    let o = run(&["check", "--scenario", "waves"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("layers circular, longitudinal"), "{s}");
    assert!(s.contains("preconditioned by multigrid"), "{s}");
    // The resolution advice: at 64² the longitudinal front does not cross its fibres.
    assert!(
        s.contains("# resolution, on the reference surface:")
            && s.contains("#   warning: longitudinal layer, across its fibres")
            && s.contains("no front travels at that spacing"),
        "{s}"
    );
    let o = run(&["check", "--scenario", "cable-hh1952"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("preconditioned by ring"), "{s}");
    // The default scenario on its refined electrical grid: no resolution warning.
    let o = run(&["check"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("(the run measures it again once inflated)") && !s.contains("warning"),
        "{s}"
    );
    expect_bad_input(
        &[
            "check",
            "--scenario",
            "waves",
            "--set",
            "pacemaker=[{layer='circular', at_deg_cm=[0.0, 999.0], amplitude_uA_per_cm2=30.0, duration_ms=5.0}]",
        ],
        "outside the surface",
    );
}

/// A scenario file of release 0.1 (old key names, in the file and in `--set`, inline tables
/// included) is read under the new names, with one warning per old name; both names of one
/// key are refused.
#[test]
fn old_key_names_are_read_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/cylinder.toml"),
    )
    .unwrap()
    .replace("p_kPa", "p_kpa");
    assert!(
        text.contains("p_kpa ="),
        "the cylinder scenario sets the pressure"
    );
    let file = write(dir.path(), "old.toml", &text);
    let o = run(&["check", &file, "--set", "material.k_mn_s_per_cm=3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("p_kPa = ") && out.contains("k_mN_s_per_cm = 3"),
        "{out}"
    );
    assert!(!out.contains("p_kpa") && !out.contains("k_mn_s"), "{out}");
    let mut err = stderr(&o);
    let o = run(&[
        "check",
        "--scenario",
        "waves",
        "--set",
        "pacemaker=[{layer='circular', at_deg_cm=[0.0, 10.0], radius_cm=3.0, amplitude_ua_per_cm2=30.0, duration_ms=5.0}]",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("amplitude_uA_per_cm2 = 30") && !out.contains("_ua_"),
        "{out}"
    );
    err += &stderr(&o);
    for (old, new) in [
        ("pressure.p_kpa", "pressure.p_kPa"),
        ("material.k_mn_s_per_cm", "material.k_mN_s_per_cm"),
        (
            "pacemaker[0].amplitude_ua_per_cm2",
            "pacemaker[0].amplitude_uA_per_cm2",
        ),
    ] {
        assert!(
            err.contains(&format!("`{old}` is the old name of `{new}`")),
            "{old}: {err}"
        );
    }
    let both = write(
        dir.path(),
        "both.toml",
        &text.replace("p_kpa =", "p_kPa = 0.1\np_kpa ="),
    );
    expect_bad_input(&["check", &both], "p_kpa");
    // The cell's stimulus keys too.
    let o = run(&[
        "cell",
        "--out",
        dir.path().join("cell").to_str().unwrap(),
        "--set",
        "stimulus.amplitude=25",
        "--set",
        "t_end_ms=20",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o)
        .contains("`stimulus.amplitude` is the old name of `stimulus.amplitude_uA_per_cm2`"));
    let toml = std::fs::read_to_string(dir.path().join("cell/cell.toml")).unwrap();
    assert!(toml.contains("amplitude_uA_per_cm2 = 25"), "{toml}");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn bad_input_gets_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let cyl = "name = \"c\"\n[geometry]\nkind = \"cylinder\"\nradius_cm = 1.0\nlength_cm = 5.0\n";
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["run".into(), write(dir.path(), "a.toml", "name = [")], "a.toml"),
        (vec!["run".into(), write(dir.path(), "b.toml", &format!("{cyl}[material]\nbogus = 1\n"))], "unknown field `bogus`"),
        (vec!["run".into(), write(dir.path(), "c.toml", &format!("{cyl}[material]\nc1 = \"five\"\n"))], "c1"),
        (vec!["run".into(), write(dir.path(), "d.toml", &format!("{cyl}[material]\nc2 = -1.0\n"))], "material.c2 = -1"),
        (vec!["run".into(), write(dir.path(), "e.toml", &format!("{cyl}[pressure]\np_kpa = nan\n"))], "pressure.p_kPa = NaN"),
        (vec!["run".into(), write(dir.path(), "f.toml", &format!("{cyl}[grid]\naround = 4\n"))], "grid.around = 4"),
        (vec!["run".into(), write(dir.path(), "g.toml", &format!("{cyl}[time]\ndt_s = 1.0\n"))], "stability limit"),
        (vec!["run".into(), write(dir.path(), "h.toml", "name = \"h\"\n[geometry]\nkind = \"sphere\"\nradius_cm = 1.0\nopening_radius_cm = 2.0\n")], "geometry.opening_radius_cm = 2"),
        (vec!["run".into(), write(dir.path(), "i.toml", "name = \"i\"\n[geometry]\nkind = \"torus\"\n")], "torus"),
        (vec!["run".into(), dir.path().join("missing.toml").to_str().unwrap().into()], "cannot read scenario file"),
        (vec!["run".into(), "--scenario".into(), "nope".into()], "no built-in scenario named 'nope'"),
        (vec!["run".into(), "--scenario".into(), "cylinder".into(), "--set".into(), "pressure".into()], "expected key.path=value"),
        (vec!["run".into(), "--scenario".into(), "cylinder".into(), "--set".into(), "time.safety=2".into()], "time.safety = 2"),
        (vec!["check".into(), write(dir.path(), "j.toml", &format!("{cyl}[geometry.extra]\n"))], "geometry"),
    ];
    let out = dir.path().join("o");
    for (args, needle) in cases {
        let mut args: Vec<&str> = args.iter().map(String::as_str).collect();
        if args[0] == "run" {
            args.extend(["--out", out.to_str().unwrap()]);
        }
        expect_bad_input(&args, needle);
    }
    // An output folder that cannot be created (a path under a regular file).
    let file = write(dir.path(), "plain", "x");
    let o = run(&[
        "run",
        "--scenario",
        "cylinder",
        "--out",
        &format!("{file}/sub"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(error_line(&o).contains("cannot write"));
}

#[test]
fn a_run_that_goes_non_finite_fails_with_exit_1_and_says_where() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("blow");
    // A fixed step just under the limit measured at the reference state; the sudden 0.5 kPa
    // stiffens the membrane beyond it.
    let o = out.to_str().unwrap();
    let base = ["run", "--scenario", "cylinder", "--out", o];
    let sets = [
        "pressure.p_kPa=0.5",
        "pressure.ramp_s=0",
        "time.dt_s=3.0e-3",
        "output.maps=false",
    ];
    expect_failed_run(
        &with_sets(&base, &sets),
        &out,
        &["non-finite", "region 'proximal'", "reduce time.dt_s"],
    );
}

const WAVES_SMALL: &[&str] = &[
    "--set",
    "grid.around=16",
    "--set",
    "grid.along=16",
    "--set",
    "time.t_end_s=0.03",
    "--set",
    "output.every_s=0.01",
    "--set",
    "output.maps_at_s=[0.02]",
];

#[test]
fn electrical_run_writes_probes_activation_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("w");
    let mut args = vec!["run", "--scenario", "waves", "--out", out.to_str().unwrap()];
    args.extend_from_slice(WAVES_SMALL);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.starts_with("t (s),cardia.phi_c (mV),cardia.ca_c (µM),cardia.phi_l (mV)"),
        "{header}"
    );
    assert!(csv.lines().count() > 5);
    let s = summary(&out);
    assert_eq!(s["status"], "complete");
    let act = &s["electro"]["probes"]["pacemaker"]["activation_s"];
    assert!(
        act["circular"].as_f64().unwrap() > 0.0 && act["longitudinal"].as_f64().unwrap() > 0.0,
        "{act}"
    );
    for f in ["phi_c", "phi_l", "ca_c", "ca_l", "act_c", "act_l"] {
        assert!(s["fields"][f]["max"].is_number(), "summary lacks {f}");
        assert!(
            out.join("maps").join(format!("{f}.png")).is_file(),
            "map {f}"
        );
    }
    assert!(out.join("maps/t_0.020s/phi_c.png").is_file());
    let vts = String::from_utf8_lossy(&std::fs::read(out.join("fields/frame_0001.vts")).unwrap())
        .into_owned();
    for a in ["phi_c", "phi_l", "ca_c", "act_l", "region"] {
        assert!(vts.contains(&format!("Name=\"{a}\"")), "frame lacks {a}");
    }
}

#[test]
fn bad_electrical_input_gets_one_line_and_exit_code_2() {
    let cases: &[(&[&str], &str)] = &[
        (&["--set", "electro.model=\"fitzhugh\""], "fitzhugh"),
        (&["--set", "pacemaker=[{layer='circular', at_deg_cm=[0.0, 999.0], amplitude_uA_per_cm2=30.0, duration_ms=5.0}]"], "outside the surface"),
        (&["--set", "pacemaker=[{layer='circular', region='nowhere', amplitude_uA_per_cm2=30.0, duration_ms=5.0}]"], "is not a region"),
        (&["--set", "pacemaker=[{layer='circular', node=[99, 0], amplitude_uA_per_cm2=30.0, duration_ms=5.0}]"], "outside the 64 × 64 grid"),
        (&["--set", "time.mode=relax"], "time.mode"),
        (&["--set", "electro.circular.sigma_i_along_mS=-1"], "electro.circular.sigma_i_along_mS = -1"),
        (&["--set", "electro.dt_ms=100"], "electro.dt_ms = 100"),
        (&["--set", "electro.smooth_muscle.g_na=-3"], "electro.smooth_muscle.g_na = -3: must be ≥ 0"),
        (&["--set", "electro.smooth_muscle.time_scale=0"], "electro.smooth_muscle.time_scale = 0: must be in (0, 1000]"),
        (&["--set", "electro.propagation_scheme=\"rk4\""], "unknown variant `rk4`, expected one of `euler`, `rkl1`, `crank-nicolson`, `backward-euler`"),
    ];
    let dir = tempfile::tempdir().unwrap();
    expect_bad_runs("waves", dir.path(), &[], cases);
}

#[test]
fn single_cell_run_writes_csv_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    for model in ["smooth-muscle", "hh1952"] {
        let out = dir.path().join(model);
        let o = run(&[
            "cell",
            "--model",
            model,
            "--out",
            out.to_str().unwrap(),
            "--set",
            "t_end_ms=50",
        ]);
        assert!(o.status.success(), "{model}: {}", stderr(&o));
        let csv = std::fs::read_to_string(out.join("cell.csv")).unwrap();
        assert!(
            csv.starts_with("t (ms),phi (mV)"),
            "{}",
            &csv[..60.min(csv.len())]
        );
        assert!(out.join("cell.png").is_file() && out.join("cell.toml").is_file());
    }
    let o = run(&[
        "cell",
        "--model",
        "nope",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(error_line(&o).contains("unknown cell model"));
}

#[test]
fn electromechanical_run_writes_coupled_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("em");
    let o = run(&[
        "run",
        "--scenario",
        "electromechanical",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "grid.around=24",
        "--set",
        "grid.along=22",
        "--set",
        "time.t_end_s=0.04",
        "--set",
        "output.every_s=0.02",
        "--set",
        "output.maps_at_s=[0.02]",
        "--set",
        "output.animation_every_s=0.01",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("inflation ") && stdout.contains("energy "),
        "{stdout}"
    );
    let s = summary(&out);
    assert_eq!(s["status"], "complete");
    let c = &s["coupling"];
    assert!(c["inflation_steps"].as_u64().unwrap() > 0);
    assert!(c["dt_mech_ms"].as_f64().unwrap() > 0.0);
    assert!(c["regions_over_run"]["body-greater-anterior"]["phi_c"]["max"].is_number());
    for f in ["Ta_c", "Ta_l", "phi_c", "lambda_c", "T_c"] {
        assert!(s["fields"][f]["max"].is_number(), "summary lacks {f}");
    }
    let header = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let header = header.lines().next().unwrap().to_string();
    for col in [
        "pacemaker.phi_c (mV)",
        "pacemaker.ca_l (µM)",
        "pacemaker.Ta_c (mN/cm)",
        "pacemaker.lambda_l (1)",
        "pacemaker.T_c (mN/cm)",
    ] {
        assert!(header.contains(col), "probes.csv lacks {col}: {header}");
    }
    let ro = std::fs::read_to_string(out.join("regions_over_run.csv")).unwrap();
    assert!(ro.starts_with("region,field,unit,min,mean,max\n") && ro.contains(",Ta_c,mN/cm,"));
    let rt = std::fs::read_to_string(out.join("regions_time.csv")).unwrap();
    assert!(rt.starts_with("t (s),region,field,unit,min,mean,max\n"));
    let times: std::collections::BTreeSet<&str> = rt
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert!(times.len() >= 3, "{times:?}");
    let vts = String::from_utf8_lossy(&std::fs::read(out.join("fields/frame_0001.vts")).unwrap())
        .into_owned();
    for a in ["Ta_c", "Ta_l", "phi_l", "lambda_c", "T_c", "region"] {
        assert!(vts.contains(&format!("Name=\"{a}\"")), "frame lacks {a}");
    }
    assert!(out.join("maps/inflated/T_c.png").is_file());
    assert!(out.join("maps/t_0.020s/phi_c.png").is_file());
    for f in [
        "fig1_lambda_l_3d.png",
        "fig1_lambda_c_map.png",
        "fig1_T_c_3d.png",
        "fig1_T_l_map.png",
        "fig2_phi_c_t_0.020s_3d.png",
        "fig2_phi_l_t_0.020s_map.png",
        "probes.png",
        "animation.gif",
    ] {
        assert!(out.join("figures").join(f).is_file(), "figures/{f} missing");
    }
    // The animation has one frame at t = 0 and one per output.animation_every_s (0.01 s).
    let gif = std::fs::read(out.join("figures/animation.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"));
    let frames = gif.windows(2).filter(|w| w == &[0x21, 0xF9]).count();
    assert!(frames >= 5, "animation frames: {frames}");
}

#[test]
fn verify_prints_a_table_and_rejects_an_unknown_case() {
    let o = run(&["verify", "--only", "mechanics/cylinder-volume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    let header = s.lines().next().unwrap();
    for col in [
        "case",
        "quantity",
        "expected",
        "obtained",
        "error",
        "tolerance",
        "pass",
    ] {
        assert!(header.contains(col), "{header}");
    }
    assert!(
        s.contains("mechanics/cylinder-volume") && s.contains("1 checks, 0 failed"),
        "{s}"
    );
    let o = run(&["verify", "--only", "no-such-case"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(error_line(&o).contains("matches no case"), "{}", stderr(&o));
}

#[test]
fn a_coupled_run_that_goes_non_finite_fails_with_exit_1_and_says_where() {
    let dir = tempfile::tempdir().unwrap();
    // The default stomach on a coarse grid, one absurd pacemaker on the circular layer; on
    // one grid and with the electrical layers on a grid of their own, whose node is named on
    // the 16 × 16 mechanics grid with its region.
    for r in ["1", "3"] {
        let out = dir.path().join(format!("blow-{r}"));
        let o = out.to_str().unwrap();
        let base = ["run", "--scenario", "electromechanical", "--out", o];
        let refinement = format!("grid.electro_refinement={r}");
        let sets = [
            "grid.around=16",
            "grid.along=16",
            &refinement,
            "time.t_end_s=0.01",
            "output.vtk=false",
            "output.maps=false",
            "output.figures=false",
            "pacemaker=[{layer='circular', at_deg_cm=[0.0, 10.0], radius_cm=3.0, amplitude_uA_per_cm2=1e300, duration_ms=5.0}]",
            // Outside the plausible range on purpose: this tests the watchdog.
            "validation.plausible_ranges=false",
        ];
        expect_failed_run(
            &with_sets(&base, &sets),
            &out,
            &[
                "non-finite phi",
                "circular layer",
                "(i = ",
                "in region 'body-",
            ],
        );
        let reason = summary(&out)["reason"].as_str().unwrap().to_string();
        let index = |key: &str| -> usize {
            let rest = &reason[reason.find(key).unwrap() + key.len()..];
            rest.chars()
                .take_while(|c| c.is_ascii_digit())
                .collect::<String>()
                .parse()
                .unwrap()
        };
        assert!(
            index("i = ") < 16 && index("j = ") < 16,
            "r = {r}: not a node of the mechanics grid: {reason}"
        );
    }
}

#[test]
fn bad_electromechanical_input_gets_one_line_and_exit_code_2() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["--set", "time.coupled_safety=2"],
            "time.coupled_safety = 2",
        ),
        (
            &["--set", "electro.feedback_interval_ms=0"],
            "electro.feedback_interval_ms = 0",
        ),
        (
            &["--set", "electro.model=\"hh1952\""],
            "electro.model = hh1952",
        ),
        (
            &[
                "--set",
                "active.c11=-30",
                "--set",
                "active.c10=0",
                "--set",
                "active.c9=0",
                "--set",
                "active.c8=0",
            ],
            "must not decrease",
        ),
        (
            &["--set", "active.ca_max_uM=0.05"],
            "active.ca_max_uM = 0.05",
        ),
        (
            &["--set", "active.length_tension_width=-1"],
            "active.length_tension_width = -1",
        ),
        (&["--set", "active.bogus=1"], "bogus"),
        (
            &["--set", "output.animation_every_s=0"],
            "output.animation_every_s = 0",
        ),
        (&["--set", "time.dt_s=1.0"], "stability limit"),
    ];
    let dir = tempfile::tempdir().unwrap();
    let small = ["--set", "grid.around=16", "--set", "grid.along=16"];
    expect_bad_runs("electromechanical", dir.path(), &small, cases);
    // The coupled mode needs an [electro] section.
    let d2 = tempfile::tempdir().unwrap();
    let f = write(
        d2.path(),
        "noel.toml",
        "name = \"n\"\n[geometry]\nkind = \"cylinder\"\nradius_cm = 1.0\nlength_cm = 5.0\n[time]\nmode = \"electromechanical\"\n",
    );
    let o = run(&["run", &f, "--out", d2.path().join("o").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        error_line(&o).contains("needs an [electro] section"),
        "{}",
        stderr(&o)
    );
}

/// An output that cannot be written after the run started (here a regular file where a
/// folder must go) fails the run with exit code 1, names the file, and `summary.json` says
/// `failed`: for a frame writer on the loop and for the inflated maps of a coupled run.
#[test]
fn an_output_that_fails_mid_run_fails_the_run_with_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[&str], &str); 2] = [
        ("cylinder", &["output.every_s=0.05"], "fields"),
        (
            "electromechanical",
            &["grid.around=16", "grid.along=16", "time.t_end_s=0.01"],
            "maps",
        ),
    ];
    for (scenario, sets, blocked) in cases {
        let out = dir.path().join(scenario);
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join(blocked), b"not a folder").unwrap();
        let o = out.to_str().unwrap();
        let o = run(&with_sets(
            &["run", "--scenario", scenario, "--out", o],
            sets,
        ));
        assert_eq!(o.status.code(), Some(1), "{scenario}: {}", stderr(&o));
        let line = error_line(&o);
        assert!(
            line.contains(blocked) && line.contains("summary.json written"),
            "{scenario}: {line}"
        );
        let s = summary(&out);
        assert_eq!(s["status"], "failed", "{scenario}");
        assert!(
            s["reason"].as_str().unwrap().contains(blocked),
            "{scenario}"
        );
    }
}

/// `gastrosim converge` refines a scenario, writes `converge.json` and `converge.csv` with
/// the observed order and GCI of its outputs, and refuses bad study options with exit code 2.
#[test]
fn converge_reports_orders_and_gcis() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("conv");
    let o = out.to_str().unwrap();
    let args = [
        "converge",
        "--scenario",
        "cable-hh1952",
        "--in",
        "time",
        "--ratio",
        "2",
        "--out",
        o,
    ];
    let r = run(&args);
    assert!(r.status.success(), "{}", stderr(&r));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(table.contains("activation.z4cm.longitudinal"), "{table}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("converge.json")).unwrap()).unwrap();
    assert_eq!(j["axis"], "time");
    assert_eq!(j["levels"].as_array().unwrap().len(), 3);
    // The scenario's 0.005 ms, halved twice.
    assert_eq!(j["levels"][2]["overrides"][0], "electro.dt_ms=0.00125");
    let act = j["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["name"] == "activation.z4cm.longitudinal")
        .unwrap();
    let e = &act["estimate"];
    assert_eq!(e["behaviour"], "monotone");
    assert!(
        e["order"].as_f64().unwrap() > 0.5 && e["gci"].as_f64().unwrap() < 0.05,
        "{e}"
    );
    assert!(out.join("converge.csv").is_file() && out.join("time-2/summary.json").is_file());
    // Run again: the complete levels are reused and give the same estimates; --fresh reruns.
    let again = run(&args);
    assert!(again.status.success(), "{}", stderr(&again));
    let table2 = String::from_utf8_lossy(&again.stdout);
    assert_eq!(table2.matches("(reused)").count(), 3, "{table2}");
    let j2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("converge.json")).unwrap()).unwrap();
    assert_eq!(j2["outputs"], j["outputs"]);
    let fresh = run(&[&args[..], &["--fresh"]].concat());
    assert!(fresh.status.success(), "{}", stderr(&fresh));
    assert!(!String::from_utf8_lossy(&fresh.stdout).contains("(reused)"));
    let base = ["converge", "--scenario", "cable-hh1952", "--out", o];
    expect_bad_input(&[&base[..], &["--levels", "5"]].concat(), "--levels = 5");
    expect_bad_input(
        &[&base[..], &["--in", "sideways"]].concat(),
        "--in sideways",
    );
    expect_bad_input(
        &[
            "converge",
            "--scenario",
            "inflation",
            "--in",
            "time",
            "--out",
            o,
        ],
        "time.mode = relax has no physical time",
    );
}

/// The run report names layers and units plainly (no Rust debug syntax such as `Some(…)`),
/// and a closed pipe ends the process without a panic (`gastrosim cell | head -1`).
#[test]
fn terminal_output_is_plain_and_survives_a_closed_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let hh = dir.path().join("hh");
    let o = run(&[
        "run",
        "--scenario",
        "cable-hh1952",
        "--out",
        hh.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = String::from_utf8_lossy(&o.stdout);
    for leak in ["Some(", "None", "{\""] {
        assert!(!s.contains(leak), "{leak} in: {s}");
    }
    assert!(s.contains("activated at longitudinal 0.00"), "{s}");
    assert!(s.contains("(φ above -20.00 mV)"), "{s}");
    let mut child = bin()
        .args(["cell", "--out", dir.path().join("cell").to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

/// `--quiet` leaves stderr to warnings and errors (stdout keeps the results), `--verbose`
/// adds debug lines; `completions` prints a script; `cell cell.toml` reruns a cell exactly.
#[test]
fn quiet_verbose_completions_and_a_rerunnable_cell() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q");
    let o = run(&[
        "--quiet",
        "run",
        "--scenario",
        "cylinder",
        "--set",
        "grid.around=12",
        "--set",
        "grid.along=10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        stderr(&o),
        "",
        "--quiet prints nothing on stderr for a clean run"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("status      complete"));
    let o = run(&[
        "check",
        "--quiet",
        "--scenario",
        "cylinder",
        "--set",
        "pressure.p_kpa=0.1",
    ]);
    assert!(stderr(&o).contains("WARN"), "warnings stay: {}", stderr(&o));
    let o = run(&["--quiet", "--verbose", "scenarios"]);
    assert_eq!(o.status.code(), Some(2), "--quiet and --verbose conflict");
    for shell in ["bash", "zsh", "fish"] {
        let o = run(&["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        let script = String::from_utf8_lossy(&o.stdout);
        assert!(
            script.contains("gastrosim") && script.contains("converge"),
            "{shell}"
        );
    }
    let first = dir.path().join("cell1");
    let o = run(&[
        "cell",
        "--model",
        "hh1952",
        "--set",
        "t_end_ms=8",
        "--out",
        first.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let again = dir.path().join("cell2");
    let o = run(&[
        "cell",
        first.join("cell.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["cell.csv", "cell.toml"] {
        assert_eq!(
            std::fs::read(first.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }
    let o = run(&[
        "cell",
        first.join("cell.toml").to_str().unwrap(),
        "--model",
        "nagumo",
    ]);
    assert_eq!(o.status.code(), Some(2), "a file and --model conflict");
}

/// `gastrosim keys`: the registry with the schema's defaults and the built-ins' own values;
/// Markdown as docs/parameters.md holds it; JSON; an unknown prefix is one line, exit 2.
#[test]
fn keys_lists_every_key_with_its_default() {
    let o = run(&["keys", "pressure.p_kPa"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.starts_with("pressure.p_kPa  (kPa)"), "{text}");
    assert!(
        text.contains("default  0.2 (") && text.contains("`inflation`: 0.05"),
        "{text}"
    );
    let o = run(&["keys", "--json"]);
    let all: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let keys: Vec<&str> = all
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["key"].as_str().unwrap())
        .collect();
    for k in [
        "time.t_end_s",
        "pacemaker[].radius_cm",
        "electro.hh1952.temperature_degC",
    ] {
        assert!(keys.contains(&k), "{k} not in {keys:?}");
    }
    let md = String::from_utf8_lossy(&run(&["keys", "--markdown", "grid."]).stdout).to_string();
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/parameters.md"),
    )
    .unwrap();
    let table = md.split_once("-->\n").unwrap().1.trim_end();
    assert!(doc.contains(table), "{table}");
    expect_bad_input(&["keys", "nope."], "no key starts with it");
}

#[test]
fn a_mesh_scenario_finds_its_file_and_the_surface_goes_back_out() {
    // examples/mesh-import.toml names its mesh relative to its own folder: checked from
    // another working directory, the resolved scenario holds the absolute path.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let example = root
        .join("examples/mesh-import.toml")
        .canonicalize()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let o = bin()
        .current_dir(dir.path())
        .args([
            "check",
            example.to_str().unwrap(),
            "--set",
            "grid.around=16",
            "--set",
            "grid.along=16",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    let mesh = root
        .join("examples/meshes/segmented-stomach.ply")
        .canonicalize()
        .unwrap();
    assert!(
        text.contains(&format!("file = \"{}\"", mesh.display())),
        "{text}"
    );
    assert!(
        text.contains("# mesh ") && text.contains("9312 vertices, 18432 triangles"),
        "{text}"
    );
    assert!(
        text.contains("angle origin: the convex side of the centreline's bend"),
        "{text}"
    );

    // The built-in scenario runs; its deformed surface and its reference go out as VTP, STL
    // and PLY.
    let out = dir.path().join("run");
    let o = run(&[
        "run",
        "--scenario",
        "inflation-mesh",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "grid.around=16",
        "--set",
        "grid.along=16",
        "--set",
        "output.maps=false",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("mesh builtin:segmented-stomach: 9312 vertices"),
        "{}",
        stderr(&o)
    );
    let vtp = dir.path().join("deformed.vtp");
    let o = run(&[
        "surface",
        "--from",
        out.to_str().unwrap(),
        "--out",
        vtp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&vtp).unwrap();
    assert!(text.contains("NumberOfPoints=\"256\"") && text.contains("NumberOfPolys=\"480\""));
    assert!(text.contains("Name=\"lambda_c\""), "the fields go along");
    for ext in ["stl", "ply"] {
        let f = dir.path().join(format!("reference.{ext}"));
        let o = run(&[
            "surface",
            "--scenario",
            "inflation-mesh",
            "--set",
            "grid.around=16",
            "--set",
            "grid.along=16",
            "--units",
            "cm",
            "--out",
            f.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let n = std::fs::metadata(&f).unwrap().len();
        assert!(n > 5_000, "{ext}: {n} bytes");
    }
    // STL: 84 + 50 bytes per triangle.
    assert_eq!(
        std::fs::metadata(dir.path().join("reference.stl"))
            .unwrap()
            .len(),
        84 + 50 * 480
    );
}

/// `--mpi` in a build without MPI says how to get one.
#[cfg(not(feature = "mpi"))]
#[test]
fn sweep_mpi_without_the_feature_says_how_to_build_it() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("s.toml");
    std::fs::write(&spec, "[base]\n").unwrap();
    let o = run(&["sweep", spec.to_str().unwrap(), "--mpi"]);
    assert_eq!(o.status.code(), Some(2));
    let e = error_line(&o);
    assert!(e.contains("--features gastrosim-cli/mpi"), "{e}");
}
