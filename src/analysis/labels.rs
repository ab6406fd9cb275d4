//! Phone labels of a recording: which phone is being spoken when.
//!
//! The format is Festival's `.lab` (the one CMU ARCTIC ships in `lab/`, and Festvox and EHMM
//! write): an optional header ended by a line holding only `#`, then one line per
//! segment, `END_TIME COLOUR PHONE` (seconds, an unused colour number, the phone), each
//! segment starting where the previous one ended (the first at 0 s). Lines of two fields,
//! `END_TIME PHONE`, are read too. Trailing fields after a `;` are ignored, as are blank
//! lines, trailing whitespace and CRLF line ends; anything else that is not a number where a
//! time belongs, or an end time before the previous one, is refused with its line number.
//!
//! Phones are compared without case and without a trailing stress digit (`IY1` = `iy`);
//! [`is_vowel`] knows the ARPAbet vowels (Festival's `radio` phone set and CMUdict's).
//!
//! Files of `START END LABEL` lines (HTK, Audacity label tracks) have three fields too; they
//! are recognised (each line starting where the previous one ended) and refused, not read
//! with every phone shifted by one segment.

use std::ops::Range;
use std::path::{Path, PathBuf};

use super::{Frame, Track, TRACKS};

/// A problem with a label file.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    #[error("cannot read the labels {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("labels {path}, line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("labels {0}: no segments (a Festival .lab file has one `END_TIME COLOUR PHONE` line per segment)")]
    NoSegments(PathBuf),
    #[error(
        "labels {0}: its lines look like `START END LABEL` (HTK, Audacity), not Festival's \
         `END_TIME COLOUR PHONE`; convert it (one line per segment: its end time in seconds, \
         any number, the phone)"
    )]
    StartEndLayout(PathBuf),
    #[error("labels {path}: larger than {limit_mib} MiB, not a label file")]
    TooLarge { path: PathBuf, limit_mib: u64 },
}

/// Largest label file read (bytes): an hour of speech has some 50 000 segments, about 1 MB.
pub const MAX_LABEL_BYTES: u64 = 64 << 20;

/// One labelled stretch of time, `[start_s, end_s)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub start_s: f64,
    pub end_s: f64,
    /// The phone as written in the file.
    pub phone: String,
}

impl Segment {
    /// The central half, `[start + d/4, end - d/4]`: where a segment is measured, away from
    /// the transitions into its neighbours.
    pub fn central_half(&self) -> (f64, f64) {
        let quarter = 0.25 * (self.end_s - self.start_s);
        (self.start_s + quarter, self.end_s - quarter)
    }

    /// Midpoint (s).
    pub fn midpoint_s(&self) -> f64 {
        0.5 * (self.start_s + self.end_s)
    }

    /// The indices of the time-ordered `frames` whose time (`time_of`) lies in the segment.
    pub fn frame_range<T>(&self, frames: &[T], time_of: impl Fn(&T) -> f64) -> Range<usize> {
        let first = frames.partition_point(|f| time_of(f) < self.start_s);
        let end = frames.partition_point(|f| time_of(f) < self.end_s);
        first..end.max(first)
    }

    /// The frame the segment is measured at: of its frames that `usable` accepts, the one
    /// nearest its midpoint within its central half (the first of two equally near).
    pub fn measured_frame<T>(
        &self,
        frames: &[T],
        time_of: impl Fn(&T) -> f64,
        usable: impl Fn(&T) -> bool,
    ) -> Option<usize> {
        let (lo, hi) = self.central_half();
        let mid = self.midpoint_s();
        let off_mid = |i: usize| (time_of(&frames[i]) - mid).abs();
        self.frame_range(frames, &time_of)
            .filter(|&i| usable(&frames[i]) && (lo..=hi).contains(&time_of(&frames[i])))
            .min_by(|&a, &b| off_mid(a).total_cmp(&off_mid(b)))
    }
}

/// The segments of a recording, in time order, contiguous from 0 s.
#[derive(Debug, Clone, PartialEq)]
pub struct PhoneLabels {
    pub segments: Vec<Segment>,
}

/// ARPAbet vowels, lower case, without stress digits (`axr`, `ix` and `ux` are TIMIT's).
pub const ARPABET_VOWELS: [&str; 19] = [
    "aa", "ae", "ah", "ao", "aw", "ax", "axr", "ay", "eh", "er", "ey", "ih", "ix", "iy", "ow",
    "oy", "uh", "uw", "ux",
];

/// The phone in the form labels are compared in: lower case, stress digit removed.
pub fn normalise_phone(phone: &str) -> String {
    phone
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .to_ascii_lowercase()
}

/// Whether `phone` is an ARPAbet vowel (any case, with or without a stress digit).
pub fn is_vowel(phone: &str) -> bool {
    ARPABET_VOWELS.contains(&normalise_phone(phone).as_str())
}

