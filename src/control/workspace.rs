//! Control points and their muscle workspaces.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::model::{static_equilibrium, Model, ModelError, StaticSettings, V3};

/// A point the controller drives towards targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlPoint {
    /// The tongue tip (model point `tongue_tip`, XRMB T1).
    TongueTip,
    /// The tongue dorsum (model point `tongue_dorsum`, XRMB T3).
    TongueDorsum,
    /// The lower incisor (MNI).
    Jaw,
}

impl ControlPoint {
    /// Every control point, in the order of [`MuscleWorkspace::for_model`]'s workspace.
    pub const ALL: [ControlPoint; 3] = [
        ControlPoint::TongueTip,
        ControlPoint::TongueDorsum,
        ControlPoint::Jaw,
    ];

    /// The snake_case name (`tongue_tip`, `tongue_dorsum`, `jaw`), the same as its serde form.
    pub fn name(self) -> &'static str {
        match self {
            ControlPoint::TongueTip => "tongue_tip",
            ControlPoint::TongueDorsum => "tongue_dorsum",
            ControlPoint::Jaw => "jaw",
        }
    }

    /// The control point of a [`ControlPoint::name`]; `None` for any other string.
    pub fn from_name(name: &str) -> Option<ControlPoint> {
        ControlPoint::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The named model point it follows.
    fn model_point(self) -> &'static str {
        match self {
            ControlPoint::TongueTip => "tongue_tip",
            ControlPoint::TongueDorsum => "tongue_dorsum",
            ControlPoint::Jaw => "jaw_incisor",
        }
    }

    /// Midsagittal position (x, y in cm) in configuration `x`.
    pub fn position(self, model: &Model, x: &[V3]) -> [f64; 2] {
        model
            .named_points(x)
            .get(self.model_point())
            .copied()
            .unwrap_or([f64::NAN, f64::NAN])
    }

    /// The muscles that serve this point (the paper's workspace uses the extrinsic tongue
    /// muscles for the dorsum; the tip adds the longitudinal muscles; the jaw its openers
    /// and closers).
    pub fn muscles(self) -> &'static [&'static str] {
        match self {
            ControlPoint::TongueTip => &["GGa", "SL", "IL", "GGm"],
            ControlPoint::TongueDorsum => &["GGp", "HG", "SG", "GGm"],
            ControlPoint::Jaw => &["DIG", "LPi", "TEa", "MP", "TEp"],
        }
    }
}

/// Activation at which workspace vectors are measured; the vector is the static
/// displacement divided by it (a secant of the activation-displacement curve).
pub const WORKSPACE_PROBE_ACTIVATION: f64 = 0.5;

/// The muscle workspace of a set of control points: `vectors[c][i]` is the displacement
/// (cm) of control point c per unit activation of muscle i (zero for muscles that do not
/// serve c).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MuscleWorkspace {
    /// The [`MuscleWorkspace::key_of`] of the model it was computed for.
    pub key: u64,
    /// The control points, in the order of the first index of `vectors` and `coupling`.
    pub points: Vec<ControlPoint>,
    /// Muscle names in model order, the second index of `vectors` and `coupling`.
    pub muscles: Vec<String>,
    /// `vectors[c][i]`: displacement `[dx, dy]` (cm) of point c per unit activation of muscle
    /// i, zero unless i serves c ([`ControlPoint::muscles`]).
    pub vectors: Vec<Vec<[f64; 2]>>,
    /// `coupling[c][i]`: the same secant displacement of point c for every muscle i that
    /// serves any point (a jaw muscle also carries the tongue); the hold solver needs it to
    /// combine several targeted points. Empty in workspaces saved before it existed.
    #[serde(default)]
    pub coupling: Vec<Vec<[f64; 2]>>,
    /// Agonist-antagonist pairs of the speaker (muscle indices).
    pub antagonists: Vec<[usize; 2]>,
}

fn cache() -> &'static Mutex<HashMap<u64, Arc<MuscleWorkspace>>> {
    static CACHE: OnceLock<Mutex<HashMap<u64, Arc<MuscleWorkspace>>>> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

impl MuscleWorkspace {
    /// The cache key: the speaker's fingerprint and the model revision.
    pub fn key_of(model: &Model) -> u64 {
        let text = format!(
            "{:016x}-{}-{}-{:?}",
            model.body.speaker_fingerprint,
            crate::model::MODEL_REVISION,
            WORKSPACE_PROBE_ACTIVATION,
            model.body.tooth_stop
        );
        crate::model::speaker::fnv1a(text.as_bytes())
    }

