//! `vtinv tube AREAS.csv`: formants and bandwidths of an area function.

use std::path::PathBuf;

use vtinv::acoustics::{self, AreaFunction, FormantSettings, TransferSettings};

#[derive(clap::Args)]
pub struct TubeArgs {
    /// Area function CSV: one section per row `length_cm,area_cm2`, glottis first; an optional
    /// header line and `#` comments are allowed.
    pub areas: PathBuf,
    /// Print `{"formants_hz": [...], "bandwidths_hz": [...]}` instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write |H(f)| as CSV `freq_hz,magnitude_db` (0 dB = unit volume-velocity gain).
    #[arg(long, value_name = "OUT.csv")]
    pub spectrum: Option<PathBuf>,
    /// Ideal lossless tube (hard walls, no viscous/thermal loss, p = 0 at the lips).
    #[arg(long)]
    pub lossless: bool,
    /// Report formants below this frequency (Hz): the first five at most, above 100 Hz (the
    /// lossy model's yielding-wall ripple; 10 Hz with --lossless).
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 5000.0,
        allow_hyphen_values = true
    )]
    pub max_freq: f64,
}

/// Lowest formant reported with `--lossless` (Hz).
const LOSSLESS_MIN_FREQ_HZ: f64 = 10.0;

/// Spectrum sample spacing (Hz) for `--spectrum`.
const SPECTRUM_STEP_HZ: f64 = 5.0;

pub fn run(args: TubeArgs) -> Result<(), vtinv::Error> {
    // Below 100 Hz no tract has a formant (a 2 m tube's first one is about 45 Hz).
    if !(args.max_freq.is_finite() && (100.0..=100_000.0).contains(&args.max_freq)) {
        return Err(vtinv::Error::InvalidArgument(format!(
            "--max-freq must be in [100, 100000] Hz, got {}",
            vtinv::error::compact_number(args.max_freq)
        )));
    }
    super::check_files(
        &[("AREAS", Some(&args.areas))],
        &[("--spectrum", args.spectrum.as_deref())],
    )?;
    let af = AreaFunction::read_csv(&args.areas)?;
    let settings = if args.lossless {
        TransferSettings::lossless()
    } else {
        TransferSettings::default()
    };
    // Keep the grid spacing of the default (62.5 Hz) whatever the range; finer for the
    // lossless tube, whose F1 may lie below the second grid point (a 1 m tube's at 87.5 Hz),
    // where no interior minimum of the grid finds it.
    let spacing_hz = if args.lossless { 20.0 } else { 62.5 };
    let grid_points = ((args.max_freq / spacing_hz).ceil() as usize).clamp(16, 100_000);
    let defaults = FormantSettings::default();
    let formant_settings = FormantSettings {
        max_freq_hz: args.max_freq,
        grid_points,
        // Hard walls have no wall resonance to skip: a long tube's F1 may be below 100 Hz.
        min_freq_hz: if args.lossless {
            LOSSLESS_MIN_FREQ_HZ
        } else {
            defaults.min_freq_hz
        }
        .min(0.5 * args.max_freq),
        ..defaults
    };
    let f = acoustics::formants(&af, &settings, &formant_settings)?;
    // Say so when the list may be cut (five found, room above the fifth), so that a caller
    // does not take the five for all resonances below --max-freq.
    let capped = f.len() == formant_settings.max_formants && {
        let fr = f.frequencies();
        let (last, before) = (fr[fr.len() - 1], fr[fr.len() - 2]);
        last + (last - before) < args.max_freq
    };

    let mut outputs = super::Outputs::default();
    if let Some(path) = &args.spectrum {
        let n = ((args.max_freq / SPECTRUM_STEP_HZ).ceil() as usize + 1).clamp(2, 100_001);
        let sp = acoustics::spectrum(&af, &settings, args.max_freq, n)?;
        let db = sp.magnitude_db();
        let mut text = String::with_capacity(24 * n);
        text.push_str("freq_hz,magnitude_db\n");
        for (fr, d) in sp.freqs_hz.iter().zip(&db) {
            text.push_str(&format!("{fr:.3},{d:.4}\n"));
        }
        outputs.stage_bytes(path, text.as_bytes())?;
    }

    let mut text = String::new();
    if args.json {
        // Millihertz is far below the model's accuracy; round so the JSON stays readable.
        let round = |v: &[f64]| {
            v.iter()
                .map(|x| (x * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        };
        let v = serde_json::json!({
            "formants_hz": round(f.frequencies()),
            "bandwidths_hz": round(f.bandwidths()),
        });
        outln!(text, "{v}");
    } else {
        outln!(
            text,
            "{} sections, length {:.2} cm, {} model",
            af.len(),
            af.total_length_cm(),
            if args.lossless { "lossless" } else { "lossy" }
        );
        if f.is_empty() {
            if af.is_closed() {
                outln!(text, "no formants: the tract is closed (an area is 0)");
            } else {
                outln!(
                    text,
                    "no formants below {} Hz",
                    vtinv::error::compact_number(args.max_freq)
                );
            }
        } else {
            outln!(text, "formant  frequency_hz  bandwidth_hz");
            for (i, (fr, bw)) in f.frequencies().iter().zip(f.bandwidths()).enumerate() {
                outln!(text, "F{:<7} {:>12.1}  {:>12.1}", i + 1, fr, bw);
            }
            if capped {
                outln!(
                    text,
                    "(the first {} formants; there may be more below {} Hz)",
                    formant_settings.max_formants,
                    args.max_freq
                );
            }
        }
    }
    super::print_stdout(&text)?;
    outputs.commit()
}
