//! `vtinv formants`: formant and F0 tracks of a WAV recording as CSV (and optionally SVG).

use std::io::Write;
use std::path::{Path, PathBuf};

use vtinv::analysis::{self, labels, AnalysisSettings, ChannelSelect, Frame, Track};
use vtinv::io::IoError;

#[derive(clap::Args)]
pub struct FormantsArgs {
    /// Input WAV (PCM 8/16/24/32-bit or 32-bit float, 8-192 kHz, any channel count).
    pub input: PathBuf,
    /// Output CSV (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Maximum formant (Hz): 5000 for a man, about 5500 for a woman.
    #[arg(long, default_value_t = 5000.0, allow_negative_numbers = true)]
    pub max_formant: f64,
    /// Time step between frames (ms).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub step_ms: f64,
    /// Analyse only this channel (0 = first); default: mix all channels to mono.
    #[arg(long)]
    pub channel: Option<u16>,
    /// Lowest F0 searched (Hz).
    #[arg(long, default_value_t = 60.0, allow_negative_numbers = true)]
    pub f0_min: f64,
    /// Highest F0 searched (Hz).
    #[arg(long, default_value_t = 400.0, allow_negative_numbers = true)]
    pub f0_max: f64,
    /// Also draw the tracks over a spectrogram into this SVG file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Closed-phase refit of the LPC on voiced frames: the fraction of each glottal period
    /// after a closure that the refit uses (0: off, the energy-weighted fit only, closer to
    /// Praat; see README, Formant and F0 analysis).
    #[arg(long, default_value_t = vtinv::analysis::AnalysisSettings::default().formant.closed_phase_fraction, allow_negative_numbers = true)]
    pub closed_phase: f64,
    /// Per labelled segment (phone labels: `--labels`, or the .lab file beside the WAV): the
    /// formants at the midpoint and averaged over the central half, and the median F0 (CSV).
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// Phone labels for `--segments` (Festival .lab, as CMU ARCTIC ships them, or a Praat
    /// TextGrid).
    #[arg(long, requires = "segments")]
    pub labels: Option<PathBuf>,
    /// The TextGrid tier that holds the phones (default: the tier called "phones", "phone",
    /// "phonemes", "segments" or "MAU", or "SPEAKER - phones", else the only interval tier).
    #[arg(long, requires = "segments")]
    pub tier: Option<String>,
}

pub fn run(args: FormantsArgs) -> Result<(), vtinv::Error> {
    if !(args.step_ms.is_finite() && args.step_ms > 0.0) {
        return Err(vtinv::Error::InvalidArgument(format!(
            "--step-ms {}: must be a positive number of milliseconds",
            args.step_ms
        )));
    }
    if !(args.max_formant.is_finite() && args.max_formant > 0.0) {
        return Err(vtinv::Error::InvalidArgument(format!(
            "--max-formant {}: must be a positive frequency in Hz",
            args.max_formant
        )));
    }
    let mut settings = AnalysisSettings::default();
    settings.formant.max_formant_hz = args.max_formant;
    settings.formant.time_step_s = args.step_ms / 1000.0;
    settings.pitch.f0_min_hz = args.f0_min;
    settings.pitch.f0_max_hz = args.f0_max;
    settings.formant.closed_phase_fraction = args.closed_phase;
    settings.validate()?;
    let channel = args
        .channel
        .map_or(ChannelSelect::Mix, ChannelSelect::Index);

    // The labels of --segments: named, or beside the WAV.
    let candidates = if args.segments.is_some() {
        super::label_candidates(args.labels.as_deref(), &args.input, args.tier.is_some())
    } else {
        Vec::new()
    };
    if args.segments.is_some() && candidates.is_empty() {
        return Err(super::segments_need_labels(&args.input, false));
    }
    // Everything that can be wrong with the input is found before any output file exists.
    let mut inputs: Vec<(&str, Option<&Path>)> = vec![("INPUT", Some(&args.input))];
    inputs.extend(candidates.iter().map(|c| ("--labels", Some(c.as_path()))));
    // Without --out the CSV goes to standard output: no other output may go there.
    if args.out.is_none() {
        for (option, path) in [("--svg", &args.svg), ("--segments", &args.segments)] {
            let to_stdout = |p: &&Path| vtinv::io::standard_stream(p) == Some("standard output");
            if let Some(p) = path.as_deref().filter(to_stdout) {
                return Err(vtinv::Error::InvalidArgument(format!(
                    "{option} {} would write to standard output, where the CSV goes without \
                     --out: give --out FILE",
                    p.display()
                )));
            }
        }
    }
    super::check_files(
        &inputs,
        &[
            // Without --out the CSV goes to standard output.
            ("--out", args.out.as_deref()),
            ("--svg", args.svg.as_deref()),
            ("--segments", args.segments.as_deref()),
        ],
    )?;
    let info = super::probe_input(&args.input, &settings, channel, false)?;
    // Only --segments uses labels, so they are always needed here.
    let labels = super::find_labels(
        &candidates,
        super::LabelNeed::Required,
        info.duration_s(),
        args.tier.as_deref(),
        false,
    )?
    .map(|(_, l)| l);
    let mut outputs = super::Outputs::default();

    let keep = args.svg.is_some() || labels.is_some();
    let mut track = Track::default();
    let mut write_rows = |w: &mut dyn Write,
                          path: &std::path::Path|
     -> Result<analysis::AnalysisSummary, vtinv::Error> {
        analysis::write_csv_header(w).map_err(|e| IoError::write(path, e))?;
        analysis::analyse_wav_streaming(&args.input, channel, &settings, |f: &Frame| {
            analysis::write_csv_row(w, f).map_err(|e| IoError::write(path, e))?;
            if keep {
                track.frames.push(f.clone());
            }
            Ok::<(), vtinv::Error>(())
        })
    };
    let summary = match &args.out {
        Some(path) => {
            let mut summary = None;
            outputs.stage(path, |w| {
                summary = Some(write_rows(w, path)?);
                Ok(())
            })?;
            summary
        }
        None => {
            let stdout = std::io::stdout();
            let mut w = std::io::BufWriter::new(stdout.lock());
            let path = std::path::Path::new("<stdout>");
            // A reader that stops early (`| head`) still gets the other outputs.
            let mut s = None;
            super::tolerate_closed_stdout((|| {
                s = Some(write_rows(&mut w, path)?);
                w.flush().map_err(|e| IoError::write(path, e).into())
            })())?;
            s
        }
    };
    if let Some(s) = &summary {
        if s.clipped_fraction > 0.001 {
            eprintln!(
                "warning: {:.2} % of the samples of {} are clipped; formants there are less reliable",
                100.0 * s.clipped_fraction,
                args.input.display()
            );
        }
    }
    if let (Some(path), Some(labels)) = (&args.segments, &labels) {
        let segments = labels::segment_formants(&track, labels);
        outputs.stage(path, |w| {
            labels::write_segments_csv(w, &segments).map_err(|e| IoError::write(path, e).into())
        })?;
    }
    if let Some(svg_path) = &args.svg {
        let times: Vec<f64> = track.frames.iter().map(|f| f.time_s).collect();
        let spec = analysis::plot::spectrogram_wav(&args.input, channel, &settings, &times)?;
        let title = format!("{}: formants over spectrogram", args.input.display());
        let doc = analysis::plot::render_tracks_svg(&spec, &track, &title);
        outputs.stage_bytes(svg_path, doc.as_bytes())?;
    }
    outputs.commit()
}
