//! A research harness, not part of `vtinv invert`: inversion through the dynamic model itself,
//! frame by frame, on the model's own speech (README, Inversion → Results, session 14).
//!
//! ```text
//! cargo run --release --example dynamic_tracking                 # the round trip's sequences
//! cargo run --release --example dynamic_tracking -- validation   # two other sequences
//! cargo run --release --example dynamic_tracking -- corpora/arctic_a0007.wav   # real speech
//! ```
//!
//! On a recording there is no truth: only the formant misfits are printed.
//!
//! Each sequence is articulated and synthesised (`inverse::groundtruth`), analysed and
//! inverted as usual. Then the dynamic model starts at the first static frame's shape, and
//! each 10 ms frame's activations, held over the frame's five 2 ms steps, are fitted by the
//! refinement's QP (`inverse::qp`) to the measured formants `LOOKAHEAD` frames ahead, with the
//! activations held that long, plus a shape anchor towards the static inversion's T1-T4 there.
//! The Jacobians are finite differences through the simulation (`Simulator::clone` keeps the
//! factorisation), hence the cost. Prints the T1-T4 error (mm, mean Euclidean distance over the
//! static frames) and the F1-F4 misfit (%) of the static inversion, of the dynamic
//! re-simulation and of this tracking. Settings: environment variables `LOOKAHEAD` (frames,
//! default 3), `EFFORT` (1e-2), `ANCHOR` (per mm² of the mean squared T1-T4 offset, 1e-2).

use vtinv::acoustics::area_function_of;
use vtinv::analysis::{analyse_samples, analyse_wav, AnalysisSettings, ChannelSelect};
use vtinv::codebook::{read, ModelForward};
use vtinv::control::TargetSequence;
use vtinv::inverse::groundtruth::{declining_f0, generate, GroundTruth, ROUND_TRIP_SEQUENCES};
use vtinv::inverse::output::model_points_mm;
use vtinv::inverse::qp::{objective_with_offset, solve_step, Anchor, StepProblem, ANCHOR_DIM};
use vtinv::inverse::{invert, Inversion, InversionSettings, Problem, Source};
use vtinv::model::{Simulator, SimulatorSettings, Speaker, V3};

/// Two sequences no setting was chosen on (u-a-i, o-e-a).
const VALIDATION: [&str; 2] = [
    "hold_ms = 200
[[target]]
time_ms = 0
tongue_dorsum_mm = [-60, 7]
jaw_mm = [-4, -8]
lip_rounding = 0.8
[[target]]
time_ms = 300
tongue_dorsum_mm = [-58, -3]
jaw_mm = [-5, -15]
[[target]]
time_ms = 600
tongue_dorsum_mm = [-45, 13]
jaw_mm = [-3, -5]
",
    "hold_ms = 280
[[target]]
time_ms = 0
tongue_dorsum_mm = [-64, 3]
jaw_mm = [-4, -12]
lip_rounding = 0.6
[[target]]
time_ms = 330
tongue_dorsum_mm = [-48, 10]
jaw_mm = [-3, -8]
[[target]]
time_ms = 700
tongue_tip_mm = [-14, -10]
tongue_dorsum_mm = [-60, -3]
jaw_mm = [-5, -16]
",
];

const TONGUE: [&str; 4] = ["T1", "T2", "T3", "T4"];
/// Simulation steps per analysis frame (10 ms of 2 ms steps).
const STEPS_PER_FRAME: usize = 5;
/// Finite-difference step of the activations.
const FD_STEP: f64 = 0.05;
/// Gauss-Newton steps per frame at most, and the trust region of one.
const GN_STEPS: usize = 3;
const TRUST_RADIUS: f64 = 0.3;
/// Continuity weight towards the previous frame's activations.
const LAMBDA_PREVIOUS: f64 = 2e-3;

type Error = Box<dyn std::error::Error>;
/// A tracked static frame: its index, T1-T4 (mm) and the model's F1-F4 (Hz; `None` when the
/// tracked tract is closed).
type TrackedFrame = (usize, [f64; ANCHOR_DIM], Option<[f64; 4]>);

