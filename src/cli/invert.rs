//! `vtinv invert`: from a WAV recording to muscle activations, shapes and targets.

use std::path::{Path, PathBuf};
use std::time::Instant;

use vtinv::acoustics::{
    encode_wav, normalize_peak, synthesize, AreaFunction, Section, SynthesisSettings,
};
use vtinv::analysis::{AnalysisSettings, ChannelSelect};
use vtinv::codebook::{self, Codebook, ModelForward};
use vtinv::eval::fixture::{synth_txy, FixtureOptions};
use vtinv::eval::xrmb::{format_txy, Pellet, PelletTrack};
use vtinv::inverse::{self, Inversion, InversionSettings, Problem, Source};
use vtinv::model::render;
use vtinv::svg::{Panel, Svg};
use vtinv::Error;

/// The default codebook, embedded at build time (`codebooks/default.vtcb`), so the binary
/// needs no data files.
pub const DEFAULT_CODEBOOK: &[u8] = include_bytes!("../../codebooks/default.vtcb");

#[derive(clap::Args)]
pub struct InvertArgs {
    /// Input WAV (as for `vtinv formants`).
    #[arg(required_unless_present = "dir", conflicts_with = "dir")]
    pub input: Option<PathBuf>,
    /// Invert every WAV of this folder (STEM.wav, with STEM.lab or STEM.TextGrid beside it
    /// when there are labels), several at a time, into --out-dir: one STEM.json each, a
    /// summary.csv and a segments.csv of the labelled files (a header only when no file has
    /// labels, so that no table of an earlier run is left behind).
    #[arg(long, requires = "out_dir", conflicts_with_all = ["out", "txy", "svg", "wav", "segments", "labels"])]
    pub dir: Option<PathBuf>,
    /// Output folder of --dir (created if missing).
    #[arg(long, requires = "dir")]
    pub out_dir: Option<PathBuf>,
    /// With --dir: also a picture per file (STEM.svg, as --svg draws it).
    #[arg(long, requires = "dir")]
    pub pictures: bool,
    /// Codebook file; default: the embedded copy of codebooks/default.vtcb.
    #[arg(long)]
    pub codebook: Option<PathBuf>,
    /// Result (JSON): per-frame activations, area functions, points, formants; targets.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Points as an XRMB-style .txy file (6866 us frames, micrometres).
    #[arg(long)]
    pub txy: Option<PathBuf>,
    /// Picture: measured vs model formant tracks and midsagittal shapes (SVG).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Resynthesis of the estimate (WAV, 16 kHz).
    #[arg(long)]
    pub wav: Option<PathBuf>,
    /// Worker threads (default: all cores; at most the larger of 256 and 4 x the cores). The
    /// result does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Speaker anatomy (JSON); the codebook must have been built for it.
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Codebook candidates per frame.
    #[arg(long, default_value_t = InversionSettings::default().candidates)]
    pub candidates: usize,
    /// Effort prior of the initial path, per unit of the summed squared activations: among
    /// shapes that fit the formants about equally, prefer the least muscular effort (0: off,
    /// the closest formant fit; see README, Inversion results).
    #[arg(long, default_value_t = InversionSettings::default().path_effort_weight, allow_negative_numbers = true)]
    pub path_effort: f64,
    /// Analysis-by-synthesis iterations of the dynamic re-simulation (0: static only).
    #[arg(long, default_value_t = InversionSettings::default().dynamic_iterations)]
    pub dynamic_iterations: usize,
    /// Speaker normalisation: measured formants are divided by this factor before matching
    /// (a uniform vocal-tract length factor), or `auto` to estimate it in 0.85-1.40 (the
    /// estimate is made and reported either way, with a note when it is far from the scale
    /// used).
    #[arg(long, default_value = "1", allow_negative_numbers = true)]
    pub formant_scale: String,
    /// Maximum formant of the analysis (Hz; 5000 for a typical man, about 5500 for a woman),
    /// or `auto`: the ceiling whose F1-F3 tracks are smoothest, chosen per recording in
    /// 4300-5500 Hz (nearest 5000 among equally smooth ones; opt-in, see README).
    #[arg(long, default_value = "5000", allow_negative_numbers = true)]
    pub max_formant: String,
    /// Analysis frame step (ms).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub step_ms: f64,
    /// Closed-phase refit of the LPC on voiced frames: the fraction of each glottal period
    /// after a closure that the refit uses (0: off, the energy-weighted fit only, closer to
    /// Praat; see README, Formant and F0 analysis).
    #[arg(long, default_value_t = vtinv::analysis::AnalysisSettings::default().formant.closed_phase_fraction, allow_negative_numbers = true)]
    pub closed_phase: f64,
    /// Analyse only this channel (0 = first); default: mix to mono.
    #[arg(long)]
    pub channel: Option<u16>,
    /// Let the inversion close the jaw through the upper teeth, as the mechanical model
    /// allows (off by default: codebook entries with the jaw through the teeth are no
    /// candidates and the refinement keeps the jaw below the occlusion limit; README, "Known
    /// defect"). The formant fit of real speech is closer with it, the jaw impossible.
    #[arg(long)]
    pub allow_jaw_through_teeth: bool,
    /// Phone labels of the recording (Festival .lab, as CMU ARCTIC ships them, or a Praat
    /// TextGrid): the summary then also gives the misfit over the vowel frames and per phone.
    /// Default: the STEM.lab, else STEM.TextGrid file beside the WAV, when there is one.
    #[arg(long, conflicts_with = "no_labels")]
    pub labels: Option<PathBuf>,
    /// The TextGrid tier that holds the phones (default: the tier called "phones", "phone",
    /// "phonemes", "segments" or "MAU", or "SPEAKER - phones", else the only interval tier).
    #[arg(long, conflicts_with = "no_labels")]
    pub tier: Option<String>,
    /// Do not look for a label file beside the WAV.
    #[arg(long)]
    pub no_labels: bool,
    /// Per labelled segment, the static estimate at its midpoint (within its central half):
    /// measured and model F1-F3 and the points (CSV; needs phone labels).
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// How a run ended when it did not fail: every input done, or (`--dir`) some inputs skipped
/// while the others were written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    All,
    Partial,
}

