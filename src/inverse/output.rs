//! The result of an inversion: per-frame activations, shapes and formants, and the targets;
//! serialised as the `invert --out` JSON.

use std::collections::BTreeMap;

use serde::Serialize;

use super::candidates::usable;
use super::refine::RefinedFrame;
use super::uncertainty::ShapeUncertainty;
use super::{InversionSettings, Problem};
use crate::analysis::Track;
use crate::codebook::N_FORMANTS;

/// Where a frame's articulatory numbers come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Refined static equilibrium of this frame (its model formants are computed).
    Static,
    /// Interpolated between the nearest refined frames (unvoiced, pause, or unusable).
    Interpolated,
    /// Nothing to interpolate from (no voiced frame in the recording).
    None,
}

/// Area function: section lengths and areas, glottis first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AreaOut {
    /// Section lengths (cm; equal sections of the tract length, divided by the formant
    /// scale: the speaker's tract).
    pub length_cm: Vec<f64>,
    /// Section areas (cm²), one per section of `length_cm`.
    pub area_cm2: Vec<f64>,
}

/// The dynamic re-simulation at a frame time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DynamicFrame {
    /// F1-F4 (Hz) of the re-simulated tract, times the formant scale (JSON
    /// `dynamic.formants_model_hz`); `None` where the tract is closed or fewer than four
    /// formants are found.
    pub formants_model_hz: Option<[f64; N_FORMANTS]>,
    /// Re-simulated [`OUTPUT_POINTS`] (mm, XRMB incisor frame; JSON `dynamic.points_mm`).
    pub points_mm: BTreeMap<String, [f64; 2]>,
    /// As [`InversionFrame::jaw_through_teeth_mm`], for the re-simulated shape (its jaw is
    /// stopped under the upper teeth, [`super::InversionSettings::dynamic_tooth_stop`], unless
    /// the jaw is allowed through them).
    pub jaw_through_teeth_mm: f64,
}

/// One frame of the result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InversionFrame {
    /// Time of the analysis frame (s from the start of the recording).
    pub time_s: f64,
    /// Voiced per the analysis' pitch path.
    pub voiced: bool,
    /// Where the articulatory numbers of this frame come from.
    pub source: Source,
    /// Measured F0 (Hz; voiced frames only).
    pub f0_hz: Option<f64>,
    /// F1-F4 as tracked from the recording (Hz; not normalised by the formant scale, not
    /// relabelled by a lost-F2 reading); `None` where a track is empty.
    pub formants_measured_hz: [Option<f64>; N_FORMANTS],
    /// Formants of the static equilibrium (only for `source = static`).
    pub formants_model_hz: Option<[f64; N_FORMANTS]>,
    /// Muscle activations (0-1) by muscle name: refined (static) or interpolated; `None`
    /// for `source = none`.
    pub activations: Option<BTreeMap<String, f64>>,
    /// Area function of the static shape, or interpolated; `None` for `source = none`.
    pub area_function: Option<AreaOut>,
    /// T1-T4, MNI, MNM, UL, LL (mm, incisor frame).
    pub points_mm: Option<BTreeMap<String, [f64; 2]>>,
    /// Largest mesh volume error of the static shape (fraction; static frames only).
    pub max_volume_error: Option<f64>,
    /// How far (mm) the static shape's lower incisor tip is above the highest place the
    /// upper teeth allow (static frames only; 0 when it is not). The mechanical model has no
    /// tooth contact: its jaw can close through the teeth, the area function then stops the
    /// jaw at occlusion, but MNI and the tongue points are the mechanical ones (a known
    /// defect; README, "Known defects").
    pub jaw_through_teeth_mm: Option<f64>,
    /// Gauss-Newton steps accepted (static frames only).
    pub refinement_steps: Option<usize>,
    /// How far the formants leave the shape open: the spread of the codebook shapes that
    /// fit this frame's formants about as well as the best (static frames only;
    /// [`super::uncertainty`]).
    pub uncertainty: Option<ShapeUncertainty>,
    /// Dynamic re-simulation at this time (when run).
    pub dynamic: Option<DynamicFrame>,
    /// The phone of the labels (`invert --labels`) whose segment holds this frame's time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phone: Option<String>,
}

