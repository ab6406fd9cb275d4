//! One file per subcommand: argument struct + `run`.

/// `println!` into a `String`, printed at the end with [`print_stdout`] (which reports a
/// failed write instead of panicking); formatting into a `String` cannot fail.
macro_rules! outln {
    ($buf:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($buf, $($arg)*);
    }};
}

pub mod articulate;
pub mod codebook;
pub mod eval;
pub mod formants;
pub mod invert;
pub mod invert_dir;
pub mod simulate;
pub mod tube;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use vtinv::io::IoError;
use vtinv::model::Speaker;

/// The speaker of `--speaker FILE`, or the embedded default.
pub fn load_speaker(path: Option<&PathBuf>) -> Result<Speaker, vtinv::Error> {
    Ok(match path {
        Some(p) => Speaker::from_file(p)?,
        None => Speaker::default_male(),
    })
}

/// Check every input and output path of a command before any work, so that a bad path is
/// reported at once, not after a long run, and no input is ever overwritten: each output must
/// be a file in an existing directory, no two outputs may be the same file (one would replace
/// the other), and no output may be the same file as an input (it would be destroyed).
/// Entries are `(option, path)`: the option (`--out`, or `INPUT` for a positional argument)
/// names the path in the error. Paths are compared as files (canonicalised, so `./a` and `a`,
/// or a symlink and its target, are one file); devices and FIFOs (`/dev/stdout`) are not
/// compared with the inputs.
pub fn check_files(
    inputs: &[(&str, Option<&Path>)],
    outputs: &[(&str, Option<&Path>)],
) -> Result<(), vtinv::Error> {
    let inputs: Vec<(&str, &Path)> = inputs
        .iter()
        .filter_map(|(o, p)| p.map(|p| (*o, p)))
        .collect();
    let outputs: Vec<(&str, &Path)> = outputs
        .iter()
        .filter_map(|(o, p)| p.map(|p| (*o, p)))
        .collect();
    let input_ids: Vec<Option<PathBuf>> = inputs.iter().map(|(_, p)| file_identity(p)).collect();
    let mut output_ids: Vec<Option<PathBuf>> = Vec::with_capacity(outputs.len());
    for (i, &(option, path)) in outputs.iter().enumerate() {
        vtinv::io::check_output_path(path)?;
        let id = file_identity(path);
        let stream = vtinv::io::standard_stream(path);
        for (j, &(other, other_path)) in outputs[..i].iter().enumerate() {
            let same_stream = stream.is_some() && vtinv::io::standard_stream(other_path) == stream;
            if same_stream {
                return Err(vtinv::Error::InvalidArgument(format!(
                    "{other} {} and {option} {} both write to {}: their contents would be \
                     mixed",
                    other_path.display(),
                    path.display(),
                    stream.unwrap_or_default()
                )));
            }
            if other_path == path || (id.is_some() && output_ids[j] == id) {
                return Err(vtinv::Error::InvalidArgument(format!(
                    "{} is given for two outputs ({other} {} and {option} {}): one would \
                     replace the other",
                    path.display(),
                    other_path.display(),
                    path.display()
                )));
            }
        }
        for (k, &(input, input_path)) in inputs.iter().enumerate() {
            if id.is_some() && input_ids[k] == id {
                return Err(vtinv::Error::InvalidArgument(format!(
                    "{option} {} is the same file as the input {input} {}: refusing to \
                     overwrite an input",
                    path.display(),
                    input_path.display()
                )));
            }
        }
        output_ids.push(id);
    }
    Ok(())
}

/// What identifies the file at `path` for [`check_files`]: its canonical path when it is a
/// regular file, the canonical directory joined with the name when it does not exist yet,
/// `None` for a device, FIFO or directory (not compared).
fn file_identity(path: &Path) -> Option<PathBuf> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => std::fs::canonicalize(path).ok(),
        Ok(_) => None,
        Err(_) => {
            let name = path.file_name()?;
            let dir = match path.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => Path::new("."),
            };
            std::fs::canonicalize(dir).ok().map(|d| d.join(name))
        }
    }
}