/// The settings of an inversion from the command line (checked).
pub(super) struct RunSettings {
    pub inversion: InversionSettings,
    pub analysis: AnalysisSettings,
    pub channel: ChannelSelect,
    /// The fixed analysis ceiling, or None for `--max-formant auto`.
    pub max_formant: Option<f64>,
}

impl RunSettings {
    pub(super) fn from_args(args: &InvertArgs) -> Result<RunSettings, Error> {
        if !(args.step_ms.is_finite() && args.step_ms >= 1.0 && args.step_ms <= 100.0) {
            return Err(Error::InvalidArgument(format!(
                "--step-ms {}: must be 1-100 ms",
                vtinv::error::compact_number(args.step_ms)
            )));
        }
        let max_formant = super::parse_max_formant(&args.max_formant)?;
        let inversion = InversionSettings {
            candidates: args.candidates,
            path_effort_weight: args.path_effort,
            dynamic_iterations: args.dynamic_iterations,
            formant_scale: parse_scale(&args.formant_scale)?,
            keep_jaw_out_of_teeth: !args.allow_jaw_through_teeth,
            ..Default::default()
        };
        inversion.validate()?;
        let mut analysis = AnalysisSettings::default();
        if let Some(hz) = max_formant {
            analysis.formant.max_formant_hz = hz;
        }
        analysis.formant.time_step_s = args.step_ms / 1000.0;
        analysis.formant.closed_phase_fraction = args.closed_phase;
        analysis.validate()?;
        let channel = args
            .channel
            .map_or(ChannelSelect::Mix, ChannelSelect::Index);
        Ok(RunSettings {
            inversion,
            analysis,
            channel,
            max_formant,
        })
    }
}

