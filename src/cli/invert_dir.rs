//! `vtinv invert --dir DIR --out-dir OUT`: every recording of a folder, several at a time.
//!
//! Each `STEM.wav` is inverted exactly as `vtinv invert STEM.wav --out OUT/STEM.json` would
//! (same settings, its `STEM.lab` or `STEM.TextGrid` found beside it), files in parallel and
//! each inversion parallel inside, so the results do not depend on the thread count.
//! `--tier` applies to the TextGrids (a label problem then skips the file); `.lab` files are
//! read as they are.
//!
//! A file that cannot be inverted (unreadable, not a WAV, too short...) is skipped with its
//! reason in `summary.csv` and on stderr, and the exit code is then 1; when none can be, it
//! is an error (exit 2) and nothing is written. Each file's outputs are moved into place as
//! soon as it is done, so an interrupted run keeps the files it finished; `summary.csv` and
//! `segments.csv` come last. A failure to write an output stops the run (exit 2).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use vtinv::analysis::labels::csv_phone;
use vtinv::codebook::ModelForward;
use vtinv::inverse::{self, Inversion, Problem};
use vtinv::Error;

use super::invert::{Completion, InvertArgs, RunSettings};

/// Header of `summary.csv`: one row per WAV of the folder.
pub const SUMMARY_CSV_HEADER: &str = "file,status,duration_s,frames,voiced_frames,\
inverted_frames,f1_error_pct,f2_error_pct,f3_error_pct,f4_error_pct,vowel_frames,\
vowel_f1_error_pct,vowel_f2_error_pct,vowel_f3_error_pct,vowel_f4_error_pct,\
tongue_uncertainty_mm,formant_scale,formant_scale_estimate,labels,message";

/// The `.wav` entries of `dir` (extension in any case), sorted by name: regular files, and
/// the others (a dangling link, a FIFO, a folder called `x.wav`), which are listed as skipped.
fn folder_wavs(dir: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::InvalidArgument(format!(
            "--dir {}: cannot read the folder: {e}",
            dir.display()
        ))
    })?;
    let (mut files, mut others): (Vec<PathBuf>, Vec<PathBuf>) = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|x| x.to_string_lossy().eq_ignore_ascii_case("wav"))
        })
        .partition(|p| p.is_file());
    files.sort();
    others.sort();
    if files.is_empty() {
        return Err(Error::InvalidArgument(format!(
            "--dir {}: no .wav file in the folder",
            dir.display()
        )));
    }
    Ok((files, others))
}

/// `OUT/STEM.EXT` for `wav`, from the stem's own bytes (a non-UTF-8 name is kept as it is).
fn output_path(out_dir: &Path, wav: &Path, ext: &str) -> PathBuf {
    let mut name = wav.file_stem().unwrap_or(wav.as_os_str()).to_os_string();
    name.push(".");
    name.push(ext);
    out_dir.join(name)
}

/// What one file gave: its rows of the folder's tables (its own outputs are written).
struct FileDone {
    summary_row: String,
    /// Its rows of `segments.csv` (with the file column), when it has labels.
    segment_rows: Vec<u8>,
    inverted_seconds: f64,
    /// Its speaker formant scale estimate is far from the scale used (`Inversion::speaker_note`).
    far_from_model_speaker: bool,
}

/// Why a file gave nothing: its input (the file is skipped), or writing its outputs (the
/// run stops).
enum FileError {
    Input(Error),
    Output(Error),
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.digits$}"))
}

fn summary_row(file: &str, inv: &Inversion, duration_s: f64, labels: Option<&Path>) -> String {
    let s = &inv.summary;
    let mut row = format!(
        "{},ok,{duration_s:.3},{},{},{}",
        csv_phone(file),
        s.frames,
        s.voiced_frames,
        s.refined_frames
    );
    for v in &s.mean_formant_error_pct {
        row += &format!(",{}", fmt_opt(*v, 2));
    }
    match &s.labelled {
        Some(l) => {
            row += &format!(",{}", l.vowel_frames);
            for v in &l.vowel_mean_formant_error_pct {
                row += &format!(",{}", fmt_opt(*v, 2));
            }
        }
        None => row += ",,,,,",
    }
    row += &format!(",{}", fmt_opt(s.mean_tongue_uncertainty_mm, 2));
    row += &format!(
        ",{:.3},{}",
        s.formant_scale,
        fmt_opt(s.formant_scale_estimate, 3)
    );
    let labels = labels.map_or(String::new(), |p| p.display().to_string());
    let note = [s.note.clone(), inv.speaker_note()]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join("; ");
    row += &format!(",{},{}", csv_phone(&labels), csv_phone(&note));
    row
}

fn skipped_row(file: &str, reason: &str) -> String {
    format!(
        "{},skipped{},{}",
        csv_phone(file),
        ",".repeat(17),
        csv_phone(reason)
    )
}

/// The shared part of the run.
struct Shared<'a> {
    args: &'a InvertArgs,
    settings: &'a RunSettings,
    forward: &'a ModelForward,
    problem: &'a Problem<'a>,
    codebook_name: &'a str,
    out_dir: &'a Path,
}