/// A control-point target of the dynamic re-simulation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetOut {
    /// Target instant (s): the static frame's time the target should be reached at; it is
    /// commanded [`super::dynamic::TARGET_LEAD_S`] earlier (the first one at 0 s).
    pub time_s: f64,
    /// `tongue_tip`, `tongue_dorsum` or `jaw` ([`crate::control::ControlPoint::name`]).
    pub control_point: String,
    /// Target position after the analysis-by-synthesis corrections (mm, XRMB incisor frame).
    pub x_mm: f64,
    /// See `x_mm`.
    pub y_mm: f64,
}

/// Summary figures.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct InversionSummary {
    /// Analysis frames of the recording (the length of [`Inversion::frames`]).
    pub frames: usize,
    /// Frames the analysis found voiced.
    pub voiced_frames: usize,
    /// Frames with a refined static equilibrium (`source = static`).
    pub refined_frames: usize,
    /// Mean |model - measured| / measured of F1-F4 over refined frames (%), static result.
    pub mean_formant_error_pct: [Option<f64>; N_FORMANTS],
    /// Same for the dynamic re-simulation over the same frames (when run).
    pub dynamic_mean_formant_error_pct: Option<[Option<f64>; N_FORMANTS]>,
    /// Frames whose re-simulated jaw is through the upper teeth (above
    /// [`JAW_THROUGH_TEETH_REPORT_MM`]; when the re-simulation ran).
    pub dynamic_jaw_through_teeth_frames: Option<usize>,
    /// Wall-clock time of the command (s), set by the CLI; 0 from [`super::invert`].
    pub elapsed_s: f64,
    /// Speaker normalisation factor: measured formants were matched after division by it;
    /// model formants are reported multiplied by it and section lengths divided by it (the
    /// speaker's tract is the model's shortened by this factor; shapes and points are the
    /// model anatomy's).
    pub formant_scale: f64,
    /// The speaker formant scale this recording's formants suggest
    /// ([`super::estimate_formant_scale`]), estimated on every inversion whether or not it
    /// was used: the model is one male speaker, and a recording whose estimate is far from
    /// the scale used ([`InversionSummary::speaker_mismatch`]) was most likely inverted with
    /// the wrong tract length. `None` when no frame was usable.
    pub formant_scale_estimate: Option<f64>,
    /// How much better the estimate explains the formants than the scale used: the ratio of
    /// their [`super::formant_scale_cost`]s (at least 1; 1 when the estimate was used).
    /// A far estimate on weak evidence is not reported as a mismatch (see
    /// [`SPEAKER_MISMATCH_EVIDENCE`]).
    pub formant_scale_evidence: Option<f64>,
    /// Static frames whose jaw is through the upper teeth ([`InversionFrame::jaw_through_teeth_mm`]
    /// above [`JAW_THROUGH_TEETH_REPORT_MM`]), and the largest closure of any (mm).
    pub jaw_through_teeth_frames: usize,
    /// Largest [`InversionFrame::jaw_through_teeth_mm`] of any static frame (mm; 0 if none).
    pub max_jaw_through_teeth_mm: f64,
    /// Pairs of consecutive static frames between which the tongue (mean displacement of
    /// T1-T4) moves faster than [`IMPLAUSIBLE_TONGUE_SPEED_CM_S`], and the largest such speed
    /// of any pair (cm/s). Each static frame is fitted to its own measured formants, with only
    /// a weak continuity term; where those jump (tracker errors, consonant releases) the static
    /// tongue can jump too. The dynamic re-simulation is the physically possible trajectory.
    pub fast_tongue_transitions: usize,
    /// The largest tongue speed between any two consecutive static frames, fast or not
    /// (cm/s; 0 when there is no such pair).
    pub max_tongue_speed_cm_s: f64,
    /// Mean over the static frames of their T1-T4 shape uncertainty
    /// ([`InversionFrame::uncertainty`], mm); `None` without static frames.
    pub mean_tongue_uncertainty_mm: Option<f64>,
    /// Why little or nothing was inverted (no voiced frames, none usable, usable frames that
    /// could not be refined); `None` when every usable frame was refined.
    pub note: Option<String>,
    /// The misfits over labelled phones (with phone labels: [`label_frames`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub labelled: Option<LabelledSummary>,
}

