//! A mutation fuzzer of the scenario parser, the validation, `--set` and the memory estimate
//! (stable Rust, no extra crate): the built-in scenarios, as shipped and resolved, mutated by
//! line and character edits and extreme values, and random `--set` overrides of every key.
//! Every input must give a scenario or an error, never a panic. 3 000 inputs in the default
//! suite, 100 000 in the release-mode target.

use super::{Scenario, BUILTINS};
use std::panic::{catch_unwind, AssertUnwindSafe};

struct Rng(crate::rng::SplitMix64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0.below(n)
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

const VALUES: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "3",
    "1e308",
    "-1e308",
    "1e-300",
    "5e-324",
    "nan",
    "inf",
    "-inf",
    "0.5",
    "8193",
    "8192",
    "100000",
    "-0.0",
    "\"x\"",
    "\"\"",
    "true",
    "false",
    "[]",
    "{}",
    "[1.0]",
    "[0.0, 1.0]",
    "[[0.0, 1.0]]",
    "18446744073709551615",
    "-9223372036854775808",
    "1.7976931348623157e308",
    "\"crank-nicolson\"",
    "\"frozen\"",
    "\"electromechanical\"",
];

const CHARS: &[u8] = b"[]{}=\"',.\n#0123456789-+eE_ az";

/// One mutation of `text`.
fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    let n = lines.len();
    match rng.below(9) {
        0 => {
            lines.remove(rng.below(n));
        }
        1 => {
            let l = lines[rng.below(n)].clone();
            lines.insert(rng.below(n), l);
        }
        2 | 3 => {
            // A value replaced.
            let i = rng.below(n);
            if let Some(eq) = lines[i].find('=') {
                let key = lines[i][..eq].to_string();
                lines[i] = format!("{key}= {}", rng.pick(VALUES));
            }
        }
        4 => {
            let i = rng.below(n);
            let l = &mut lines[i];
            if !l.is_empty() {
                let at = rng.below(l.len());
                if l.is_char_boundary(at) {
                    l.remove(at);
                }
            }
        }
        5 => {
            let i = rng.below(n);
            let l = &mut lines[i];
            let at = rng.below(l.len() + 1);
            if l.is_char_boundary(at) {
                l.insert(at, *rng.pick(CHARS) as char);
            }
        }
        6 => {
            let (a, b) = (rng.below(n), rng.below(n));
            lines.swap(a, b);
        }
        7 => {
            let cut = rng.below(text.len() + 1);
            let mut t = text.to_string();
            while !t.is_char_boundary(cut.min(t.len())) {
                t.pop();
            }
            t.truncate(cut.min(t.len()));
            return t;
        }
        _ => {
            let extra = [
                "bogus = 1",
                "[nosuch]",
                "[[probe]]\nname = \"f\"\nat_deg_cm = [0.0, 1.0]",
                "[[pacemaker]]\nlayer = \"circular\"\nat_deg_cm = [0.0, 1.0]\namplitude_uA_per_cm2 = 1.0\nduration_ms = 1.0",
                "[electro]",
                "[grid]\nspacing_cm = 0.5",
            ];
            lines.insert(rng.below(n + 1), rng.pick(&extra).to_string());
        }
    }
    lines.join("\n")
}

/// The dotted keys of a scenario's TOML (for random `--set`s).
fn keys(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    if let toml::Value::Table(t) = v {
        for (k, c) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match c {
                toml::Value::Table(_) => keys(c, &key, out),
                toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {}
                _ => out.push(key),
            }
        }
    }
}

/// Parse, validate and estimate one input (whether it gave a scenario); a panic is
/// reported with the input.
fn exercise(text: &str, overrides: &[String]) -> bool {
    let r = catch_unwind(AssertUnwindSafe(|| {
        match Scenario::from_toml(text, Some("fuzz"), overrides) {
            Ok(s) => {
                // The grid only where it needs no surface (a spacing builds one).
                if s.grid.spacing_cm.is_none() {
                    let _ = crate::run::estimate_memory(&s);
                }
                let _ = s.to_toml();
                true
            }
            Err(e) => {
                // Every error is one line.
                assert!(!e.to_string().contains('\n'), "a multi-line error: {e}");
                false
            }
        }
    }));
    match r {
        Ok(ok) => ok,
        Err(_) => {
            panic!("the scenario input panicked:\n--- text\n{text}\n--- overrides {overrides:?}")
        }
    }
}

/// Run `n` fuzz inputs from `seed`.
fn fuzz(n: usize, seed: u64) {
    let mut rng = Rng(crate::rng::SplitMix64(seed));
    let mut seeds: Vec<String> = Vec::new();
    let mut all_keys = Vec::new();
    for (name, _, text) in BUILTINS {
        seeds.push(text.to_string());
        let s = Scenario::builtin(name, &[]).expect("built-in");
        let resolved = s.to_toml();
        if let Ok(v) = resolved.parse::<toml::Value>() {
            keys(&v, "", &mut all_keys);
        }
        seeds.push(resolved);
    }
    all_keys.sort();
    all_keys.dedup();
    // Panics are caught and reported by `exercise`; keep the default hook quiet meanwhile.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut result = Ok(());
    let mut accepted = 0;
    for i in 0..n {
        let base = rng.pick(&seeds).clone();
        let r = catch_unwind(AssertUnwindSafe(|| {
            if i % 4 == 3 {
                // Random --set overrides on a built-in.
                let k = 1 + rng.below(3);
                let o: Vec<String> = (0..k)
                    .map(|_| format!("{}={}", rng.pick(&all_keys), rng.pick(VALUES)))
                    .collect();
                exercise(&base, &o)
            } else {
                let mut t = base;
                for _ in 0..1 + rng.below(4) {
                    t = mutate(&t, &mut rng);
                }
                exercise(&t, &[])
            }
        }));
        if let Ok(true) = r {
            accepted += 1;
        }
        if let Err(e) = r {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_else(|| "panic".into());
            result = Err(format!("input {i} of seed {seed}: {msg}"));
            break;
        }
    }
    std::panic::set_hook(hook);
    if let Err(m) = result {
        panic!("{m}");
    }
    // The mutations reach both sides: valid scenarios and every kind of error.
    let share = accepted as f64 / n as f64;
    assert!(
        (0.05..0.8).contains(&share),
        "{accepted} of {n} inputs accepted: the fuzzer does not reach both sides"
    );
    eprintln!("{n} inputs, {accepted} accepted, none panicked");
}

#[test]
fn the_scenario_parser_and_validation_never_panic() {
    fuzz(3_000, 0x5eed);
}

#[test]
#[ignore]
fn the_scenario_parser_and_validation_never_panic_on_100_000_inputs() {
    fuzz(100_000, 0x0123_4567_89ab_cdef);
}