/// Whether three-field lines read `START END LABEL` rather than `END_TIME COLOUR PHONE`:
/// every second number at least the first, and each line starting where the previous one
/// ended (a single line: starting at 0 and ending later). Festival's colour is a constant
/// small number that no following line starts at.
fn looks_like_start_end(pairs: &[(f64, f64)]) -> bool {
    match pairs {
        [] => false,
        [(a, b)] => *a == 0.0 && b > a,
        _ => {
            pairs.iter().all(|(a, b)| b >= a)
                && pairs.windows(2).all(|w| w[0].1 == w[1].0)
                && pairs.iter().any(|(a, b)| b > a)
        }
    }
}

impl PhoneLabels {
    /// Read a Festival `.lab` file.
    pub fn read(path: &Path) -> Result<Self, LabelError> {
        use std::io::Read;
        let read_err = |source| LabelError::Read {
            path: path.to_path_buf(),
            source,
        };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .map_err(read_err)?
            .take(MAX_LABEL_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(read_err)?;
        if bytes.len() as u64 > MAX_LABEL_BYTES {
            return Err(LabelError::TooLarge {
                path: path.to_path_buf(),
                limit_mib: MAX_LABEL_BYTES >> 20,
            });
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            let upto = &e.as_bytes()[..e.utf8_error().valid_up_to()];
            LabelError::Line {
                path: path.to_path_buf(),
                line: 1 + upto.iter().filter(|&&b| b == b'\n').count(),
                message: "not UTF-8 text (is this a label file?)".into(),
            }
        })?;
        Self::parse(&text, path)
    }

    /// Parse the text of a Festival `.lab` file; `path` names it in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, LabelError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let lines: Vec<&str> = text.lines().collect();
        // The header, when there is one, ends at a line holding only `#`.
        let first = lines
            .iter()
            .position(|l| l.trim() == "#")
            .map_or(0, |i| i + 1);
        let err = |line: usize, message: String| LabelError::Line {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut segments: Vec<Segment> = Vec::new();
        // (first, second) number of three-field lines, to recognise `START END LABEL` files.
        let mut pairs: Vec<(f64, f64)> = Vec::new();
        let mut two_field_lines = 0usize;
        let mut start = 0.0f64;
        for (i, raw) in lines.iter().enumerate().skip(first) {
            let number = i + 1;
            let body = raw.split(';').next().unwrap_or("").trim();
            if body.is_empty() {
                continue;
            }
            let fields: Vec<&str> = body.split_whitespace().collect();
            let phone = match fields.len() {
                2 => fields[1],
                3 => fields[2],
                n => {
                    return Err(err(
                        number,
                        format!(
                            "{n} fields in {body:?}; expected `END_TIME COLOUR PHONE` (or \
                             `END_TIME PHONE`)"
                        ),
                    ))
                }
            };
            let end: f64 = fields[0].parse().map_err(|_| {
                err(
                    number,
                    format!("end time {:?} is not a number (seconds)", fields[0]),
                )
            })?;
            if !end.is_finite() || end < 0.0 {
                return Err(err(
                    number,
                    format!("end time {} s is not a time", fields[0]),
                ));
            }
            if end < start {
                return Err(err(
                    number,
                    format!(
                        "end time {end} s is before the previous segment's end ({start} s): \
                         segments must be in time order"
                    ),
                ));
            }
            if fields.len() == 3 {
                let second: f64 = fields[1].parse().map_err(|_| {
                    err(
                        number,
                        format!(
                            "colour field {:?} is not a number (`END_TIME COLOUR PHONE`)",
                            fields[1]
                        ),
                    )
                })?;
                pairs.push((end, second));
            } else {
                two_field_lines += 1;
            }
            segments.push(Segment {
                start_s: start,
                end_s: end,
                phone: phone.to_string(),
            });
            start = end;
        }
        if segments.is_empty() {
            return Err(LabelError::NoSegments(path.to_path_buf()));
        }
        if two_field_lines == 0 && looks_like_start_end(&pairs) {
            return Err(LabelError::StartEndLayout(path.to_path_buf()));
        }
        Ok(PhoneLabels { segments })
    }

    /// The segment that contains time `t_s` (`start <= t < end`), if any.
    pub fn segment_at(&self, t_s: f64) -> Option<&Segment> {
        // Segments are sorted by their (non-decreasing) ends.
        let i = self.segments.partition_point(|s| s.end_s <= t_s);
        self.segments.get(i).filter(|s| s.start_s <= t_s)
    }

    /// Whether any segment is an ARPAbet vowel.
    pub fn has_vowels(&self) -> bool {
        self.segments.iter().any(|s| is_vowel(&s.phone))
    }

