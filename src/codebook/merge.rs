//! Merging shard files, and describing a codebook file.

use super::format::{verify_file, CodebookHeader, FORMAT_VERSION};
use super::{read, CodebookError, Flags};
use crate::io::IoError;
use serde::Serialize;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// What a merge did.
#[derive(Debug, Clone, Serialize)]
pub struct MergeReport {
    /// The merged file written.
    pub out: PathBuf,
    /// Number of part files merged.
    pub parts: usize,
    /// Entries of the merged file (N of the build).
    pub entries: u64,
}

fn ranges_text(r: &[(u64, u64)]) -> String {
    r.iter()
        .map(|(a, b)| format!("{a}..{b}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Merge shard files into one codebook, byte-identical to an unsharded build.
///
/// Every part is fully verified (checksums) first. The parts must share fingerprint, sampling
/// spec, seed, N and layout; their entry ranges must be disjoint and cover `0..N` exactly. Shard
/// indices missing or given twice are named in the error. Parts may be given in any order.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<MergeReport, CodebookError> {
    if parts.is_empty() {
        return Err(CodebookError::Spec("merge needs at least one part".into()));
    }
    let mut heads: Vec<(PathBuf, CodebookHeader, usize)> = Vec::with_capacity(parts.len());
    for p in parts {
        let (h, hl, _) = verify_file(p)?;
        heads.push((p.clone(), h, hl));
    }
    let (first_path, first, _) = heads[0].clone();
    for (p, h, _) in &heads[1..] {
        let mism = |field: &'static str, found: String, expected: String| {
            Err(CodebookError::MergeMismatch {
                path: p.clone(),
                first: first_path.clone(),
                field,
                found,
                expected,
            })
        };
        if h.fingerprint != first.fingerprint {
            return mism(
                "model/speaker fingerprint",
                format!("{:#018x}", h.fingerprint),
                format!("{:#018x}", first.fingerprint),
            );
        }
        if h.seed != first.seed {
            return mism("seed", h.seed.to_string(), first.seed.to_string());
        }
        if h.total_entries != first.total_entries {
            return mism(
                "total entries N",
                h.total_entries.to_string(),
                first.total_entries.to_string(),
            );
        }
        if h.spec_hash != first.spec_hash {
            return mism(
                "sampling specification",
                format!("{:#018x}", h.spec_hash),
                format!("{:#018x}", first.spec_hash),
            );
        }
        if h.layout != first.layout {
            return mism(
                "entry layout",
                format!("{:?}", h.layout),
                format!("{:?}", first.layout),
            );
        }
    }
    let n_total = first.total_entries;
    // Duplicated shard indices (same index and count given twice).
    let same_count = heads
        .iter()
        .all(|(_, h, _)| h.shard_count == first.shard_count);
    let mut idx: Vec<u32> = heads.iter().map(|(_, h, _)| h.shard_index).collect();
    idx.sort_unstable();
    if same_count {
        let mut dup: Vec<u32> = idx
            .windows(2)
            .filter(|w| w[0] == w[1])
            .map(|w| w[0])
            .collect();
        dup.dedup();
        if !dup.is_empty() {
            let files: Vec<String> = heads
                .iter()
                .filter(|(_, h, _)| dup.contains(&h.shard_index))
                .map(|(p, h, _)| format!("{} is {}/{}", p.display(), h.shard_index, h.shard_count))
                .collect();
            return Err(CodebookError::DuplicateShards {
                duplicated: dup,
                detail: files.join("; "),
            });
        }
    }
    heads.sort_by_key(|(_, h, _)| (h.entry_start, h.entry_end));
    // Coverage of 0..N by ranges.
    let mut overlaps = Vec::new();
    let mut gaps = Vec::new();
    let mut at = 0u64;
    for (p, h, _) in &heads {
        if h.entry_start > at {
            gaps.push((at, h.entry_start));
        } else if h.entry_start < at && h.entry_end > h.entry_start {
            overlaps.push(format!(
                "{} (shard {}/{}, entries {}..{}) overlaps entries before {at}",
                p.display(),
                h.shard_index,
                h.shard_count,
                h.entry_start,
                h.entry_end
            ));
        }
        at = at.max(h.entry_end);
    }
    if at < n_total {
        gaps.push((at, n_total));
    }
    if !overlaps.is_empty() {
        return Err(CodebookError::OverlappingShards {
            detail: overlaps.join("; "),
        });
    }
    if !gaps.is_empty() {
        let missing: Vec<u32> = if same_count {
            (0..first.shard_count)
                .filter(|i| idx.binary_search(i).is_err())
                .collect()
        } else {
            Vec::new()
        };
        return Err(CodebookError::MissingShards {
            missing,
            count: first.shard_count,
            gaps: ranges_text(&gaps),
        });
    }
    let merged = CodebookHeader {
        shard_index: 0,
        shard_count: 1,
        entry_start: 0,
        entry_end: n_total,
        ..first
    };
    let hbytes = merged.encode();
    crate::io::write_atomic(out, |w| -> Result<(), CodebookError> {
        let werr = |e| CodebookError::Io(IoError::write(out, e));
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&hbytes);
        w.write_all(&hbytes).map_err(werr)?;
        let mut buf = vec![0u8; 1 << 20];
        for (p, h, hl) in &heads {
            let rerr = |e| CodebookError::Io(IoError::read(p, e));
            let mut f = std::fs::File::open(p).map_err(rerr)?;
            f.seek(SeekFrom::Start(*hl as u64)).map_err(rerr)?;
            let mut remaining = h.n_entries() * h.layout.record_bytes() as u64;
            while remaining > 0 {
                let n = remaining.min(buf.len() as u64) as usize;
                f.read_exact(&mut buf[..n]).map_err(rerr)?;
                hasher.update(&buf[..n]);
                w.write_all(&buf[..n]).map_err(werr)?;
                remaining -= n as u64;
            }
        }
        w.write_all(&hasher.finalize().to_le_bytes())
            .map_err(werr)?;
        Ok(())
    })?;
    Ok(MergeReport {
        out: out.to_path_buf(),
        parts: parts.len(),
        entries: n_total,
    })
}

