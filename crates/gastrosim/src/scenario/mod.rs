//! Scenario files: what a run is, as the user writes it (TOML). This is the only module that
//! knows the file format and the key names. By concern:
//!
//! | file | concern |
//! |---|---|
//! | [`schema`] | the serde types of every table, with their defaults |
//! | `parse.rs` | TOML text (a file or a built-in) → [`Scenario`], and back |
//! | `overrides.rs` | `--set key.path=value` |
//! | `deprecated.rs` | the old key names, read under their new names with a note |
//! | `validate.rs` | every value against its allowed range |
//! | `build.rs` | the physics objects (surface, membrane, cell, tissue, probes), in internal units |
//! | `electrodes.rs` | the electrode arrays of `[[electrodes]]` on the surface |
//! | `error.rs` | [`ScenarioError`], naming the key, the value and what is allowed |
//! | `builtins.rs` | the built-in scenarios |
//! | [`keys`], `key_table.rs` | every key described (unit, default, allowed, meaning): `gastrosim keys`, the tables of `docs/parameters.md` |
//! | `cell.rs` | the single-cell experiment of `gastrosim cell` |
//!
//! **One policy for parameters.** Every table is deserialized into exactly one struct. A
//! physics parameter set (`[material]` → [`crate::mechanics::MaterialParams`], `[active]` →
//! [`crate::mechanics::ActiveLaw`], `[electro.smooth_muscle]` and the other cell tables) is
//! the physics module's own struct: it owns its defaults and its validation, which reports
//! field names that this module prefixes with the table. Run-control tables (`[grid]`,
//! `[time]`, `[output]`, …) are this module's types. Nothing is mirrored field by field.
//! Every dimensional key carries its unit in its name (`p_kPa`, `t_end_s`, `radius_cm`, …, `docs/naming.md`);
//! material and cell constants use the paper's names with the units listed in
//! `docs/parameters.md`.

mod build;
mod builtins;
mod cell;
mod deprecated;
mod electrodes;
mod error;
#[cfg(test)]
mod fuzz;
mod key_table;
pub mod keys;
mod overrides;
mod parse;
pub mod ranges;
pub mod schema;
mod validate;

pub use builtins::{BUILTINS, DEFAULT_SCENARIO};
pub use cell::CellScenario;
pub use deprecated::Deprecation;
pub(crate) use error::invalid;
pub use error::ScenarioError;
pub use overrides::apply_override;
pub use parse::ReadScenario;
pub use schema::{
    BandSpec, BoundarySpec, CellKind, ElectroSpec, EndKind, GeometryKind, GeometrySpec, GridSpec,
    LayerSpec, LengthUnit, Location, OutputSpec, PacemakerSpec, PressureKind, PressureSpec,
    ProbeSpec, RegionalSpec, Scenario, TimeMode, TimeSpec,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_validate() {
        for (name, _, _) in BUILTINS {
            let s = Scenario::builtin(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
            let again = Scenario::from_toml(&s.to_toml(), None, &[]).unwrap();
            assert_eq!(s, again, "round trip of {name}");
        }
    }

    #[test]
    fn auto_preconditioner_is_the_ring_solver_only_on_an_undeformed_surface_of_revolution() {
        use crate::electro::Preconditioner::{Multigrid, Ring};
        let pre = |name: &str, set: &[&str]| {
            let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
            Scenario::builtin(name, &set).unwrap().preconditioner()
        };
        assert_eq!(pre("cable-hh1952", &[]), Ring);
        assert_eq!(pre("waves", &[]), Multigrid);
        assert_eq!(pre("electromechanical", &[]), Multigrid);
        assert_eq!(
            pre("cable-hh1952", &["electro.preconditioner=\"multigrid\""]),
            Multigrid
        );
        assert_eq!(pre("waves", &["electro.preconditioner=\"ring\""]), Ring);
        let e = Scenario::builtin("waves", &["electro.preconditioner=\"amg\"".into()]).unwrap_err();
        assert!(e.to_string().contains("auto"), "{e}");
    }

    #[test]
    fn errors_name_the_key() {
        let e = Scenario::builtin("cylinder", &["material.c1=-5".into()]).unwrap_err();
        assert!(e.to_string().starts_with("material.c1 = -5"), "{e}");
        let e = Scenario::builtin("cylinder", &["material.bogus=1".into()]).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = Scenario::builtin("cylinder", &["grid.around=3".into()]).unwrap_err();
        assert!(e.to_string().contains("grid.around = 3"), "{e}");
        let e = Scenario::builtin("cylinder", &["pressure.p_kPa=\"high\"".into()]).unwrap_err();
        assert!(e.to_string().contains("p_kPa"), "{e}");
        let e = Scenario::builtin("cylinder", &["time.dt_s=nan".into()]).unwrap_err();
        assert!(e.to_string().contains("time.dt_s"), "{e}");
        let e = Scenario::from_toml("name = \"x\"\n[geometry]\nkind = \"cylinder\"\n", None, &[])
            .unwrap_err();
        assert!(e.to_string().contains("geometry.radius_cm"), "{e}");
        let e = Scenario::from_toml("name = [", Some("bad.toml"), &[]).unwrap_err();
        assert!(e.to_string().starts_with("scenario bad.toml"), "{e}");
    }

    #[test]
    fn overrides_set_nested_values() {
        let s = Scenario::builtin(
            "cylinder",
            &["grid.around=24".into(), "pressure.law=adiabatic".into()],
        )
        .unwrap();
        assert_eq!(s.grid.around, Some(24));
        assert_eq!(s.pressure.law, PressureKind::Adiabatic);
    }

    #[test]
    fn spacing_sets_the_grid() {
        let s = Scenario::builtin("cylinder", &[]).unwrap();
        let mut s2 = s.clone();
        s2.grid = GridSpec {
            around: None,
            along: None,
            spacing_cm: Some(0.5),
            electro_refinement: None,
        };
        let g = s2.resolved_grid().unwrap();
        let r = s.geometry.radius_cm.unwrap();
        let l = s.geometry.length_cm.unwrap();
        assert_eq!(
            g.n1,
            ((2.0 * std::f64::consts::PI * r * (std::f64::consts::PI / 96.0).sin()
                / (std::f64::consts::PI / 96.0))
                / 0.5)
                .ceil() as usize
        );
        assert_eq!(g.n2, (l / 0.5).ceil() as usize + 1);
    }
}