/// Invert one file of the folder and write its outputs.
fn invert_one(sh: &Shared<'_>, wav: &Path, candidates: &[PathBuf]) -> Result<FileDone, FileError> {
    let start = Instant::now();
    let (args, rs) = (sh.args, sh.settings);
    let stem = super::stem_name(wav);
    let input = FileError::Input;
    let info = super::probe_input(wav, &rs.analysis, rs.channel, rs.max_formant.is_none())
        .map_err(input)?;
    let need = if args.tier.is_some() {
        super::LabelNeed::Required
    } else {
        super::LabelNeed::Optional
    };
    let (labels_path, labels) = super::find_labels(
        candidates,
        need,
        info.duration_s(),
        args.tier.as_deref(),
        true,
    )
    .map_err(input)?
    .map_or((None, None), |(p, l)| (Some(p), Some(l)));
    let (track, ceiling) =
        super::analyse_for_inversion(wav, rs.channel, &rs.analysis, rs.max_formant)
            .map_err(input)?;
    let mut inv = inverse::invert(sh.problem, &track, &rs.inversion, &|_, _, _| {})
        .map_err(|e| input(e.into()))?;
    inv.analysis_max_formant_hz = Some(ceiling);
    inv.codebook = sh.codebook_name.to_string();
    if let (Some(labels), Some(path)) = (&labels, &labels_path) {
        inverse::output::label_frames(&mut inv, labels, &path.display().to_string());
    }
    inv.summary.elapsed_s = start.elapsed().as_secs_f64();
    let mut segment_rows = Vec::new();
    if let Some(labels) = &labels {
        let rows = inverse::output::segment_articulation(&inv, labels);
        inverse::output::write_segment_articulation_rows(
            &mut segment_rows,
            &inv,
            &rows,
            Some(&csv_phone(&stem)),
        )
        .expect("writing to memory");
    }
    let output = FileError::Output;
    let mut outputs = super::Outputs::default();
    outputs
        .stage_json(&output_path(sh.out_dir, wav, "json"), &inv)
        .map_err(output)?;
    if args.pictures {
        let svg = super::invert::picture(sh.forward, &inv, wav);
        outputs
            .stage_bytes(&output_path(sh.out_dir, wav, "svg"), svg.as_bytes())
            .map_err(output)?;
    }
    outputs.commit().map_err(output)?;
    Ok(FileDone {
        summary_row: summary_row(&stem, &inv, info.duration_s(), labels_path.as_deref()),
        segment_rows,
        inverted_seconds: info.duration_s(),
        far_from_model_speaker: inv.summary.speaker_mismatch().is_some(),
    })
}

