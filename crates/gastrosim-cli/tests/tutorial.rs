//! The README's tutorial, run as written: the shell lines between its `tutorial:begin` and
//! `tutorial:end` markers, with `gastrosim` the binary under test, in a fresh folder. A
//! change of the README that breaks the tutorial, or of the program that breaks the README,
//! fails here.

use std::path::Path;
use std::process::Command;

/// The tutorial's commands: each a list of words (single and double quotes and `\` line
/// continuations as a POSIX shell reads them) and an optional `> file`.
fn tutorial_commands() -> Vec<(Vec<String>, Option<String>)> {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md"))
            .expect("README.md");
    let begin = readme
        .find("<!-- tutorial:begin")
        .expect("the tutorial's begin marker");
    let end = readme
        .find("<!-- tutorial:end")
        .expect("the tutorial's end marker");
    let block = &readme[begin..end];
    let code = block
        .split("```sh")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("a ```sh block in the tutorial");
    let joined = code.replace("\\\n", " ");
    joined
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let mut words = Vec::new();
            let (mut word, mut quote, mut any) = (String::new(), None, false);
            for c in line.chars() {
                match (quote, c) {
                    (None, '\'' | '"') => {
                        quote = Some(c);
                        any = true;
                    }
                    (Some(q), c) if c == q => quote = None,
                    (None, c) if c.is_whitespace() => {
                        if any {
                            words.push(std::mem::take(&mut word));
                            any = false;
                        }
                    }
                    (_, c) => {
                        word.push(c);
                        any = true;
                    }
                }
            }
            assert!(quote.is_none(), "unbalanced quotes in: {line}");
            if any {
                words.push(word);
            }
            let redirect = words.iter().position(|w| w == ">").map(|k| {
                let file = words.get(k + 1).expect("a file after >").clone();
                words.truncate(k);
                file
            });
            assert_eq!(words[0], "gastrosim", "{line}");
            (words[1..].to_vec(), redirect)
        })
        .collect()
}

#[test]
fn the_readme_tutorial_parses_into_gastrosim_commands() {
    let cmds = tutorial_commands();
    assert_eq!(cmds.len(), 3, "{cmds:?}");
    assert_eq!(cmds[0].1.as_deref(), Some("my.toml"));
    assert!(cmds[0]
        .0
        .iter()
        .any(|w| w.starts_with("probe=[{name=\"proximal\"")));
}

/// Slow (about 2.5 min): the release-mode target.
#[test]
#[ignore]
fn the_readme_tutorial_runs_and_its_wave_spreads() {
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for (args, redirect) in tutorial_commands() {
        let o = Command::new(env!("CARGO_BIN_EXE_gastrosim"))
            .args(&args)
            .current_dir(dir.path())
            .output()
            .expect("the binary runs");
        let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            o.status.success(),
            "gastrosim {args:?}: {}\n{stdout}",
            String::from_utf8_lossy(&o.stderr)
        );
        if let Some(f) = redirect {
            std::fs::write(dir.path().join(f), &stdout).unwrap();
        }
        outputs.push(stdout);
    }
    // The checks warn about nothing; the run, as the README says, about exactly one thing:
    // on the inflated stomach the longitudinal front across its fibres is more than 10 % slow.
    assert!(
        outputs[..2].iter().all(|o| !o.contains("warning")),
        "{outputs:?}"
    );
    let run = &outputs[2];
    let warnings: Vec<&str> = run.lines().filter(|l| l.starts_with("warning")).collect();
    assert_eq!(warnings.len(), 1, "{run}");
    assert!(
        warnings[0].contains("before the run: longitudinal layer, across its fibres")
            && warnings[0].contains("slower than as the spacing → 0"),
        "{run}"
    );
    assert!(run.contains("status      complete"), "{run}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("my-run/summary.json")).unwrap(),
    )
    .unwrap();
    let e = &summary["electro"];
    let advice = e["resolution"].as_array().unwrap();
    let slow = advice
        .iter()
        .find(|a| a["verdict"] == "underresolved")
        .expect("one direction under-resolved");
    let (edge, error) = (
        slow["spacing_cm"].as_f64().unwrap(),
        slow["speed_error"].as_f64().unwrap(),
    );
    // The README's numbers: 0.29 cm, 13 % slow.
    assert!(
        (edge - 0.29).abs() < 0.005 && (error + 0.13).abs() < 0.005,
        "{slow}"
    );
    // The three probes of the tutorial: the circular wave reaches them all within 2 s, the
    // longitudinal one the two on the greater curvature.
    let probes = e["probes"].as_object().unwrap();
    assert_eq!(
        probes.keys().collect::<Vec<_>>(),
        ["distal", "lesser", "proximal"]
    );
    for (name, p) in probes {
        let t = |layer: &str| p["activation_s"][layer].as_f64();
        assert!(t("circular").is_some_and(|t| t < 2.0), "{name}: {p}");
        if name != "lesser" {
            assert!(t("longitudinal").is_some_and(|t| t < 2.0), "{name}: {p}");
        }
    }
    let inflated = summary["coupling"]["inflated_pressure_kPa"]
        .as_f64()
        .unwrap();
    assert!((inflated - 0.1).abs() < 1e-3, "{inflated}");
}
