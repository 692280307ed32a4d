use super::*;

/// A small, fast sweep over the clamped cylinder (a relaxation of a few hundred steps).
fn spec_text(design: &str, params: &str) -> String {
    format!(
        r#"
name = "cyl"
outputs = ["volume", "max.T_c.(all)", "max.lambda_c.(all)"]
[base]
scenario = "cylinder"
set = ["grid.around=8", "grid.along=9", "output.vtk=false", "output.maps=false", "output.checkpoint=false"]
[design]
{design}
{params}
"#
    )
}

fn plan(text: &str, out: &Path) -> Result<Sweep, SweepError> {
    Sweep::plan(Spec::from_toml(text, "test.toml")?, Path::new("."), out)
}

fn run_all(s: &Sweep, workers: usize) -> Report {
    let _lock = s.prepare(false).unwrap();
    let todo = s.todo(false);
    run_local(s, &todo, workers, 1, &RunOptions::default(), &mut |_, _| {});
    s.finish().unwrap()
}

const LIST: &str = r#"kind = "list""#;
const PRESSURES: &str = r#"
[[parameter]]
key = "pressure.p_kPa"
values = [0.05, 0.1, 0.15]
"#;

#[test]
fn a_list_sweep_tabulates_every_point_and_resumes_only_the_missing_ones() {
    let dir = tempfile::tempdir().unwrap();
    let s = plan(&spec_text(LIST, PRESSURES), dir.path()).unwrap();
    assert_eq!(s.len(), 3);
    assert_eq!(s.overrides(1), ["pressure.p_kPa=0.1"]);
    let r = run_all(&s, 2);
    assert_eq!((r.status, r.complete, r.failed), ("complete", 3, 0));
    let table = std::fs::read_to_string(dir.path().join("table.csv")).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(
        lines[0],
        "point,pressure.p_kPa (kPa),status,volume (mL),max.T_c.(all) (mN/cm),max.lambda_c.(all) (1),reason"
    );
    assert_eq!(lines.len(), 4);
    // The volume grows with the pressure, and each row is the point's own summary.
    let volumes: Vec<f64> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(3).unwrap().parse().unwrap())
        .collect();
    assert!(
        volumes[0] < volumes[1] && volumes[1] < volumes[2],
        "{volumes:?}"
    );
    let s1: Summary = serde_json::from_str(
        &std::fs::read_to_string(s.point_dir(1).join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(volumes[1], s1.volume_ml);
    assert_eq!(s1.pressure_kpa, 0.1);

    // Nothing is left to run; a point whose folder went, or whose run was killed (its
    // summary still says running), is run again, and the table comes out the same.
    assert!(s.todo(false).is_empty());
    std::fs::remove_dir_all(s.point_dir(0)).unwrap();
    let p2 = s.point_dir(2).join("summary.json");
    let killed = std::fs::read_to_string(&p2)
        .unwrap()
        .replace("\"status\": \"complete\"", "\"status\": \"running\"");
    std::fs::write(&p2, killed).unwrap();
    assert_eq!(s.todo(false), [0, 2]);
    let again = run_all(&s, 1);
    assert_eq!(again.complete, 3);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("table.csv")).unwrap(),
        table
    );

    // Other outputs of the same runs need no rerun: the table is made again.
    let fewer = plan(
        &spec_text(LIST, PRESSURES).replace(r#", "max.lambda_c.(all)""#, ""),
        dir.path(),
    )
    .unwrap();
    drop(fewer.prepare(false).unwrap());
    assert!(fewer.todo(false).is_empty());
    let r = fewer.finish().unwrap();
    assert_eq!((r.complete, r.outputs.len()), (3, 2));

    // Another sweep in the same folder is refused, unless fresh.
    let other = plan(
        &spec_text(LIST, &PRESSURES.replace("0.15", "0.2")),
        dir.path(),
    )
    .unwrap();
    let e = other.prepare(false).unwrap_err().to_string();
    assert!(e.contains("holds a sweep of other runs"), "{e}");
    drop(other.prepare(true).unwrap());
    assert_eq!(other.todo(false), [0, 1, 2]);
}

