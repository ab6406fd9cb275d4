//! `vtinv eval`: score an inversion against X-ray microbeam (XRMB) pellet data.
//!
//! One task: `--txy tpNNN.txy` with `--wav` (default: the `.wav` of the same name), the
//! inversion is run on the audio and its points scored; or `--estimate RESULT.json` (an
//! `invert --out` file) is scored as it is. A folder: `--dir SPEAKER_DIR` scores every
//! `tpNNN.txy` with its `tpNNN.wav` in parallel (rayon over tasks; output in name order) and
//! writes the table of `--out-csv`. With `PAL.DAT` (given by `--pal`, or present in the
//! folder) the estimate is mapped into the recorded speaker's frame by a similarity fitted on
//! the palate only; see `vtinv::eval::run` for what is fitted on what.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;

use vtinv::analysis::{self, AnalysisSettings, ChannelSelect};
use vtinv::codebook::{Codebook, ModelForward};
use vtinv::eval::{
    evaluate, folder_listing, format_csv, matching_wav, model_palate, read_pal, read_pha, read_txy,
    Estimate, EvalSettings, Evaluation, PalateInputs, Pellet, Point, TaskFiles, Txy,
};
use vtinv::inverse::{self, InversionSettings, Problem};
use vtinv::model::Speaker;
use vtinv::svg::{Panel, Svg};
use vtinv::Error;

use super::invert::Completion;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Measured pellet trajectories of one task (XRMB .txy).
    #[arg(long, conflicts_with = "dir")]
    pub txy: Option<PathBuf>,
    /// Audio of the task (default: the .wav next to the .txy, same name).
    #[arg(long, conflicts_with = "estimate")]
    pub wav: Option<PathBuf>,
    /// Score this `vtinv invert --out` result instead of running the inversion.
    #[arg(long)]
    pub estimate: Option<PathBuf>,
    /// Score every tpNNN.txy + tpNNN.wav of a speaker folder (with its PAL.DAT, PHA.DAT).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Palate outline of the recorded speaker (XRMB PAL.DAT): align the speakers on it.
    #[arg(long)]
    pub pal: Option<PathBuf>,
    /// Two posterior pharyngeal wall points (XRMB PHA.DAT), added to the alignment.
    #[arg(long)]
    pub pha: Option<PathBuf>,
    /// Report (JSON): alignment, what was fitted on what, scores per pellet (with --dir: an
    /// array, one report per task).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Table of `--dir` (CSV): task,pellet,dim,rmse_mm,r,n_frames.
    #[arg(long)]
    pub out_csv: Option<PathBuf>,
    /// Picture (one task): measured and estimated trajectories per pellet over time (SVG).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Codebook file; default: the embedded copy of codebooks/default.vtcb.
    #[arg(long)]
    pub codebook: Option<PathBuf>,
    /// Speaker anatomy (JSON); the codebook must have been built for it.
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Worker threads (default: all cores; at most the larger of 256 and 4 x the cores). The
    /// result does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Maximum formant of the analysis (Hz), or `auto` (chosen per recording, as `invert`)
    /// [default: 5000].
    #[arg(long, allow_negative_numbers = true)]
    pub max_formant: Option<String>,
    /// Let the inversion close the jaw through the upper teeth (as `invert
    /// --allow-jaw-through-teeth`).
    #[arg(long)]
    pub allow_jaw_through_teeth: bool,
    /// Closed-phase refit of the LPC on voiced frames: the fraction of each glottal period
    /// after a closure that the refit uses (0: off, the energy-weighted fit only, closer to
    /// Praat; see README, Formant and F0 analysis) [default: 0.3].
    #[arg(long, allow_negative_numbers = true)]
    pub closed_phase: Option<f64>,
    /// Nothing on stdout but the summary.
    #[arg(long)]
    pub quiet: bool,
}

/// `--max-formant` as given, or its default.
fn max_formant_arg(args: &EvalArgs) -> &str {
    args.max_formant.as_deref().unwrap_or("5000")
}

struct Shared {
    forward: ModelForward,
    speaker: Speaker,
    /// Loaded only when an inversion is run.
    codebook: Option<Codebook>,
    palate: (Vec<Point>, Vec<Point>),
    /// `--max-formant` (`None`: chosen per recording).
    max_formant: Option<f64>,
    /// `--allow-jaw-through-teeth`.
    allow_jaw_through_teeth: bool,
}