fn setting(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn tongue_of(points: &std::collections::BTreeMap<String, [f64; 2]>) -> [f64; ANCHOR_DIM] {
    let mut o = [0.0; ANCHOR_DIM];
    for (i, n) in TONGUE.iter().enumerate() {
        o[2 * i] = points[*n][0];
        o[2 * i + 1] = points[*n][1];
    }
    o
}

/// Mean T1-T4 error (mm) and F1-F4 misfit (%) over the static frames.
#[derive(Default)]
struct Score {
    tongue_mm: f64,
    misfit_pct: [f64; 4],
    frames: usize,
    /// Frames with model formants (an open tract).
    with_formants: usize,
}

impl Score {
    fn add(
        &mut self,
        truth: [f64; ANCHOR_DIM],
        est: [f64; ANCHOR_DIM],
        model: Option<[f64; 4]>,
        measured: &[Option<f64>; 4],
    ) {
        for i in 0..4 {
            let t = [truth[2 * i], truth[2 * i + 1]];
            let e = [est[2 * i], est[2 * i + 1]];
            self.tongue_mm += dist(t, e) / 4.0;
        }
        self.frames += 1;
        let Some(model) = model else { return };
        for (q, m) in measured.iter().enumerate() {
            if let Some(m) = m {
                self.misfit_pct[q] += 100.0 * (model[q] - m).abs() / m;
            }
        }
        self.with_formants += 1;
    }

    fn line(&self, what: &str) -> String {
        let n = self.frames.max(1) as f64;
        let m = self.with_formants.max(1) as f64;
        format!(
            "{what}: T1-T4 {:.2} mm, F1-F4 misfit {:.1} / {:.1} / {:.1} / {:.1} % ({} closed)",
            self.tongue_mm / n,
            self.misfit_pct[0] / m,
            self.misfit_pct[1] / m,
            self.misfit_pct[2] / m,
            self.misfit_pct[3] / m,
            self.frames - self.with_formants
        )
    }
}

struct Tracker<'a> {
    fw: &'a ModelForward,
    problem: &'a Problem<'a>,
    weights: [f64; 4],
    lookahead: usize,
    effort: f64,
    anchor: f64,
}