/// Misfits over the static frames of labelled phones. The real-speech criterion is
/// on vowel frames: the all-voiced mean of [`InversionSummary::mean_formant_error_pct`] also
/// counts nasals, laterals, glides and releases, which a vowel tract cannot reproduce.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelledSummary {
    /// The label file.
    pub labels: String,
    /// Its alphabet, which decides what a vowel is ([`crate::analysis::labels::PhoneSet`]).
    pub phone_set: crate::analysis::labels::PhoneSet,
    /// Static frames inside a vowel segment ([`crate::analysis::PhoneLabels::is_vowel`]).
    pub vowel_frames: usize,
    /// Mean misfit of F1-F4 (%) over those frames, static result ...
    pub vowel_mean_formant_error_pct: [Option<f64>; N_FORMANTS],
    /// ... and the dynamic re-simulation at the same frames (when run).
    pub vowel_dynamic_mean_formant_error_pct: Option<[Option<f64>; N_FORMANTS]>,
    /// The same per phone (in the alphabet's compared form: ARPAbet in lower case without
    /// stress digits, IPA and SAMPA without stress marks), sorted by phone.
    pub phones: Vec<PhoneMisfit>,
}

/// Misfits over the static frames of one phone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhoneMisfit {
    /// The phone, in its alphabet's compared form.
    pub phone: String,
    /// Whether the alphabet counts it as a vowel.
    pub vowel: bool,
    /// Static frames inside its segments.
    pub frames: usize,
    /// Mean misfit of F1-F4 (%) over those frames, static result.
    pub mean_formant_error_pct: [Option<f64>; N_FORMANTS],
    /// The same for the dynamic re-simulation at those frames (when run).
    pub dynamic_mean_formant_error_pct: Option<[Option<f64>; N_FORMANTS]>,
}

/// The static estimate at one labelled segment: the static frame nearest its midpoint within
/// its central half (`invert --segments`).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentArticulation {
    /// The segment's label, as in the label file.
    pub phone: String,
    /// Whether the labels' alphabet counts it as a vowel.
    pub vowel: bool,
    /// Start of the segment (s).
    pub start_s: f64,
    /// End of the segment (s).
    pub end_s: f64,
    /// Static frames inside the segment.
    pub static_frames: usize,
    /// The frame measured (none when no static frame lies in the central half).
    pub frame: Option<usize>,
}

/// One [`SegmentArticulation`] per segment of `labels`.
pub fn segment_articulation(
    inv: &Inversion,
    labels: &crate::analysis::PhoneLabels,
) -> Vec<SegmentArticulation> {
    labels
        .segments
        .iter()
        .map(|s| {
            let time_of = |f: &InversionFrame| f.time_s;
            let is_static = |f: &InversionFrame| f.source == Source::Static;
            SegmentArticulation {
                phone: s.phone.clone(),
                vowel: labels.is_vowel(&s.phone),
                start_s: s.start_s,
                end_s: s.end_s,
                static_frames: inv.frames[s.frame_range(&inv.frames, time_of)]
                    .iter()
                    .filter(|f| is_static(f))
                    .count(),
                frame: s.measured_frame(&inv.frames, time_of, is_static),
            }
        })
        .collect()
}

/// Write [`segment_articulation`] as CSV: per segment its times, the measured frame's time,
/// measured and model F1-F3 (Hz), the points of [`OUTPUT_POINTS`] (mm, XRMB frame) and then
/// their shape uncertainty (mm, [`super::uncertainty`]); empty fields where no static frame
/// lies in the segment's central half.
pub fn write_segment_articulation_csv<W: std::io::Write + ?Sized>(
    w: &mut W,
    inv: &Inversion,
    segments: &[SegmentArticulation],
) -> std::io::Result<()> {
    writeln!(w, "{}", segment_articulation_header())?;
    write_segment_articulation_rows(w, inv, segments, None)
}

/// The header line of [`write_segment_articulation_csv`].
pub fn segment_articulation_header() -> String {
    let mut header =
        "phone,vowel,start_s,end_s,static_frames,time_s,f1_measured_hz,f2_measured_hz,\
         f3_measured_hz,f1_model_hz,f2_model_hz,f3_model_hz"
            .to_string();
    for p in OUTPUT_POINTS {
        header.push_str(&format!(",{p}_x_mm,{p}_y_mm"));
    }
    for p in OUTPUT_POINTS {
        header.push_str(&format!(",{p}_uncertainty_mm"));
    }
    header
}