struct Anatomy {
    pal: Option<Vec<Point>>,
    pha: Option<[Point; 2]>,
}

impl Anatomy {
    fn inputs<'a>(&'a self, shared: &'a Shared) -> Option<PalateInputs<'a>> {
        self.pal.as_ref().map(|p| PalateInputs {
            model_palate: &shared.palate.0,
            model_pharynx: &shared.palate.1,
            recorded_palate: p,
            recorded_pharynx: self.pha.as_ref(),
        })
    }
}

/// Runs `eval`; with `--dir`, [`Completion::Partial`] when some tasks were skipped (exit 1).
pub fn run(args: EvalArgs) -> Result<Completion, Error> {
    let start = Instant::now();
    let pool = super::thread_pool(args.threads)?;
    super::parse_max_formant(max_formant_arg(&args))?;
    analysis_settings(&args).validate()?;
    check_files(&args, &[])?;
    let work = || -> Result<(super::Outputs, String, Completion), Error> {
        match (&args.txy, &args.dir) {
            (Some(txy), None) => {
                run_one(&args, txy).map(|(outputs, text)| (outputs, text, Completion::All))
            }
            (None, Some(dir)) => run_dir(&args, dir),
            _ => Err(Error::InvalidArgument(
                "give --txy FILE (one task) or --dir SPEAKER_DIR (a speaker folder)".into(),
            )),
        }
    };
    let (outputs, mut text, completion) = super::run_in(&pool, work)?;
    if !args.quiet {
        outln!(text, "  time taken: {:.2} s", start.elapsed().as_secs_f64());
    }
    super::print_stdout(&text)?;
    outputs.commit()?;
    Ok(completion)
}

/// [`super::check_files`] for the options of `eval`, and `extra` inputs (a folder's files).
fn check_files(args: &EvalArgs, extra: &[(&str, Option<&Path>)]) -> Result<(), Error> {
    // The default audio of one task is read too.
    let default_wav = match (&args.estimate, &args.wav) {
        (None, None) => args.txy.as_deref().and_then(matching_wav),
        _ => None,
    };
    let mut inputs: Vec<(&str, Option<&Path>)> = vec![
        ("--txy", args.txy.as_deref()),
        ("--wav", args.wav.as_deref()),
        ("--estimate", args.estimate.as_deref()),
        ("--pal", args.pal.as_deref()),
        ("--pha", args.pha.as_deref()),
        ("--codebook", args.codebook.as_deref()),
        ("--speaker", args.speaker.as_deref()),
    ];
    inputs.push(("(the .wav of --txy)", default_wav.as_deref()));
    inputs.extend_from_slice(extra);
    super::check_files(
        &inputs,
        &[
            ("--out", args.out.as_deref()),
            ("--out-csv", args.out_csv.as_deref()),
            ("--svg", args.svg.as_deref()),
        ],
    )
}

fn load_shared(args: &EvalArgs, with_codebook: bool) -> Result<Shared, Error> {
    let speaker = super::load_speaker(args.speaker.as_ref())?;
    let forward = ModelForward::new(&speaker)?;
    let codebook = if with_codebook {
        let (cb, _) = super::invert::load_codebook(args.codebook.as_deref(), &forward)?;
        Some(cb)
    } else {
        None
    };
    let palate = model_palate(&forward.model);
    Ok(Shared {
        forward,
        speaker,
        codebook,
        palate,
        max_formant: super::parse_max_formant(max_formant_arg(args))?,
        allow_jaw_through_teeth: args.allow_jaw_through_teeth,
    })
}

fn read_anatomy(pal: Option<&Path>, pha: Option<&Path>) -> Result<Anatomy, Error> {
    let pal = pal.map(read_pal).transpose()?;
    let pha = pha.map(read_pha).transpose()?;
    if pha.is_some() && pal.is_none() {
        return Err(Error::InvalidArgument(
            "--pha needs --pal (the alignment is fitted on the palate)".into(),
        ));
    }
    Ok(Anatomy { pal, pha })
}

fn analysis_settings(args: &EvalArgs) -> AnalysisSettings {
    let mut s = AnalysisSettings::default();
    if let Ok(Some(hz)) = super::parse_max_formant(max_formant_arg(args)) {
        s.formant.max_formant_hz = hz;
    }
    if let Some(f) = args.closed_phase {
        s.formant.closed_phase_fraction = f;
    }
    s
}