impl Tracker<'_> {
    fn run(&self, sim: &Simulator, map: &[f64], frames: usize) -> Result<Simulator, Error> {
        let mut copy = sim.clone();
        let map = map.to_vec();
        for _ in 0..STEPS_PER_FRAME * frames {
            copy.step(&map)?;
        }
        Ok(copy)
    }

    fn formants(&self, sim: &Simulator, map: &[f64]) -> Option<[f64; 4]> {
        let model = &self.fw.model;
        let shape = self
            .fw
            .grid()
            .area_function(model, sim.positions(), map)
            .ok()?;
        self.fw
            .formants_of(&area_function_of(&shape).ok()?)
            .map(|f| f.0)
    }

    /// The tracked static frames.
    fn track(&self, inv: &Inversion) -> Result<Vec<TrackedFrame>, Error> {
        let model = &self.fw.model;
        let problem = self.problem;
        let names = model.muscle_names();
        let map_of = |k: usize| -> Vec<f64> {
            let a = inv.frames[k].activations.as_ref().expect("static frame");
            names.iter().map(|n| a[n]).collect()
        };
        let Some(first) = inv.frames.iter().position(|f| f.source == Source::Static) else {
            return Ok(Vec::new());
        };
        let start: &[V3] = inv.static_positions[first]
            .as_deref()
            .ok_or("no static shape")?;
        let mut sim = Simulator::from_positions(model, SimulatorSettings::default(), start)?;
        let mut map = map_of(first);
        let free = &problem.free;
        let lower: Vec<f64> = free.iter().map(|&i| problem.lower[i]).collect();
        let upper: Vec<f64> = free.iter().map(|&i| problem.upper[i]).collect();
        let mut out = Vec::new();
        for k in first..inv.frames.len() {
            let ahead = (k + self.lookahead.max(1) - 1).min(inv.frames.len() - 1);
            let span = ahead + 1 - k;
            let target = &inv.frames[ahead];
            if k > first
                && inv.frames[k].source == Source::Static
                && target.source == Source::Static
            {
                let anchor_at = tongue_of(target.points_mm.as_ref().ok_or("no points")?);
                let offset = |s: &Simulator| -> [f64; ANCHOR_DIM] {
                    let p = tongue_of(&model_points_mm(model, s.positions()));
                    std::array::from_fn(|i| p[i] - anchor_at[i])
                };
                let previous: Vec<f64> = free.iter().map(|&i| map[i]).collect();
                let end = self.run(&sim, &map, span)?;
                // A tract closed at the fitted instant has no formants to fit: keep the
                // activations there.
                let mut formants = self.formants(&end, &map).unwrap_or([f64::NAN; 4]);
                let mut off = offset(&end);
                let steps = if formants[0].is_nan() { 0 } else { GN_STEPS };
                for _ in 0..steps {
                    let current: Vec<f64> = free.iter().map(|&i| map[i]).collect();
                    let mut jacobian = vec![[0.0; 4]; free.len()];
                    let mut anchor_jacobian = vec![[0.0; ANCHOR_DIM]; free.len()];
                    for (j, &m) in free.iter().enumerate() {
                        let mut perturbed = map.clone();
                        let h = if perturbed[m] + FD_STEP <= upper[j] {
                            FD_STEP
                        } else {
                            -FD_STEP
                        };
                        perturbed[m] += h;
                        let s = self.run(&sim, &perturbed, span)?;
                        let f = self.formants(&s, &perturbed).unwrap_or(formants);
                        let o = offset(&s);
                        jacobian[j] = std::array::from_fn(|q| (f[q] - formants[q]) / h);
                        anchor_jacobian[j] = std::array::from_fn(|q| (o[q] - off[q]) / h);
                    }
                    let p = StepProblem {
                        current: &current,
                        previous: Some(&previous),
                        lower: &lower,
                        upper: &upper,
                        model_hz: formants,
                        measured_hz: target.formants_measured_hz,
                        jacobian: &jacobian,
                        weights: self.weights,
                        lambda_previous: LAMBDA_PREVIOUS,
                        lambda_effort: self.effort,
                        radius: TRUST_RADIUS,
                        anchor: (self.anchor > 0.0).then_some(Anchor {
                            offset_mm: off,
                            jacobian: &anchor_jacobian,
                            weight: self.anchor,
                        }),
                        jaw_limit: None,
                    };
                    let before = objective_with_offset(&p, &formants, &current, Some(&off));
                    let step = solve_step(&p)?;
                    let mut trial = map.clone();
                    for (j, &m) in free.iter().enumerate() {
                        trial[m] = (map[m] + step.delta[j]).clamp(lower[j], upper[j]);
                    }
                    let s = self.run(&sim, &trial, span)?;
                    let Some(f) = self.formants(&s, &trial) else {
                        break;
                    };
                    let o = offset(&s);
                    let trial_free: Vec<f64> = free.iter().map(|&i| trial[i]).collect();
                    let after = objective_with_offset(&p, &f, &trial_free, Some(&o));
                    if after >= before {
                        break;
                    }
                    (map, formants, off) = (trial, f, o);
                    if after > 0.9 * before {
                        break;
                    }
                }
            }
            // Commit one frame of the chosen activations (unvoiced frames keep the last ones).
            if k > first {
                sim = self.run(&sim, &map, 1)?;
            }
            if inv.frames[k].source == Source::Static {
                let points = tongue_of(&model_points_mm(model, sim.positions()));
                out.push((k, points, self.formants(&sim, &map)));
            }
        }
        Ok(out)
    }
}