/// Counts of flag bits over a codebook.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FlagCounts {
    /// Entries with [`Flags::CLOSURE`].
    pub closure: u64,
    /// Entries with [`Flags::CONTACT`] (still valid).
    pub contact: u64,
    /// Entries with [`Flags::NON_CONVERGENCE`].
    pub non_convergence: u64,
    /// Entries with [`Flags::NON_FINITE`].
    pub non_finite: u64,
}

/// A description of a codebook file (`vtinv codebook info`).
#[derive(Debug, Clone, Serialize)]
pub struct CodebookInfo {
    /// The file described.
    pub path: PathBuf,
    /// File size, bytes.
    pub size_bytes: u64,
    /// Format version of the file ([`super::format::FORMAT_VERSION`]: only that one is read).
    pub format_version: u32,
    /// Model + speaker fingerprint. Hex, `0x...` (JSON numbers lose precision above 2^53).
    pub fingerprint: String,
    /// Hash of the sampling specification, hex `0x...` like `fingerprint`.
    pub spec_hash: String,
    /// Seed of the sampling randomisation.
    pub seed: u64,
    /// Entries N of the whole build (all shards).
    pub total_entries: u64,
    /// `[index, count]` of the shard (0-based index); `[0, 1]` for a whole codebook.
    pub shard: [u32; 2],
    /// Entries `[start, end)` of the build stored in the file.
    pub entry_range: [u64; 2],
    /// Entries stored in the file.
    pub entries: u64,
    /// Muscle names, in MAP order.
    pub muscle_names: Vec<String>,
    /// Names of the stored points.
    pub point_names: Vec<String>,
    /// Area-function sections per entry.
    pub n_sections: usize,
    /// Bytes of one entry record.
    pub record_bytes: usize,
    /// Entries without an invalid flag ([`Flags::is_valid`]).
    pub valid_entries: u64,
    /// `valid_entries / entries` (0 for an empty file).
    pub valid_fraction: f64,
    /// How many entries carry each flag.
    pub flag_counts: FlagCounts,
    /// F1 `[min, max]` over valid entries, Hz; `None` when there is no valid entry.
    pub f1_range_hz: Option<[f64; 2]>,
    /// F2 `[min, max]` over valid entries, Hz; `None` when there is no valid entry.
    pub f2_range_hz: Option<[f64; 2]>,
    /// F3 `[min, max]` over valid entries, Hz; `None` when there is no valid entry.
    pub f3_range_hz: Option<[f64; 2]>,
    /// Vocal-tract length `[min, max]` over valid entries, cm.
    pub length_range_cm: Option<[f64; 2]>,
}

