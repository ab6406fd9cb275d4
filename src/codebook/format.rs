//! The codebook file format (version 1).
//!
//! All integers and floats are **little-endian**. A file is:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic [`MAGIC`] (`VTINVCB` and a zero byte) |
//! | 4 | format version `u32` ([`FORMAT_VERSION`]) |
//! | 4 | header body length `L` (`u32`, at most [`MAX_HEADER_BYTES`]) |
//! | L | header body, below |
//! | 4 | CRC32 of all preceding bytes (header checksum) |
//! | n·R | `n = entry_end - entry_start` entry records of `R` bytes each |
//! | 4 | CRC32 (crc32fast, IEEE) of **all** preceding bytes (file checksum) |
//!
//! Header body: `fingerprint u64`, `spec_hash u64`, `seed u64`, `total_entries u64`,
//! `shard_index u32`, `shard_count u32`, `entry_start u64`, `entry_end u64`, `n_muscles u32`,
//! `n_points u32`, `n_sections u32`, then the muscle names and the point names, each as a `u16`
//! byte length and UTF-8 bytes.
//!
//! Entry record (all `f32` except the last word): MAP (`n_muscles`), areas (`n_sections`,
//! cm²), total length (cm), F1-F4 (Hz), B1-B4 (Hz), points (`n_points` × (x, y), mm), flags
//! (`u32`, see [`Flags`]). Records are in entry order.
//!
//! The header has its own checksum so that a corrupted header byte is reported as corruption,
//! not as a wrong size; declared sizes are checked against the real file length before any
//! allocation.

use super::{CodebookError, EntryData, EntryLayout, Flags, N_FORMANTS};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Magic bytes at the start of every codebook file.
pub const MAGIC: [u8; 8] = *b"VTINVCB\0";
/// The format version this code reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// Upper bound on the header body length (names included).
pub const MAX_HEADER_BYTES: u32 = 1 << 20;
/// Bytes before the header body (magic, version, body length).
pub const PREFIX_BYTES: usize = 16;

/// The header of a codebook file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CodebookHeader {
    /// Model + speaker fingerprint ([`super::ForwardModel::fingerprint`]).
    pub fingerprint: u64,
    /// Hash of the sampling specification ([`super::SamplingSpec::hash`]).
    pub spec_hash: u64,
    /// Seed of the sampling randomisation ([`super::BuildOptions::seed`]).
    pub seed: u64,
    /// N of the whole build (all shards).
    pub total_entries: u64,
    /// Shard `(index, count)`; `(0, 1)` for an unsharded or merged file.
    pub shard_index: u32,
    /// Number of shards of the build; see `shard_index`.
    pub shard_count: u32,
    /// Entries `entry_start..entry_end` of the build are stored in this file.
    pub entry_start: u64,
    /// End of the stored entries (exclusive); see `entry_start`.
    pub entry_end: u64,
    /// Names and sizes of every entry record.
    pub layout: EntryLayout,
}

impl CodebookHeader {
    /// Entries stored in this file.
    pub fn n_entries(&self) -> u64 {
        self.entry_end - self.entry_start
    }

    /// Encoded header: prefix, body and header checksum.
    pub fn encode(&self) -> Vec<u8> {
        let mut body = Vec::new();
        for v in [
            self.fingerprint,
            self.spec_hash,
            self.seed,
            self.total_entries,
        ] {
            body.extend_from_slice(&v.to_le_bytes());
        }
        body.extend_from_slice(&self.shard_index.to_le_bytes());
        body.extend_from_slice(&self.shard_count.to_le_bytes());
        body.extend_from_slice(&self.entry_start.to_le_bytes());
        body.extend_from_slice(&self.entry_end.to_le_bytes());
        let l = &self.layout;
        for v in [l.muscle_names.len(), l.point_names.len(), l.n_sections] {
            body.extend_from_slice(&(v as u32).to_le_bytes());
        }
        for name in l.muscle_names.iter().chain(l.point_names.iter()) {
            body.extend_from_slice(&(name.len() as u16).to_le_bytes());
            body.extend_from_slice(name.as_bytes());
        }
        let mut out = Vec::with_capacity(PREFIX_BYTES + body.len() + 4);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&body);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Total file size implied by this header, or `None` on overflow.
    pub fn file_size(&self, header_bytes: usize) -> Option<u64> {
        let rec = self.layout.record_bytes() as u64;
        self.n_entries()
            .checked_mul(rec)?
            .checked_add(header_bytes as u64)?
            .checked_add(4)
    }
}

