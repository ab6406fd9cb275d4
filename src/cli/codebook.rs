//! `vtinv codebook build | merge | info | plot`: codebooks of MAPs run through the model.

use std::io::Write;
use std::path::{Path, PathBuf};

use vtinv::codebook::{
    self, default_sampling, target_coverage, BuildOptions, ForwardModel, ModelForward, Shard,
    TargetCoverage,
};
use vtinv::io::{write_atomic, IoError};
use vtinv::svg::{Panel, Svg};

/// The default vowel table of `codebook info` and `plot`: the male vowel means of
/// `tests/data/male_vowel_formants.csv`, built into the binary (the command works from any
/// folder, and a file of that name in the current folder does not replace it).
pub const DEFAULT_TARGETS: &str = include_str!("../../tests/data/male_vowel_formants.csv");

#[derive(clap::Args)]
pub struct CodebookArgs {
    #[command(subcommand)]
    pub command: CodebookCommand,
}

#[derive(clap::Subcommand)]
pub enum CodebookCommand {
    /// Run N sampled MAPs through the model (static equilibrium, area function, formants).
    Build {
        /// Total entries N of the build (all shards).
        #[arg(long)]
        entries: u64,
        /// Seed of the quasi-random sampling.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Build only shard I of N (0-based), e.g. `--shard 0/4`.
        #[arg(long)]
        shard: Option<String>,
        /// Reuse finished chunks of an interrupted build (journal OUT.partial).
        #[arg(long)]
        resume: bool,
        /// Speaker JSON (default: the embedded male speaker).
        #[arg(long)]
        speaker: Option<PathBuf>,
        /// Rayon worker threads (default: all cores; at most the larger of 256 and 4 x the
        /// cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Output codebook file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Join the shards of one build into one codebook.
    Merge {
        /// Shard files (any order).
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Describe a codebook: size, fingerprint, flags, ranges, vowel coverage.
    Info {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Vowel table (CSV source,vowel_ipa,f1_hz,f2_hz,...) for the coverage figures
        /// (default: the built-in male vowel means, tests/data/male_vowel_formants.csv).
        #[arg(long)]
        targets: Option<PathBuf>,
    },
    /// F1-F2 scatter of the valid entries, with vowel means overlaid.
    Plot {
        file: PathBuf,
        #[arg(long)]
        svg: PathBuf,
        /// Vowel table to overlay (default: the built-in male vowel means, tests/data/male_vowel_formants.csv).
        #[arg(long)]
        targets: Option<PathBuf>,
    },
}

pub fn run(args: CodebookArgs) -> Result<(), vtinv::Error> {
    match args.command {
        CodebookCommand::Build {
            entries,
            seed,
            shard,
            resume,
            speaker,
            threads,
            out,
        } => build(entries, seed, shard, resume, speaker, threads, out),
        CodebookCommand::Merge { parts, out } => {
            let inputs: Vec<(&str, Option<&Path>)> = parts
                .iter()
                .map(|p| ("(a shard)", Some(p.as_path())))
                .collect();
            super::check_files(&inputs, &[("--out", Some(&out))])?;
            let r = codebook::merge(&parts, &out)?;
            eprintln!(
                "merged {} part(s) into {} ({} entries)",
                parts.len(),
                out.display(),
                r.entries
            );
            Ok(())
        }
        CodebookCommand::Info {
            file,
            json,
            targets,
        } => info(&file, json, targets.as_deref()),
        CodebookCommand::Plot { file, svg, targets } => plot(&file, &svg, targets.as_deref()),
    }
}

fn build(
    entries: u64,
    seed: u64,
    shard: Option<String>,
    resume: bool,
    speaker: Option<PathBuf>,
    threads: Option<usize>,
    out: PathBuf,
) -> Result<(), vtinv::Error> {
    let shard = shard.as_deref().map(Shard::parse).transpose()?;
    if entries == 0 {
        return Err(vtinv::Error::InvalidArgument(
            "--entries must be at least 1".into(),
        ));
    }
    let pool = super::thread_pool(threads)?;
    // A bad --out would otherwise be found only when the finished build is renamed into place.
    super::check_files(
        &[("--speaker", speaker.as_deref())],
        &[("--out", Some(&out))],
    )?;
    // The build journals beside its output (OUT.partial, for --resume), so the output must be
    // a file in a folder, not a device or a stream (/dev/null, /dev/stdout, -).
    if std::fs::metadata(&out).is_ok_and(|m| !m.is_file())
        || vtinv::io::standard_stream(&out).is_some()
    {
        return Err(vtinv::Error::InvalidArgument(format!(
            "--out {}: a codebook build writes a file (and its resume journal beside it), \
             not a device or stream",
            out.display()
        )));
    }
    let speaker = super::load_speaker(speaker.as_ref())?;
    let fwd = ModelForward::new(&speaker)?;
    let spec = default_sampling(&fwd.layout(), &speaker)?;
    let mut opts = BuildOptions::new(seed, entries);
    opts.shard = shard;
    opts.resume = resume;
    opts.progress = true;
    let run = || codebook::build(&fwd, &spec, &opts, &out);
    let report = super::run_in(&pool, run)?;
    eprintln!(
        "{}: entries {}..{} ({} valid), {} computed in {:.1} s ({:.1} entries/s), {} chunk(s) reused",
        out.display(),
        report.entry_start,
        report.entry_end,
        report.valid_entries,
        report.entries_computed,
        report.elapsed_s,
        report.entries_per_s,
        report.chunks_reused
    );
    if report.journal_records_discarded > 0 {
        eprintln!(
            "note: {} record(s) of the resume journal were damaged or incomplete and were \
             computed again",
            report.journal_records_discarded
        );
    }
    Ok(())
}

/// A vowel target: `source/vowel`, F1 (Hz), F2 (Hz).
type Target = (String, f64, f64);

/// Vowel targets `(source/vowel, F1, F2)` of a CSV table: `--targets`, else the built-in one.
fn load_targets(explicit: Option<&Path>) -> Result<Option<Vec<Target>>, vtinv::Error> {
    let (path, text) = match explicit {
        Some(p) => (p.to_path_buf(), vtinv::io::read_text(p)?),
        None => (
            PathBuf::from("<built-in male vowel means>"),
            DEFAULT_TARGETS.to_string(),
        ),
    };
    let mut out = Vec::new();
    let mut header_seen = false;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !header_seen {
            header_seen = true;
            if line.starts_with("source") {
                continue;
            }
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = || {
            vtinv::Error::InvalidArgument(format!(
                "{}:{}: expected source,vowel,f1_hz,f2_hz[,...]",
                path.display(),
                ln + 1
            ))
        };
        if cols.len() < 4 {
            return Err(bad());
        }
        let f1: f64 = cols[2].parse().map_err(|_| bad())?;
        let f2: f64 = cols[3].parse().map_err(|_| bad())?;
        // A vowel formant lies well inside 50-10000 Hz (F1 of a closed /i/ ~ 200 Hz, F2 of a
        // child's /i/ ~ 4000 Hz).
        if ![f1, f2].iter().all(|f| (50.0..=10_000.0).contains(f)) {
            return Err(vtinv::Error::InvalidArgument(format!(
                "{}:{}: F1 {} Hz and F2 {} Hz must each be in [50, 10000] Hz",
                path.display(),
                ln + 1,
                vtinv::error::compact_number(f1),
                vtinv::error::compact_number(f2)
            )));
        }
        out.push((format!("{}/{}", cols[0], cols[1]), f1, f2));
    }
    if out.is_empty() {
        // Coverage over no vowels would print as an empty table, which looks like a result.
        return Err(vtinv::Error::InvalidArgument(format!(
            "{}: no vowel rows (expected source,vowel,f1_hz,f2_hz[,...] after the header)",
            path.display()
        )));
    }
    Ok(Some(out))
}

fn coverage(cb: &codebook::Codebook, targets: &[(String, f64, f64)]) -> Vec<TargetCoverage> {
    let t: Vec<(&str, f64, f64)> = targets
        .iter()
        .map(|(n, a, b)| (n.as_str(), *a, *b))
        .collect();
    target_coverage(cb, &t)
}

fn info(file: &Path, json: bool, targets: Option<&Path>) -> Result<(), vtinv::Error> {
    let info = codebook::info(file)?;
    let targets = load_targets(targets)?;
    let cov = match &targets {
        Some(t) => Some(coverage(&codebook::read(file)?, t)),
        None => None,
    };
    let stdout = std::io::stdout();
    let mut o = stdout.lock();
    let w = |e: std::io::Error| IoError::write(Path::new("<stdout>"), e);
    if json {
        let worst = cov
            .as_ref()
            .map(|c| c.iter().map(|t| t.worst_error_pct()).fold(0.0f64, f64::max));
        let v = serde_json::json!({
            "info": info,
            "coverage": cov,
            "worst_coverage_error_pct": worst,
        });
        writeln!(o, "{v}").map_err(w)?;
        return Ok(());
    }
    let text = (|| -> std::io::Result<()> {
        writeln!(o, "file          {}", info.path.display())?;
        writeln!(o, "size          {} bytes", info.size_bytes)?;
        writeln!(o, "format        version {}", info.format_version)?;
        writeln!(o, "fingerprint   {}", info.fingerprint)?;
        writeln!(o, "spec hash     {}", info.spec_hash)?;
        writeln!(o, "seed          {}", info.seed)?;
        writeln!(
            o,
            "entries       {} (entries {}..{} of {}, shard {}/{})",
            info.entries,
            info.entry_range[0],
            info.entry_range[1],
            info.total_entries,
            info.shard[0],
            info.shard[1]
        )?;
        writeln!(
            o,
            "valid         {} ({:.1} %)",
            info.valid_entries,
            100.0 * info.valid_fraction
        )?;
        let f = &info.flag_counts;
        writeln!(
            o,
            "flags         closure {}, contact {}, non-convergence {}, non-finite {}",
            f.closure, f.contact, f.non_convergence, f.non_finite
        )?;
        let r = |x: Option<[f64; 2]>| x.map_or("-".to_string(), |[a, b]| format!("{a:.0}-{b:.0}"));
        writeln!(
            o,
            "ranges (Hz)   F1 {}, F2 {}, F3 {}",
            r(info.f1_range_hz),
            r(info.f2_range_hz),
            r(info.f3_range_hz)
        )?;
        if let Some([a, b]) = info.length_range_cm {
            writeln!(o, "length (cm)   {a:.2}-{b:.2}")?;
        }
        writeln!(o, "muscles       {}", info.muscle_names.join(" "))?;
        writeln!(o, "points        {}", info.point_names.join(" "))?;
        writeln!(o, "sections      {}", info.n_sections)?;
        if let Some(cov) = &cov {
            writeln!(
                o,
                "coverage      nearest valid entry, relative F1/F2 error:"
            )?;
            for t in cov {
                writeln!(
                    o,
                    "  {:28} F1 {:5.0} F2 {:5.0}  entry {:5.0} {:5.0}  err {:5.1} % {:5.1} %",
                    t.name,
                    t.f1_hz,
                    t.f2_hz,
                    t.entry_f1_hz,
                    t.entry_f2_hz,
                    t.f1_error_pct,
                    t.f2_error_pct
                )?;
            }
            if let Some(worst) = cov
                .iter()
                .max_by(|a, b| a.worst_error_pct().total_cmp(&b.worst_error_pct()))
            {
                writeln!(
                    o,
                    "  worst: {} {:.1} %",
                    worst.name,
                    worst.worst_error_pct()
                )?;
            }
        }
        Ok(())
    })();
    text.map_err(w)?;
    Ok(())
}

fn plot(file: &Path, out: &Path, targets: Option<&Path>) -> Result<(), vtinv::Error> {
    super::check_files(
        &[("FILE", Some(file)), ("--targets", targets)],
        &[("--svg", Some(out))],
    )?;
    let cb = codebook::read(file)?;
    let targets = load_targets(targets)?;
    let (f1_lo, f1_hi, f2_lo, f2_hi) = (150.0, 1100.0, 500.0, 3000.0);
    let mut svg = Svg::new(720.0, 560.0);
    // F2 on x (decreasing to the right like a vowel chart is not supported by Panel, keep it
    // increasing), F1 on y.
    let panel = Panel {
        left: 70.0,
        top: 50.0,
        width: 620.0,
        height: 450.0,
        x_min: f2_lo,
        x_max: f2_hi,
        y_min: f1_lo,
        y_max: f1_hi,
    };
    let mut n_valid = 0usize;
    for e in cb.iter() {
        if !e.flags.is_valid() {
            continue;
        }
        let (f1, f2) = (e.formants[0] as f64, e.formants[1] as f64);
        if (f1_lo..=f1_hi).contains(&f1) && (f2_lo..=f2_hi).contains(&f2) {
            svg.circle(&panel, f2, f1, 1.2, "#5b8bd0");
        }
        n_valid += 1;
    }
    let title = format!(
        "{}: {} valid of {} entries",
        file.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        n_valid,
        cb.len()
    );
    svg.axes(&panel, "F2 (Hz)", "F1 (Hz)", &title);
    svg.legend(560.0, 520.0, "#5b8bd0", "codebook entries");
    if let Some(t) = &targets {
        for (name, f1, f2) in t {
            if (f1_lo..=f1_hi).contains(f1) && (f2_lo..=f2_hi).contains(f2) {
                svg.circle(&panel, *f2, *f1, 4.0, "#d03030");
                let (px, py) = panel.map(*f2, *f1);
                let label = name.rsplit('/').next().unwrap_or(name);
                svg.text(px + 5.0, py - 4.0, 10.0, label);
            }
        }
        svg.legend(560.0, 540.0, "#d03030", "male vowel means");
    }
    let doc = svg.finish();
    write_atomic(out, |w| -> Result<(), vtinv::Error> {
        w.write_all(doc.as_bytes())
            .map_err(|e| IoError::write(out, e))?;
        Ok(())
    })
}
