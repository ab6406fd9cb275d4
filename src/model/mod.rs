//! The physiological articulatory model of Dang & Honda: tongue, jaw and hyoid as one
//! mass-spring network driven by Hill-type muscles.
//!
//! * [`speaker`]: anatomy as data (the default male is embedded; `--speaker FILE` for others).
//! * [`mesh`]: the network built from it (231 tongue nodes in 120 hexahedral meshes, jaw and
//!   hyoid mass points, Voigt links, muscle units, walls).
//! * [`params`]: the paper's physical parameters turned into solver coefficients, in one place.
//! * [`forces`]: forces and tangents; [`assembly`]: symmetric reduction and sparse Cholesky.
//! * [`Simulator`]: Houbolt integration (Eq. 7) with Newton iterations on the nonlinear
//!   links (direction cosines of Eq. 8 re-evaluated at every iterate), volume (Eq. 11) and
//!   condyle (Eq. 10) penalties, and contact with the hard shell.
//! * [`static_equilibrium`]: the shape a constant MAP settles to, by pseudo-transient Newton.
//!
//! Units: CGS (cm, g, s, dyne); frame: origin at the upper incisor tip, x anterior, y up,
//! z to the speaker's left.

pub mod assembly;
pub mod contact;
pub mod forces;
pub mod mesh;
pub mod params;
pub mod speaker;
pub mod volume;

pub mod lips;
pub mod render;
pub mod rigid;
pub mod sensitivity;
mod simulate;
mod statics;
pub mod tract;

pub use mesh::{Body, ToothStop, V3};
pub use simulate::{Simulator, SimulatorSettings, StepReport, MAX_STEP_S, MIN_STEP_S};
pub use speaker::Speaker;
pub use statics::{static_equilibrium, StaticSettings, StaticSolution, StaticStatus};

use std::collections::BTreeMap;
use std::sync::Arc;

/// Errors of the model layer (bad speaker files, bad activations, bad parameters).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The speaker description cannot be read, parsed, validated or built into a network.
    #[error("invalid speaker description: {0}")]
    Speaker(String),
    /// A setting, MAP or input shape is invalid (the message says which and why).
    #[error("invalid parameter: {0}")]
    Parameter(String),
    /// A MAP names a muscle the model does not have.
    #[error("unknown muscle '{name}' (known: {known})")]
    UnknownMuscle {
        /// The name given.
        name: String,
        /// The model's muscle names, comma-separated.
        known: String,
    },
    /// An activation is not a finite number in [0, 1].
    #[error("activation of {muscle} is {}, outside [0, 1]", crate::error::compact_number(*value))]
    ActivationOutOfRange {
        /// The muscle's name.
        muscle: String,
        /// The value given.
        value: f64,
    },
    /// A solve met a non-finite force or update, or a step matrix that is not positive
    /// definite.
    #[error("the simulation diverged at t = {time_s:.4} s ({reason})")]
    Diverged {
        /// Simulated time (s) at the start of the failed step; 0 for a static solve.
        time_s: f64,
        /// What failed.
        reason: String,
    },
    /// Neither the exact nor the clipped static tangent is positive definite at the shape
    /// (from [`sensitivity::EquilibriumSensitivity::factorise`]).
    #[error("the static tangent is not positive definite at this shape")]
    IndefiniteTangent,
}

/// A built model: the network of a speaker plus its assembled-system topology. Cheap to
/// share between threads (`Arc`); simulators and static solves own their mutable state.
#[derive(Debug, Clone)]
pub struct Model {
    /// The mechanical network (nodes, links, muscle units, walls).
    pub body: Arc<Body>,
    /// Reduced coordinates, sparsity patterns and symbolic factorisations of the body's equations.
    pub system: Arc<forces::System>,
    /// [`Speaker::name`] of the speaker it was built from.
    pub speaker_name: String,
}

/// Revision of the model's mechanics: bump it whenever a change alters simulated shapes, so
/// caches (muscle workspaces) and codebooks computed with an older model are not reused.
/// 2 (session 8): fibre segments smoothed at collapse ([`params::FIBRE_SEGMENT_SMOOTHING`]).
pub const MODEL_REVISION: u32 = 2;

/// Muscle activation pattern: one activation in [0, 1] per muscle of the model.
pub type Map = Vec<f64>;

impl Model {
    /// Build the network of `speaker`; [`ModelError::Speaker`] if the description is invalid or
    /// does not make a mesh.
    pub fn new(speaker: &Speaker) -> Result<Model, ModelError> {
        let body = Body::build(speaker)?;
        let system = forces::System::new(&body);
        Ok(Model {
            body: Arc::new(body),
            system: Arc::new(system),
            speaker_name: speaker.name.clone(),
        })
    }

    /// The same model with the lower incisors stopped under the upper teeth ([`ToothStop`];
    /// `None`: without a stop). The system (pattern, symbolic factorisation) is shared: the
    /// stop only adds to the incisor nodes' diagonal blocks.
    pub fn with_tooth_stop(&self, stop: Option<ToothStop>) -> Model {
        let mut body = (*self.body).clone();
        body.tooth_stop = stop;
        Model {
            body: Arc::new(body),
            system: self.system.clone(),
            speaker_name: self.speaker_name.clone(),
        }
    }

    /// The model of the embedded default speaker.
    pub fn default_male() -> Model {
        Model::new(&Speaker::default_male()).expect("embedded default speaker builds")
    }