/// The output files of a command, staged: each is written completely to its temporary file
/// ([`vtinv::io::write_staged`]) and renamed into place only by [`Outputs::commit`], once
/// the whole command has succeeded. If the command fails first, dropping this removes the
/// temporary files: every file that existed before is untouched and no new one is left.
#[derive(Default)]
pub struct Outputs {
    staged: Vec<vtinv::io::StagedFile>,
}

impl Outputs {
    /// Stage an output written by `fill` into a buffered temporary file.
    pub fn stage<F>(&mut self, path: &Path, fill: F) -> Result<(), vtinv::Error>
    where
        F: FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), vtinv::Error>,
    {
        self.staged.push(vtinv::io::write_staged(path, fill)?);
        Ok(())
    }

    /// Stage an output given as a whole byte buffer.
    pub fn stage_bytes(&mut self, path: &Path, bytes: &[u8]) -> Result<(), vtinv::Error> {
        self.staged
            .push(vtinv::io::write_bytes_staged(path, bytes)?);
        Ok(())
    }

    /// Stage a value as one JSON document.
    pub fn stage_json<T: serde::Serialize>(
        &mut self,
        path: &Path,
        value: &T,
    ) -> Result<(), vtinv::Error> {
        self.stage(path, |w| {
            serde_json::to_writer(&mut *w, value)
                .map_err(|e| IoError::write(path, std::io::Error::other(e)))?;
            w.write_all(b"\n").map_err(|e| IoError::write(path, e))?;
            Ok(())
        })
    }

    /// Rename every staged output into place, in the order staged.
    pub fn commit(self) -> Result<(), vtinv::Error> {
        for f in self.staged {
            f.commit()?;
        }
        Ok(())
    }
}

/// Set when the reader of standard output closed it early (`vtinv ... | head`): the command
/// still finishes its output files, and `main` then exits quietly with 141.
static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);

/// Whether a write to standard output found it closed by its reader.
pub fn stdout_was_closed() -> bool {
    STDOUT_CLOSED.load(Ordering::Relaxed)
}

/// `error` is a write to standard output that found the pipe closed by its reader.
pub fn is_closed_stdout(error: &vtinv::Error) -> bool {
    matches!(
        error,
        vtinv::Error::Io(IoError::Write { path, source })
            if path.as_os_str() == "<stdout>" && source.kind() == std::io::ErrorKind::BrokenPipe
    )
}