/// Check that a layout can be written (names fit, sizes sane).
pub fn validate_layout(layout: &EntryLayout) -> Result<(), CodebookError> {
    let bad = |m: String| Err(CodebookError::Spec(m));
    if layout.muscle_names.is_empty() {
        return bad("layout has no muscles".into());
    }
    if layout.muscle_names.len() > 4096 || layout.point_names.len() > 4096 {
        return bad("layout has more than 4096 muscles or points".into());
    }
    if layout.n_sections == 0 || layout.n_sections > 65536 {
        return bad(format!("layout has {} sections", layout.n_sections));
    }
    for n in layout.muscle_names.iter().chain(layout.point_names.iter()) {
        if n.is_empty() || n.len() > 256 {
            return bad(format!("name {n:?} must have 1 to 256 bytes"));
        }
        // Names are printed (`codebook info`, error messages): no terminal control codes.
        if n.chars().any(char::is_control) {
            return bad(format!("name {n:?} holds control characters"));
        }
    }
    Ok(())
}

fn truncated(path: &Path, expected: u64, actual: u64, what: &'static str) -> CodebookError {
    CodebookError::Truncated {
        path: path.to_path_buf(),
        expected,
        actual,
        what,
    }
}

struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| {
            let mut a = [0u8; 8];
            a.copy_from_slice(b);
            u64::from_le_bytes(a)
        })
    }
}