    /// Names of the muscles in MAP order (entry i of a [`Map`] is muscle i).
    pub fn muscle_names(&self) -> Vec<String> {
        self.body.muscle_names()
    }

    /// A MAP with every muscle at rest.
    pub fn rest_map(&self) -> Map {
        vec![0.0; self.body.muscles.len()]
    }

    /// Build a MAP from (name, value) pairs, checking names and ranges.
    pub fn map_from_pairs(&self, pairs: &[(String, f64)]) -> Result<Map, ModelError> {
        let mut map = self.rest_map();
        let mut given = vec![false; map.len()];
        for (name, value) in pairs {
            let i = self
                .body
                .muscle_index(name)
                .ok_or_else(|| ModelError::UnknownMuscle {
                    name: name.clone(),
                    known: self.muscle_names().join(", "),
                })?;
            // `GGp=1,GGp=0.5` is a typo, not an instruction: refuse it instead of silently
            // keeping the last value.
            if std::mem::replace(&mut given[i], true) {
                return Err(ModelError::Parameter(format!(
                    "muscle {name} is given twice"
                )));
            }
            if !(value.is_finite() && (0.0..=1.0).contains(value)) {
                return Err(ModelError::ActivationOutOfRange {
                    muscle: name.clone(),
                    value: *value,
                });
            }
            map[i] = *value;
        }
        Ok(map)
    }

    /// Check a MAP's length and range.
    pub fn check_map(&self, map: &[f64]) -> Result<(), ModelError> {
        if map.len() != self.body.muscles.len() {
            return Err(ModelError::Parameter(format!(
                "a MAP needs {} activations, got {}",
                self.body.muscles.len(),
                map.len()
            )));
        }
        for (i, &a) in map.iter().enumerate() {
            if !(a.is_finite() && (0.0..=1.0).contains(&a)) {
                return Err(ModelError::ActivationOutOfRange {
                    muscle: self.body.muscles[i].name.clone(),
                    value: a,
                });
            }
        }
        Ok(())
    }

    /// Named points of a configuration (x, y in cm, midsagittal projection): the tongue
    /// surface points (`tongue_tip`, `tongue_blade`, `tongue_dorsum`, `tongue_back`, in the
    /// spirit of XRMB T1..T4), `jaw_incisor` (MNI), `jaw_molar` (MNM) and `hyoid`.
    pub fn named_points(&self, x: &[V3]) -> BTreeMap<String, [f64; 2]> {
        let b = &self.body;
        let mut out = BTreeMap::new();
        for (name, &n) in &b.named_nodes {
            out.insert(name.clone(), [x[n].x, x[n].y]);
        }
        let inc = x[mesh::jaw_node(1, 0)];
        out.insert("jaw_incisor".into(), [inc.x, inc.y]);
        let molar = b.molar.position(x);
        out.insert("jaw_molar".into(), [molar.x, molar.y]);
        let h = (x[mesh::hyoid_node(0, 0)] + x[mesh::hyoid_node(1, 0)]) * 0.5;
        out.insert("hyoid".into(), [h.x, h.y]);
        out
    }

    /// Relative volume error of every mesh, (V - V0) / V0.
    pub fn volume_errors(&self, x: &[V3]) -> Vec<f64> {
        (0..self.body.hexes.len())
            .map(|j| {
                (self.body.mesh_volume(j, x) - self.body.rest_volumes[j])
                    / self.body.rest_volumes[j]
            })
            .collect()
    }

    /// Distance of each condyle from its path (cm), Eq. 10.
    pub fn condyle_path_errors(&self, x: &[V3]) -> [f64; 2] {
        let mut e = [0.0; 2];
        for (side, err) in e.iter_mut().enumerate() {
            let c = x[self.body.condyles[side]];
            let (yp, slope) = self.body.condyle_path_y(side, c.x);
            *err = (c.y - yp).abs() / (1.0 + slope * slope).sqrt();
        }
        e
    }

    /// Largest penetration of a tongue node into the palate/pharynx shell (cm, 0 if none).
    pub fn max_penetration(&self, x: &[V3]) -> f64 {
        let plane = mesh::RAYS * mesh::RINGS;
        (0..mesh::TONGUE_NODES)
            .map(|n| {
                let (d, _) = contact::signed_distance(
                    &self.body.walls[n / plane],
                    mesh::V2::new(x[n].x, x[n].y),
                );
                (-d).max(0.0)
            })
            .fold(0.0, f64::max)
    }

    /// Elastic energy (erg) of the links and the volume penalty only: the muscle units'
    /// passive springs, strap springs, contact and condyle penalties are not counted.
    pub fn elastic_energy(&self, x: &[V3]) -> f64 {
        let b = &self.body;
        let mut e = 0.0;
        for l in &b.links {
            let s = (x[l.b] - x[l.a]).norm() - l.rest_length;
            e += 0.5 * l.stiffness * s * s;
        }
        for j in 0..b.hexes.len() {
            let v0 = b.rest_volumes[j];
            let dv = b.mesh_volume(j, x) - v0;
            e += 0.5 * params::VOLUME_BULK_MODULUS / v0 * dv * dv;
        }
        e
    }

    /// Kinetic energy (erg) of velocities `v`.
    pub fn kinetic_energy(&self, v: &[V3]) -> f64 {
        self.body
            .mass
            .iter()
            .zip(v)
            .map(|(m, v)| 0.5 * m * v.norm_squared())
            .sum()
    }
}