pub fn run(args: InvertArgs) -> Result<Completion, Error> {
    // clap's `requires` on --out-dir is not enforced when the positional input is given.
    if args.out_dir.is_some() && args.dir.is_none() {
        return Err(Error::InvalidArgument(
            "--out-dir goes with --dir FOLDER; for one recording give --out, --txy, --svg or \
             --wav"
                .into(),
        ));
    }
    match &args.dir {
        Some(_) => super::invert_dir::run(&args),
        None => run_file(args).map(|()| Completion::All),
    }
}

fn run_file(args: InvertArgs) -> Result<(), Error> {
    let start = Instant::now();
    let RunSettings {
        inversion: settings,
        analysis: analysis_settings,
        channel,
        max_formant,
    } = RunSettings::from_args(&args)?;
    let input = args
        .input
        .clone()
        .expect("clap requires INPUT without --dir");
    let candidates = if args.no_labels {
        Vec::new()
    } else {
        super::label_candidates(args.labels.as_deref(), &input, args.tier.is_some())
    };
    let mut inputs: Vec<(&str, Option<&Path>)> = vec![
        ("INPUT", Some(&input)),
        ("--codebook", args.codebook.as_deref()),
        ("--speaker", args.speaker.as_deref()),
    ];
    inputs.extend(candidates.iter().map(|c| ("--labels", Some(c.as_path()))));
    super::check_files(
        &inputs,
        &[
            ("--out", args.out.as_deref()),
            ("--txy", args.txy.as_deref()),
            ("--svg", args.svg.as_deref()),
            ("--wav", args.wav.as_deref()),
            ("--segments", args.segments.as_deref()),
        ],
    )?;
    if args.segments.is_some() && candidates.is_empty() {
        return Err(super::segments_need_labels(&input, args.no_labels));
    }
    if args.tier.is_some() && candidates.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "--tier names a tier of a TextGrid, but there are no labels: --labels FILE.TextGrid, \
             or {} beside the WAV",
            input.with_extension("TextGrid").display()
        )));
    }
    let pool = super::thread_pool(args.threads)?;
    // Input checks first (WAV, codebook, model), before any work or output.
    let info = super::probe_input(&input, &analysis_settings, channel, max_formant.is_none())?;
    let speaker = super::load_speaker(args.speaker.as_ref())?;
    // A label file that was only found beside the WAV is used if it reads as labels of this
    // recording, unless an option needs labels.
    let need = if args.labels.is_some() || args.segments.is_some() || args.tier.is_some() {
        super::LabelNeed::Required
    } else {
        super::LabelNeed::Optional
    };
    let (labels_path, labels) = super::find_labels(
        &candidates,
        need,
        info.duration_s(),
        args.tier.as_deref(),
        false,
    )?
    .map_or((None, None), |(p, l)| (Some(p), Some(l)));
    let forward = ModelForward::new(&speaker)?;
    let (codebook, codebook_name) = load_codebook(args.codebook.as_deref(), &forward)?;
    let problem = Problem::new_with(
        &forward,
        &speaker,
        &codebook,
        settings.keep_jaw_out_of_teeth,
    )?;
    let work = || -> Result<Inversion, Error> {
        let (track, ceiling) =
            super::analyse_for_inversion(&input, channel, &analysis_settings, max_formant)?;
        let bar = progress_bar(args.quiet);
        let progress = |stage: &str, done: usize, total: usize| {
            if let Some(b) = &bar {
                b.set_length(total as u64);
                b.set_position(done as u64);
                b.set_message(stage.to_string());
            }
        };
        let mut inv = inverse::invert(&problem, &track, &settings, &progress)?;
        inv.analysis_max_formant_hz = Some(ceiling);
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        Ok(inv)
    };
    let mut inv = super::run_in(&pool, work)?;
    inv.codebook = codebook_name;
    if let (Some(labels), Some(path)) = (&labels, &labels_path) {
        inverse::output::label_frames(&mut inv, labels, &path.display().to_string());
    }
    inv.summary.elapsed_s = start.elapsed().as_secs_f64();
    // --txy and --wav can fail on what the inversion found: `outputs` renames the staged
    // files into place only once all of them are written.
    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.out {
        outputs.stage_json(path, &inv)?;
    }
    // Without a voiced frame there are no points and no shapes: the result (with its note)
    // and the picture are written, the point track and the resynthesis are not.
    let nothing_inverted = inv.summary.refined_frames == 0;
    let why_nothing = if inv.summary.voiced_frames == 0 {
        format!("no frame of {} was voiced", input.display())
    } else {
        format!(
            "none of the {} voiced frames of {} could be inverted",
            inv.summary.voiced_frames,
            input.display()
        )
    };
    // (output, why it is not written)
    let mut not_written: Vec<(String, String)> = Vec::new();
    if let Some(path) = &args.txy {
        let what = format!("--txy {}", path.display());
        if nothing_inverted {
            not_written.push((what, why_nothing.clone()));
        } else if let Some(why) = txy_frames_missing(&inv) {
            not_written.push((what, why));
        } else {
            outputs.stage_bytes(path, points_txy(&inv)?.as_bytes())?;
        }
    }
    if let Some(path) = &args.svg {
        outputs.stage_bytes(path, picture(&forward, &inv, &input).as_bytes())?;
    }
    if let (Some(path), Some(labels)) = (&args.segments, &labels) {
        let rows = inverse::output::segment_articulation(&inv, labels);
        outputs.stage(path, |w| {
            inverse::output::write_segment_articulation_csv(w, &inv, &rows)
                .map_err(|e| vtinv::io::IoError::write(path, e).into())
        })?;
    }
    if let Some(path) = &args.wav {
        match resynthesise(path, &inv, info.duration_s())? {
            Some(bytes) => outputs.stage_bytes(path, &bytes)?,
            None => not_written.push((format!("--wav {}", path.display()), why_nothing.clone())),
        }
    }
    for (what, why) in &not_written {
        eprintln!("note: {what} not written: {why}, so there is nothing to write");
    }
    super::print_stdout(&summary(&inv, &input, info.duration_s()))?;
    outputs.commit()
}

