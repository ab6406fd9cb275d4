//! The real forward model for codebooks: MAP → static equilibrium → area function → formants.
//!
//! [`ModelForward`] wraps a [`Model`] and a [`TractGrid`] (built once) and implements
//! [`ForwardModel`]. One evaluation:
//! 1. [`static_equilibrium`] with [`StaticSettings::default`], from the rest shape
//!    ([`ForwardModel::evaluate`]) or, in codebook builds, from the equilibrium of the nearest
//!    already solved entry of the same warm-start group ([`WARM_GROUP`] entries,
//!    [`ForwardModel::evaluate_group`]); a status other than `Converged` (which requires the
//!    solver's residual criterion) sets [`Flags::NON_CONVERGENCE`] (the shape is still
//!    evaluated);
//! 2. [`TractGrid::area_function`] of the equilibrium shape (the OO activation drives the lip
//!    tube), resampled to [`N_SECTIONS`] equal-length sections (`TractShape::resampled`);
//! 3. [`area_function_of`] and a per-thread [`FormantSolver`] with default settings: F1-F4 and
//!    B1-B4. A closed tract (`shape.closure`) or fewer than four formants sets
//!    [`Flags::CLOSURE`]; tongue contacts of the static solve (`contacts > 0`) or a grid
//!    contact set [`Flags::CONTACT`].
//!
//! Points ([`POINT_NAMES`], mm, incisor frame = the model frame): `T1`..`T4` are the tongue
//! points `tongue_tip`, `tongue_blade`, `tongue_dorsum`, `tongue_back` of
//! [`Model::named_points`]; `MNI` = `jaw_incisor`, `MNM` = `jaw_molar`, `UL`/`LL` from
//! [`lip_points`], `HY` = `hyoid`. The controller's control points are among them: tongue tip
//! = `T1`, tongue dorsum = `T3`, jaw = `MNI`.
//!
//! ## Fingerprint: what invalidates a codebook
//! [`ModelForward::fingerprint`] hashes the speaker fingerprint (every speaker parameter),
//! [`MODEL_REVISION`] (bumped when the mechanics change shapes), [`FORWARD_REVISION`] (bumped
//! when this pipeline changes), the number of sections and the `Debug` text of the tract,
//! static, transfer and formant settings and the warm-start group size. A codebook is stale (refused by
//! [`super::read_expecting`]) when any of those changes.
//!
//! ## Default sampling ([`default_sampling`])
//! The 17 non-passive tongue and jaw muscles and OO sample [0, 1], except the jaw
//! closers (TEa, TEp, MP, LPs) which sample [0, 0.8] so that fewer entries clench the teeth;
//! the passive muscles MAS, SH, STH, SP are fixed at 0. (Restricting the codebook to the
//! controller's 12 muscles was tried: coverage barely changed, but the inversion lost the
//! intrinsic muscles' reach in F2 — mean F2 misfit on arctic_a0007 rose from 5.7 to 8.5 % —
//! and the round trip did not improve.) The speaker's antagonist pairs apply.
//! A fraction of entries is drawn in balls around vowel-like MAPs ([`VOWEL_CENTRES`]).

use super::sampling::{SamplingSpec, SpeechCentres};
use super::{fnv1a64, EntryData, EntryLayout, Flags, ForwardModel, N_FORMANTS};
use crate::acoustics::{area_function_of, FormantSettings, FormantSolver, TransferSettings};
use crate::model::lips::lip_points;
use crate::model::tract::{TractGrid, TractSettings};
use crate::model::{
    static_equilibrium, Model, ModelError, Speaker, StaticSettings, StaticStatus, MODEL_REVISION,
    V3,
};
use std::cell::RefCell;

/// Revision of this forward pipeline: bump it when [`ModelForward::evaluate`] changes what it
/// stores (e.g. point definitions, flag rules, resampling).
pub const FORWARD_REVISION: u32 = 2;
/// Entries per warm-start group of codebook builds ([`ForwardModel::group_size`]): larger
/// groups give each static solve a nearer solved neighbour, smaller ones allow finer sharding
/// and parallelism (a shard owns whole groups; one thread solves a group). Mean Newton
/// iterations per entry on the first 2048 default-sampling entries: 12.7 from rest, 5.58 with
/// groups of 256, 5.14 with 512, 4.81 with 1024, 4.58 with 2048 (session 5). 1024 still splits
/// the shipped 10 000-entry build into ten groups, five per thread on two cores; 2048 would
/// leave one thread with three of five.
pub const WARM_GROUP: usize = 1024;
/// Area-function sections stored per entry.
pub const N_SECTIONS: usize = 40;
/// Stored points (mm, incisor frame).
pub const POINT_NAMES: [&str; 9] = ["T1", "T2", "T3", "T4", "MNI", "MNM", "UL", "LL", "HY"];
const MODEL_POINTS: [&str; 7] = [
    "tongue_tip",
    "tongue_blade",
    "tongue_dorsum",
    "tongue_back",
    "jaw_incisor",
    "jaw_molar",
    "hyoid",
];

