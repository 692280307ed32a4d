//! A plane front on a straight cable: the conduction velocity of a cell model at a given
//! effective conductivity, axial spacing and step, or the finding that no front travels.
//!
//! The cable is a thin cylinder (radius 0.2 cm, 3 nodes around: a plane front is uniform
//! around, so the ring's nodes carry the same values and the axial operator does not depend
//! on their number) with the isotropic local operator of the layers
//! ([`super::diffusion::SurfaceDiffusion`]). The train is applied to the rings within
//! `source_cm` of the start; the speed is the distance over the difference of the activation
//! times (the tissue's threshold) of the rings nearest `z1_cm` and `z2_cm`. It is what the
//! verification cases measure the tissue setting and the physiological setting with, and what
//! the resolution advice of a run ([`crate::run::resolution`]) tests a grid's spacing with.

use super::cell::CellModel;
use super::diffusion::{Conductivity, FibreDirection, SurfaceDiffusion};
use super::single_cell::StimulusTrain;
use super::tissue::{ElectroError, Layer, LayerKind, Pacemaker, Tissue};
use super::{Propagation, PropagationScheme, Splitting};
use crate::geometry::{Cylinder, SurfaceMap};
use crate::grid::Grid;

/// The cable's extent and the measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cable {
    /// Length (cm).
    pub length_cm: f64,
    /// The stimulated rings: those within this distance of the start (cm).
    pub source_cm: f64,
    /// First measuring point (cm from the start).
    pub z1_cm: f64,
    /// Second measuring point (cm), beyond `z1_cm`.
    pub z2_cm: f64,
    /// Simulated time after which a front that has not reached `z2_cm` has failed (ms).
    pub t_max_ms: f64,
}

/// How the cable is integrated: as a layer of a run is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CableNumerics {
    /// Reaction step (ms).
    pub dt_ms: f64,
    /// Propagation scheme.
    pub scheme: PropagationScheme,
    /// Composition of reaction and propagation.
    pub splitting: Splitting,
    /// Tabulated gate rates.
    pub lookup_tables: bool,
    /// Activation threshold (mV; 0.5 for Nagumo).
    pub threshold: f64,
}

/// What a cable shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Front {
    /// A front reached `z2_cm`, at this speed (cm/s).
    Speed(f64),
    /// None did: it died out (no node above the threshold any more) or did not arrive within
    /// `t_max_ms`; `reached_cm` is the farthest activated ring (cm from the start).
    Failed {
        /// The farthest activated ring (cm).
        reached_cm: f64,
        /// When the cable was given up (ms).
        at_ms: f64,
    },
}

impl Front {
    /// The speed (cm/s), if a front arrived.
    pub fn speed(self) -> Option<f64> {
        match self {
            Front::Speed(v) => Some(v),
            Front::Failed { .. } => None,
        }
    }
}