pub(super) fn parse_scale(text: &str) -> Result<Option<f64>, Error> {
    if text == "auto" {
        return Ok(None);
    }
    text.parse::<f64>().map(Some).map_err(|_| {
        Error::InvalidArgument(format!(
            "--formant-scale {text:?}: a number (1 = none) or `auto`"
        ))
    })
}

/// The codebook of `--codebook`, or the embedded default; checked against the model.
pub fn load_codebook(
    path: Option<&Path>,
    forward: &ModelForward,
) -> Result<(Codebook, String), Error> {
    use vtinv::codebook::ForwardModel;
    match path {
        Some(p) => Ok((
            codebook::read_expecting(p, forward.fingerprint())?,
            p.display().to_string(),
        )),
        None => {
            let cb = Codebook::decode(Path::new("<embedded default codebook>"), DEFAULT_CODEBOOK)?;
            Ok((cb, "default (embedded codebooks/default.vtcb)".into()))
        }
    }
}

pub(super) fn progress_bar(quiet: bool) -> Option<indicatif::ProgressBar> {
    if quiet {
        return None;
    }
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>8} [{bar:40}] {pos}/{len} frames {elapsed}")
            .ok()?
            .progress_chars("=> "),
    );
    Some(bar)
}

/// The summary printed on stdout.
pub(super) fn summary(inv: &Inversion, input: &Path, duration_s: f64) -> String {
    let mut text = String::new();
    let s = &inv.summary;
    let fmt = |e: &[Option<f64>; 4]| -> String {
        e.iter()
            .map(|v| v.map_or("-".to_string(), |v| format!("{v:.1} %")))
            .collect::<Vec<_>>()
            .join(", ")
    };
    outln!(
        text,
        "{}: {:.2} s, {} frames, {} voiced, {} inverted",
        input.display(),
        duration_s,
        s.frames,
        s.voiced_frames,
        s.refined_frames
    );
    if let Some(hz) = inv.analysis_max_formant_hz {
        outln!(text, "  analysis ceiling (max formant): {hz:.0} Hz");
    }
    if s.formant_scale != 1.0 {
        outln!(text, "  speaker formant scale: {:.3}", s.formant_scale);
    }
    if let Some(note) = inv.speaker_note() {
        outln!(text, "  note: {note}");
    }
    outln!(
        text,
        "  mean formant misfit F1-F4 (static):  {}",
        fmt(&s.mean_formant_error_pct)
    );
    if let Some(d) = &s.dynamic_mean_formant_error_pct {
        outln!(text, "  mean formant misfit F1-F4 (dynamic): {}", fmt(d));
    }
    if let Some(u) = s.mean_tongue_uncertainty_mm {
        outln!(
            text,
            "  shape uncertainty (T1-T4 spread of the codebook shapes that fit the formants as \
             well, within {:.0} %): {u:.1} mm mean (per frame: \"uncertainty\" in --out)",
            100.0 * inv.settings.uncertainty_formant_accuracy
        );
    }
    if !inv.targets.is_empty() {
        outln!(text, "  targets: {}", inv.targets.len() / 3);
    }
    if s.jaw_through_teeth_frames > 0 {
        outln!(
            text,
            "  warning: jaw through the upper teeth in {} of {} static frames (up to {:.1} mm; \
             the area function stops it at occlusion, MNI and the tongue points do not: a \
             known model defect, see README)",
            s.jaw_through_teeth_frames,
            s.refined_frames,
            s.max_jaw_through_teeth_mm
        );
    }
    if s.fast_tongue_transitions > 0 {
        outln!(
            text,
            "  static tongue faster than {:.0} cm/s between {} pairs of consecutive frames (up to \
             {:.0} cm/s): the static frames are fitted one by one to the measured formants, \
             the dynamic re-simulation is the physically possible trajectory",
            vtinv::inverse::output::IMPLAUSIBLE_TONGUE_SPEED_CM_S,
            s.fast_tongue_transitions,
            s.max_tongue_speed_cm_s
        );
    }
    if let Some(n) = s.dynamic_jaw_through_teeth_frames.filter(|&n| n > 0) {
        outln!(
            text,
            "  dynamic re-simulation: jaw through the upper teeth in {n} of {} frames (its \
             tooth stop is off with --allow-jaw-through-teeth; see README)",
            s.frames
        );
    }
    if let Some(l) = &s.labelled {
        outln!(
            text,
            "  vowel frames ({}): {} of {} inverted",
            l.labels,
            l.vowel_frames,
            s.refined_frames
        );
        outln!(
            text,
            "    mean formant misfit F1-F4 over them (static):  {}",
            fmt(&l.vowel_mean_formant_error_pct)
        );
        if let Some(d) = &l.vowel_dynamic_mean_formant_error_pct {
            outln!(
                text,
                "    mean formant misfit F1-F4 over them (dynamic): {}",
                fmt(d)
            );
        }
    }
    if let Some(n) = &s.note {
        outln!(text, "  note: {n}");
    }
    outln!(
        text,
        "  time taken: {:.2} s ({:.2} x real time)",
        s.elapsed_s,
        duration_s / s.elapsed_s.max(1e-9)
    );
    text
}