#[test]
fn a_failed_point_is_recorded_and_the_others_run() {
    let dir = tempfile::tempdir().unwrap();
    // A step far above the membrane's stability limit: that point refuses to start.
    let params = r#"
[[parameter]]
key = "time.dt_s"
values = [1e-4, 10.0]
"#;
    let text = spec_text(LIST, params);
    let text = text.replace(
        r#"set = ["grid.around=8""#,
        r#"set = ["time.mode=dynamic", "time.t_end_s=0.01", "grid.around=8""#,
    );
    let s = plan(&text, dir.path()).unwrap();
    let r = run_all(&s, 2);
    assert_eq!(r.status, "complete-with-failed-points");
    assert_eq!((r.complete, r.failed, r.unfinished), (1, 1, 0));
    let bad = &r.rows[1];
    assert_eq!(bad.outcome.as_ref().unwrap().status, Status::Failed);
    let why = bad.reason.as_deref().unwrap();
    assert!(why.contains("time.dt_s"), "{why}");
    let table = std::fs::read_to_string(dir.path().join("table.csv")).unwrap();
    assert!(
        table
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("1,10.0,failed,,,,"),
        "{table}"
    );
    // A failed point is finished: not rerun unless asked.
    assert!(s.todo(false).is_empty());
    assert_eq!(s.todo(true), [1]);
    // Its record counts for its own scenario only: with another base it is run again.
    let other = plan(
        &text.replace("time.t_end_s=0.01", "time.t_end_s=0.02"),
        dir.path(),
    )
    .unwrap();
    assert_eq!(other.todo(false), [0, 1]);
}