/// Muscles fixed at 0 in the default sampling (passive in the controller).
pub const PASSIVE_MUSCLES: [&str; 4] = ["MAS", "SH", "STH", "SP"];
/// Jaw closers, sampled in [0, [`JAW_CLOSER_MAX`]].
pub const JAW_CLOSERS: [&str; 4] = ["TEa", "TEp", "MP", "LPs"];
/// Upper bound of the jaw closers' activation range in the default sampling: below 1, so
/// fewer entries clench the teeth.
pub const JAW_CLOSER_MAX: f64 = 0.8;

/// Vowel-like centre MAPs of the default sampling: (label, (muscle, activation) pairs).
///
/// The first eight are hand-made vowel postures. The others were found by a pattern search
/// over MAPs (default ranges and antagonist rule) on this static model, started from the
/// default codebook entry nearest to a male vowel mean and minimising
/// `max(|ΔF1|/F1, |ΔF2|/F2)` (the ignored test `vowel_reach` in `tests/codebook_model.rs`);
/// the label gives the target and the error the search reached. They put entries where the
/// hand-made centres and the uniform part leave holes in the model's vowel space. (Optima for
/// Japanese /a/, Hillenbrand /i/ and /e/ were tried too and left out: 24-90 % of the entries
/// around them did not converge, and they improved those vowels by under 2 points.)
pub const VOWEL_CENTRES: [(&str, &[(&str, f64)]); 14] = [
    ("i", &[("GGp", 0.8), ("TEa", 0.3)]),
    (
        "i+",
        &[("GGp", 1.0), ("GGm", 0.3), ("TEa", 0.5), ("MP", 0.3)],
    ),
    ("e", &[("GGp", 0.4)]),
    ("a", &[("HG", 0.6), ("DIG", 0.5)]),
    ("o", &[("HG", 0.4), ("SG", 0.4), ("OO", 0.6), ("DIG", 0.2)]),
    ("u", &[("SG", 0.7), ("OO", 0.9)]),
    (
        "u+",
        &[("SG", 0.9), ("GGp", 0.3), ("OO", 1.0), ("TEa", 0.3)],
    ),
    ("rest", &[]),
    // Peterson & Barney /ɔ/ (570, 840 Hz): 1.3 %.
    (
        "PB ɔ",
        &[
            ("GGa", 1.0),
            ("HG", 0.57),
            ("SG", 0.61),
            ("T", 0.69),
            ("V", 0.31),
            ("GH", 0.78),
            ("MH", 0.71),
            ("DIG", 1.0),
            ("LPs", 0.8),
            ("OO", 0.68),
        ],
    ),
    // Peterson & Barney /u/ (300, 870 Hz): 19.7 % (F2 1041 Hz; see codebooks/README.md).
    (
        "PB u",
        &[
            ("GGa", 1.0),
            ("SG", 1.0),
            ("IL", 1.0),
            ("T", 1.0),
            ("GH", 0.33),
            ("MH", 0.38),
            ("DIG", 0.37),
            ("MP", 0.8),
            ("TEp", 0.4),
            ("OO", 1.0),
        ],
    ),
    // Hillenbrand /u/ (378, 997 Hz): 4.1 %.
    (
        "H u",
        &[
            ("GGa", 1.0),
            ("SG", 1.0),
            ("IL", 0.17),
            ("T", 1.0),
            ("V", 1.0),
            ("GH", 0.48),
            ("MH", 0.1),
            ("DIG", 0.89),
            ("MP", 0.69),
            ("OO", 1.0),
        ],
    ),
    // Hillenbrand /o/ (497, 910 Hz): 0.0 %.
    (
        "H o",
        &[
            ("GGa", 0.28),
            ("GGm", 0.49),
            ("HG", 1.0),
            ("SG", 0.84),
            ("T", 0.49),
            ("V", 0.71),
            ("GH", 0.58),
            ("MH", 0.81),
            ("DIG", 1.0),
            ("LPs", 0.8),
            ("TEp", 0.1),
            ("OO", 0.88),
        ],
    ),
    // Hillenbrand /ɔ/ (652, 997 Hz): 3.4 %.
    (
        "H ɔ",
        &[
            ("GGa", 0.59),
            ("GGm", 0.17),
            ("HG", 1.0),
            ("SG", 1.0),
            ("IL", 0.56),
            ("T", 1.0),
            ("V", 0.22),
            ("GH", 0.34),
            ("MH", 0.71),
            ("DIG", 0.87),
            ("LPi", 0.63),
            ("LPs", 0.47),
            ("OO", 0.31),
        ],
    ),
    // Peterson & Barney /ɑ/ (730, 1090 Hz): 6.3 %.
    (
        "PB ɑ",
        &[
            ("GGa", 0.68),
            ("GGm", 0.89),
            ("HG", 0.8),
            ("SG", 0.09),
            ("IL", 0.58),
            ("GH", 0.24),
            ("MH", 0.12),
            ("DIG", 1.0),
            ("LPi", 0.2),
            ("LPs", 0.64),
        ],
    ),
];
/// Fraction of entries drawn around [`VOWEL_CENTRES`].
pub const CENTRE_FRACTION: f64 = 0.6;
/// Ball radius (activation units) around each centre. Points are uniform in the 22-D ball,
/// so nearly all lie close to its surface: 0.3 keeps them near the vowel postures.
pub const CENTRE_RADIUS: f64 = 0.3;