pub fn run(args: &InvertArgs) -> Result<Completion, Error> {
    let start = Instant::now();
    let dir = args.dir.as_deref().expect("run is called with --dir");
    let out_dir = args
        .out_dir
        .as_deref()
        .expect("clap requires --out-dir with --dir");
    let rs = RunSettings::from_args(args)?;
    if out_dir.exists() && !out_dir.is_dir() {
        return Err(Error::InvalidArgument(format!(
            "--out-dir {}: exists and is not a folder",
            out_dir.display()
        )));
    }
    let (wavs, not_files) = folder_wavs(dir)?;
    // Two files whose outputs would have the same name (a.wav and a.WAV).
    let mut stems: Vec<(PathBuf, &Path)> = wavs
        .iter()
        .map(|w| (output_path(Path::new(""), w, "json"), w.as_path()))
        .collect();
    stems.sort();
    for w in stems.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(Error::InvalidArgument(format!(
                "--dir: {} and {} would both be written as {}",
                w[0].1.display(),
                w[1].1.display(),
                w[0].0.display()
            )));
        }
    }
    // No output may be an input (a speaker file called STEM.json in the folder, a link).
    let candidates: Vec<Vec<PathBuf>> = wavs
        .iter()
        .map(|w| {
            if args.no_labels {
                Vec::new()
            } else {
                super::label_candidates(None, w, args.tier.is_some())
            }
        })
        .collect();
    let mut inputs: Vec<(&str, Option<&Path>)> = vec![
        ("--codebook", args.codebook.as_deref()),
        ("--speaker", args.speaker.as_deref()),
    ];
    for (w, c) in wavs.iter().zip(&candidates) {
        inputs.push(("(a WAV of --dir)", Some(w.as_path())));
        inputs.extend(c.iter().map(|p| ("(labels in --dir)", Some(p.as_path()))));
    }
    let mut planned: Vec<PathBuf> = vec![out_dir.join("summary.csv"), out_dir.join("segments.csv")];
    for w in &wavs {
        planned.push(output_path(out_dir, w, "json"));
        if args.pictures {
            planned.push(output_path(out_dir, w, "svg"));
        }
    }
    let outputs_named: Vec<(&str, Option<&Path>)> = planned
        .iter()
        .map(|p| ("(an output of --out-dir)", Some(p.as_path())))
        .collect();
    // The folders this run creates (OUT and any missing parents), innermost first.
    let created: Vec<PathBuf> = out_dir
        .ancestors()
        .take_while(|p| !p.as_os_str().is_empty() && !p.exists())
        .map(Path::to_path_buf)
        .collect();
    let created_out_dir = !created.is_empty();
    if !created_out_dir {
        super::check_files(&inputs, &outputs_named)?;
    }
    // A stem too long for its output's name would stop the run half way (exit 2).
    for p in &planned {
        vtinv::io::check_file_name_length(p)?;
    }
    let pool = super::thread_pool(args.threads)?;
    let speaker = super::load_speaker(args.speaker.as_ref())?;
    let forward = ModelForward::new(&speaker)?;
    let (codebook, codebook_name) =
        super::invert::load_codebook(args.codebook.as_deref(), &forward)?;
    let problem = Problem::new_with(
        &forward,
        &speaker,
        &codebook,
        rs.inversion.keep_jaw_out_of_teeth,
    )?;
    std::fs::create_dir_all(out_dir).map_err(|e| {
        Error::InvalidArgument(format!(
            "--out-dir {}: cannot create it: {e}",
            out_dir.display()
        ))
    })?;
    let remove_created = || {
        // Nothing was written into them (remove_dir refuses a folder that is not empty):
        // leave no trace of the run.
        for dir in &created {
            if std::fs::remove_dir(dir).is_err() {
                break;
            }
        }
    };
    // The folder can be written (before hours of work, not after).
    if let Err(e) = super::Outputs::default()
        .stage_bytes(&out_dir.join(".vtinv-write-test"), b"")
        .map(drop)
    {
        remove_created();
        return Err(e);
    }
    let sh = Shared {
        args,
        settings: &rs,
        forward: &forward,
        problem: &problem,
        codebook_name: &codebook_name,
        out_dir,
    };
    let (done_count, n) = (AtomicUsize::new(0), wavs.len());
    let results: Vec<Result<FileDone, FileError>> = super::run_in(&pool, || {
        wavs.par_iter()
            .zip(&candidates)
            .map(|(wav, c)| {
                let r = invert_one(&sh, wav, c);
                let k = done_count.fetch_add(1, Ordering::Relaxed) + 1;
                if !args.quiet {
                    super::warn(&format!("  [{k}/{n}] {}", wav.display()));
                }
                r
            })
            .collect()
    });
    let mut summary = format!("{SUMMARY_CSV_HEADER}\n");
    let mut segments =
        format!("file,{}\n", inverse::output::segment_articulation_header()).into_bytes();
    let (mut ok, mut seconds) = (0usize, 0.0f64);
    let mut skipped: Vec<String> = Vec::new();
    let mut far: Vec<String> = Vec::new();
    let mut rows: Vec<(PathBuf, Result<FileDone, FileError>)> =
        wavs.iter().cloned().zip(results).collect();
    rows.extend(not_files.iter().map(|p| {
        let why = Error::InvalidArgument(format!("{}: not a regular file", p.display()));
        (p.clone(), Err(FileError::Input(why)))
    }));
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    for (wav, r) in rows {
        let stem = super::stem_name(&wav);
        match r {
            Ok(done) => {
                summary += &done.summary_row;
                segments.extend_from_slice(&done.segment_rows);
                if done.far_from_model_speaker {
                    far.push(stem.clone());
                }
                ok += 1;
                seconds += done.inverted_seconds;
            }
            Err(FileError::Input(e)) => {
                let why = super::error_reason(&e);
                super::warn(&format!("warning: {} skipped: {why}", wav.display()));
                summary += &skipped_row(&stem, &why);
                skipped.push(stem);
            }
            Err(FileError::Output(e)) => {
                // (Removes the folder only if nothing is in it.)
                remove_created();
                return Err(e);
            }
        }
        summary.push('\n');
    }
    if ok == 0 {
        remove_created();
        return Err(Error::InvalidArgument(format!(
            "no file of {} could be inverted (see the warnings above)",
            dir.display()
        )));
    }
    let mut outputs = super::Outputs::default();
    outputs.stage_bytes(&out_dir.join("summary.csv"), summary.as_bytes())?;
    outputs.stage_bytes(&out_dir.join("segments.csv"), &segments)?;
    let elapsed = start.elapsed().as_secs_f64();
    let total = n + not_files.len();
    let mut text = format!(
        "{}: {ok} of {total} files inverted ({seconds:.1} s of audio) into {}\n",
        dir.display(),
        out_dir.display()
    );
    if !skipped.is_empty() {
        text += &format!("  skipped: {}\n", skipped.join(", "));
    }
    if !far.is_empty() {
        text += &format!(
            "  note: the voice of {} looks far from the model speaker's (their speaker formant \
             scale estimate; see summary.csv's message): --formant-scale auto normalises it\n",
            far.join(", ")
        );
    }
    text += &format!(
        "  time taken: {elapsed:.2} s ({:.2} x real time)\n",
        seconds / elapsed.max(1e-9)
    );
    super::print_stdout(&text)?;
    outputs.commit()?;
    Ok(if skipped.is_empty() {
        Completion::All
    } else {
        Completion::Partial
    })
}