/// The rows of [`write_segment_articulation_csv`], each after `first` (a field already in CSV
/// form, e.g. the recording's name in a table of several) when given.
pub fn write_segment_articulation_rows<W: std::io::Write + ?Sized>(
    w: &mut W,
    inv: &Inversion,
    segments: &[SegmentArticulation],
    first: Option<&str>,
) -> std::io::Result<()> {
    let opt =
        |v: Option<f64>, decimals: usize| v.map_or(String::new(), |x| format!("{x:.decimals$}"));
    for s in segments {
        if let Some(field) = first {
            write!(w, "{field},")?;
        }
        let phone = crate::analysis::labels::csv_phone(&s.phone);
        write!(
            w,
            "{phone},{},{:.4},{:.4},{}",
            s.vowel as u8, s.start_s, s.end_s, s.static_frames
        )?;
        let f = s.frame.map(|i| &inv.frames[i]);
        write!(w, ",{}", opt(f.map(|f| f.time_s), 4))?;
        for k in 0..3 {
            write!(w, ",{}", opt(f.and_then(|f| f.formants_measured_hz[k]), 2))?;
        }
        for k in 0..3 {
            write!(
                w,
                ",{}",
                opt(f.and_then(|f| f.formants_model_hz.map(|m| m[k])), 2)
            )?;
        }
        for p in OUTPUT_POINTS {
            let xy = f.and_then(|f| f.points_mm.as_ref()).and_then(|m| m.get(p));
            write!(
                w,
                ",{},{}",
                opt(xy.map(|v| v[0]), 3),
                opt(xy.map(|v| v[1]), 3)
            )?;
        }
        for p in OUTPUT_POINTS {
            let u = f
                .and_then(|f| f.uncertainty.as_ref())
                .and_then(|u| u.points_mm.get(p));
            write!(w, ",{}", opt(u.copied(), 3))?;
        }
        writeln!(w)?;
    }
    Ok(())
}

