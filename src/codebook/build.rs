//! The codebook build driver: parallel, shardable, resumable.
//!
//! ## Groups and sharding
//! The entries `0..N` are cut into groups of the model's [`ForwardModel::group_size`] `G`
//! (`g·G .. (g+1)·G`, the last one shorter), evaluated together by
//! [`ForwardModel::evaluate_group`] (the real model warm-starts static solves inside a group).
//! Shard `i` of `n` owns the **contiguous** groups `floor(i·NG/n) .. floor((i+1)·NG/n)` of the
//! `NG = ceil(N/G)` groups ([`Shard::range_grouped`]; with `G = 1` the entries
//! `floor(i·N/n) .. floor((i+1)·N/n)`), so merging shards is a concatenation of their records
//! and a merged file is byte-identical to an unsharded build.
//!
//! ## Chunks and parallelism
//! A shard's range is cut into chunks of `chunk_size` entries rounded up to a multiple of `G`
//! (the last one shorter), so a chunk holds whole groups. Chunks are computed in parallel with
//! rayon (the groups of a chunk in order, by one thread) and appended to the journal as each
//! finishes; results never depend on the thread count because entry `k`'s MAP depends only on
//! `(seed, k, N, spec)` and the model is a pure function of a group's MAPs.
//!
//! ## Journal and resume
//! While building, completed chunks are appended to the journal `OUT.partial`:
//! a journal header (magic `VTINVCBJ`, version, chunk size, the encoded codebook header, CRC32)
//! and then one record per chunk: `chunk index u64`, `entry count u32`, the encoded entry
//! records, and a CRC32 of the chunk record. With `resume`, an existing journal for the same
//! build (same header bytes and chunk size) is scanned: chunks with a valid checksum are kept,
//! damaged or missing ones are computed; a torn record at the end is cut off. A journal from a
//! different build is refused ([`CodebookError::JournalMismatch`]). Without `resume` any old
//! journal is overwritten. When every chunk is done, the final file is assembled in entry order
//! from the journal into a temporary file ([`crate::io::write_atomic`]), renamed into place, and
//! the journal is deleted. An interrupted build therefore never leaves a file that looks valid.

use super::format::{encode_record, validate_layout, CodebookHeader};
use super::sampling::Sampler;
use super::{CodebookError, EntryData, EntryLayout, Flags, ForwardModel, SamplingSpec};
use crate::error::compact_number;
use crate::io::IoError;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, IsTerminal, Read, Seek, SeekFrom, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Journal magic bytes.
pub const JOURNAL_MAGIC: [u8; 8] = *b"VTINVCBJ";
/// Journal format version.
pub const JOURNAL_VERSION: u32 = 1;
/// Default chunk size (entries per journal record).
pub const DEFAULT_CHUNK_SIZE: usize = 256;

/// One shard of a build: `index` of `count` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: u32,
    /// Number of shards the build is cut into (at least 1).
    pub count: u32,
}

impl Shard {
    /// Validated constructor (`count >= 1`, `index < count`).
    pub fn new(index: u32, count: u32) -> Result<Self, CodebookError> {
        if count == 0 || index >= count {
            return Err(CodebookError::Spec(format!(
                "shard {index}/{count}: need 0 <= index < count"
            )));
        }
        Ok(Shard { index, count })
    }