/// `--max-formant auto` (the automatic ceiling).
fn auto_ceiling(args: &EvalArgs) -> bool {
    matches!(super::parse_max_formant(max_formant_arg(args)), Ok(None))
}

/// Check a WAV (before any work) and return its duration.
fn probe(wav: &Path, settings: &AnalysisSettings, auto_ceiling: bool) -> Result<f64, Error> {
    let info = analysis::probe_wav(wav)?;
    super::check_rate(settings, auto_ceiling, info.sample_rate_hz)?;
    settings.check_duration(wav, &info)?;
    Ok(info.duration_s())
}

/// Run the inversion on a WAV (no progress output).
fn invert_wav(shared: &Shared, wav: &Path, settings: &AnalysisSettings) -> Result<Estimate, Error> {
    let codebook = shared
        .codebook
        .as_ref()
        .expect("codebook loaded for inversions");
    let problem = Problem::new_with(
        &shared.forward,
        &shared.speaker,
        codebook,
        !shared.allow_jaw_through_teeth,
    )?;
    let (track, _) =
        super::analyse_for_inversion(wav, ChannelSelect::Mix, settings, shared.max_formant)?;
    let inv = inverse::invert(
        &problem,
        &track,
        &InversionSettings {
            keep_jaw_out_of_teeth: !shared.allow_jaw_through_teeth,
            ..Default::default()
        },
        &|_, _, _| {},
    )?;
    if inv.summary.refined_frames == 0 {
        return Err(Error::InvalidArgument(format!(
            "{}: no voiced frame could be inverted, nothing to score",
            wav.display()
        )));
    }
    if let (Some(_), Some(estimate)) = (
        inv.summary.speaker_mismatch(),
        inv.summary.formant_scale_estimate,
    ) {
        eprintln!(
            "warning: {}: speaker formant scale estimate {estimate:.3}: the voice is far from the \
             model speaker's, so the inversion, and its scores, fit it poorly (see the note of \
             `vtinv invert` on this recording)",
            wav.display()
        );
    }
    Ok(Estimate::from_inversion(&inv))
}

/// One task: the staged outputs and the text for stdout.
fn run_one(args: &EvalArgs, txy_path: &Path) -> Result<(super::Outputs, String), Error> {
    if args.out_csv.is_some() {
        return Err(Error::InvalidArgument("--out-csv goes with --dir".into()));
    }
    if args.estimate.is_some()
        && (args.codebook.is_some()
            || args.allow_jaw_through_teeth
            || args.max_formant.is_some()
            || args.closed_phase.is_some()
            || args.threads.is_some())
    {
        return Err(Error::InvalidArgument(
            "--codebook, --allow-jaw-through-teeth, --max-formant, --closed-phase and --threads \
             set up an inversion; --estimate scores one already made (give them to `vtinv \
             invert` instead)"
                .into(),
        ));
    }
    // Every input is read and checked before any work or output.
    let measured = read_txy(txy_path)?;
    let anatomy = read_anatomy(args.pal.as_deref(), args.pha.as_deref())?;
    let settings = analysis_settings(args);
    let mut files = TaskFiles {
        task: super::stem_name(txy_path),
        txy: txy_path.to_path_buf(),
        ..Default::default()
    };
    let shared;
    let estimate = match &args.estimate {
        Some(est) => {
            let e = Estimate::read_json(est)?;
            files.estimate = Some(est.clone());
            // The model is needed for its palate only.
            shared = load_shared(args, false)?;
            e
        }
        None => {
            let wav = match &args.wav {
                Some(w) => w.clone(),
                None => matching_wav(txy_path).ok_or_else(|| {
                    Error::InvalidArgument(format!(
                        "{}: no matching wav ({} not found); give --wav FILE or --estimate \
                         RESULT.json",
                        txy_path.display(),
                        txy_path.with_extension("wav").display()
                    ))
                })?,
            };
            files.audio_duration_s = Some(probe(&wav, &settings, auto_ceiling(args))?);
            files.wav = Some(wav.clone());
            shared = load_shared(args, true)?;
            invert_wav(&shared, &wav, &settings)?
        }
    };
    let ev = evaluate(
        &files,
        &estimate,
        &measured,
        anatomy.inputs(&shared),
        &EvalSettings::default(),
    )?;
    for w in &ev.warnings {
        eprintln!("warning: {w}");
    }
    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.out {
        outputs.stage_json(path, &ev)?;
    }
    if let Some(path) = &args.svg {
        outputs.stage_bytes(path, picture(&ev).as_bytes())?;
    }
    Ok((outputs, task_text(&ev)))
}

