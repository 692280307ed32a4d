//! The built-in scenarios (embedded in the binary).

/// Built-in scenarios: `(name, one-line description, file text)`.
pub const BUILTINS: &[(&str, &str, &str)] = &[
    (
        "electromechanical",
        "Paper §5.2: inflation, then two pacemakers (n = 5) driving the coupled model for 6 s",
        include_str!("../../../../scenarios/electromechanical.toml"),
    ),
    (
        "inflation",
        "Paper §5.1: the stomach inflated to static equilibrium",
        include_str!("../../../../scenarios/inflation.toml"),
    ),
    (
        "inflation-mesh",
        "Paper §5.1 on an imported mesh: the built-in segmented-stomach triangulation, inflated to static equilibrium",
        include_str!("../../../../scenarios/inflation-mesh.toml"),
    ),
    (
        "cylinder",
        "A long clamped cylinder under pressure (hoop equilibrium check)",
        include_str!("../../../../scenarios/cylinder.toml"),
    ),
    (
        "cable-hh1952",
        "Hodgkin–Huxley 1952 axon as a tube: conduction velocity (published 18.8 m/s)",
        include_str!("../../../../scenarios/cable-hh1952.toml"),
    ),
    (
        "waves",
        "Paper §5.2 electrical waves: two pacemakers (n = 5) on the frozen stomach",
        include_str!("../../../../scenarios/waves.toml"),
    ),
    (
        "slow-waves",
        "Gastric slow waves: an ICC network paced from the corpus entrains the circular muscle (frozen stomach, 400 s)",
        include_str!("../../../../scenarios/slow-waves.toml"),
    ),
    (
        "slow-waves-ectopic",
        "Dysrhythmia: an ectopic antral pacemaker (1.15 × the corpus one) drives retrograde slow waves",
        include_str!("../../../../scenarios/slow-waves-ectopic.toml"),
    ),
    (
        "slow-waves-block",
        "Dysrhythmia: a conduction block at the corpus–antrum border; the antrum escapes at its own rhythm",
        include_str!("../../../../scenarios/slow-waves-block.toml"),
    ),
    (
        "slow-waves-depletion",
        "Dysrhythmia: ICC depletion (no ICC network in the antrum), as in gastroparesis",
        include_str!("../../../../scenarios/slow-waves-depletion.toml"),
    ),
];

/// The scenario run by `gastrosim run` without arguments.
pub const DEFAULT_SCENARIO: &str = "electromechanical";