/// Mark each frame with the phone of its time and summarise the misfits per phone and over
/// the vowels (`name` identifies the labels in the result).
pub fn label_frames(inv: &mut Inversion, labels: &crate::analysis::PhoneLabels, name: &str) {
    for f in inv.frames.iter_mut() {
        f.phone = labels.segment_at(f.time_s).map(|s| s.phone.clone());
    }
    let dynamic_ran = inv.summary.dynamic_mean_formant_error_pct.is_some();
    // Static frames with their normalised phone.
    let labelled: Vec<(String, &InversionFrame)> = inv
        .frames
        .iter()
        .filter(|f| f.source == Source::Static)
        .filter_map(|f| f.phone.as_deref().map(|p| (labels.normalise(p), f)))
        .collect();
    let misfits = |frames: &[&InversionFrame]| {
        let stat = mean_errors_pct(frames.iter().filter_map(|f| {
            f.formants_model_hz
                .as_ref()
                .map(|m| (m, &f.formants_measured_hz))
        }));
        let dynamic = dynamic_ran.then(|| {
            mean_errors_pct(frames.iter().filter_map(|f| {
                f.dynamic
                    .as_ref()
                    .and_then(|d| d.formants_model_hz.as_ref())
                    .map(|m| (m, &f.formants_measured_hz))
            }))
        });
        (stat, dynamic)
    };
    let mut names: Vec<&str> = labelled.iter().map(|(p, _)| p.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    let phones = names
        .iter()
        .map(|&name| {
            let frames: Vec<&InversionFrame> = labelled
                .iter()
                .filter(|(p, _)| p == name)
                .map(|(_, f)| *f)
                .collect();
            let (stat, dynamic) = misfits(&frames);
            PhoneMisfit {
                phone: name.to_string(),
                vowel: labels.is_vowel(name),
                frames: frames.len(),
                mean_formant_error_pct: stat,
                dynamic_mean_formant_error_pct: dynamic,
            }
        })
        .collect();
    let vowels: Vec<&InversionFrame> = labelled
        .iter()
        .filter(|(p, _)| labels.is_vowel(p))
        .map(|(_, f)| *f)
        .collect();
    let (stat, dynamic) = misfits(&vowels);
    let summary = LabelledSummary {
        labels: name.to_string(),
        phone_set: labels.phone_set,
        vowel_frames: vowels.len(),
        vowel_mean_formant_error_pct: stat,
        vowel_dynamic_mean_formant_error_pct: dynamic,
        phones,
    };
    inv.summary.labelled = Some(summary);
}

/// Tongue speed (cm/s, mean of T1-T4 between consecutive static frames) above which the
/// summary counts a transition as implausible: 5 mm per 10 ms frame. Peak tongue speeds
/// measured in speech are of the order of 10-30 cm/s, so this flags only clear artefacts of
/// the per-frame inversion, not fast speech.
pub const IMPLAUSIBLE_TONGUE_SPEED_CM_S: f64 = 50.0;

/// Speeds (cm/s) of the mean T1-T4 displacement between consecutive static frames.
pub fn static_tongue_speeds_cm_s(frames: &[InversionFrame]) -> Vec<f64> {
    let tongue = |f: &InversionFrame| -> Option<Vec<[f64; 2]>> {
        let p = f.points_mm.as_ref()?;
        ["T1", "T2", "T3", "T4"]
            .iter()
            .map(|n| p.get(*n).copied())
            .collect()
    };
    frames
        .windows(2)
        .filter(|w| w[0].source == Source::Static && w[1].source == Source::Static)
        .filter_map(|w| {
            let (a, b) = (tongue(&w[0])?, tongue(&w[1])?);
            let dt = w[1].time_s - w[0].time_s;
            (dt > 0.0).then(|| {
                let mean_mm = a
                    .iter()
                    .zip(&b)
                    .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                    .sum::<f64>()
                    / 4.0;
                0.1 * mean_mm / dt
            })
        })
        .collect()
}

/// The whole result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inversion {
    /// Version of vtinv that wrote the result ([`crate::VERSION`]).
    pub version: String,
    /// The codebook used: its path, or the embedded default's description; set by the CLI
    /// (empty from [`super::invert`]).
    pub codebook: String,
    /// The codebook's model fingerprint (16 hex digits).
    pub codebook_fingerprint: String,
    /// The analysis ceiling (maximum formant, Hz) of the measured tracks, when the caller
    /// analysed the recording (the CLI: chosen per recording unless given).
    pub analysis_max_formant_hz: Option<f64>,
    /// The units of the numbers, in words (for a reader of the JSON).
    pub units: String,
    /// The settings the inversion ran with.
    pub settings: InversionSettings,
    /// Summary figures.
    pub summary: InversionSummary,
    /// One per analysis frame, in time order.
    pub frames: Vec<InversionFrame>,
    /// Control-point targets of the dynamic re-simulation, three per target instant (empty
    /// when it did not run).
    pub targets: Vec<TargetOut>,
    /// Node positions of the static frames (for pictures; not serialised).
    #[serde(skip)]
    pub static_positions: Vec<Option<Vec<crate::model::V3>>>,
}

/// Closures through the teeth (mm) counted in [`InversionSummary::jaw_through_teeth_frames`]:
/// above the refinement's linearisation slack ([`super::refine::JAW_SLACK_CM`]).
pub const JAW_THROUGH_TEETH_REPORT_MM: f64 = 0.1;

/// Codebook point names of the model's named points (T1-T4, MNI, MNM).
pub const MODEL_POINT_NAMES: [(&str, &str); 6] = [
    ("T1", "tongue_tip"),
    ("T2", "tongue_blade"),
    ("T3", "tongue_dorsum"),
    ("T4", "tongue_back"),
    ("MNI", "jaw_incisor"),
    ("MNM", "jaw_molar"),
];

/// The model's tongue and jaw points of configuration `x` under their codebook names (mm,
/// incisor frame).
pub fn model_points_mm(
    model: &crate::model::Model,
    x: &[crate::model::V3],
) -> BTreeMap<String, [f64; 2]> {
    let named = model.named_points(x);
    MODEL_POINT_NAMES
        .iter()
        .filter_map(|(cb, m)| {
            named
                .get(*m)
                .map(|p| (cb.to_string(), [10.0 * p[0], 10.0 * p[1]]))
        })
        .collect()
}