    /// End of the last segment (s).
    pub fn end_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.end_s)
    }
}

/// Formants of one labelled segment, measured as phoneticians do: at the midpoint, and
/// averaged over the central half (which leaves out the transitions into the neighbours).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SegmentFormants {
    pub phone: String,
    pub vowel: bool,
    pub start_s: f64,
    pub end_s: f64,
    /// Voiced frames whose time is inside the segment.
    pub voiced_frames: usize,
    /// Median F0 of those frames (Hz; the mean of the two middle values for an even count).
    pub f0_median_hz: Option<f64>,
    /// F1-F4 (Hz) of the voiced frame nearest the segment's midpoint, if one lies in the
    /// central half.
    pub midpoint_hz: [Option<f64>; TRACKS],
    /// Mean F1-F4 (Hz) over the voiced frames of the central half (25-75 % of the segment);
    /// each formant over the frames that have it.
    pub central_mean_hz: [Option<f64>; TRACKS],
}

/// Formants of every labelled segment of `track` (frames by their centre times).
pub fn segment_formants(track: &Track, labels: &PhoneLabels) -> Vec<SegmentFormants> {
    labels
        .segments
        .iter()
        .map(|s| {
            let time_of = |f: &Frame| f.time_s;
            let voiced: Vec<&Frame> = track.frames[s.frame_range(&track.frames, time_of)]
                .iter()
                .filter(|f| f.voiced)
                .collect();
            let mut f0: Vec<f64> = voiced.iter().filter_map(|f| f.f0_hz).collect();
            f0.sort_by(f64::total_cmp);
            let f0_median_hz = match f0.len() {
                0 => None,
                n if n % 2 == 1 => Some(f0[n / 2]),
                n => Some(0.5 * (f0[n / 2 - 1] + f0[n / 2])),
            };
            let (lo, hi) = s.central_half();
            let central: Vec<&Frame> = voiced
                .iter()
                .copied()
                .filter(|f| lo <= f.time_s && f.time_s <= hi)
                .collect();
            let midpoint_hz = s
                .measured_frame(&track.frames, time_of, |f| f.voiced)
                .map_or([None; TRACKS], |i| track.frames[i].formants_hz);
            let mut central_mean_hz = [None; TRACKS];
            for (k, out) in central_mean_hz.iter_mut().enumerate() {
                let values: Vec<f64> = central.iter().filter_map(|f| f.formants_hz[k]).collect();
                if !values.is_empty() {
                    *out = Some(values.iter().sum::<f64>() / values.len() as f64);
                }
            }
            SegmentFormants {
                phone: s.phone.clone(),
                vowel: is_vowel(&s.phone),
                start_s: s.start_s,
                end_s: s.end_s,
                voiced_frames: voiced.len(),
                f0_median_hz,
                midpoint_hz,
                central_mean_hz,
            }
        })
        .collect()
}

/// A phone as a CSV field: as given, quoted when a comma or a quote would break the row.
pub fn csv_phone(phone: &str) -> String {
    if phone.contains([',', '"']) {
        format!("\"{}\"", phone.replace('"', "\"\""))
    } else {
        phone.to_string()
    }
}

/// Header of the segment CSV ([`write_segments_csv`]).
pub const SEGMENTS_CSV_HEADER: &str = "phone,vowel,start_s,end_s,voiced_frames,f0_median_hz,\
f1_mid_hz,f2_mid_hz,f3_mid_hz,f4_mid_hz,f1_mean_hz,f2_mean_hz,f3_mean_hz,f4_mean_hz";

/// Write the segments as CSV: times with 4 decimals, frequencies with 2, empty where
/// undefined, `vowel` as 0/1 (as the frame CSV of `vtinv formants`).
pub fn write_segments_csv<W: std::io::Write + ?Sized>(
    w: &mut W,
    segments: &[SegmentFormants],
) -> std::io::Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.2}"));
    writeln!(w, "{SEGMENTS_CSV_HEADER}")?;
    for s in segments {
        let phone = csv_phone(&s.phone);
        write!(
            w,
            "{phone},{},{:.4},{:.4},{},{}",
            s.vowel as u8,
            s.start_s,
            s.end_s,
            s.voiced_frames,
            opt(s.f0_median_hz)
        )?;
        for v in s.midpoint_hz.iter().chain(&s.central_mean_hz) {
            write!(w, ",{}", opt(*v))?;
        }
        writeln!(w)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_length_segment_is_never_the_one_found() {
        let l = PhoneLabels::parse("0.1 1 a\n0.1 1 b\n0.2 1 c\n", Path::new("x")).unwrap();
        assert_eq!(l.segment_at(0.1).unwrap().phone, "c");
        assert_eq!(l.segment_at(0.0999).unwrap().phone, "a");
        assert!(l.segment_at(0.2).is_none());
    }
}
