//! Targets from the static trajectory, and the dynamic model driven through them.
//!
//! 1. **Steady states.** Within each voiced run of refined frames, the articulatory speed
//!    (tongue tip T1, dorsum T3, jaw MNI) is smoothed over 3 frames; its local minima at
//!    least [`MIN_TARGET_SPACING_S`] apart, plus each run's first and last frame, are the
//!    target instants `t_i`.
//! 2. **Targets.** Each instant gives one target of the three control points (the static
//!    positions at `t_i`) and a lip rounding (the static OO activation); optionally the
//!    static MAP at `t_i` as the target's feed-forward activation
//!    ([`InversionSettings::dynamic_feedforward`], off by default). The controller lags its targets, so the
//!    target is switched on [`TARGET_LEAD_S`] before `t_i`.
//! 3. **Analysis by synthesis.** The model is simulated through the sequence
//!    ([`crate::control::articulate`]), the re-simulated control points at each `t_i` are
//!    compared with the static ones, and each target moves by the difference (at most
//!    [`MAX_CORRECTION_CM`] per iteration) to compensate undershoot; repeated
//!    `dynamic_iterations` times. The last run's formants and points are reported per frame
//!    under `dynamic`.
//!
//! The re-simulated model has a tooth stop ([`crate::model::ToothStop`] at the tract's
//! occlusion limit, [`TOOTH_STOP_STIFFNESS`]) unless the jaw is allowed through the teeth:
//! without it the paper's jaw closes through the upper teeth (64 of arctic_a0007's 396
//! frames before session 20). The controller's muscle workspace stays the one of the model
//! without the stop (its probe of a jaw closer would end on the stop and understate the
//! muscle; measured with the stopped workspace, the round trip's dynamic e-o error was 2.51
//! mm, with this one 2.40 mm, without any stop 2.36 mm).

use super::output::{mean_errors_pct, DynamicFrame, Inversion, TargetOut, OUTPUT_POINTS};
use super::refine::RefinedFrame;
use super::{InverseError, InversionSettings, Problem, Progress};
use crate::acoustics::area_function_of;
use crate::analysis::Track;
use rayon::prelude::*;
use std::sync::Arc;

use crate::control::{
    articulate_at, ArticulationFrame, ControlPoint, ControllerSettings, MuscleWorkspace,
    PhoneTarget, TargetSequence, TimedTarget,
};
use crate::model::lips::lip_points;
use crate::model::V3;

/// Shortest interval between two targets (s).
pub const MIN_TARGET_SPACING_S: f64 = 0.06;
/// The target is commanded this long before the instant it should be reached (s). The
/// controlled model needs about 0.3 s to settle a 1 cm move (issue 5), so it lags fast
/// speech. Measured in session 6 (scan with feed-forward targets): 0.04 -> 0.1 s lowered
/// the re-simulated F1-F3 misfit on arctic_a0007 from 31.0 / 21.3 / 14.5 % to 28.2 / 20.9 /
/// 13.6 % and the dynamic T1-T4 error on the tuning sequences 3.15 -> 2.90 mm (0.02: 3.24,
/// 0.07: 3.00, 0.13: 2.87, 0.16: 2.99 mm; arctic F1 worse again from 0.13). With solved
/// holds (the default) 0.1 s gives 28.5 / 21.0 / 13.6 % and 2.75 mm (0.04 s: 30.8 / 21.1 /
/// 14.5 % and 3.08 mm).
pub const TARGET_LEAD_S: f64 = 0.1;
/// Largest correction of a target per analysis-by-synthesis iteration (cm).
pub const MAX_CORRECTION_CM: f64 = 0.5;

const CONTROL: [(ControlPoint, &str); 3] = [
    (ControlPoint::TongueTip, "T1"),
    (ControlPoint::TongueDorsum, "T3"),
    (ControlPoint::Jaw, "MNI"),
];

/// A target instant: frame index and the static positions (cm) of the control points.
#[derive(Debug, Clone)]
struct Instant {
    frame: usize,
    time_s: f64,
    points_cm: [[f64; 2]; 3],
    rounding: f64,
    /// The static MAP at the instant (the feed-forward of its target).
    map: Vec<f64>,
    /// The static shape at the instant (where its hold's static solves start).
    shape: Arc<Vec<V3>>,
}