/// Points written to the result (codebook names).
pub const OUTPUT_POINTS: [&str; 8] = ["T1", "T2", "T3", "T4", "MNI", "MNM", "UL", "LL"];

/// Mean relative error (%) of F1-F4 over pairs (model, measured).
pub fn mean_errors_pct<'a>(
    pairs: impl Iterator<Item = (&'a [f64; N_FORMANTS], &'a [Option<f64>; N_FORMANTS])>,
) -> [Option<f64>; N_FORMANTS] {
    let mut sum = [0.0; N_FORMANTS];
    let mut n = [0usize; N_FORMANTS];
    for (m, meas) in pairs {
        for k in 0..N_FORMANTS {
            if let Some(v) = meas[k] {
                sum[k] += 100.0 * (m[k] - v).abs() / v;
                n[k] += 1;
            }
        }
    }
    let mut out = [None; N_FORMANTS];
    for k in 0..N_FORMANTS {
        if n[k] > 0 {
            out[k] = Some(sum[k] / n[k] as f64);
        }
    }
    out
}

fn lerp(a: &[f64], b: &[f64], w: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + (y - x) * w).collect()
}

/// Build the result from the refined frames (static inversion only; targets empty).
pub fn assemble(
    problem: &Problem<'_>,
    track: &Track,
    refined: &[Option<RefinedFrame>],
    settings: &InversionSettings,
) -> Inversion {
    let layout = problem.codebook.layout();
    let point_idx: Vec<(String, usize)> = OUTPUT_POINTS
        .iter()
        .filter_map(|n| layout.point_index(n).map(|i| (n.to_string(), i)))
        .collect();
    let model = &problem.forward.model;
    // Flat per-frame vectors of what interpolates: MAP, points, areas (+ length).
    struct Flat {
        map: Vec<f64>,
        points: Vec<f64>,
        areas: Vec<f64>,
        length: f64,
    }
    let flat: Vec<Option<Flat>> = refined
        .iter()
        .map(|r| {
            r.as_ref().map(|r| Flat {
                map: r.map.clone(),
                points: point_idx
                    .iter()
                    .flat_map(|(_, i)| r.data.points_mm[*i])
                    .collect(),
                areas: r.data.areas.clone(),
                length: r.data.length_cm,
            })
        })
        .collect();
    let known: Vec<usize> = (0..flat.len()).filter(|&i| flat[i].is_some()).collect();
    let mut frames = Vec::with_capacity(track.frames.len());
    for (t, f) in track.frames.iter().enumerate() {
        let base = InversionFrame {
            time_s: f.time_s,
            voiced: f.voiced,
            source: Source::None,
            f0_hz: f.f0_hz,
            formants_measured_hz: f.formants_hz,
            formants_model_hz: None,
            activations: None,
            area_function: None,
            points_mm: None,
            max_volume_error: None,
            jaw_through_teeth_mm: None,
            refinement_steps: None,
            uncertainty: None,
            dynamic: None,
            phone: None,
        };
        let make = |fl: &Flat| {
            let n = fl.areas.len().max(1);
            let points: BTreeMap<String, [f64; 2]> = point_idx
                .iter()
                .enumerate()
                .map(|(k, (name, _))| (name.clone(), [fl.points[2 * k], fl.points[2 * k + 1]]))
                .collect();
            (
                problem.named(&fl.map),
                AreaOut {
                    length_cm: vec![fl.length / n as f64; fl.areas.len()],
                    area_cm2: fl.areas.clone(),
                },
                points,
            )
        };
        let frame = if let (Some(fl), Some(r)) = (&flat[t], &refined[t]) {
            let (acts, area, points) = make(fl);
            let vol = model
                .volume_errors(&r.positions)
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            InversionFrame {
                source: Source::Static,
                formants_model_hz: Some(r.data.formants),
                activations: Some(acts),
                area_function: Some(area),
                points_mm: Some(points),
                max_volume_error: Some(vol),
                jaw_through_teeth_mm: Some(
                    10.0 * problem.forward.grid().jaw_through_teeth_cm(&r.positions),
                ),
                refinement_steps: Some(r.steps),
                ..base
            }
        } else if known.is_empty() {
            base
        } else {
            // Nearest refined frames on each side (hold at the ends).
            let after = known.partition_point(|&k| k < t);
            let (a, b) = match (after.checked_sub(1), known.get(after)) {
                (Some(i), Some(&j)) => (known[i], j),
                (Some(i), None) => (known[i], known[i]),
                (None, Some(&j)) => (j, j),
                (None, None) => unreachable!("known is not empty"),
            };
            let (fa, fb) = (flat[a].as_ref().unwrap(), flat[b].as_ref().unwrap());
            let w = if a == b {
                0.0
            } else {
                (t - a) as f64 / (b - a) as f64
            };
            let fl = Flat {
                map: lerp(&fa.map, &fb.map, w),
                points: lerp(&fa.points, &fb.points, w),
                areas: lerp(&fa.areas, &fb.areas, w),
                length: fa.length + (fb.length - fa.length) * w,
            };
            let (acts, area, points) = make(&fl);
            InversionFrame {
                source: Source::Interpolated,
                activations: Some(acts),
                area_function: Some(area),
                points_mm: Some(points),
                ..base
            }
        };
        frames.push(frame);
    }
    let voiced = track.frames.iter().filter(|f| f.voiced).count();
    let refined_frames = refined.iter().filter(|r| r.is_some()).count();
    let errors = mean_errors_pct(
        refined
            .iter()
            .zip(&track.frames)
            .filter_map(|(r, f)| r.as_ref().map(|r| (&r.data.formants, &f.formants_hz))),
    );
    let through: Vec<f64> = frames
        .iter()
        .filter_map(|f| f.jaw_through_teeth_mm)
        .filter(|&d| d > JAW_THROUGH_TEETH_REPORT_MM)
        .collect();
    let usable_frames = track.frames.iter().filter(|f| usable(f)).count();
    let speeds = static_tongue_speeds_cm_s(&frames);
    let note = if voiced == 0 {
        Some("no voiced frames: nothing to invert (the recording is silent or unvoiced)".into())
    } else if usable_frames == 0 {
        Some(format!(
            "{voiced} voiced frames, but none with F1-F3 measured (the signal is too \
             faint or too noisy for the formant analysis): nothing to invert"
        ))
    } else if refined_frames < usable_frames {
        Some(format!(
            "{} usable voiced frames could not be refined and are interpolated",
            usable_frames - refined_frames
        ))
    } else {
        None
    };
    Inversion {
        version: crate::VERSION.to_string(),
        codebook: String::new(),
        codebook_fingerprint: format!("{:016x}", problem.codebook.header.fingerprint),
        analysis_max_formant_hz: None,
        units: "time s, formants Hz, points mm (incisor frame: x anterior, y up), areas cm2, \
                lengths cm, activations 0-1"
            .into(),
        settings: settings.clone(),
        summary: InversionSummary {
            frames: track.frames.len(),
            voiced_frames: voiced,
            refined_frames,
            mean_formant_error_pct: errors,
            dynamic_mean_formant_error_pct: None,
            dynamic_jaw_through_teeth_frames: None,
            elapsed_s: 0.0,
            formant_scale: 1.0,
            formant_scale_estimate: None,
            formant_scale_evidence: None,
            jaw_through_teeth_frames: through.len(),
            fast_tongue_transitions: speeds
                .iter()
                .filter(|&&v| v > IMPLAUSIBLE_TONGUE_SPEED_CM_S)
                .count(),
            max_tongue_speed_cm_s: speeds.iter().copied().fold(0.0, f64::max),
            mean_tongue_uncertainty_mm: None,
            max_jaw_through_teeth_mm: frames
                .iter()
                .filter_map(|f| f.jaw_through_teeth_mm)
                .fold(0.0, f64::max),
            note,
            labelled: None,
        },
        frames,
        targets: Vec::new(),
        static_positions: refined
            .iter()
            .map(|r| r.as_ref().map(|r| r.positions.clone()))
            .collect(),
    }
}