/// Why a `.txy` of the result would have no frame (`None`: it has some): its frames are on
/// the XRMB clock (multiples of 6866 us), and a recording of a few analysis frames can span
/// none of its ticks.
fn txy_frames_missing(inv: &Inversion) -> Option<String> {
    let iv = vtinv::eval::xrmb::FRAME_INTERVAL_US;
    let (first, last) = (inv.frames.first()?.time_s, inv.frames.last()?.time_s);
    let ticks =
        vtinv::eval::fixture::xrmb_clock(first, last, iv, FixtureOptions::default().start_us);
    ticks.is_none().then(|| {
        format!(
            "the recording's frames ({first:.3}-{last:.3} s) span no XRMB frame (one every \
             {:.3} ms)",
            iv as f64 * 1e-3
        )
    })
}

/// The points of the result as the text of an XRMB-style .txy file.
fn points_txy(inv: &Inversion) -> Result<String, Error> {
    let times: Vec<f64> = inv.frames.iter().map(|f| f.time_s).collect();
    let tracks: Vec<PelletTrack> = Pellet::ALL
        .iter()
        .map(|&p| PelletTrack {
            pellet: p,
            times_s: times.clone(),
            points: inv
                .frames
                .iter()
                .map(|f| {
                    f.points_mm
                        .as_ref()
                        .and_then(|m| m.get(p.name()))
                        .map(|v| [v[0] / 10.0, v[1] / 10.0])
                })
                .collect(),
        })
        .collect();
    if times.is_empty() {
        // Not reached from the command line: a recording without analysis frames is refused.
        return Err(Error::InvalidArgument(
            "--txy: the recording has no analysis frames".into(),
        ));
    }
    let txy = synth_txy(&tracks, &FixtureOptions::default())?;
    Ok(format_txy(&txy)?)
}