/// Check magic and version of the first bytes; returns the header body length.
fn check_prefix(path: &Path, prefix: &[u8], file_len: u64) -> Result<u32, CodebookError> {
    let n = prefix.len().min(MAGIC.len());
    if prefix[..n] != MAGIC[..n] {
        return Err(CodebookError::BadMagic {
            path: path.to_path_buf(),
        });
    }
    if prefix.len() < PREFIX_BYTES {
        return Err(truncated(
            path,
            PREFIX_BYTES as u64,
            file_len,
            "file header",
        ));
    }
    let version = u32::from_le_bytes([prefix[8], prefix[9], prefix[10], prefix[11]]);
    if version != FORMAT_VERSION {
        return Err(CodebookError::UnsupportedVersion {
            path: path.to_path_buf(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let body_len = u32::from_le_bytes([prefix[12], prefix[13], prefix[14], prefix[15]]);
    if body_len > MAX_HEADER_BYTES {
        return Err(CodebookError::Format(format!(
            "{}: header length {body_len} exceeds {MAX_HEADER_BYTES}",
            path.display()
        )));
    }
    Ok(body_len)
}

/// Parse and verify a complete header (`bytes` = prefix + body + header CRC).
fn parse_header(path: &Path, bytes: &[u8]) -> Result<CodebookHeader, CodebookError> {
    let n = bytes.len() - 4;
    let stored = u32::from_le_bytes([bytes[n], bytes[n + 1], bytes[n + 2], bytes[n + 3]]);
    let computed = crc32fast::hash(&bytes[..n]);
    if stored != computed {
        return Err(CodebookError::Corrupt {
            path: path.to_path_buf(),
            part: "header",
            stored,
            computed,
        });
    }
    let bad = |m: &str| CodebookError::Format(format!("{}: {m}", path.display()));
    let mut c = Cursor {
        bytes: &bytes[PREFIX_BYTES..n],
        pos: 0,
    };
    let short = || bad("header body too short");
    let fingerprint = c.u64().ok_or_else(short)?;
    let spec_hash = c.u64().ok_or_else(short)?;
    let seed = c.u64().ok_or_else(short)?;
    let total_entries = c.u64().ok_or_else(short)?;
    let shard_index = c.u32().ok_or_else(short)?;
    let shard_count = c.u32().ok_or_else(short)?;
    let entry_start = c.u64().ok_or_else(short)?;
    let entry_end = c.u64().ok_or_else(short)?;
    let n_muscles = c.u32().ok_or_else(short)? as usize;
    let n_points = c.u32().ok_or_else(short)? as usize;
    let n_sections = c.u32().ok_or_else(short)? as usize;
    if n_muscles > 4096 || n_points > 4096 || n_sections > 65536 {
        return Err(bad("implausible layout sizes"));
    }
    let mut names = Vec::with_capacity(n_muscles + n_points);
    for _ in 0..n_muscles + n_points {
        let len = c.u16().ok_or_else(short)? as usize;
        let raw = c.take(len).ok_or_else(short)?;
        let s = std::str::from_utf8(raw).map_err(|_| bad("name is not UTF-8"))?;
        if s.chars().any(char::is_control) {
            return Err(bad("a muscle or point name holds control characters"));
        }
        names.push(s.to_string());
    }
    if c.pos != c.bytes.len() {
        return Err(bad("header body has unexpected extra bytes"));
    }
    if shard_count == 0 || shard_index >= shard_count {
        return Err(bad("shard index out of range"));
    }
    if entry_start > entry_end || entry_end > total_entries {
        return Err(bad("entry range outside 0..N"));
    }
    let point_names = names.split_off(n_muscles);
    Ok(CodebookHeader {
        fingerprint,
        spec_hash,
        seed,
        total_entries,
        shard_index,
        shard_count,
        entry_start,
        entry_end,
        layout: EntryLayout {
            muscle_names: names,
            point_names,
            n_sections,
        },
    })
}

/// Decode and verify a header from the start of `bytes` (a whole file or its beginning);
/// returns the header and its encoded length.
pub fn decode_header(
    path: &Path,
    bytes: &[u8],
    file_len: u64,
) -> Result<(CodebookHeader, usize), CodebookError> {
    let body_len = check_prefix(path, &bytes[..bytes.len().min(PREFIX_BYTES)], file_len)?;
    let header_len = PREFIX_BYTES + body_len as usize + 4;
    if bytes.len() < header_len {
        return Err(truncated(path, header_len as u64, file_len, "header"));
    }
    let h = parse_header(path, &bytes[..header_len])?;
    Ok((h, header_len))
}

/// Check a file's length against its header.
fn check_size(
    path: &Path,
    h: &CodebookHeader,
    header_len: usize,
    file_len: u64,
) -> Result<(), CodebookError> {
    let expected = h.file_size(header_len).ok_or_else(|| {
        CodebookError::Format(format!("{}: declared size overflows", path.display()))
    })?;
    if file_len < expected {
        return Err(truncated(path, expected, file_len, "entry records"));
    }
    if file_len > expected {
        return Err(CodebookError::TrailingBytes {
            path: path.to_path_buf(),
            extra: file_len - expected,
        });
    }
    Ok(())
}

/// Verify a file without loading it (streaming checksum): returns its header, header
/// length and file length (bytes). Used by merge and info.
pub fn verify_file(path: &Path) -> Result<(CodebookHeader, usize, u64), CodebookError> {
    let io_err = |e| CodebookError::Io(crate::io::IoError::read(path, e));
    let mut f = std::fs::File::open(path).map_err(io_err)?;
    let file_len = f.metadata().map_err(io_err)?.len();
    let mut prefix = Vec::with_capacity(PREFIX_BYTES);
    (&mut f)
        .take(PREFIX_BYTES as u64)
        .read_to_end(&mut prefix)
        .map_err(io_err)?;
    let body_len = check_prefix(path, &prefix, file_len)?;
    let header_len = PREFIX_BYTES + body_len as usize + 4;
    if file_len < header_len as u64 {
        return Err(truncated(path, header_len as u64, file_len, "header"));
    }
    let mut hbytes = prefix;
    (&mut f)
        .take((header_len - PREFIX_BYTES) as u64)
        .read_to_end(&mut hbytes)
        .map_err(io_err)?;
    let h = parse_header(path, &hbytes)?;
    check_size(path, &h, header_len, file_len)?;
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&hbytes);
    // Record by record: the checksum first, then (once it holds) the values, as `decode`.
    let words = h.layout.record_words();
    let count = h.n_entries();
    let mut reader = std::io::BufReader::with_capacity(1 << 20, f);
    let mut record = vec![0u8; 4 * words];
    let mut values = vec![0.0f32; words - 1];
    let mut suspect: Option<CodebookError> = None;
    for k in 0..count {
        reader.read_exact(&mut record).map_err(io_err)?;
        hasher.update(&record);
        if suspect.is_some() {
            continue;
        }
        for (v, b) in values.iter_mut().zip(record.chunks_exact(4)) {
            *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        let b = &record[4 * (words - 1)..];
        let flags = Flags(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if let Err(e) = check_record(path, &h.layout, h.entry_start + k, &values, flags) {
            suspect = Some(e);
        }
    }
    let mut crc = [0u8; 4];
    reader.read_exact(&mut crc).map_err(io_err)?;
    let stored = u32::from_le_bytes(crc);
    let computed = hasher.finalize();
    if stored != computed {
        return Err(CodebookError::Corrupt {
            path: path.to_path_buf(),
            part: "file",
            stored,
            computed,
        });
    }
    if let Some(e) = suspect {
        return Err(e);
    }
    Ok((h, header_len, file_len))
}

/// Append one encoded entry record. The caller guarantees the sizes match the layout.
pub fn encode_record(layout: &EntryLayout, map: &[f64], d: &EntryData, out: &mut Vec<u8>) {
    debug_assert_eq!(map.len(), layout.muscle_names.len());
    let mut put = |v: f64| out.extend_from_slice(&(v as f32).to_le_bytes());
    map.iter().for_each(|&v| put(v));
    d.areas.iter().for_each(|&v| put(v));
    put(d.length_cm);
    d.formants.iter().for_each(|&v| put(v));
    d.bandwidths.iter().for_each(|&v| put(v));
    for p in &d.points_mm {
        put(p[0]);
        put(p[1]);
    }
    out.extend_from_slice(&d.flags.0.to_le_bytes());
}

/// A codebook loaded in memory.
#[derive(Debug, Clone)]
pub struct Codebook {
    /// The file's header (fingerprint, build, shard range, layout).
    pub header: CodebookHeader,
    /// Source file, if read from one.
    pub path: Option<PathBuf>,
    /// Record values without the flags word (stride `record_words - 1`).
    values: Vec<f32>,
    flags: Vec<u32>,
}

/// One entry of a loaded codebook (borrowed slices, stored precision f32).
#[derive(Debug, Clone, Copy)]
pub struct EntryView<'a> {
    /// Global entry index in the build (`entry_start + local index`).
    pub index: u64,
    /// Activations in [0, 1], one per muscle in layout order.
    pub map: &'a [f32],
    /// cm², glottis to lips.
    pub areas: &'a [f32],
    /// Total vocal-tract length, cm.
    pub length_cm: f32,
    /// F1-F4, Hz.
    pub formants: &'a [f32],
    /// B1-B4, Hz.
    pub bandwidths: &'a [f32],
    /// Points as x0, y0, x1, y1, ... in mm, layout order.
    pub points_mm: &'a [f32],
    /// Validity flags of the entry.
    pub flags: Flags,
}

impl EntryView<'_> {
    /// Point `j` (mm).
    pub fn point(&self, j: usize) -> [f32; 2] {
        [self.points_mm[2 * j], self.points_mm[2 * j + 1]]
    }
    /// The MAP in f64.
    pub fn map_f64(&self) -> Vec<f64> {
        self.map.iter().map(|&v| v as f64).collect()
    }
    /// Convert to the model's output type (f64).
    pub fn to_entry_data(&self) -> EntryData {
        let f = |s: &[f32]| {
            let mut a = [0.0; N_FORMANTS];
            for (o, &v) in a.iter_mut().zip(s) {
                *o = v as f64;
            }
            a
        };
        EntryData {
            areas: self.areas.iter().map(|&v| v as f64).collect(),
            length_cm: self.length_cm as f64,
            formants: f(self.formants),
            bandwidths: f(self.bandwidths),
            points_mm: self
                .points_mm
                .chunks_exact(2)
                .map(|p| [p[0] as f64, p[1] as f64])
                .collect(),
            flags: self.flags,
        }
    }
}

/// One record's values that no build writes, though the checksum holds (a file written by
/// other software, or edited and re-summed): activations outside [0, 1] or not finite in any
/// entry; in a valid entry, formants, bandwidths, length, areas or points that are not finite,
/// formants and the length outside what a vocal tract has, formants not ascending, or an area
/// or bandwidth that is not positive. `values` are the record's
/// words before its flags.
fn check_record(
    path: &Path,
    layout: &EntryLayout,
    index: u64,
    values: &[f32],
    flags: Flags,
) -> Result<(), CodebookError> {
    let bad = |what: String| {
        Err(CodebookError::Format(format!(
            "{}: entry {index}: {what}: not a codebook this vtinv built",
            path.display()
        )))
    };
    let (map, rest) = values.split_at(layout.muscle_names.len());
    let (areas, rest) = rest.split_at(layout.n_sections);
    let length_cm = rest[0];
    let (formants, rest) = rest[1..].split_at(N_FORMANTS);
    let (bandwidths, points_mm) = rest.split_at(N_FORMANTS);
    if let Some((k, a)) = map
        .iter()
        .enumerate()
        .find(|(_, a)| !(0.0..=1.0).contains(*a))
    {
        return bad(format!("activation of {} is {a}", layout.muscle_names[k]));
    }
    if !flags.is_valid() {
        return Ok(());
    }
    if let Some(f) = formants
        .iter()
        .find(|f| !(f.is_finite() && **f > 0.0 && **f < MAX_FORMANT_HZ))
    {
        return bad(format!("formant {f} Hz in a valid entry"));
    }
    if !(length_cm.is_finite() && length_cm > 0.0 && length_cm < MAX_LENGTH_CM) {
        return bad(format!("tract length {length_cm} cm in a valid entry"));
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !(finite(bandwidths) && finite(areas) && finite(points_mm)) {
        return bad("non-finite bandwidth, area or point in a valid entry".into());
    }
    // A valid entry is open everywhere: a closed section (area <= 0) sets the closure flag.
    if let Some(a) = areas.iter().find(|a| **a <= 0.0) {
        return bad(format!(
            "area {a} cm² in a valid entry (only closed entries have one)"
        ));
    }
    if formants.windows(2).any(|w| w[0] >= w[1]) {
        return bad(format!(
            "formants {formants:?} Hz not ascending in a valid entry"
        ));
    }
    if let Some(b) = bandwidths.iter().find(|b| **b <= 0.0) {
        return bad(format!(
            "bandwidth {b} Hz in a valid entry (a lossy tract has none <= 0)"
        ));
    }
    Ok(())
}

/// Largest formant (Hz) and tract length (cm) a valid entry may hold: far above any vocal
/// tract's (F4 below 5 kHz, 20 cm), a sanity bound on files this vtinv did not write.
const MAX_FORMANT_HZ: f32 = 20_000.0;
const MAX_LENGTH_CM: f32 = 100.0;

impl Codebook {
    /// Decode a whole file held in memory.
    pub fn decode(path: &Path, bytes: &[u8]) -> Result<Self, CodebookError> {
        let file_len = bytes.len() as u64;
        let (header, header_len) = decode_header(path, bytes, file_len)?;
        check_size(path, &header, header_len, file_len)?;
        let n = bytes.len() - 4;
        let stored = u32::from_le_bytes([bytes[n], bytes[n + 1], bytes[n + 2], bytes[n + 3]]);
        let computed = crc32fast::hash(&bytes[..n]);
        if stored != computed {
            return Err(CodebookError::Corrupt {
                path: path.to_path_buf(),
                part: "file",
                stored,
                computed,
            });
        }
        // Sizes are now proven by the real length of `bytes`.
        let words = header.layout.record_words();
        let count = header.n_entries() as usize;
        let mut values = Vec::with_capacity(count * (words - 1));
        let mut flags = Vec::with_capacity(count);
        for rec in bytes[header_len..n].chunks_exact(4 * words) {
            let mut it = rec.chunks_exact(4).map(|b| [b[0], b[1], b[2], b[3]]);
            for _ in 0..words - 1 {
                if let Some(b) = it.next() {
                    values.push(f32::from_le_bytes(b));
                }
            }
            if let Some(b) = it.next() {
                flags.push(u32::from_le_bytes(b));
            }
        }
        let cb = Codebook {
            header,
            path: Some(path.to_path_buf()),
            values,
            flags,
        };
        cb.check_values(path)?;
        Ok(cb)
    }

    /// Values a build cannot have written, though the checksum holds: see [`check_record`].
    fn check_values(&self, path: &Path) -> Result<(), CodebookError> {
        let stride = self.header.layout.record_words() - 1;
        for (i, values) in self.values.chunks_exact(stride).enumerate() {
            check_record(
                path,
                &self.header.layout,
                self.header.entry_start + i as u64,
                values,
                Flags(self.flags[i]),
            )?;
        }
        Ok(())
    }

    /// Entries held.
    pub fn len(&self) -> usize {
        self.flags.len()
    }
    /// True when the codebook holds no entries.
    pub fn is_empty(&self) -> bool {
        self.flags.is_empty()
    }
    /// Names and sizes of the entries (from the header).
    pub fn layout(&self) -> &EntryLayout {
        &self.header.layout
    }

    /// Entry `i` (local index, `0..len()`). Panics if out of range, like slice indexing.
    pub fn entry(&self, i: usize) -> EntryView<'_> {
        let l = &self.header.layout;
        let stride = l.record_words() - 1;
        let r = &self.values[i * stride..(i + 1) * stride];
        let (map, r) = r.split_at(l.muscle_names.len());
        let (areas, r) = r.split_at(l.n_sections);
        let length_cm = r[0];
        let (formants, r) = r[1..].split_at(N_FORMANTS);
        let (bandwidths, points_mm) = r.split_at(N_FORMANTS);
        EntryView {
            index: self.header.entry_start + i as u64,
            map,
            areas,
            length_cm,
            formants,
            bandwidths,
            points_mm,
            flags: Flags(self.flags[i]),
        }
    }

    /// Flags of entry `i`.
    pub fn flags(&self, i: usize) -> Flags {
        Flags(self.flags[i])
    }

    /// Iterate over all entries.
    pub fn iter(&self) -> impl Iterator<Item = EntryView<'_>> + '_ {
        (0..self.len()).map(move |i| self.entry(i))
    }
}

/// Read and fully verify a codebook file.
pub fn read(path: &Path) -> Result<Codebook, CodebookError> {
    let bytes = crate::io::read_bytes(path)?;
    Codebook::decode(path, &bytes)
}

/// Read a whole codebook (not one shard of a build) and refuse it unless it was built for the
/// model/speaker `fingerprint`.
pub fn read_expecting(path: &Path, fingerprint: u64) -> Result<Codebook, CodebookError> {
    let cb = read(path)?;
    let h = &cb.header;
    if h.fingerprint != fingerprint {
        return Err(CodebookError::FingerprintMismatch {
            path: path.to_path_buf(),
            found: h.fingerprint,
            expected: fingerprint,
        });
    }
    if h.shard_count > 1 || h.n_entries() != h.total_entries {
        return Err(CodebookError::Shard {
            path: path.to_path_buf(),
            index: h.shard_index,
            count: h.shard_count,
            start: h.entry_start,
            end: h.entry_end,
            total: h.total_entries,
        });
    }
    Ok(cb)
}