/// Ratio of the estimated to the used speaker formant scale beyond which
/// [`InversionSummary::speaker_mismatch`] reports it: 12 %, four times the estimator's error
/// on recordings of a known factor (within 3 % for 0.9-1.3, `tests/inverse_speaker_scale.rs`)
/// and well beyond the estimate of the shipped male recording (1.045) and of the model's own
/// speech; an adult female voice is typically 15-20 % above a male one.
pub const SPEAKER_MISMATCH_RATIO: f64 = 1.12;

/// Least [`InversionSummary::formant_scale_evidence`] of a reported mismatch: the estimate
/// must explain the formants at least 10 % better than the scale used. Measured (session
/// 22, scale used 1): arctic_a0007 at 1.15, 1.2, 1.3 and 1.5 times its frequencies 1.23,
/// 1.25, 1.14 and 1.13; the recording as it is 1.07 (estimate 1.045); Fant's /a/ 1.58
/// (estimate 1.025, no mismatch).
pub const SPEAKER_MISMATCH_EVIDENCE: f64 = 1.1;

impl InversionSummary {
    /// The estimated speaker formant scale over the one used, when it lies outside
    /// [1 / [`SPEAKER_MISMATCH_RATIO`], [`SPEAKER_MISMATCH_RATIO`]] on evidence of at least
    /// [`SPEAKER_MISMATCH_EVIDENCE`] (above 1: the recording's tract looks shorter than the
    /// one assumed, as a female or child voice against the male model).
    pub fn speaker_mismatch(&self) -> Option<f64> {
        if self.formant_scale_evidence? < SPEAKER_MISMATCH_EVIDENCE {
            return None;
        }
        let ratio = self.formant_scale_estimate? / self.formant_scale;
        (!(1.0 / SPEAKER_MISMATCH_RATIO..=SPEAKER_MISMATCH_RATIO).contains(&ratio)).then_some(ratio)
    }
}