#[test]
fn a_grid_gives_the_same_table_on_one_or_two_workers() {
    let params = r#"
[[parameter]]
key = "pressure.p_kPa"
values = [0.05, 0.1]
[[parameter]]
key = "material.c2"
values = [8.0, 12.0]
"#;
    let text = spec_text(r#"kind = "grid""#, params);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sa = plan(&text, a.path()).unwrap();
    let sb = plan(&text, b.path()).unwrap();
    assert_eq!(sa.len(), 4);
    run_all(&sa, 1);
    run_all(&sb, 2);
    let ta = std::fs::read_to_string(a.path().join("table.csv")).unwrap();
    assert_eq!(
        ta,
        std::fs::read_to_string(b.path().join("table.csv")).unwrap()
    );
    assert!(ta.contains("\n3,0.1,12.0,complete,"), "{ta}");
}

#[test]
fn a_saltelli_design_gives_indices_of_every_output() {
    // The volume of the cylinder depends on the pressure and on the circumferential
    // constants; c3 (a coupling term) matters less. Four base rows: 20 points.
    let dir = tempfile::tempdir().unwrap();
    let params = r#"
[[parameter]]
key = "pressure.p_kPa"
min = 0.05
max = 0.15
[[parameter]]
key = "material.c2"
min = 5.0
max = 20.0
scale = "log"
[[parameter]]
key = "material.c3"
min = 0.5
max = 1.0
"#;
    let text = spec_text("kind = \"saltelli\"\nsamples = 4\nresamples = 50", params);
    let s = plan(&text, dir.path()).unwrap();
    assert_eq!(s.len(), 20);
    let r = run_all(&s, 2);
    assert_eq!(r.complete, 20);
    let vol = r.sensitivity.iter().find(|x| x.output == "volume").unwrap();
    assert_eq!(vol.indices.len(), 3);
    let p = &vol.indices["pressure.p_kPa"];
    let c3 = &vol.indices["material.c3"];
    assert!(p.total > c3.total, "{p:?} {c3:?}");
    let csv = std::fs::read_to_string(dir.path().join("sensitivity.csv")).unwrap();
    assert!(csv.contains("\nvolume,pressure.p_kPa,"), "{csv}");
}

#[test]
fn bad_sweep_files_are_refused_with_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(String, &str)> = vec![
        (spec_text(LIST, ""), "parameter = (none)"),
        (
            spec_text(
                LIST,
                &format!("{PRESSURES}\n[[parameter]]\nkey = \"material.c2\"\nvalues = [1.0]"),
            ),
            "parameter[1].values = 1 values: design.kind = list needs lists of one length (3",
        ),
        (
            spec_text(r#"kind = "sobol""#, PRESSURES),
            "parameter[0].values = (a list): design.kind = sobol samples a range",
        ),
        (
            spec_text(
                r#"kind = "sobol""#,
                "[[parameter]]\nkey = \"pressure.p_kPa\"\nmin = 0.1\nmax = 0.2",
            ),
            "design.samples = (missing)",
        ),
        (
            spec_text(
                "kind = \"latin-hypercube\"\nsamples = 4",
                "[[parameter]]\nkey = \"pressure.p_kPa\"\nmin = 0.2\nmax = 0.1",
            ),
            "parameter[0].max = 0.1: must be finite and above min = 0.2",
        ),
        (
            spec_text(
                "kind = \"sobol\"\nsamples = 4",
                "[[parameter]]\nkey = \"pressure.p_kPa\"\nmin = 0.0\nmax = 0.1\nscale = \"log\"",
            ),
            "parameter[0].min = 0: must be > 0 on a log scale",
        ),
        (
            spec_text(r#"kind = "grid""#, &format!("{PRESSURES}{PRESSURES}")),
            "parameter[1].key = pressure.p_kPa: each key may be swept once",
        ),
        (
            spec_text(r#"kind = "fractal""#, PRESSURES),
            "test.toml: unknown variant `fractal`",
        ),
        (
            spec_text(LIST, PRESSURES)
                .replace("outputs = [\"volume\"", "outputs = [\"max.T_k.(all)\""),
            "outputs[0] = max.T_k.(all): an output is volume",
        ),
        (
            spec_text(LIST, PRESSURES)
                .replace("outputs = [\"volume\"", "outputs = [\"max.T_c.pylorus\""),
            "outputs[0] = max.T_c.pylorus: an output is volume",
        ),
        (
            spec_text(LIST, &PRESSURES.replace("0.15", "-1.0")),
            "point 2 (pressure.p_kPa=-1.0): pressure.p_kPa = -1",
        ),
        (
            spec_text(
                LIST,
                &PRESSURES.replace("pressure.p_kPa", "pressure.p_kpa_typo"),
            ),
            "point 0 (pressure.p_kpa_typo=0.05)",
        ),
        (
            spec_text(
                "kind = \"saltelli\"\nsamples = 100000",
                "[[parameter]]\nkey = \"pressure.p_kPa\"\nmin = 0.1\nmax = 0.2",
            ),
            "design = 300000 points: a sweep has 1 … 100000 points",
        ),
        (
            spec_text(LIST, PRESSURES).replace("[design]", "[design]\ncolour = 1"),
            "test.toml: unknown field `colour`",
        ),
        (
            spec_text(LIST, PRESSURES).replace("outputs = [\"volume\"", "outputs = [\"activated_area.circular@0.8s\""),
            "outputs[0] = activated_area.circular@0.8s: an activated area is activated_area.<layer>@<t>s with a layer of (none in this scenario)",
        ),
        (
            spec_text(LIST, PRESSURES).replace("outputs = [\"volume\"", "outputs = [\"activation.antrum.circular\""),
            "outputs[0] = activation.antrum.circular: an activation time is activation.<probe>.<layer> with a probe of",
        ),
        (
            spec_text(
                "kind = \"saltelli\"\nsamples = 2",
                &(0..501)
                    .map(|i| format!("[[parameter]]\nkey = \"k{i}\"\nmin = 0.0\nmax = 1.0\n"))
                    .collect::<String>(),
            ),
            "parameter = 501 parameters: design.kind = saltelli takes at most 500 parameters",
        ),
    ];
    for (text, want) in cases {
        let e = plan(&text, dir.path()).unwrap_err().to_string();
        assert!(e.contains(want), "expected {want:?} in\n{e}");
    }
}

#[test]
fn an_interrupted_sweep_runs_nothing_more_and_says_what_is_pending() {
    let dir = tempfile::tempdir().unwrap();
    let s = plan(&spec_text(LIST, PRESSURES), dir.path()).unwrap();
    let _lock = s.prepare(false).unwrap();
    let interrupt = crate::simulation::Interrupt::new();
    interrupt.raise(2);
    let opts = RunOptions {
        interrupt: Some(interrupt),
        max_memory_bytes: None,
    };
    let mut heard = 0;
    run_local(&s, &s.todo(false), 2, 1, &opts, &mut |_, _| heard += 1);
    assert_eq!(heard, 0);
    let r = s.finish().unwrap();
    assert_eq!((r.status, r.unfinished), ("incomplete", 3));
    let table = std::fs::read_to_string(dir.path().join("table.csv")).unwrap();
    assert!(
        table.lines().skip(1).all(|l| l.contains(",pending,,,,")),
        "{table}"
    );
}

#[test]
fn electrical_outputs_are_named_by_the_scenarios_layers_probes_and_times() {
    let dir = tempfile::tempdir().unwrap();
    let text = |outputs: &str| {
        format!(
            r#"
outputs = [{outputs}]
output_times_s = [0.1]
[base]
scenario = "waves"
set = ["grid.around=16", "grid.along=16", "time.t_end_s=0.2"]
[design]
kind = "list"
[[parameter]]
key = "pacemaker.0.radius_cm"
values = [3.5]
"#
        )
    };
    let probe = Scenario::builtin("waves", &[]).unwrap().probes[0]
        .name
        .clone();
    let good = format!(
        r#""activated_area.circular@0.1s", "activated_area.longitudinal@0.1s", "activation.{probe}.circular", "max.phi_c.(all)""#
    );
    plan(&text(&good), dir.path()).unwrap();
    for (bad, want) in [
        (
            r#""activated_area.circular@0.15s""#,
            "a time of output_times_s written with one decimal (0.1s)",
        ),
        (
            r#""activated_area.icc@0.1s""#,
            "a layer of circular, longitudinal",
        ),
        (r#""activation.nowhere.circular""#, "an activation time is"),
    ] {
        let e = plan(&text(bad), dir.path()).unwrap_err().to_string();
        assert!(e.contains(want), "expected {want:?} in\n{e}");
    }
}