/// The resynthesis of the estimate as WAV bytes (`path` names the file in errors); `None`
/// when no frame has a shape (nothing voiced was inverted).
fn resynthesise(path: &Path, inv: &Inversion, duration_s: f64) -> Result<Option<Vec<u8>>, Error> {
    let mut frames: Vec<(f64, AreaFunction)> = Vec::new();
    for f in &inv.frames {
        if let Some(a) = &f.area_function {
            let secs: Vec<Section> = a
                .length_cm
                .iter()
                .zip(&a.area_cm2)
                .map(|(l, s)| Section::new(*l, s.max(0.0)))
                .collect();
            if let Ok(af) = AreaFunction::new(secs) {
                frames.push((f.time_s, af));
            }
        }
    }
    if frames.is_empty() {
        return Ok(None);
    }
    let f0: Vec<(f64, f64)> = inv
        .frames
        .iter()
        .map(|f| (f.time_s, f.f0_hz.unwrap_or(0.0)))
        .collect();
    let f0_at = move |t: f64| -> f64 {
        let k = f0.partition_point(|p| p.0 <= t);
        if k == 0 || k >= f0.len() {
            return 0.0;
        }
        let (a, b) = (f0[k - 1], f0[k]);
        if a.1 <= 0.0 || b.1 <= 0.0 {
            return 0.0;
        }
        a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
    };
    let settings = SynthesisSettings {
        sample_rate_hz: 16000,
        ..Default::default()
    };
    let mut samples = synthesize(&frames, &f0_at, duration_s, &settings)?;
    normalize_peak(&mut samples, 0.9);
    encode_wav(path, &samples, 16000).map(Some)
}

/// With phone labels: vowel segments shaded behind the tracks, every phone written along the
/// top (from the frames' phones; a segment spans its frames, half a frame step either side).
fn phone_segments(svg: &mut Svg, panel: &Panel, inv: &Inversion) {
    let step = match inv.frames.as_slice() {
        [a, b, ..] => b.time_s - a.time_s,
        _ => return,
    };
    let mut runs: Vec<(f64, f64, &str)> = Vec::new();
    for f in &inv.frames {
        let Some(p) = f.phone.as_deref() else {
            continue;
        };
        match runs.last_mut() {
            Some(r) if r.2 == p && f.time_s - r.1 < 1.5 * step => r.1 = f.time_s,
            _ => runs.push((f.time_s, f.time_s, p)),
        }
    }
    let phone_set = inv.summary.labelled.as_ref().map(|l| l.phone_set);
    for &(t0, t1, p) in &runs {
        if phone_set.is_some_and(|set| set.is_vowel(p)) {
            svg.data_rect(
                panel,
                t0 - 0.5 * step,
                panel.y_min,
                t1 + 0.5 * step,
                panel.y_max,
                "#ececec",
            );
        }
    }
    // Two staggered rows, so that the names of short neighbouring segments do not overlap.
    for (i, &(t0, t1, p)) in runs.iter().enumerate() {
        let (x, y) = panel.map(0.5 * (t0 + t1), panel.y_max);
        let row = if i % 2 == 0 { 12.0 } else { 23.0 };
        svg.text(x - 2.5 * p.len() as f64, y + row, 9.0, p);
    }
}