    /// The workspace of all control points, computed once per speaker and model revision and
    /// cached in memory (a new speaker or model revision gives a new key, so a stale
    /// workspace is never reused).
    pub fn for_model(model: &Model) -> Result<Arc<MuscleWorkspace>, ModelError> {
        let key = Self::key_of(model);
        if let Some(w) = cache().lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(w);
        }
        let w = Arc::new(Self::compute(model, &ControlPoint::ALL)?);
        if let Ok(mut c) = cache().lock() {
            c.insert(key, w.clone());
        }
        Ok(w)
    }

    /// Compute the workspace from static equilibria (one per muscle used, in parallel).
    pub fn compute(model: &Model, points: &[ControlPoint]) -> Result<MuscleWorkspace, ModelError> {
        let muscles = model.muscle_names();
        let used: Vec<usize> = (0..muscles.len())
            .filter(|&i| {
                points
                    .iter()
                    .any(|p| p.muscles().contains(&muscles[i].as_str()))
            })
            .collect();
        let rest: Vec<[f64; 2]> = points
            .iter()
            .map(|p| p.position(model, &model.body.rest))
            .collect();
        // Per muscle used: its index and the displaced positions of the points.
        type Displaced = Result<(usize, Vec<[f64; 2]>), ModelError>;
        let displaced: Vec<Displaced> = used
            .par_iter()
            .map(|&i| {
                let mut map = model.rest_map();
                map[i] = WORKSPACE_PROBE_ACTIVATION;
                let st = static_equilibrium(model, &map, None, &StaticSettings::default())?;
                Ok((
                    i,
                    points
                        .iter()
                        .map(|p| p.position(model, &st.positions))
                        .collect(),
                ))
            })
            .collect();
        let mut vectors = vec![vec![[0.0; 2]; muscles.len()]; points.len()];
        let mut coupling = vectors.clone();
        for r in displaced {
            let (i, pos) = r?;
            for (c, p) in points.iter().enumerate() {
                coupling[c][i] = [
                    (pos[c][0] - rest[c][0]) / WORKSPACE_PROBE_ACTIVATION,
                    (pos[c][1] - rest[c][1]) / WORKSPACE_PROBE_ACTIVATION,
                ];
                if p.muscles().contains(&muscles[i].as_str()) {
                    vectors[c][i] = coupling[c][i];
                }
            }
        }
        Ok(MuscleWorkspace {
            key: Self::key_of(model),
            points: points.to_vec(),
            muscles,
            vectors,
            coupling,
            antagonists: model.body.antagonists.clone(),
        })
    }

    /// Whether the jaw is free under `targets` (one per workspace point): no jaw point has a
    /// target (a workspace without the jaw point leaves the jaw free).
    pub fn jaw_is_free(&self, targets: &[Option<[f64; 2]>]) -> bool {
        !self
            .points
            .iter()
            .zip(targets)
            .any(|(&p, t)| p == ControlPoint::Jaw && t.is_some())
    }

    /// The synergy of point c: per muscle of the workspace, the displacement of c per unit
    /// activation for the muscles that drive it, zero for the others. These are the muscles
    /// that serve c ([`ControlPoint::muscles`]) and, for a tongue point when `with_jaw` (the
    /// free jaw is recruited, see [`crate::control::HoldSettings::jaw_recruitment_cm`]), the
    /// jaw's muscles too, by their coupling: the jaw carries the tongue.
    pub fn synergy(&self, c: usize, with_jaw: bool) -> Vec<[f64; 2]> {
        let mut out = self.vectors.get(c).cloned().unwrap_or_default();
        let tongue = self.points.get(c).is_some_and(|&p| p != ControlPoint::Jaw);
        if tongue && with_jaw {
            let jaw = ControlPoint::Jaw.muscles();
            for (i, v) in out.iter_mut().enumerate() {
                if self
                    .muscles
                    .get(i)
                    .is_some_and(|m| jaw.contains(&m.as_str()))
                {
                    *v = self.coupling_of(c, i);
                }
            }
        }
        out
    }

    /// Displacement of point c per unit activation of muscle i (the full coupling when
    /// known, else the serving vector).
    pub fn coupling_of(&self, c: usize, i: usize) -> [f64; 2] {
        self.coupling
            .get(c)
            .and_then(|r| r.get(i))
            .or_else(|| self.vectors.get(c).and_then(|r| r.get(i)))
            .copied()
            .unwrap_or([0.0; 2])
    }
}
