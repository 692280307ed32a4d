//! The corpus of bad inputs (`tests/corpus/bad_inputs.txt`): every case gets its exit code
//! and a one-line error that contains its substring, and nothing panics. Every built-in
//! scenario passes `check`.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gastrosim"))
}

const CORPUS: &str = include_str!("corpus/bad_inputs.txt");

#[test]
fn every_bad_input_of_the_corpus_gets_its_exit_code_and_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    let mut count = 0;
    for (n, line) in CORPUS.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        count += 1;
        let mut parts = line.splitn(3, " | ");
        let (code, needle, args) = (
            parts.next().unwrap().trim().parse::<i32>().unwrap(),
            parts.next().unwrap().trim(),
            parts.next().unwrap().trim(),
        );
        let out = dir.path().join(format!("out{n}"));
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(
            out.join("scenario.toml"),
            "name = \"c\"\n[geometry]\nkind = \"cylinder\"\nradius_cm = 1.0\nlength_cm = 2.0\n",
        )
        .unwrap();
        let args: Vec<String> = args
            .split(' ')
            .map(|a| {
                if let Some(text) = a.strip_prefix("FILE:") {
                    let p = dir.path().join(format!("case{n}.toml"));
                    std::fs::write(&p, text.replace("\\n", "\n")).unwrap();
                    p.display().to_string()
                } else {
                    a.replace("OUT", out.to_str().unwrap())
                }
            })
            .collect();
        let o = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        // Our errors are one line, the last; the argument parser's (an unknown flag) start
        // with one line and add the usage.
        let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
        let one_line = errors.len() == 1;
        let last = errors.first().copied().unwrap_or("");
        let ok = o.status.code() == Some(code)
            && last.contains(needle)
            && one_line
            && !err.contains("panicked")
            && !err.contains("RUST_BACKTRACE");
        if !ok {
            failures.push(format!(
                "line {}: {line}\n    exit {:?}, last line: {last}",
                n + 1,
                o.status.code()
            ));
        }
    }
    assert!(count >= 80, "the corpus has {count} cases, fewer than 80");
    assert!(
        failures.is_empty(),
        "{} of {count} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    eprintln!("{count} bad inputs, each with its exit code and one line");
}

#[test]
fn check_accepts_every_built_in_scenario() {
    let list = bin().arg("scenarios").output().unwrap();
    let names: Vec<String> = String::from_utf8_lossy(&list.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    assert!(names.len() >= 5, "{names:?}");
    for name in names {
        let o = bin().args(["check", "--scenario", &name]).output().unwrap();
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(String::from_utf8_lossy(&o.stdout).contains("# ok"));
    }
}