fn main() -> Result<(), Error> {
    let arg = std::env::args().nth(1);
    let round_trip = ROUND_TRIP_SEQUENCES.map(|(_, toml)| toml);
    let sequences: &[&str] = match arg.as_deref() {
        Some("validation") => &VALIDATION,
        None | Some("round-trip") => &round_trip,
        Some(wav) if wav.ends_with(".wav") => &[],
        Some(other) => {
            return Err(format!("unknown set {other:?} (round-trip, validation or a .wav)").into())
        }
    };
    let speaker = Speaker::default_male();
    let fw = ModelForward::new(&speaker)?;
    let cb =
        read(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("codebooks/default.vtcb"))?;
    let problem = Problem::new(&fw, &speaker, &cb)?;
    let settings = InversionSettings::default();
    let tracker = Tracker {
        fw: &fw,
        problem: &problem,
        weights: settings.formant_weights,
        lookahead: setting("LOOKAHEAD", 3.0) as usize,
        effort: setting("EFFORT", 1e-2),
        anchor: setting("ANCHOR", 1e-2),
    };
    if sequences.is_empty() {
        let wav = arg.unwrap_or_default();
        let (track, _) = analyse_wav(
            std::path::Path::new(&wav),
            ChannelSelect::Mix,
            &AnalysisSettings::default(),
        )?;
        let inv = invert(&problem, &track, &settings, &|_, _, _| {})?;
        let started = std::time::Instant::now();
        let tracked = tracker.track(&inv)?;
        let seconds = started.elapsed().as_secs_f64();
        let (mut fixed, mut resim, mut dynamic) =
            (Score::default(), Score::default(), Score::default());
        let nowhere = [0.0; ANCHOR_DIM];
        for (k, _, formants) in tracked {
            let f = &inv.frames[k];
            let measured = &f.formants_measured_hz;
            fixed.add(nowhere, nowhere, f.formants_model_hz, measured);
            if let Some(d) = &f.dynamic {
                resim.add(nowhere, nowhere, d.formants_model_hz, measured);
            }
            dynamic.add(nowhere, nowhere, formants, measured);
        }
        println!(
            "{wav}: {} static frames (no truth: T1-T4 errors are 0)",
            fixed.frames
        );
        println!("  {}", fixed.line("static inversion"));
        println!("  {}", resim.line("dynamic re-simulation"));
        println!(
            "  {} ({seconds:.1} s)",
            dynamic.line("frame-by-frame dynamic tracking")
        );
        return Ok(());
    }
    for text in sequences {
        let seq = TargetSequence::from_toml(text, &speaker)?;
        let gt: GroundTruth = generate(&fw, &seq, &declining_f0(120.0), 16000)?;
        let samples: Vec<f64> = gt.samples.iter().map(|&v| v as f64).collect();
        let track = analyse_samples(&samples, 16000, &AnalysisSettings::default())?;
        let inv = invert(&problem, &track, &settings, &|_, _, _| {})?;
        let started = std::time::Instant::now();
        let tracked = tracker.track(&inv)?;
        let seconds = started.elapsed().as_secs_f64();
        let (mut fixed, mut resim, mut dynamic) =
            (Score::default(), Score::default(), Score::default());
        for (k, points, formants) in tracked {
            let f = &inv.frames[k];
            let truth = tongue_of(&gt.points_mm_at(&fw, f.time_s));
            let measured = &f.formants_measured_hz;
            let est = tongue_of(f.points_mm.as_ref().ok_or("no points")?);
            fixed.add(truth, est, f.formants_model_hz, measured);
            if let Some(d) = &f.dynamic {
                resim.add(
                    truth,
                    tongue_of(&d.points_mm),
                    d.formants_model_hz,
                    measured,
                );
            }
            dynamic.add(truth, points, formants, measured);
        }
        println!("{} static frames", fixed.frames);
        println!("  {}", fixed.line("static inversion"));
        println!("  {}", resim.line("dynamic re-simulation"));
        println!(
            "  {} ({seconds:.1} s)",
            dynamic.line("frame-by-frame dynamic tracking")
        );
    }
    Ok(())
}