/// Describe a codebook file (fully verified; loads it).
pub fn info(path: &Path) -> Result<CodebookInfo, CodebookError> {
    let cb = read(path)?;
    let size_bytes = std::fs::metadata(path)
        .map_err(|e| CodebookError::Io(IoError::read(path, e)))?
        .len();
    let h = &cb.header;
    let mut fc = FlagCounts::default();
    let mut ranges: [Option<[f64; 2]>; 4] = [None; 4];
    let mut valid = 0u64;
    for e in cb.iter() {
        let f = e.flags;
        fc.closure += f.contains(Flags::CLOSURE) as u64;
        fc.contact += f.contains(Flags::CONTACT) as u64;
        fc.non_convergence += f.contains(Flags::NON_CONVERGENCE) as u64;
        fc.non_finite += f.contains(Flags::NON_FINITE) as u64;
        if !f.is_valid() {
            continue;
        }
        valid += 1;
        let vals = [
            e.formants[0] as f64,
            e.formants[1] as f64,
            e.formants[2] as f64,
            e.length_cm as f64,
        ];
        for (r, v) in ranges.iter_mut().zip(vals) {
            *r = Some(match *r {
                None => [v, v],
                Some([a, b]) => [a.min(v), b.max(v)],
            });
        }
    }
    let n = cb.len() as u64;
    Ok(CodebookInfo {
        path: path.to_path_buf(),
        size_bytes,
        format_version: FORMAT_VERSION,
        fingerprint: format!("{:#018x}", h.fingerprint),
        spec_hash: format!("{:#018x}", h.spec_hash),
        seed: h.seed,
        total_entries: h.total_entries,
        shard: [h.shard_index, h.shard_count],
        entry_range: [h.entry_start, h.entry_end],
        entries: n,
        muscle_names: h.layout.muscle_names.clone(),
        point_names: h.layout.point_names.clone(),
        n_sections: h.layout.n_sections,
        record_bytes: h.layout.record_bytes(),
        valid_entries: valid,
        valid_fraction: if n > 0 { valid as f64 / n as f64 } else { 0.0 },
        flag_counts: fc,
        f1_range_hz: ranges[0],
        f2_range_hz: ranges[1],
        f3_range_hz: ranges[2],
        length_range_cm: ranges[3],
    })
}

/// How well a codebook covers one formant target (e.g. a vowel mean).
#[derive(Debug, Clone, Serialize)]
pub struct TargetCoverage {
    /// Name of the target, as given to [`target_coverage`].
    pub name: String,
    /// Target F1, Hz.
    pub f1_hz: f64,
    /// Target F2, Hz.
    pub f2_hz: f64,
    /// Local index of the valid entry with the smallest `max(|ΔF1|/F1, |ΔF2|/F2)`; `None` if
    /// the codebook has no valid entry.
    pub best_entry: Option<usize>,
    /// F1 of that entry, Hz (NaN without one).
    pub entry_f1_hz: f64,
    /// F2 of that entry, Hz (NaN without one).
    pub entry_f2_hz: f64,
    /// Relative errors of that entry, percent: `|ΔF1|/F1` (infinite without an entry).
    pub f1_error_pct: f64,
    /// `|ΔF2|/F2` of that entry, percent (infinite without an entry).
    pub f2_error_pct: f64,
}

impl TargetCoverage {
    /// Largest of the two relative errors, percent.
    pub fn worst_error_pct(&self) -> f64 {
        self.f1_error_pct.max(self.f2_error_pct)
    }
}

/// For each `(name, F1, F2)` target (Hz), the valid entry closest in the relative sense
/// `max(|ΔF1|/F1, |ΔF2|/F2)` (exhaustive search; ties by smaller index). The acceptance check
/// "an entry within 5 % in F1 and F2" is `worst_error_pct() <= 5`.
pub fn target_coverage(
    codebook: &super::Codebook,
    targets: &[(&str, f64, f64)],
) -> Vec<TargetCoverage> {
    targets
        .iter()
        .map(|&(name, f1, f2)| {
            let mut best: Option<(f64, usize, f64, f64)> = None;
            for (i, e) in codebook.iter().enumerate() {
                if !e.flags.is_valid() {
                    continue;
                }
                let (g1, g2) = (e.formants[0] as f64, e.formants[1] as f64);
                let err = ((g1 - f1) / f1).abs().max(((g2 - f2) / f2).abs());
                if best.is_none_or(|b| err < b.0) {
                    best = Some((err, i, g1, g2));
                }
            }
            match best {
                Some((_, i, g1, g2)) => TargetCoverage {
                    name: name.to_string(),
                    f1_hz: f1,
                    f2_hz: f2,
                    best_entry: Some(i),
                    entry_f1_hz: g1,
                    entry_f2_hz: g2,
                    f1_error_pct: 100.0 * ((g1 - f1) / f1).abs(),
                    f2_error_pct: 100.0 * ((g2 - f2) / f2).abs(),
                },
                None => TargetCoverage {
                    name: name.to_string(),
                    f1_hz: f1,
                    f2_hz: f2,
                    best_entry: None,
                    entry_f1_hz: f64::NAN,
                    entry_f2_hz: f64::NAN,
                    f1_error_pct: f64::INFINITY,
                    f2_error_pct: f64::INFINITY,
                },
            }
        })
        .collect()
}
