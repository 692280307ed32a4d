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
    let mut last = String::new();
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
        // No step of the tutorial is warned about: not the resolution, not a dead wave.
        assert!(!stdout.contains("warning"), "gastrosim {args:?}:\n{stdout}");
        last = stdout;
    }
    assert!(last.contains("status      complete"), "{last}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("my-run/summary.json")).unwrap(),
    )
    .unwrap();
    let e = &summary["electro"];
    // The three probes of the tutorial, and the wave reaches them in both layers by 2 s.
    let probes = e["probes"].as_object().unwrap();
    assert_eq!(
        probes.keys().collect::<Vec<_>>(),
        ["distal", "lesser", "proximal"]
    );
    for (name, p) in probes {
        for layer in ["circular", "longitudinal"] {
            let t = p["activation_s"][layer].as_f64();
            assert!(t.is_some_and(|t| t < 2.0), "{name} {layer}: {t:?}");
        }
    }
    let inflated = summary["coupling"]["inflated_pressure_kPa"]
        .as_f64()
        .unwrap();
    assert!((inflated - 0.1).abs() < 1e-3, "{inflated}");
    assert!(
        e["resolution"]
            .as_array()
            .is_some_and(|a| a.len() == 4 && a.iter().all(|x| x["verdict"] == "resolved")),
        "{}",
        e["resolution"]
    );
}