/// The real model as a codebook [`ForwardModel`].
#[derive(Debug, Clone)]
pub struct ModelForward {
    /// The articulatory model run for every entry. The fingerprint is computed when the
    /// `ModelForward` is made, so a model changed afterwards is not reflected in it.
    pub model: Model,
    grid: TractGrid,
    tract_settings: TractSettings,
    statics: StaticSettings,
    transfer: TransferSettings,
    formant_settings: FormantSettings,
    muscle_names: Vec<String>,
    group: usize,
    fingerprint: u64,
}

thread_local! {
    static SOLVER: RefCell<Option<FormantSolver>> = const { RefCell::new(None) };
}

impl ModelForward {
    /// The forward model of a speaker (builds the model and the tract grid).
    pub fn new(speaker: &Speaker) -> Result<ModelForward, ModelError> {
        let model = Model::new(speaker)?;
        let tract_settings = TractSettings::for_speaker(speaker);
        Self::with_model(model, tract_settings)
    }

    /// From a built model and tract settings.
    pub fn with_model(
        model: Model,
        tract_settings: TractSettings,
    ) -> Result<ModelForward, ModelError> {
        let grid = TractGrid::new(&model, &tract_settings)?;
        let statics = StaticSettings::default();
        let transfer = TransferSettings::default();
        let formant_settings = FormantSettings::default();
        let muscle_names = model.muscle_names();
        let mut forward = ModelForward {
            model,
            grid,
            tract_settings,
            statics,
            transfer,
            formant_settings,
            muscle_names,
            group: WARM_GROUP,
            fingerprint: 0,
        };
        forward.fingerprint = forward.compute_fingerprint();
        Ok(forward)
    }

    /// The same model with another warm-start group size (at least 1; 1 solves every entry
    /// from the rest shape). The group size changes the entries, so it is in the fingerprint.
    pub fn with_group_size(mut self, group: usize) -> Result<ModelForward, ModelError> {
        if group == 0 {
            return Err(ModelError::Parameter(
                "warm-start group size must be at least 1".into(),
            ));
        }
        self.group = group;
        self.fingerprint = self.compute_fingerprint();
        Ok(self)
    }

    fn compute_fingerprint(&self) -> u64 {
        let text = format!(
            "vtinv-forward-{FORWARD_REVISION}|speaker={:016x}|model={MODEL_REVISION}|\
             sections={N_SECTIONS}|points={POINT_NAMES:?}|tract={:?}|statics={:?}|\
             transfer={:?}|formants={:?}|group={}",
            self.model.body.speaker_fingerprint,
            self.tract_settings,
            self.statics,
            self.transfer,
            self.formant_settings,
            self.group
        );
        fnv1a64(text.as_bytes())
    }

    /// The tract settings of the area functions.
    pub fn tract_settings(&self) -> &TractSettings {
        &self.tract_settings
    }

    /// The forward model of the embedded default speaker.
    pub fn default_male() -> Result<ModelForward, ModelError> {
        Self::new(&Speaker::default_male())
    }

    fn formants(&self, af: &crate::acoustics::AreaFunction) -> Option<([f64; 4], [f64; 4])> {
        self.formants_with(af, None)
    }