impl Inversion {
    /// A note for the user when the recording's speaker formant scale estimate is far from
    /// the one used ([`InversionSummary::speaker_mismatch`]): how much shorter or longer the
    /// recording's tract looks, and what to do. An estimate at an end of
    /// [`super::SCALE_RANGE`] is given as a bound (the true factor may lie beyond).
    pub fn speaker_note(&self) -> Option<String> {
        let s = &self.summary;
        let ratio = s.speaker_mismatch()?;
        let estimate = s.formant_scale_estimate?;
        let (lo, hi, step) = super::SCALE_RANGE;
        let bound = if estimate >= hi - step / 2.0 {
            "at least "
        } else if estimate <= lo + step / 2.0 {
            "at most "
        } else {
            ""
        };
        let (pct, which) = if ratio > 1.0 {
            (100.0 * (1.0 - 1.0 / ratio), "shorter")
        } else {
            (100.0 * (1.0 / ratio - 1.0), "longer")
        };
        // A shorter tract's formants also need a higher analysis ceiling.
        let ceiling = if ratio > 1.0 && self.analysis_max_formant_hz.is_none_or(|hz| hz <= 5000.0) {
            " (with --max-formant 5500, the usual analysis ceiling for a woman's voice)"
        } else {
            ""
        };
        let amount = if bound.is_empty() {
            "about"
        } else {
            "at least"
        };
        Some(format!(
            "these formants look like those of a vocal tract {amount} {pct:.0} % {which} than \
             the one assumed (speaker formant scale {bound}{estimate:.3} estimated, {:.3} used; \
             the model is one adult male speaker): the shapes are likely wrong; \
             --formant-scale auto normalises the formants to the estimate{ceiling}",
            s.formant_scale
        ))
    }
}

/// Undo the speaker normalisation for the output: measured formants back to the recording's,
/// model formants times `scale`, section lengths divided by it. (Relative misfits are
/// unchanged by a common factor, so the summary's errors stay valid.)
pub fn unscale(inv: &mut Inversion, track: &Track, scale: f64) {
    inv.summary.formant_scale = scale;
    for (f, orig) in inv.frames.iter_mut().zip(&track.frames) {
        f.formants_measured_hz = orig.formants_hz;
        if let Some(m) = f.formants_model_hz.as_mut() {
            m.iter_mut().for_each(|v| *v *= scale);
        }
        if let Some(a) = f.area_function.as_mut() {
            a.length_cm.iter_mut().for_each(|v| *v /= scale);
        }
        if let Some(d) = f.dynamic.as_mut() {
            if let Some(m) = d.formants_model_hz.as_mut() {
                m.iter_mut().for_each(|v| *v *= scale);
            }
        }
    }
}