    /// Parse `"I/N"` (as on the command line).
    pub fn parse(s: &str) -> Result<Self, CodebookError> {
        let bad = || CodebookError::Spec(format!("shard {s:?}: expected I/N, e.g. 0/4"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }

    /// Entries owned by this shard in a build of `n_total` entries of independent entries
    /// (group size 1).
    pub fn range(&self, n_total: u64) -> Range<u64> {
        self.range_grouped(n_total, 1)
    }

    /// Entries owned by this shard in a build of `n_total` entries evaluated in groups of
    /// `group` (`>= 1`): whole groups only, so no group is split between shards. A shard
    /// that [`Shard::new`] refuses (`count` 0, `index >= count`) owns none
    /// (`n_total..n_total`).
    pub fn range_grouped(&self, n_total: u64, group: u64) -> Range<u64> {
        if self.index >= self.count {
            return n_total..n_total;
        }
        let group = group.max(1);
        let n_groups = n_total.div_ceil(group);
        let f = |i: u32| {
            let g = (n_groups as u128 * i as u128 / self.count as u128) as u64;
            g.saturating_mul(group).min(n_total)
        };
        f(self.index)..f(self.index + 1)
    }
}

/// Settings of one build run.
#[derive(Debug, Clone)]
pub struct BuildOptions {
    /// Seed of the sampling randomisation.
    pub seed: u64,
    /// Total entries N of the whole build (all shards).
    pub n_entries: u64,
    /// Build only this shard (`None`: everything, stored as shard 0/1).
    pub shard: Option<Shard>,
    /// Keep valid chunks of an existing journal instead of recomputing them.
    pub resume: bool,
    /// Show a progress bar (only if stderr is a terminal).
    pub progress: bool,
    /// Entries per chunk (journal granularity, rounded up to whole groups of the model; does
    /// not change the output file).
    pub chunk_size: usize,
    /// Test hook: stop with [`CodebookError::Interrupted`] after computing this many chunks
    /// in this run (the journal is kept, as after a kill).
    pub stop_after_chunks: Option<usize>,
}

impl BuildOptions {
    /// Options for a whole (unsharded) build of `n_entries` entries from `seed`: no resume, no
    /// progress bar, [`DEFAULT_CHUNK_SIZE`].
    pub fn new(seed: u64, n_entries: u64) -> Self {
        BuildOptions {
            seed,
            n_entries,
            shard: None,
            resume: false,
            progress: false,
            chunk_size: DEFAULT_CHUNK_SIZE,
            stop_after_chunks: None,
        }
    }
}

/// What a build did.
#[derive(Debug, Clone, Serialize)]
pub struct BuildReport {
    /// The file written.
    pub out: PathBuf,
    /// Entry range written to `out`: first entry (inclusive).
    pub entry_start: u64,
    /// End of the entry range written to `out` (exclusive).
    pub entry_end: u64,
    /// Chunks of this shard's range.
    pub chunks_total: usize,
    /// Chunks computed in this run.
    pub chunks_computed: usize,
    /// Chunks taken from a resumed journal instead of being computed.
    pub chunks_reused: usize,
    /// Records of a resumed journal given up and recomputed: damaged (checksum) or incomplete
    /// (a write cut short by the interruption).
    pub journal_records_discarded: usize,
    /// Entries computed in this run (reused chunks not counted).
    pub entries_computed: u64,
    /// Entries of the file without an invalid flag.
    pub valid_entries: u64,
    /// Wall time of this run, s.
    pub elapsed_s: f64,
    /// Computed entries per second of wall time in this run.
    pub entries_per_s: f64,
}

/// The journal path of an output path: `OUT.partial`, or, when that name would be longer
/// than a file name may be, `OUT` cut to 200 bytes + `.` + the CRC-32 of the whole name +
/// `.partial` (the same output always has the same journal, so `--resume` finds it).
pub fn journal_path(out: &Path) -> PathBuf {
    use std::os::unix::ffi::{OsStrExt, OsStringExt};
    const SUFFIX: &[u8] = b".partial";
    let name = out.file_name().map_or(&[][..], |n| n.as_bytes());
    if name.len() + SUFFIX.len() <= crate::io::MAX_FILE_NAME_BYTES {
        let mut s = out.as_os_str().to_os_string();
        s.push(".partial");
        return PathBuf::from(s);
    }
    let mut short = name[..200].to_vec();
    short.extend_from_slice(format!(".{:08x}", crc32fast::hash(name)).as_bytes());
    short.extend_from_slice(SUFFIX);
    out.with_file_name(std::ffi::OsString::from_vec(short))
}

fn check_output(layout: &EntryLayout, entry: u64, d: &EntryData) -> Result<Flags, CodebookError> {
    let bad = |reason: String| Err(CodebookError::ModelOutput { entry, reason });
    if d.areas.len() != layout.n_sections {
        return bad(format!(
            "{} areas for {} sections",
            d.areas.len(),
            layout.n_sections
        ));
    }
    if d.points_mm.len() != layout.point_names.len() {
        return bad(format!(
            "{} points for {} point names",
            d.points_mm.len(),
            layout.point_names.len()
        ));
    }
    let finite = d.areas.iter().all(|v| v.is_finite())
        && d.length_cm.is_finite()
        && d.formants
            .iter()
            .chain(d.bandwidths.iter())
            .all(|v| v.is_finite())
        && d.points_mm
            .iter()
            .all(|p| p[0].is_finite() && p[1].is_finite());
    let mut flags = d.flags;
    if !finite {
        flags.0 |= Flags::NON_FINITE;
    }
    Ok(flags)
}

/// Compute the encoded records of entries `range` (whole groups of `group` entries, starting
/// at a group boundary).
fn compute_range<M: ForwardModel + ?Sized>(
    model: &M,
    layout: &EntryLayout,
    sampler: &Sampler,
    range: Range<u64>,
    group: u64,
) -> Result<Vec<u8>, CodebookError> {
    let mut out = Vec::with_capacity((range.end - range.start) as usize * layout.record_bytes());
    let mut a = range.start;
    while a < range.end {
        let b = (a + group).min(range.end);
        let maps: Vec<Vec<f64>> = (a..b).map(|k| sampler.map(k)).collect();
        let data = model.evaluate_group(&maps);
        if data.len() != maps.len() {
            return Err(CodebookError::ModelOutput {
                entry: a,
                reason: format!("{} results for a group of {} MAPs", data.len(), maps.len()),
            });
        }
        for ((k, map), mut d) in (a..b).zip(&maps).zip(data) {
            d.flags = check_output(layout, k, &d)?;
            encode_record(layout, map, &d, &mut out);
        }
        a = b;
    }
    Ok(out)
}

struct Journal {
    path: PathBuf,
    /// chunk index -> offset of its payload in the journal file.
    chunks: BTreeMap<u64, u64>,
    file: BufWriter<File>,
    end: u64,
    /// Records of a resumed journal that were given up ([`JournalScan::discarded`]).
    discarded: usize,
}

fn journal_header(chunk_size: usize, header: &[u8]) -> Vec<u8> {
    let mut j = Vec::with_capacity(header.len() + 28);
    j.extend_from_slice(&JOURNAL_MAGIC);
    j.extend_from_slice(&JOURNAL_VERSION.to_le_bytes());
    j.extend_from_slice(&(chunk_size as u64).to_le_bytes());
    j.extend_from_slice(&(header.len() as u32).to_le_bytes());
    j.extend_from_slice(header);
    let crc = crc32fast::hash(&j);
    j.extend_from_slice(&crc.to_le_bytes());
    j
}

/// What a scan of an existing journal found.
struct JournalScan {
    /// chunk index -> offset of its payload.
    chunks: BTreeMap<u64, u64>,
    /// End of the last whole record (the journal is cut there).
    end: u64,
    /// Records given up: a checksum that fails, or bytes after the last whole record (a torn
    /// write or garbage).
    discarded: usize,
}

/// Scan an existing journal for its valid chunks.
fn scan_journal(
    path: &Path,
    expected_header: &[u8],
    chunk_len: &dyn Fn(u64) -> Option<u64>,
    record_bytes: u64,
) -> Result<JournalScan, CodebookError> {
    let io_err = |e| CodebookError::Io(IoError::read(path, e));
    let mut f = File::open(path).map_err(io_err)?;
    let file_len = f.metadata().map_err(io_err)?.len();
    let mismatch = |reason: &str| CodebookError::JournalMismatch {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    };
    let hlen = expected_header.len() as u64;
    if file_len < hlen {
        // A journal cut inside its header holds nothing: start again.
        return Ok(JournalScan {
            chunks: BTreeMap::new(),
            end: 0,
            discarded: usize::from(file_len > 0),
        });
    }
    let mut head = vec![0u8; expected_header.len()];
    f.read_exact(&mut head).map_err(io_err)?;
    if head != expected_header {
        if head[..8] != JOURNAL_MAGIC {
            return Err(mismatch("not a codebook journal"));
        }
        // A header of this build's length whose own checksum fails is damaged, not another
        // build's (magic 8 bytes, version 4, chunk size 8, then the codebook header's length).
        let n = head.len() - 4;
        let same_length = head[20..24] == expected_header[20..24];
        let stored = u32::from_le_bytes([head[n], head[n + 1], head[n + 2], head[n + 3]]);
        if same_length && stored != crc32fast::hash(&head[..n]) {
            return Err(mismatch("its header is damaged (checksum mismatch)"));
        }
        return Err(mismatch(
            "it belongs to a different build (model, speaker, seed, N, shard, sampling or \
             chunk size)",
        ));
    }
    let mut chunks = BTreeMap::new();
    let mut pos = hlen;
    let mut buf = Vec::new();
    let mut discarded = 0usize;
    loop {
        if pos + 12 > file_len {
            break;
        }
        let mut rh = [0u8; 12];
        f.read_exact(&mut rh).map_err(io_err)?;
        let mut ib = [0u8; 8];
        ib.copy_from_slice(&rh[..8]);
        let idx = u64::from_le_bytes(ib);
        let n = u32::from_le_bytes([rh[8], rh[9], rh[10], rh[11]]) as u64;
        match chunk_len(idx) {
            Some(len) if len == n => {}
            _ => break, // garbage: stop scanning here
        }
        let payload = n * record_bytes;
        if pos + 12 + payload + 4 > file_len {
            break; // torn record at the end
        }
        buf.resize(payload as usize + 4, 0);
        f.read_exact(&mut buf).map_err(io_err)?;
        let mut h = crc32fast::Hasher::new();
        h.update(&rh);
        h.update(&buf[..payload as usize]);
        let p = payload as usize;
        let stored = u32::from_le_bytes([buf[p], buf[p + 1], buf[p + 2], buf[p + 3]]);
        if stored == h.finalize() {
            chunks.insert(idx, pos + 12);
        } else {
            discarded += 1;
        }
        pos += 12 + payload + 4;
    }
    if pos < file_len {
        discarded += 1;
    }
    Ok(JournalScan {
        chunks,
        end: pos,
        discarded,
    })
}

impl Journal {
    fn open(
        path: &Path,
        header: &[u8],
        resume: bool,
        chunk_len: &dyn Fn(u64) -> Option<u64>,
        record_bytes: u64,
    ) -> Result<Self, CodebookError> {
        let werr = |e| CodebookError::Io(IoError::write(path, e));
        let JournalScan {
            chunks,
            end,
            discarded,
        } = if resume && path.exists() {
            scan_journal(path, header, chunk_len, record_bytes)?
        } else {
            JournalScan {
                chunks: BTreeMap::new(),
                end: 0,
                discarded: 0,
            }
        };
        let mut file = if end == 0 {
            let mut f = File::create(path).map_err(werr)?;
            f.write_all(header).map_err(werr)?;
            f
        } else {
            let mut f = OpenOptions::new().write(true).open(path).map_err(werr)?;
            f.set_len(end).map_err(werr)?;
            f.seek(SeekFrom::Start(end)).map_err(werr)?;
            f
        };
        file.flush().map_err(werr)?;
        let end = end.max(header.len() as u64);
        Ok(Journal {
            path: path.to_path_buf(),
            chunks,
            file: BufWriter::new(file),
            end,
            discarded,
        })
    }

    fn append(&mut self, idx: u64, n: u64, payload: &[u8]) -> Result<(), CodebookError> {
        let werr = |e| CodebookError::Io(IoError::write(&self.path, e));
        let mut rh = [0u8; 12];
        rh[..8].copy_from_slice(&idx.to_le_bytes());
        rh[8..].copy_from_slice(&(n as u32).to_le_bytes());
        let mut h = crc32fast::Hasher::new();
        h.update(&rh);
        h.update(payload);
        let crc = h.finalize();
        self.file.write_all(&rh).map_err(werr)?;
        self.file.write_all(payload).map_err(werr)?;
        self.file.write_all(&crc.to_le_bytes()).map_err(werr)?;
        self.chunks.insert(idx, self.end + 12);
        self.end += 12 + payload.len() as u64 + 4;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), CodebookError> {
        self.file
            .flush()
            .map_err(|e| CodebookError::Io(IoError::write(&self.path, e)))
    }
}

fn progress_bar(show: bool, len: u64, done: u64) -> indicatif::ProgressBar {
    if !show || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} entries ({per_sec}, ETA {eta})",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_position(done);
    pb.reset_eta();
    pb
}

/// Build a codebook (or one shard of it) into `out`.
///
/// Entry `k` of the build is the result for `map_k` of `model.evaluate_group` over the MAPs of
/// its group, `map_k` from [`Sampler::map`](super::sampling::Sampler::map). See the module documentation for sharding,
/// chunks and the resume journal. Runs on the current rayon pool (use
/// `ThreadPool::install` to choose the thread count).
pub fn build<M: ForwardModel + ?Sized>(
    model: &M,
    spec: &SamplingSpec,
    opts: &BuildOptions,
    out: &Path,
) -> Result<BuildReport, CodebookError> {
    let start_time = Instant::now();
    let layout = model.layout();
    validate_layout(&layout)?;
    spec.validate(layout.muscle_names.len())?;
    if opts.chunk_size == 0 {
        return Err(CodebookError::Spec("chunk size must be at least 1".into()));
    }
    // A build holds at most 2^32 - 1 entries (see `Sampler::new`), and a journal record
    // counts its entries in a u32; a larger chunk would overflow the chunk arithmetic.
    if opts.chunk_size as u64 > u32::MAX as u64 {
        return Err(CodebookError::Spec(format!(
            "chunk_size is {} entries, allowed 1 to {}",
            compact_number(opts.chunk_size as f64),
            u32::MAX
        )));
    }
    let sampler = Sampler::new(spec, opts.seed, opts.n_entries)?;
    let group = model.group_size() as u64;
    if group == 0 {
        return Err(CodebookError::Spec(
            "the forward model's group size must be at least 1".into(),
        ));
    }
    let shard = opts.shard.unwrap_or(Shard { index: 0, count: 1 });
    let shard = Shard::new(shard.index, shard.count)?;
    let range = shard.range_grouped(opts.n_entries, group);
    let header = CodebookHeader {
        fingerprint: model.fingerprint(),
        spec_hash: spec.hash(),
        seed: opts.seed,
        total_entries: opts.n_entries,
        shard_index: shard.index,
        shard_count: shard.count,
        entry_start: range.start,
        entry_end: range.end,
        layout: layout.clone(),
    };
    let header_bytes = header.encode();
    // Whole groups per chunk; the shard starts at a group boundary, so every chunk does too.
    let cs = (opts.chunk_size as u64).div_ceil(group) * group;
    let n_in = range.end - range.start;
    let n_chunks = n_in.div_ceil(cs);
    let chunk_range = |c: u64| {
        let a = range.start + c * cs;
        a..(a + cs).min(range.end)
    };
    let chunk_len = |c: u64| {
        if c < n_chunks {
            let r = chunk_range(c);
            Some(r.end - r.start)
        } else {
            None
        }
    };
    let rec = layout.record_bytes() as u64;
    let jpath = journal_path(out);
    let jheader = journal_header(cs as usize, &header_bytes);
    let journal = Journal::open(&jpath, &jheader, opts.resume, &chunk_len, rec)?;

    let chunks_reused = journal.chunks.len();
    let journal_records_discarded = journal.discarded;
    let pending: Vec<u64> = (0..n_chunks)
        .filter(|c| !journal.chunks.contains_key(c))
        .collect();
    let reused_entries: u64 = journal.chunks.keys().filter_map(|&c| chunk_len(c)).sum();
    let pb = progress_bar(opts.progress, n_in, reused_entries);

    // Chunks go to the journal as they finish (any order: the journal is indexed by chunk),
    // so no thread waits for the slowest chunk of a batch.
    let todo: &[u64] = match opts.stop_after_chunks {
        Some(limit) => &pending[..limit.min(pending.len())],
        None => &pending,
    };
    let journal = Mutex::new(journal);
    let entries_computed = AtomicU64::new(0);
    let outcome: Result<(), CodebookError> = todo.par_iter().try_for_each(|&c| {
        let r = chunk_range(c);
        let payload = compute_range(model, &layout, &sampler, r.clone(), group)?;
        let n = r.end - r.start;
        let mut j = journal.lock().unwrap_or_else(|e| e.into_inner());
        j.append(c, n, &payload)?;
        j.flush()?;
        drop(j);
        entries_computed.fetch_add(n, Ordering::Relaxed);
        pb.inc(n);
        Ok(())
    });
    let mut journal = journal.into_inner().unwrap_or_else(|e| e.into_inner());
    journal.flush()?;
    outcome?;
    let computed = todo.len();
    let entries_computed = entries_computed.into_inner();
    if todo.len() < pending.len() {
        pb.abandon();
        return Err(CodebookError::Interrupted {
            chunks_done: computed,
        });
    }
    pb.finish_and_clear();

    // Assemble the final file in entry order from the journal.
    let Journal { chunks, file, .. } = journal;
    drop(file);
    let rerr = |e| CodebookError::Io(IoError::read(&jpath, e));
    let mut jf = File::open(&jpath).map_err(rerr)?;
    let mut valid = 0u64;
    crate::io::write_atomic(out, |w| -> Result<(), CodebookError> {
        let werr = |e| CodebookError::Io(IoError::write(out, e));
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&header_bytes);
        w.write_all(&header_bytes).map_err(werr)?;
        let mut buf = Vec::new();
        for c in 0..n_chunks {
            let off = *chunks.get(&c).ok_or_else(|| {
                CodebookError::Format(format!("internal: chunk {c} missing from the journal"))
            })?;
            let n = chunk_len(c).unwrap_or(0);
            buf.resize((n * rec) as usize, 0);
            jf.seek(SeekFrom::Start(off)).map_err(rerr)?;
            jf.read_exact(&mut buf).map_err(rerr)?;
            for r in buf.chunks_exact(rec as usize) {
                let f = &r[r.len() - 4..];
                if Flags(u32::from_le_bytes([f[0], f[1], f[2], f[3]])).is_valid() {
                    valid += 1;
                }
            }
            hasher.update(&buf);
            w.write_all(&buf).map_err(werr)?;
        }
        w.write_all(&hasher.finalize().to_le_bytes())
            .map_err(werr)?;
        Ok(())
    })?;
    drop(jf);
    std::fs::remove_file(&jpath).map_err(|e| CodebookError::Io(IoError::write(&jpath, e)))?;
    let elapsed_s = start_time.elapsed().as_secs_f64();
    Ok(BuildReport {
        out: out.to_path_buf(),
        entry_start: range.start,
        entry_end: range.end,
        chunks_total: n_chunks as usize,
        chunks_computed: computed,
        chunks_reused,
        journal_records_discarded,
        entries_computed,
        valid_entries: valid,
        elapsed_s,
        entries_per_s: if elapsed_s > 0.0 {
            entries_computed as f64 / elapsed_s
        } else {
            0.0
        },
    })
}