    /// Formants and bandwidths (F1-F4) of `af`: the full search, or with `near` (the F1-F4
    /// of a nearby tract) [`FormantSolver::formants_near`] (`None` if that fails).
    fn formants_with(
        &self,
        af: &crate::acoustics::AreaFunction,
        near: Option<&[f64; N_FORMANTS]>,
    ) -> Option<([f64; 4], [f64; 4])> {
        SOLVER.with(|cell| {
            let mut slot = cell.borrow_mut();
            if slot.is_none() {
                *slot = FormantSolver::new(self.transfer, self.formant_settings).ok();
            }
            let solver = slot.as_mut()?;
            let f = match near {
                None => solver.formants(af),
                Some(near) => solver.formants_near(af, near)?,
            };
            let (fr, bw) = (f.frequencies(), f.bandwidths());
            if fr.len() < N_FORMANTS {
                return None;
            }
            let mut a = [0.0; N_FORMANTS];
            let mut b = [0.0; N_FORMANTS];
            a.copy_from_slice(&fr[..N_FORMANTS]);
            b.copy_from_slice(&bw[..N_FORMANTS]);
            Some((a, b))
        })
    }

    fn failed(&self, flags: u32) -> EntryData {
        EntryData {
            areas: vec![0.0; N_SECTIONS],
            length_cm: 0.0,
            formants: [0.0; N_FORMANTS],
            bandwidths: [0.0; N_FORMANTS],
            points_mm: vec![[0.0, 0.0]; POINT_NAMES.len()],
            flags: Flags(flags),
        }
    }
}

/// The default sampling specification for a forward model's layout and its speaker's
/// antagonist pairs (see the module docs).
pub fn default_sampling(
    layout: &EntryLayout,
    speaker: &Speaker,
) -> Result<SamplingSpec, super::CodebookError> {
    let n = layout.muscle_names.len();
    let mut spec = SamplingSpec::uniform(n);
    for (i, name) in layout.muscle_names.iter().enumerate() {
        if PASSIVE_MUSCLES.contains(&name.as_str()) {
            spec.ranges[i] = [0.0, 0.0];
        } else if JAW_CLOSERS.contains(&name.as_str()) {
            spec.ranges[i] = [0.0, JAW_CLOSER_MAX];
        }
    }
    let pairs: Vec<(&str, &str)> = speaker
        .antagonists
        .iter()
        .map(|[a, b]| (a.as_str(), b.as_str()))
        .collect();
    let mut spec = spec.with_antagonists_by_name(layout, &pairs)?;
    let mut maps = Vec::new();
    for (label, pairs) in VOWEL_CENTRES {
        let mut m = vec![0.0; n];
        for &(name, v) in pairs {
            let i = layout.muscle_index(name).ok_or_else(|| {
                super::CodebookError::Spec(format!(
                    "vowel centre {label:?}: unknown muscle {name:?}"
                ))
            })?;
            m[i] = v;
        }
        maps.push(m);
    }
    spec.centres = SpeechCentres {
        maps,
        fraction: CENTRE_FRACTION,
        radius: CENTRE_RADIUS,
    };
    Ok(spec)
}

impl ForwardModel for ModelForward {
    fn layout(&self) -> EntryLayout {
        EntryLayout {
            muscle_names: self.muscle_names.clone(),
            point_names: POINT_NAMES.iter().map(|s| s.to_string()).collect(),
            n_sections: N_SECTIONS,
        }
    }

    fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    fn evaluate(&self, map: &[f64]) -> EntryData {
        self.evaluate_from(map, None).0
    }

    fn group_size(&self) -> usize {
        self.group
    }

    /// Warm starts inside the group, in the order of Prim's algorithm from the rest MAP: the
    /// next entry solved is the unsolved one nearest (Euclidean, MAP space) to the rest MAP or
    /// to an already converged entry, and its static solve starts from that one's equilibrium.
    /// Ties go to the lower entry. Non-converged shapes are never used as starts.
    fn evaluate_group(&self, maps: &[Vec<f64>]) -> Vec<EntryData> {
        let n = maps.len();
        let dist2 =
            |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum() };
        // Nearest start of each entry so far: squared distance and the solved entry (None:
        // the rest shape, whose MAP is all zeros).
        let mut best: Vec<f64> = maps.iter().map(|m| m.iter().map(|v| v * v).sum()).collect();
        let mut parent: Vec<Option<usize>> = vec![None; n];
        let mut shapes: Vec<Option<Vec<V3>>> = vec![None; n];
        let mut out: Vec<Option<EntryData>> = vec![None; n];
        for _ in 0..n {
            let mut j = usize::MAX;
            for i in 0..n {
                if out[i].is_none() && (j == usize::MAX || best[i] < best[j]) {
                    j = i;
                }
            }
            let start = parent[j].and_then(|p| shapes[p].as_deref());
            let (data, shape) = self.evaluate_from(&maps[j], start);
            if !data.flags.contains(Flags::NON_CONVERGENCE) {
                for i in 0..n {
                    if out[i].is_none() && i != j {
                        let d = dist2(&maps[i], &maps[j]);
                        if d < best[i] {
                            best[i] = d;
                            parent[i] = Some(j);
                        }
                    }
                }
                shapes[j] = shape;
            }
            out[j] = Some(data);
        }
        out.into_iter()
            .map(|d| d.unwrap_or_else(|| self.failed(Flags::NON_CONVERGENCE)))
            .collect()
    }
}