/// The front of `model` on `cable` with axial spacing `dz` (cm; rounded to whole
/// intervals), effective conductivity `sigma` (mS, as the layers': D = σ / C_m), the train
/// `stim` and the integration `num`.
pub fn front<M: CellModel + Clone>(
    cable: &Cable,
    model: M,
    sigma: f64,
    dz: f64,
    stim: StimulusTrain,
    num: &CableNumerics,
) -> Result<Front, ElectroError> {
    let len = cable.length_cm;
    let n2 = ((len / dz).round() as usize).max(2) + 1;
    let grid = Grid::new(3, n2);
    let surf = Cylinder::new(0.2, len)
        .surface(grid)
        .expect("a cylinder of radius 0.2 cm and positive length is a valid surface");
    let x = surf.x;
    let op = SurfaceDiffusion::new(
        grid,
        &x,
        Conductivity {
            fibre: FibreDirection::Along,
            along: sigma,
            across: sigma,
        },
    );
    let layer = Layer::new(LayerKind::Circular, grid, model, Propagation::Local(op));
    let nodes: Vec<usize> = (0..grid.nodes())
        .filter(|&k| x[k][2] < cable.source_cm)
        .collect();
    let pm = Pacemaker {
        layer: 0,
        nodes,
        train: stim,
    };
    let mut tissue = Tissue::new(vec![layer], vec![pm], num.dt_ms, 0.9, num.threshold)
        .with_scheme(num.scheme)
        .with_splitting(num.splitting)
        .with_lookup_tables(num.lookup_tables);
    let z = |j: usize| x[grid.idx(0, j)][2];
    let ring = |zc: f64| ((zc / len * (n2 - 1) as f64).round() as usize).min(n2 - 1);
    let (j1, j2) = (ring(cable.z1_cm), ring(cable.z2_cm));
    let stim_end = stim.start + stim.period * stim.count.saturating_sub(1) as f64 + stim.duration;
    let reached = |t: &Tissue<M>| {
        let act = t.layers()[0].activation_times();
        (0..n2)
            .rev()
            .find(|&j| !act[grid.idx(0, j)].is_nan())
            .map_or(0.0, z)
    };
    loop {
        let layer = &tissue.layers()[0];
        if !layer.activation_times()[grid.idx(0, j2)].is_nan() {
            break;
        }
        let t = tissue.time();
        let dead = t > stim_end + num.dt_ms && layer.phi().iter().all(|&p| p < num.threshold);
        if dead || t > cable.t_max_ms {
            return Ok(Front::Failed {
                reached_cm: reached(&tissue),
                at_ms: t,
            });
        }
        tissue.step()?;
    }
    let act = tissue.layers()[0].activation_times();
    let (t1, t2) = (act[grid.idx(0, j1)], act[grid.idx(0, j2)]);
    Ok(Front::Speed((z(j2) - z(j1)) / (t2 - t1) * 1e3))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::electro::nagumo::{Nagumo, NagumoParams};

    /// The Nagumo front (D = k = 1) of threshold `a` on a 30 cm cable with spacing `dz`.
    fn nagumo(a: f64, dz: f64) -> Front {
        let cable = Cable {
            length_cm: 30.0,
            source_cm: 4.0,
            z1_cm: 10.0,
            z2_cm: 25.0,
            t_max_ms: 300.0,
        };
        let num = CableNumerics {
            dt_ms: 0.05,
            scheme: PropagationScheme::CrankNicolson,
            splitting: Splitting::Strang,
            lookup_tables: false,
            threshold: 0.5,
        };
        let model = Nagumo {
            p: NagumoParams { k: 1.0, a },
        };
        // D = σ / C_m = 1 cm²/ms; the source raised to ≈ 1 over 4 ms.
        front(
            &cable,
            model,
            1.0,
            dz,
            StimulusTrain::single(0.5, 4.0, 0.0),
            &num,
        )
        .unwrap()
    }

    #[test]
    fn a_nagumo_front_has_the_exact_speed_and_pins_on_a_coarse_cable() {
        for a in [0.1, 0.3] {
            // c = √(D k / 2) (1 − 2a) (cm/ms; the cable reports cm/s).
            let exact = (0.5f64).sqrt() * (1.0 - 2.0 * a) * 1e3;
            let v = nagumo(a, 0.1)
                .speed()
                .expect("a resolved Nagumo front travels");
            assert!(
                (v / exact - 1.0).abs() < 5e-3,
                "a = {a}: {v} against {exact} cm/s"
            );
        }
        // A slow front (a = 0.45, c = 70.7 cm/s) travels at 1 cm and pins at 4 cm (the
        // discrete bistable equation's propagation failure): it stays in the source.
        let exact = (0.5f64).sqrt() * 0.1 * 1e3;
        let v = nagumo(0.45, 1.0)
            .speed()
            .expect("a = 0.45 travels at dz = 1");
        assert!((v / exact - 1.0).abs() < 1.5e-2, "{v} against {exact}");
        match nagumo(0.45, 4.0) {
            Front::Failed { reached_cm, at_ms } => {
                assert!(
                    reached_cm < 5.0 && at_ms >= 300.0,
                    "{reached_cm} cm at {at_ms} ms"
                )
            }
            f => panic!("a = 0.45 at dz = 4 should pin: {f:?}"),
        }
    }
}