/// The result of a write to standard output, with a pipe closed by its reader recorded (see
/// [`stdout_was_closed`]) and not an error: the reader chose to stop, and the command's
/// output files are still wanted.
pub fn tolerate_closed_stdout(result: Result<(), vtinv::Error>) -> Result<(), vtinv::Error> {
    match result {
        Err(e) if is_closed_stdout(&e) => {
            STDOUT_CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        other => other,
    }
}

/// Write text to standard output, reporting a failure (a full disk) as an error instead of
/// the panic of `print!`; a pipe closed by its reader is not one
/// ([`tolerate_closed_stdout`]). When an output file went to standard output (`--out -`), the
/// text goes to stderr instead.
pub fn print_stdout(text: &str) -> Result<(), vtinv::Error> {
    if vtinv::io::stdout_holds_output() {
        let mut err = std::io::stderr().lock();
        return err
            .write_all(text.as_bytes())
            .and_then(|()| err.flush())
            .map_err(|e| IoError::write(Path::new("<stderr>"), e).into());
    }
    let path = Path::new("<stdout>");
    let mut out = std::io::stdout().lock();
    tolerate_closed_stdout(
        out.write_all(text.as_bytes())
            .and_then(|()| out.flush())
            .map_err(|e| IoError::write(path, e).into()),
    )
}

/// Worker threads of `--threads` beyond which a request is refused: far above any useful
/// count, low enough that a typo cannot make the command spawn thousands of threads.
pub fn max_threads() -> usize {
    256.max(4 * cores())
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The rayon pool of `--threads N` (`None`: rayon's global pool, one thread per core). `N`
/// must be 1..=[`max_threads`].
pub fn thread_pool(threads: Option<usize>) -> Result<Option<rayon::ThreadPool>, vtinv::Error> {
    let Some(n) = threads else {
        return Ok(None);
    };
    let max = max_threads();
    if n == 0 || n > max {
        return Err(vtinv::Error::InvalidArgument(format!(
            "--threads {n}: must be 1-{max} (at most the larger of 256 and 4 x the {} cores)",
            cores()
        )));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map(Some)
        .map_err(|e| vtinv::codebook::CodebookError::ThreadPool(e.to_string()).into())
}

/// Run `work` in the pool of [`thread_pool`], or directly when there is none.
pub fn run_in<T: Send>(pool: &Option<rayon::ThreadPool>, work: impl FnOnce() -> T + Send) -> T {
    match pool {
        Some(p) => p.install(work),
        None => work(),
    }
}

/// Check a WAV input against the analysis settings and the channel choice before any work or
/// output: readable, supported rate (for the automatic ceiling: one its search can use, see
/// [`check_rate`]), long enough for an analysis frame, existing channel.
pub fn probe_input(
    path: &Path,
    settings: &vtinv::analysis::AnalysisSettings,
    channel: vtinv::analysis::ChannelSelect,
    auto_ceiling: bool,
) -> Result<vtinv::analysis::AudioInfo, vtinv::Error> {
    use vtinv::analysis::{probe_wav, AnalysisError, ChannelSelect};
    let info = probe_wav(path)?;
    check_rate(settings, auto_ceiling, info.sample_rate_hz)?;
    settings.check_duration(path, &info)?;
    if let ChannelSelect::Index(c) = channel {
        if c >= info.channels {
            return Err(AnalysisError::Channel {
                path: path.to_path_buf(),
                channel: c,
                channels: info.channels,
            }
            .into());
        }
    }
    Ok(info)
}

/// `--max-formant`: `auto` (chosen per recording, see [`vtinv::analysis::ceiling`]) or a
/// frequency in Hz.
pub fn parse_max_formant(text: &str) -> Result<Option<f64>, vtinv::Error> {
    if text == "auto" {
        return Ok(None);
    }
    match text.parse::<f64>() {
        Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(Some(hz)),
        _ => Err(vtinv::Error::InvalidArgument(format!(
            "--max-formant {text:?}: `auto` or a positive frequency in Hz"
        ))),
    }
}

/// Whether a recording at `rate_hz` can be analysed with `settings`' maximum formant, or with
/// `--max-formant auto` (`auto_ceiling`) by the automatic search, limited to its Nyquist
/// frequency.
pub fn check_rate(
    settings: &vtinv::analysis::AnalysisSettings,
    auto_ceiling: bool,
    rate_hz: u32,
) -> Result<(), vtinv::Error> {
    if auto_ceiling {
        vtinv::analysis::CeilingSearch::default().within_nyquist(rate_hz as f64 / 2.0)?;
    } else {
        settings.analysis_rate_hz(rate_hz)?;
    }
    Ok(())
}

/// Analyse a WAV for the inversion: with the given ceiling, or the one chosen for the
/// recording (`None`). Returns the track and the ceiling used (Hz).
pub fn analyse_for_inversion(
    path: &Path,
    channel: vtinv::analysis::ChannelSelect,
    settings: &vtinv::analysis::AnalysisSettings,
    max_formant_hz: Option<f64>,
) -> Result<(vtinv::analysis::Track, f64), vtinv::Error> {
    use vtinv::analysis;
    match max_formant_hz {
        Some(hz) => {
            let mut s = settings.clone();
            s.formant.max_formant_hz = hz;
            Ok((analysis::analyse_wav(path, channel, &s)?.0, hz))
        }
        None => {
            let nyquist = analysis::wav::probe_wav(path)?.sample_rate_hz as f64 / 2.0;
            let search = analysis::CeilingSearch::default().within_nyquist(nyquist)?;
            let (track, choice) = analysis::analyse_with_chosen_ceiling(settings, &search, |s| {
                analysis::analyse_wav(path, channel, s).map(|r| r.0)
            })?;
            Ok((track, choice.max_formant_hz))
        }
    }
}

/// How far (s) the end of phone labels may be from the end of their recording before a
/// warning says they may belong to another one (frame times are window centres, so a few
/// tens of ms either way is normal).
const LABEL_END_TOLERANCE_S: f64 = 0.1;
/// Labels that end this much (s) after the recording are not its labels (or not in
/// Festival's format): refused.
const LABELS_PAST_END_S: f64 = 1.0;

/// An error as a reason in a list or table (skipped tasks, skipped files): without the
/// `invalid argument: ` prefix, which the list's own error adds once.
pub fn error_reason(e: &vtinv::Error) -> String {
    match e {
        vtinv::Error::InvalidArgument(m) => m.clone(),
        e => e.to_string(),
    }
}

/// The name a file is called by in reports: its stem (a non-UTF-8 name lossily).
pub fn stem_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// A line on stderr; a stderr that cannot be written (closed, full) is not a reason to stop
/// (`eprintln!` would panic).
pub fn warn(line: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Extensions of the label files looked for beside a recording, in this order.
const LABEL_EXTENSIONS: [&str; 3] = ["lab", "TextGrid", "textgrid"];

/// The label files to try for `input`: the one named, else those of `STEM.lab`,
/// `STEM.TextGrid`, `STEM.textgrid` beside it that exist, in this order (the TextGrids first
/// when a tier is asked for). A `STEM.lab` may be a transcript (the Montreal Forced
/// Aligner's input corpora keep one beside each WAV), so all are tried ([`find_labels`]).
pub fn label_candidates(named: Option<&Path>, input: &Path, tier_asked: bool) -> Vec<PathBuf> {
    if let Some(p) = named {
        return vec![p.to_path_buf()];
    }
    let mut found: Vec<PathBuf> = LABEL_EXTENSIONS
        .iter()
        .map(|ext| input.with_extension(ext))
        .filter(|p| p.is_file())
        .collect();
    found.dedup();
    if tier_asked {
        found.sort_by_key(|p| p.extension().is_some_and(|x| x == "lab"));
    }
    found
}

/// How [`find_labels`] treats a problem with a label file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelNeed {
    /// Named or needed (`--labels`, `--segments`, `--tier`): a problem is an error.
    Required,
    /// Only found beside the WAV: a problem is a warning and that file is not used.
    Optional,
}

/// The phone labels of a recording of `duration_s`: of `candidates` ([`label_candidates`]),
/// the first that reads as labels of it (its path and labels), earlier ones that do not
/// being left out with a warning. When none does: an error if `need` is
/// [`LabelNeed::Required`], else warnings and None. `tier`: the TextGrid tier asked for;
/// `tier_of_textgrids_only` reads a `.lab` as it is whatever `tier` says (`invert --dir`).
pub fn find_labels(
    candidates: &[PathBuf],
    need: LabelNeed,
    duration_s: f64,
    tier: Option<&str>,
    tier_of_textgrids_only: bool,
) -> Result<Option<(PathBuf, vtinv::analysis::PhoneLabels)>, vtinv::Error> {
    let mut failures: Vec<(&PathBuf, vtinv::Error)> = Vec::new();
    let hint = if tier_of_textgrids_only {
        "ignore label files with --no-labels"
    } else {
        "name labels with --labels, or ignore the file with --no-labels"
    };
    let leave_out = |path: &Path, e: &vtinv::Error| {
        warn(&format!(
            "warning: not using {} (found beside the WAV): {e}; {hint}",
            path.display()
        ));
    };
    for path in candidates {
        match read_checked_labels(path, duration_s, tier, tier_of_textgrids_only) {
            Ok(labels) => {
                for (p, e) in &failures {
                    leave_out(p, e);
                }
                warn_about_labels(path, &labels, duration_s);
                return Ok(Some((path.clone(), labels)));
            }
            Err(e) => failures.push((path, e)),
        }
    }
    match need {
        LabelNeed::Required if !failures.is_empty() => {
            if failures.len() == 1 {
                return Err(failures.pop().expect("one failure").1);
            }
            let list: Vec<String> = failures.iter().map(|(_, e)| e.to_string()).collect();
            Err(vtinv::Error::InvalidArgument(format!(
                "no usable phone labels: {}",
                list.join("; ")
            )))
        }
        _ => {
            for (p, e) in &failures {
                leave_out(p, e);
            }
            Ok(None)
        }
    }
}

/// The labels at `path`, refused when they end far after the recording.
fn read_checked_labels(
    path: &Path,
    duration_s: f64,
    tier: Option<&str>,
    tier_of_textgrids_only: bool,
) -> Result<vtinv::analysis::PhoneLabels, vtinv::Error> {
    use vtinv::analysis::{AnalysisError, PhoneLabels};
    let read = if tier_of_textgrids_only {
        PhoneLabels::read_tier_of_textgrids(path, tier)
    } else {
        PhoneLabels::read_tier(path, tier)
    };
    let labels = read.map_err(AnalysisError::from)?;
    let end = labels.declared_end_s().max(labels.end_s());
    if end > duration_s + LABELS_PAST_END_S {
        return Err(vtinv::Error::InvalidArgument(format!(
            "the labels {} end at {} s, more than {LABELS_PAST_END_S} s after the \
             recording ({duration_s:.3} s): they are not this recording's, or not in seconds",
            path.display(),
            vtinv::error::compact_fixed(end, 3)
        )));
    }
    Ok(labels)
}

/// Warnings about labels that are used but look odd: another duration, a TextGrid that
/// starts after 0 s, no vowel.
fn warn_about_labels(path: &Path, labels: &vtinv::analysis::PhoneLabels, duration_s: f64) {
    let end = labels.declared_end_s();
    if (end - duration_s).abs() > LABEL_END_TOLERANCE_S {
        warn(&format!(
            "warning: the labels {} end at {end:.3} s, the recording at {duration_s:.3} s: are \
             they this recording's? Frames outside the labels have no phone",
            path.display()
        ));
    }
    if let Some((start, _)) = labels.span_s.filter(|(start, _)| *start > 0.0) {
        warn(&format!(
            "warning: the TextGrid {} starts at {start:.3} s, not 0 (extracted from a longer \
             recording with its times kept?); its times are used as they are",
            path.display()
        ));
    }
    if !labels.has_vowels() {
        warn(&format!(
            "warning: the labels {} name no vowel (read as {}: ARPAbet aa, ae, ... uw in any \
             case, with or without stress digits; IPA; SAMPA): the vowel figures will be empty",
            path.display(),
            labels.phone_set.name()
        ));
    }
}

/// The error of `--segments` without labels.
pub fn segments_need_labels(input: &Path, ignored: bool) -> vtinv::Error {
    vtinv::Error::InvalidArgument(format!(
        "--segments needs phone labels: --labels FILE (Festival .lab or Praat TextGrid), or {} \
         or {} beside the WAV{}",
        input.with_extension("lab").display(),
        input.with_extension("TextGrid").display(),
        if ignored { " (and no --no-labels)" } else { "" }
    ))
}