impl ModelForward {
    /// The tract grid of the area functions.
    pub fn grid(&self) -> &TractGrid {
        &self.grid
    }

    /// The static solver settings of the codebook pipeline.
    pub fn static_settings(&self) -> &StaticSettings {
        &self.statics
    }

    /// Formants and bandwidths (F1-F4, Hz) of an area function with this pipeline's transfer
    /// and formant settings (`None` when fewer than four formants are found).
    pub fn formants_of(
        &self,
        af: &crate::acoustics::AreaFunction,
    ) -> Option<([f64; N_FORMANTS], [f64; N_FORMANTS])> {
        self.formants(af)
    }

    /// [`ModelForward::formants_of`] of a small perturbation of a tract whose F1-F4 are
    /// `near`, by Muller steps from those ([`FormantSolver::formants_near`]: no grid scan,
    /// each formant followed from its own start). `None` when that search fails; the full
    /// search is then the one to use.
    pub fn formants_near_of(
        &self,
        af: &crate::acoustics::AreaFunction,
        near: &[f64; N_FORMANTS],
    ) -> Option<([f64; N_FORMANTS], [f64; N_FORMANTS])> {
        self.formants_with(af, Some(near))
    }

    /// [`ForwardModel::evaluate`] with the static solve started from `initial` (a nearby
    /// equilibrium makes it several times faster); also returns the equilibrium positions
    /// (`None` when the solve failed).
    pub fn evaluate_from(
        &self,
        map: &[f64],
        initial: Option<&[V3]>,
    ) -> (EntryData, Option<Vec<V3>>) {
        let model = &self.model;
        let sol = match static_equilibrium(model, &map.to_vec(), initial, &self.statics) {
            Ok(s) => s,
            Err(_) => return (self.failed(Flags::NON_CONVERGENCE), None),
        };
        let mut flags = 0u32;
        if sol.status != StaticStatus::Converged {
            flags |= Flags::NON_CONVERGENCE;
        }
        if sol.contacts > 0 {
            flags |= Flags::CONTACT;
        }
        let data = self.evaluate_positions(&sol.positions, map, flags);
        (data, Some(sol.positions))
    }

    /// Everything an entry stores, for given node positions (no static solve): area
    /// function, formants, points. `flags` are OR-ed into the result's.
    pub fn evaluate_positions(&self, x: &[V3], map: &[f64], flags: u32) -> EntryData {
        let model = &self.model;
        let mut flags = flags;
        let shape = match self.grid.area_function(model, x, map) {
            Ok(s) => s,
            Err(_) => return self.failed(flags | Flags::NON_CONVERGENCE),
        };
        if shape.contact {
            flags |= Flags::CONTACT;
        }
        let (areas, length_cm) = shape.resampled(N_SECTIONS);
        let mut formants = [0.0; N_FORMANTS];
        let mut bandwidths = [0.0; N_FORMANTS];
        if shape.closure {
            flags |= Flags::CLOSURE;
        } else {
            match area_function_of(&shape)
                .ok()
                .and_then(|af| self.formants(&af))
            {
                Some((f, b)) => {
                    formants = f;
                    bandwidths = b;
                }
                None => flags |= Flags::CLOSURE,
            }
        }
        let named = model.named_points(x);
        let mut points_mm: Vec<[f64; 2]> = MODEL_POINTS[..6]
            .iter()
            .map(|n| {
                named
                    .get(*n)
                    .map(|p| [10.0 * p[0], 10.0 * p[1]])
                    .unwrap_or([f64::NAN, f64::NAN])
            })
            .collect();
        let lp = lip_points(&shape.lips);
        points_mm.push(lp.ul_mm);
        points_mm.push(lp.ll_mm);
        points_mm.push(
            named
                .get(MODEL_POINTS[6])
                .map(|p| [10.0 * p[0], 10.0 * p[1]])
                .unwrap_or([f64::NAN, f64::NAN]),
        );
        EntryData {
            areas,
            length_cm,
            formants,
            bandwidths,
            points_mm,
            flags: Flags(flags),
        }
    }
}