/// Formant tracks (measured dots, model lines) over time, and midsagittal shapes at up to
/// four instants spread over the static frames.
pub(super) fn picture(forward: &ModelForward, inv: &Inversion, input: &Path) -> String {
    let mut svg = Svg::new(1200.0, 640.0);
    let t_end = inv.frames.last().map_or(1.0, |f| f.time_s).max(0.1);
    let tracks = Panel {
        left: 70.0,
        top: 40.0,
        width: 620.0,
        height: 540.0,
        x_min: 0.0,
        x_max: t_end,
        y_min: 0.0,
        y_max: 4500.0,
    };
    svg.axes(
        &tracks,
        "time (s)",
        "frequency (Hz)",
        &format!(
            "{}: measured (dots) and model (lines) F1-F4{}",
            input.display(),
            if inv.frames.iter().any(|f| f.phone.is_some()) {
                ", vowels shaded"
            } else {
                ""
            }
        ),
    );
    phone_segments(&mut svg, &tracks, inv);
    let colours = ["#d62728", "#2ca02c", "#1f77b4", "#9467bd"];
    for k in 0..4 {
        for f in &inv.frames {
            if let (true, Some(m)) = (f.voiced, f.formants_measured_hz[k]) {
                svg.circle(&tracks, f.time_s, m, 1.5, "#888");
            }
        }
        // Model lines, broken where a frame is not static.
        let mut run: Vec<(f64, f64)> = Vec::new();
        for f in &inv.frames {
            match (f.source, f.formants_model_hz) {
                (Source::Static, Some(m)) => run.push((f.time_s, m[k])),
                _ => {
                    if run.len() > 1 {
                        svg.polyline(&tracks, &run, colours[k], 1.5);
                    }
                    run.clear();
                }
            }
        }
        if run.len() > 1 {
            svg.polyline(&tracks, &run, colours[k], 1.5);
        }
    }
    let shapes = Panel::equal_aspect(730.0, 40.0, 440.0, 540.0, (-11.0, 2.0), (-11.0, 3.0));
    svg.axes(
        &shapes,
        "x (cm, anterior)",
        "y (cm)",
        "static shapes (dashed: T1-T4 shape uncertainty)",
    );
    let statics: Vec<usize> = (0..inv.static_positions.len())
        .filter(|&i| inv.static_positions[i].is_some())
        .collect();
    let shape_colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];
    let n = statics.len().min(4);
    for s in 0..n {
        // Centres of n equal parts of the static frames.
        let i = statics[((2 * s + 1) * statics.len() / (2 * n)).min(statics.len() - 1)];
        if let Some(x) = &inv.static_positions[i] {
            render::draw_midsagittal(
                &mut svg,
                &shapes,
                &forward.model,
                x,
                shape_colours[s],
                s == 0,
            );
            // How far the formants leave the tongue points open (Inversion, step 7).
            if let (Some(u), Some(pts)) = (&inv.frames[i].uncertainty, &inv.frames[i].points_mm) {
                for p in ["T1", "T2", "T3", "T4"] {
                    if let (Some(r), Some(xy)) = (u.points_mm.get(p), pts.get(p)) {
                        svg.ring(
                            &shapes,
                            xy[0] / 10.0,
                            xy[1] / 10.0,
                            r / 10.0,
                            shape_colours[s],
                        );
                    }
                }
            }
            svg.legend(
                1000.0,
                60.0 + 16.0 * s as f64,
                shape_colours[s],
                &format!("t = {:.2} s", inv.frames[i].time_s),
            );
        }
    }
    svg.finish()
}