fn instants(
    problem: &Problem<'_>,
    track: &Track,
    refined: &[Option<RefinedFrame>],
) -> Vec<Instant> {
    let layout = problem.codebook.layout();
    let idx: Vec<usize> = CONTROL
        .iter()
        .map(|(_, n)| layout.point_index(n).expect("codebook has T1, T3, MNI"))
        .collect();
    let oo = layout.muscle_index("OO");
    let inst = |t: usize, r: &RefinedFrame| Instant {
        frame: t,
        time_s: track.frames[t].time_s,
        points_cm: [0, 1, 2].map(|k| {
            let p = r.data.points_mm[idx[k]];
            [p[0] / 10.0, p[1] / 10.0]
        }),
        rounding: oo.map_or(0.0, |i| r.map[i]),
        map: r.map.clone(),
        shape: Arc::new(r.positions.clone()),
    };
    // Runs of consecutive refined frames.
    let mut runs: Vec<Vec<usize>> = Vec::new();
    for (t, r) in refined.iter().enumerate() {
        if r.is_some() {
            match runs.last_mut() {
                Some(run) if *run.last().unwrap() + 1 == t => run.push(t),
                _ => runs.push(vec![t]),
            }
        }
    }
    let mut out = Vec::new();
    for run in runs {
        let pts: Vec<Instant> = run
            .iter()
            .map(|&t| inst(t, refined[t].as_ref().unwrap()))
            .collect();
        let n = pts.len();
        let speed: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                if a == b {
                    return 0.0;
                }
                let mut s = 0.0;
                for k in 0..3 {
                    let d0 = pts[b].points_cm[k][0] - pts[a].points_cm[k][0];
                    let d1 = pts[b].points_cm[k][1] - pts[a].points_cm[k][1];
                    s += (d0 * d0 + d1 * d1).sqrt();
                }
                s / (b - a) as f64
            })
            .collect();
        let smooth: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                speed[a..=b].iter().sum::<f64>() / (b - a + 1) as f64
            })
            .collect();
        let mut chosen = vec![0usize];
        for i in 1..n.saturating_sub(1) {
            if smooth[i] <= smooth[i - 1] && smooth[i] < smooth[i + 1] {
                let last = *chosen.last().unwrap();
                if pts[i].time_s - pts[last].time_s >= MIN_TARGET_SPACING_S {
                    chosen.push(i);
                }
            }
        }
        if n > 1 {
            let last = *chosen.last().unwrap();
            if pts[n - 1].time_s - pts[last].time_s >= MIN_TARGET_SPACING_S / 2.0 {
                chosen.push(n - 1);
            } else if chosen.len() > 1 {
                *chosen.last_mut().unwrap() = n - 1;
            }
        }
        out.extend(chosen.into_iter().map(|i| pts[i].clone()));
    }
    out
}

fn sequence_of(
    instants: &[Instant],
    targets: &[[[f64; 2]; 3]],
    end_s: f64,
    feedforward: bool,
) -> TargetSequence {
    let mut seq = Vec::with_capacity(instants.len());
    for (i, (ins, tg)) in instants.iter().zip(targets).enumerate() {
        let t = if i == 0 {
            0.0
        } else {
            (ins.time_s - TARGET_LEAD_S)
                .max(seq.last().map_or(0.0, |s: &TimedTarget| s.time_s) + 1e-3)
        };
        seq.push(TimedTarget {
            time_s: t,
            label: format!("frame {}", ins.frame),
            target: PhoneTarget {
                tongue_tip: Some(tg[0]),
                tongue_dorsum: Some(tg[1]),
                jaw: Some(tg[2]),
                lip_rounding: Some(ins.rounding),
            },
            feedforward: feedforward.then(|| ins.map.clone()),
            warm_start: Some(ins.shape.clone()),
        });
    }
    let last = seq.last().map_or(0.0, |s| s.time_s);
    TargetSequence {
        targets: seq,
        hold_s: (end_s - last).max(0.05),
    }
}

/// Positions of the run at time t (linear interpolation between simulation frames).
fn positions_at(frames: &[ArticulationFrame], t: f64) -> (Vec<V3>, Vec<f64>) {
    let k = frames.partition_point(|f| f.time_s <= t);
    if k == 0 {
        return (frames[0].positions.clone(), frames[0].activations.clone());
    }
    if k >= frames.len() {
        let f = frames.last().unwrap();
        return (f.positions.clone(), f.activations.clone());
    }
    let (a, b) = (&frames[k - 1], &frames[k]);
    let w = ((t - a.time_s) / (b.time_s - a.time_s)).clamp(0.0, 1.0);
    let pos = a
        .positions
        .iter()
        .zip(&b.positions)
        .map(|(p, q)| p + (q - p) * w)
        .collect();
    let act = a
        .activations
        .iter()
        .zip(&b.activations)
        .map(|(p, q)| p + (q - p) * w)
        .collect();
    (pos, act)
}

/// Stiffness of the re-simulation's tooth stop (the model's
/// [`crate::model::params::TOOTH_STOP_STIFFNESS`]).
pub const TOOTH_STOP_STIFFNESS: f64 = crate::model::params::TOOTH_STOP_STIFFNESS;