/// A speaker folder: the staged outputs and the text for stdout.
fn run_dir(args: &EvalArgs, dir: &Path) -> Result<(super::Outputs, String, Completion), Error> {
    if args.estimate.is_some() || args.wav.is_some() || args.svg.is_some() {
        return Err(Error::InvalidArgument(
            "--estimate, --wav and --svg go with --txy (one task), not --dir".into(),
        ));
    }
    let listing = folder_listing(dir)?;
    let tasks = listing.tasks;
    // A task that cannot be scored (no audio, an unreadable file, silent, nothing voiced) is
    // skipped with its reason; the folder fails only when no task can be scored.
    let mut skipped: Vec<(String, String)> = listing
        .without_wav
        .iter()
        .map(|txy| {
            let name = txy
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (
                name,
                format!(
                    "no matching wav ({} not found)",
                    txy.with_extension("wav").display()
                ),
            )
        })
        .collect();
    let pal = args
        .pal
        .clone()
        .or_else(|| Some(dir.join("PAL.DAT")).filter(|p| p.is_file()));
    let pha = args.pha.clone().or_else(|| {
        pal.as_ref()
            .and(Some(dir.join("PHA.DAT")))
            .filter(|p| p.is_file())
    });
    // No output may be one of the folder's files.
    let mut folder_files: Vec<(&str, Option<&Path>)> =
        vec![("PAL.DAT", pal.as_deref()), ("PHA.DAT", pha.as_deref())];
    for t in &tasks {
        folder_files.push(("(a task of --dir)", Some(&t.txy)));
        folder_files.push(("(a task of --dir)", Some(&t.wav)));
    }
    check_files(args, &folder_files)?;
    let anatomy = read_anatomy(pal.as_deref(), pha.as_deref())?;
    let settings = analysis_settings(args);
    // Read and check every task's files first.
    let mut inputs: Vec<(TaskFiles, Txy)> = Vec::with_capacity(tasks.len());
    for t in &tasks {
        let read = read_txy(&t.txy)
            .map_err(Error::from)
            .and_then(|measured| Ok((measured, probe(&t.wav, &settings, auto_ceiling(args))?)));
        match read {
            Ok((measured, duration)) => {
                let files = TaskFiles {
                    task: t.name.clone(),
                    txy: t.txy.clone(),
                    wav: Some(t.wav.clone()),
                    estimate: None,
                    audio_duration_s: Some(duration),
                };
                inputs.push((files, measured));
            }
            Err(e) => skipped.push((t.name.clone(), super::error_reason(&e))),
        }
    }
    if inputs.is_empty() {
        return Err(no_task_scored(dir, &skipped));
    }
    if anatomy.pal.is_none() {
        eprintln!(
            "warning: {}: no PAL.DAT, scoring in the model frame without speaker alignment",
            dir.display()
        );
    }
    let shared = load_shared(args, true)?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let n = inputs.len();
    let results: Vec<Result<Evaluation, String>> = inputs
        .par_iter()
        .map(|(files, measured)| {
            let wav = files.wav.as_ref().expect("folder tasks have a wav");
            let ev = invert_wav(&shared, wav, &settings).and_then(|est| {
                evaluate(
                    files,
                    &est,
                    measured,
                    anatomy.inputs(&shared),
                    &EvalSettings::default(),
                )
                .map_err(Error::from)
            });
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if !args.quiet {
                eprintln!("  [{k}/{n}] {}", files.task);
            }
            ev.map_err(|e| super::error_reason(&e))
        })
        .collect();
    let mut evals: Vec<Evaluation> = Vec::with_capacity(results.len());
    for ((files, _), r) in inputs.iter().zip(results) {
        match r {
            Ok(ev) => evals.push(ev),
            Err(why) => skipped.push((files.task.clone(), why)),
        }
    }
    skipped.sort();
    for (task, why) in &skipped {
        eprintln!("warning: {task} skipped, not scored: {why}");
    }
    if evals.is_empty() {
        return Err(no_task_scored(dir, &skipped));
    }
    // The cross-validated correction (leave one task out) needs a second task to fit on.
    if evals.len() >= 2 {
        let data: Vec<vtinv::eval::FolderTaskData<'_>> = evals
            .iter()
            .map(|e| vtinv::eval::FolderTaskData {
                task: &e.task,
                aligned: &e.aligned,
                measured: &e.measured,
            })
            .collect();
        // The raw scores stand on their own: a correction that cannot be fitted (too few
        // tongue frames in the other tasks) is left out with a warning, not an error.
        match vtinv::eval::leave_one_task_out(&data, &EvalSettings::default().score) {
            Ok(cv) => {
                for (ev, c) in evals.iter_mut().zip(cv) {
                    ev.cross_validated = Some(c);
                }
            }
            Err(e) => eprintln!("warning: no cross-validated tongue correction: {e}"),
        }
    }
    for ev in &evals {
        for w in &ev.warnings {
            eprintln!("warning: {w}");
        }
    }
    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.out_csv {
        let rows: Vec<(&str, &vtinv::eval::ScoreReport)> =
            evals.iter().map(|e| (e.task.as_str(), &e.scores)).collect();
        outputs.stage_bytes(path, format_csv(&rows).as_bytes())?;
    }
    if let Some(path) = &args.out {
        outputs.stage_json(path, &evals)?;
    }
    let completion = if skipped.is_empty() {
        Completion::All
    } else {
        Completion::Partial
    };
    Ok((outputs, summary_text(dir, &evals, &skipped), completion))
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The report of one task on stdout.
fn task_text(ev: &Evaluation) -> String {
    let mut text = String::new();
    outln!(
        text,
        "{}: {} frames scored against {}",
        ev.task,
        ev.scores.frames_total,
        ev.txy
    );
    match &ev.alignment {
        Some(a) => outln!(
            text,
            "  alignment (palate): scale {:.3}, rotation {:.2} deg, translation ({:.2}, {:.2}) mm, \
             palate residual rms {:.2} mm",
            a.scale, a.rotation_deg, a.translation_mm[0], a.translation_mm[1], a.fit.rms_residual_mm
        ),
        None => outln!(text, "  no alignment (no PAL.DAT): model frame"),
    }
    outln!(
        text,
        "  pellet  frames  rmse_x  rmse_y  r_x     r_y     mean_dist (mm)"
    );
    for p in &ev.scores.pellets {
        outln!(
            text,
            "  {:<6}  {:>6}  {:>6.2}  {:>6.2}  {:>6}  {:>6}  {:>6.2}",
            p.pellet.name(),
            p.frames,
            p.x.rmse_mm,
            p.y.rmse_mm,
            fmt_opt(p.x.r, 3),
            fmt_opt(p.y.r, 3),
            p.mean_distance_mm
        );
    }
    if let Some(d) = &ev.outline_distances {
        for o in d {
            outln!(
                text,
                "  {} to tongue outline: mean {:.2} mm, rms {:.2} mm ({} frames)",
                o.pellet.name(),
                o.mean_mm,
                o.rms_mm,
                o.frames
            );
        }
    }
    outln!(
        text,
        "  T1-T4: mean r {}, mean RMSE {} mm",
        fmt_opt(ev.scores.tongue_mean_r, 3),
        fmt_opt(ev.scores.tongue_mean_rmse_mm, 2)
    );
    let one = [(
        ev.aligned.as_slice(),
        ev.aligned_spreads.as_slice(),
        &ev.measured,
    )];
    uncertainty_line(&mut text, "", &one);
    text
}

/// The T1-T4 line of how the estimate's shape uncertainty foretold its error, when the
/// estimate has one.
fn uncertainty_line(
    text: &mut String,
    scope: &str,
    tasks: &[(
        &[vtinv::eval::PelletTrack],
        &[vtinv::eval::SpreadTrack],
        &vtinv::eval::Txy,
    )],
) {
    let score =
        vtinv::eval::pooled_uncertainty(tasks, &Pellet::TONGUE, &EvalSettings::default().score);
    if let Ok(Some(u)) = score {
        outln!(
            text,
            "  shape uncertainty{scope}, T1-T4: error within {} x the uncertainty in {:.0} % of \
             {} pellet frames (mean uncertainty {:.2} mm, mean error {:.2} mm, r {})",
            vtinv::eval::UNCERTAINTY_COVERAGE_FACTOR,
            100.0 * u.covered,
            u.frames,
            u.mean_uncertainty_mm,
            u.mean_error_mm,
            fmt_opt(u.r, 2)
        );
    }
}

/// The table of a folder on stdout.
/// The error of a folder none of whose tasks could be scored, with every task's reason.
fn no_task_scored(dir: &Path, skipped: &[(String, String)]) -> Error {
    let list: Vec<String> = skipped.iter().map(|(t, w)| format!("{t}: {w}")).collect();
    Error::InvalidArgument(format!(
        "no task of {} could be scored ({})",
        dir.display(),
        list.join("; ")
    ))
}

fn summary_text(dir: &Path, evals: &[Evaluation], skipped: &[(String, String)]) -> String {
    let mut text = String::new();
    outln!(text, "{}: {} tasks", dir.display(), evals.len());
    if !skipped.is_empty() {
        outln!(text, "  skipped (not scored): {}", skipped.len());
    }
    outln!(
        text,
        "  task        T1-T4 mean r   mean RMSE (mm)   corrected: mean r   mean RMSE (mm)"
    );
    for e in evals {
        let cv = e.cross_validated.as_ref().map(|c| &c.scores);
        outln!(
            text,
            "  {:<10}  {:>12}   {:>14}   {:>17}   {:>14}",
            e.task,
            fmt_opt(e.scores.tongue_mean_r, 3),
            fmt_opt(e.scores.tongue_mean_rmse_mm, 2),
            fmt_opt(cv.and_then(|s| s.tongue_mean_r), 3),
            fmt_opt(cv.and_then(|s| s.tongue_mean_rmse_mm), 2)
        );
    }
    let mean = |f: &dyn Fn(&Evaluation) -> Option<f64>| {
        let v: Vec<f64> = evals.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    outln!(
        text,
        "  over tasks, T1-T4: mean r {}, mean RMSE {} mm",
        fmt_opt(mean(&|e| e.scores.tongue_mean_r), 3),
        fmt_opt(mean(&|e| e.scores.tongue_mean_rmse_mm), 2)
    );
    if evals.iter().all(|e| e.cross_validated.is_some()) {
        fn cv(e: &Evaluation) -> Option<&vtinv::eval::ScoreReport> {
            e.cross_validated.as_ref().map(|c| &c.scores)
        }
        outln!(
            text,
            "  with the tongue-region affine correction fitted on the other tasks (leave one \
             task out): mean r {}, mean RMSE {} mm",
            fmt_opt(mean(&|e| cv(e).and_then(|s| s.tongue_mean_r)), 3),
            fmt_opt(mean(&|e| cv(e).and_then(|s| s.tongue_mean_rmse_mm)), 2)
        );
    }
    let tasks: Vec<(&[vtinv::eval::PelletTrack], &vtinv::eval::Txy)> = evals
        .iter()
        .map(|e| (e.aligned.as_slice(), &e.measured))
        .collect();
    if let Ok(p) = vtinv::eval::score_pooled(&tasks, &EvalSettings::default().score) {
        outln!(
            text,
            "  pooled over the {} tasks (r and RMSE per pellet and dimension over all their \
             frames, as the literature reports a test set), T1-T4: mean r {}, mean RMSE {} mm",
            p.tasks,
            fmt_opt(p.tongue_mean_r, 3),
            fmt_opt(p.tongue_mean_rmse_mm, 2)
        );
    }
    let with_spreads: Vec<_> = evals
        .iter()
        .map(|e| {
            (
                e.aligned.as_slice(),
                e.aligned_spreads.as_slice(),
                &e.measured,
            )
        })
        .collect();
    uncertainty_line(
        &mut text,
        &format!(" (pooled over the {} tasks)", evals.len()),
        &with_spreads,
    );
    for (task, why) in skipped {
        outln!(text, "  {task:<10}  skipped: {why}");
    }
    text
}

/// Measured (dots) and estimated (lines) x and y of every pellet over time, mm.
fn picture(ev: &Evaluation) -> String {
    let m = &ev.measured;
    let pellets: Vec<Pellet> = Pellet::ALL
        .into_iter()
        .filter(|p| {
            m.frames.iter().any(|f| f[p.index()].is_some())
                || ev.aligned.iter().any(|t| t.pellet == *p)
        })
        .collect();
    let (row_h, top0, left, width) = (150.0, 50.0, 70.0, 520.0);
    let height = top0 + row_h * pellets.len().max(1) as f64 + 20.0;
    let mut svg = Svg::new(2.0 * (left + width) + 40.0, height);
    let t0 = m.times_s.first().copied().unwrap_or(0.0);
    let t1 = m.times_s.last().copied().unwrap_or(1.0).max(t0 + 0.01);
    svg.text(
        left,
        20.0,
        14.0,
        &format!(
            "{}: measured (dots) and estimated (lines) pellets{}{}",
            ev.task,
            if ev.alignment.is_some() {
                ", aligned on the palate"
            } else {
                ""
            },
            if ev.aligned_spreads.is_empty() {
                ""
            } else {
                "; shaded: the estimate +- its shape uncertainty"
            }
        ),
    );
    for (row, &p) in pellets.iter().enumerate() {
        let est = ev.aligned.iter().find(|t| t.pellet == p);
        for dim in 0..2 {
            let meas: Vec<(f64, f64)> = m
                .times_s
                .iter()
                .zip(&m.frames)
                .filter_map(|(t, f)| f[p.index()].map(|q| (*t, 10.0 * q[dim])))
                .collect();
            let line: Vec<(f64, f64)> = est.map_or(Vec::new(), |e| {
                e.times_s
                    .iter()
                    .zip(&e.points)
                    .filter(|(t, _)| **t >= t0 && **t <= t1)
                    .map(|(t, q)| (*t, q.map_or(f64::NAN, |q| 10.0 * q[dim])))
                    .collect()
            });
            // The estimate +- its shape uncertainty (the 2-D RMS radius, mm), in runs of frames
            // that have both.
            let spread = ev.aligned_spreads.iter().find(|s| s.pellet == p);
            let mut bands: Vec<Vec<(f64, f64, f64)>> = Vec::new();
            if let (Some(e), Some(sp)) = (est, spread) {
                let mut run = Vec::new();
                for ((t, q), u) in e.times_s.iter().zip(&e.points).zip(&sp.spread_cm) {
                    match (q, u) {
                        (Some(q), Some(u)) if *t >= t0 && *t <= t1 => {
                            run.push((*t, 10.0 * q[dim], 10.0 * u))
                        }
                        _ => {
                            if run.len() > 1 {
                                bands.push(std::mem::take(&mut run));
                            }
                            run.clear();
                        }
                    }
                }
                if run.len() > 1 {
                    bands.push(run);
                }
            }
            let band_ends = bands.iter().flatten().flat_map(|&(_, v, u)| [v - u, v + u]);
            let vals = meas
                .iter()
                .chain(&line)
                .map(|v| v.1)
                .chain(band_ends)
                .filter(|v| v.is_finite());
            let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
            let (lo, hi) = if lo.is_finite() {
                let pad = ((hi - lo) * 0.1).max(1.0);
                (lo - pad, hi + pad)
            } else {
                (-1.0, 1.0)
            };
            let panel = Panel {
                left: left + dim as f64 * (left + width + 20.0),
                top: top0 + row as f64 * row_h + 10.0,
                width,
                height: row_h - 60.0,
                x_min: t0,
                x_max: t1,
                y_min: lo,
                y_max: hi,
            };
            svg.axes(
                &panel,
                "time (s)",
                "mm",
                &format!("{} {}", p.name(), if dim == 0 { "x" } else { "y" }),
            );
            for band in &bands {
                let outline: Vec<(f64, f64)> = band
                    .iter()
                    .map(|&(t, v, u)| (t, v + u))
                    .chain(band.iter().rev().map(|&(t, v, u)| (t, v - u)))
                    .collect();
                svg.polygon(&panel, &outline, "none", "#f6d0cc");
            }
            for &(t, v) in &meas {
                svg.circle(&panel, t, v, 1.5, "#888");
            }
            if line.len() > 1 {
                svg.polyline(&panel, &line, "#d62728", 1.5);
            }
        }
    }
    svg.finish()
}