/// Run the targets + re-simulation stage and write its results into `inversion`.
pub fn resimulate(
    problem: &Problem<'_>,
    track: &Track,
    refined: &[Option<RefinedFrame>],
    inversion: &mut Inversion,
    settings: &InversionSettings,
    progress: Progress<'_>,
) -> Result<(), InverseError> {
    let forward = problem.forward;
    // The re-simulated jaw is stopped under the upper teeth unless the inversion lets it
    // through (the static frames are kept out of them the same way).
    let stopped = (settings.keep_jaw_out_of_teeth && settings.dynamic_tooth_stop).then(|| {
        forward
            .model
            .with_tooth_stop(Some(forward.grid().tooth_stop(TOOTH_STOP_STIFFNESS)))
    });
    let model = stopped.as_ref().unwrap_or(&forward.model);
    let ins = instants(problem, track, refined);
    if ins.is_empty() {
        return Ok(());
    }
    // The muscles' linear reach from rest, as without the stop: it stays the controller's
    // model of what each muscle does (a probe activation of a jaw closer would otherwise end
    // on the stop and understate the muscle).
    let workspace = MuscleWorkspace::for_model(&forward.model)?;
    let mut controller = ControllerSettings::default();
    controller.hold.refinements = settings.dynamic_hold_refinements;
    let end_s = track.frames.last().map_or(0.0, |f| f.time_s) + 0.01;
    let mut targets: Vec<[[f64; 2]; 3]> = ins.iter().map(|i| i.points_cm).collect();
    // Times the run is read at: the target instants (corrections) and the frames (results).
    let queries: Vec<f64> = ins
        .iter()
        .map(|i| i.time_s)
        .chain(inversion.frames.iter().map(|f| f.time_s))
        .collect();
    let mut run = Vec::new();
    for it in 0..settings.dynamic_iterations {
        let seq = sequence_of(&ins, &targets, end_s, settings.dynamic_feedforward);
        run = articulate_at(model, &workspace, &seq, controller, &queries)?;
        progress("dynamic", it + 1, settings.dynamic_iterations);
        if it + 1 == settings.dynamic_iterations {
            break;
        }
        for (i, inst) in ins.iter().enumerate() {
            let (x, _) = positions_at(&run, inst.time_s);
            for (k, (c, _)) in CONTROL.iter().enumerate() {
                let p = c.position(model, &x);
                for d in 0..2 {
                    let corr =
                        (inst.points_cm[k][d] - p[d]).clamp(-MAX_CORRECTION_CM, MAX_CORRECTION_CM);
                    targets[i][k][d] += corr;
                }
            }
        }
    }
    // Per-frame dynamic results at the analysis frame times (in parallel; each frame's is a
    // pure function of the run).
    let named_idx: Vec<&str> = OUTPUT_POINTS.to_vec();
    let read_out: Vec<DynamicFrame> = inversion
        .frames
        .par_iter()
        .map(|frame| -> Result<DynamicFrame, InverseError> {
            let (x, acts) = positions_at(&run, frame.time_s);
            let shape = forward.grid().area_function(model, &x, &acts)?;
            let formants = if shape.closure {
                None
            } else {
                area_function_of(&shape)
                    .ok()
                    .and_then(|af| forward.formants_of(&af))
                    .map(|(f, _)| f)
            };
            let lp = lip_points(&shape.lips);
            let mut pts = super::output::model_points_mm(model, &x);
            pts.insert("UL".into(), lp.ul_mm);
            pts.insert("LL".into(), lp.ll_mm);
            pts.retain(|k, _| named_idx.contains(&k.as_str()));
            Ok(DynamicFrame {
                formants_model_hz: formants,
                points_mm: pts,
                jaw_through_teeth_mm: 10.0 * forward.grid().jaw_through_teeth_cm(&x),
            })
        })
        .collect::<Result<_, _>>()?;
    let mut pairs = Vec::new();
    for (t, (frame, dynamic)) in inversion.frames.iter_mut().zip(read_out).enumerate() {
        if let (Some(f), Some(_)) = (dynamic.formants_model_hz, &refined[t]) {
            pairs.push((f, frame.formants_measured_hz));
        }
        frame.dynamic = Some(dynamic);
    }
    inversion.summary.dynamic_mean_formant_error_pct =
        Some(mean_errors_pct(pairs.iter().map(|(a, b)| (a, b))));
    inversion.summary.dynamic_jaw_through_teeth_frames = Some(
        inversion
            .frames
            .iter()
            .filter_map(|f| f.dynamic.as_ref())
            .filter(|d| d.jaw_through_teeth_mm > super::output::JAW_THROUGH_TEETH_REPORT_MM)
            .count(),
    );
    inversion.targets = ins
        .iter()
        .zip(&targets)
        .flat_map(|(inst, tg)| {
            let time = inst.time_s;
            CONTROL.iter().zip(tg).map(move |((c, _), p)| TargetOut {
                time_s: time,
                control_point: c.name().to_string(),
                x_mm: 10.0 * p[0],
                y_mm: 10.0 * p[1],
            })
        })
        .collect();
    Ok(())
}
