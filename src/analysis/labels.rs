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
//! Praat TextGrids are read too ([`super::textgrid`]; recognised by their content, whatever
//! the file is called): the phones are the non-empty intervals of one interval tier, the
//! one named with [`PhoneLabels::read_tier`], else the tier called `phones` (or `phone`,
//! `phoneme(s)`, `segment(s)`, `MAU`, `SPEAKER - phones`: what the Montreal Forced Aligner,
//! WebMAUS and Praat users call it), else the only interval tier. Empty intervals (Praat's unlabelled stretches, the
//! aligners' silences) are gaps: their frames have no phone.
//!
//! The alphabet of the labels is detected from all of them ([`PhoneSet`]): ARPAbet (Festival's
//! `radio` phone set, CMUdict, the Montreal Forced Aligner's English ARPAbet models, TIMIT),
//! compared without case and without a trailing stress digit (`IY1` = `iy`); IPA (MFA's IPA
//! models: `ɑː`, `aɪ`, `aj`, `ˈi`; Praat's backslash trigraphs such as `\as` read as their
//! characters); or SAMPA (WebMAUS: `{`, `@U`, `O:`, case-sensitive). It decides which labels
//! are vowels ([`PhoneLabels::is_vowel`]).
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
    /// The label file cannot be opened or read.
    #[error("cannot read the labels {path}: {source}")]
    Read {
        /// The label file.
        path: PathBuf,
        /// What the operating system reported.
        source: std::io::Error,
    },
    /// The content is malformed at a line: a bad field, time or order in a `.lab` (or text
    /// that is not UTF-8), a syntax or consistency error in a TextGrid, or a binary or
    /// chronological TextGrid.
    #[error("labels {path}, line {line}: {message}")]
    Line {
        /// The label file.
        path: PathBuf,
        /// Line number, 1-based (1 for problems of the whole file, e.g. binary TextGrids).
        line: usize,
        /// What is wrong there.
        message: String,
    },
    /// A Festival `.lab` without any segment line (only a header, blank or comment lines).
    #[error("labels {0}: no segments (a Festival .lab file has one `END_TIME COLOUR PHONE` line per segment)")]
    NoSegments(PathBuf),
    /// The three-field lines are `START END LABEL` (HTK, Audacity), not Festival's layout;
    /// refused rather than read with every phone one segment off.
    #[error(
        "labels {0}: its lines look like `START END LABEL` (HTK, Audacity), not Festival's \
         `END_TIME COLOUR PHONE`; convert it (one line per segment: its end time in seconds, \
         any number, the phone)"
    )]
    StartEndLayout(PathBuf),
    /// The file is larger than [`MAX_LABEL_BYTES`].
    #[error("labels {path}: larger than {limit_mib} MiB, not a label file")]
    TooLarge {
        /// The label file.
        path: PathBuf,
        /// The limit, [`MAX_LABEL_BYTES`] in MiB.
        limit_mib: u64,
    },
    /// A TextGrid whose phone tier cannot be chosen or holds no labelled interval, or a tier
    /// asked of a file that is not a TextGrid.
    #[error("labels {path}: {message}")]
    Tier {
        /// The label file.
        path: PathBuf,
        /// Why, with the file's interval tier names where they help.
        message: String,
    },
}

/// Largest label file read (bytes): an hour of speech has some 50 000 segments, about 1 MB.
pub const MAX_LABEL_BYTES: u64 = 64 << 20;

/// One labelled stretch of time, `[start_s, end_s)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Start (s from the start of the recording), inclusive.
    pub start_s: f64,
    /// End (s), exclusive; `>= start_s`.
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

/// The segments of a recording, in time order and not overlapping: contiguous from 0 s when
/// read from a Festival `.lab`, possibly with gaps (unlabelled stretches) from a TextGrid.
#[derive(Debug, Clone, PartialEq)]
pub struct PhoneLabels {
    /// The labelled segments, in time order (index 0-based).
    pub segments: Vec<Segment>,
    /// The symbol set of the labels, detected from all of them ([`PhoneSet::detect`]).
    pub phone_set: PhoneSet,
    /// The time span the labels declare (a TextGrid tier's xmin and xmax), when the format
    /// has one; its end is where the labelled recording ends, pauses included.
    pub span_s: Option<(f64, f64)>,
}

/// The phonetic alphabet of a set of labels, which decides what a vowel is and how labels are
/// compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PhoneSet {
    /// ARPAbet (Festival, CMUdict, the Montreal Forced Aligner's English ARPAbet models,
    /// TIMIT): compared without case and without a trailing stress digit (`IY1` = `iy`).
    Arpabet,
    /// IPA (the Montreal Forced Aligner's MFA models, hand transcriptions): compared as
    /// written, without stress marks.
    Ipa,
    /// SAMPA / X-SAMPA (WebMAUS, many European corpora; also plain `a e i o u` sets):
    /// case-sensitive (`I` is not `i`), compared without stress marks (`"`, `%`).
    Sampa,
}

/// ARPAbet vowels, lower case, without stress digits (`axr`, `ix` and `ux` are TIMIT's).
pub const ARPABET_VOWELS: [&str; 20] = [
    "aa", "ae", "ah", "ao", "aw", "ax", "ax-h", "axr", "ay", "eh", "er", "ey", "ih", "ix", "iy",
    "ow", "oy", "uh", "uw", "ux",
];

/// ARPAbet consonants, lower case (CMUdict's, TIMIT's syllabic, flap and closure symbols).
pub const ARPABET_CONSONANTS: [&str; 40] = [
    "b", "ch", "d", "dh", "dx", "el", "em", "en", "eng", "f", "g", "hh", "hv", "jh", "k", "l", "m",
    "n", "ng", "nx", "p", "q", "r", "s", "sh", "t", "th", "v", "w", "y", "z", "zh", "bcl", "dcl",
    "gcl", "kcl", "pcl", "tcl", "epi", "wh",
];

/// Pause and silence labels of ARPAbet label sets (Festival, TIMIT, MFA, CMU ARCTIC).
pub const ARPABET_PAUSES: [&str; 6] = ["pau", "sil", "sp", "spn", "ssil", "h#"];

/// The phone in the form ARPAbet labels are compared in: lower case, stress digit removed.
pub fn normalise_phone(phone: &str) -> String {
    phone
        .trim()
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .to_ascii_lowercase()
}

/// Whether `phone` is an ARPAbet symbol (vowel, consonant or pause; any case, stress digits).
fn is_arpabet_symbol(phone: &str) -> bool {
    let p = normalise_phone(phone);
    let p = p.as_str();
    ARPABET_VOWELS.contains(&p) || ARPABET_CONSONANTS.contains(&p) || ARPABET_PAUSES.contains(&p)
}

/// IPA vowel letters (the chart's, plus the r-coloured schwas and the Latin-alpha and
/// small-capital letters of lax vowels).
const IPA_VOWEL_LETTERS: &str = "aeiouyæøœɶɐɑɒɔəɘɚɛɜɝɞɤɨɪɯɵʉʊʌʏ";

/// X-SAMPA vowel symbols (SAMPA's are a subset): the IPA chart's vowels, one ASCII symbol each.
const SAMPA_VOWEL_SYMBOLS: &str = "aeiouyAEIOUVQY@{}3&26789M1";

/// Praat's backslash trigraphs of the IPA vowels and of the common length, stress and vowel
/// diacritics (Praat's manual, "Phonetic symbols"), which Praat keeps as typed in a TextGrid
/// until it is converted to Unicode.
const PRAAT_TRIGRAPHS: [(&str, &str); 34] = [
    ("\\as", "ɑ"),
    ("\\ab", "ɒ"),
    ("\\at", "ɐ"),
    ("\\ae", "æ"),
    ("\\ep", "ɛ"),
    ("\\ef", "ɛ"),
    ("\\er", "ɜ"),
    ("\\kb", "ɞ"),
    ("\\ct", "ɔ"),
    ("\\sw", "ə"),
    ("\\sr", "ɚ"),
    ("\\e-", "ɘ"),
    ("\\ic", "ɪ"),
    ("\\i-", "ɨ"),
    ("\\yc", "ʏ"),
    ("\\hs", "ʊ"),
    ("\\u-", "ʉ"),
    ("\\mt", "ɯ"),
    ("\\rh", "ɤ"),
    ("\\vt", "ʌ"),
    ("\\o/", "ø"),
    ("\\o-", "ɵ"),
    ("\\oe", "œ"),
    ("\\Oe", "ɶ"),
    ("\\:f", "ː"),
    ("\\.f", "ˑ"),
    ("\\'1", "ˈ"),
    ("\\'2", "ˌ"),
    ("\\~^", "\u{303}"),
    ("\\:^", "\u{308}"),
    ("\\nv", "\u{32f}"),
    ("\\0v", "\u{325}"),
    ("\\Tv", "\u{31e}"),
    ("\\T^", "\u{31d}"),
];

/// `label` with Praat's trigraphs ([`PRAAT_TRIGRAPHS`]) replaced by their characters.
fn praat_to_unicode(label: &str) -> std::borrow::Cow<'_, str> {
    if !label.contains('\\') {
        return label.into();
    }
    let mut out = label.to_string();
    for (code, c) in PRAAT_TRIGRAPHS {
        out = out.replace(code, c);
    }
    out.into()
}

/// Whether `label` is an annotation rather than a phone: `<p:>`, `<unk>`, `{LG}`, `[noise]`
/// (WebMAUS, aligners, transcription conventions). A lone `{` is SAMPA's æ.
fn is_marker(label: &str) -> bool {
    let b = label.as_bytes();
    b.len() >= 3
        && matches!(
            (b[0], b[b.len() - 1]),
            (b'<', b'>') | (b'{', b'}') | (b'[', b']')
        )
}

/// Whether `c` only modifies the symbol before it: combining diacritics (nasal, non-syllabic
/// ...), IPA spacing modifier letters (length `ː`, rhotic hook, aspiration), SAMPA's length `:`,
/// nasal `~`, rhotic `` ` `` and syllabic `=`, tone or stress digits (IPA only).
fn is_modifier(c: char, set: PhoneSet) -> bool {
    // Spacing modifier letters (U+02B0-02FF) and combining diacritics (U+0300-036F).
    matches!(c as u32, 0x02B0..=0x036F)
        || matches!(c, ':' | '~' | '`' | '=')
        || (set == PhoneSet::Ipa && c.is_ascii_digit())
}

impl PhoneSet {
    /// The alphabet of `labels` (the non-empty ones that are not annotations such as `<p:>`
    /// or `{LG}` count): ARPAbet if at least 90 % are ARPAbet symbols (a Festival or CMUdict
    /// file is entirely, an English SAMPA or IPA one about half, its consonants); else IPA if
    /// at least 5 % hold a non-ASCII character or a Praat trigraph (`\as`); else SAMPA.
    pub fn detect<'a>(labels: impl IntoIterator<Item = &'a str>) -> PhoneSet {
        let (mut n, mut arpabet, mut ipa) = (0usize, 0usize, 0usize);
        for l in labels {
            let l = l.trim();
            if l.is_empty() || is_marker(l) {
                continue;
            }
            n += 1;
            arpabet += is_arpabet_symbol(l) as usize;
            ipa += (!l.is_ascii() || praat_to_unicode(l) != l) as usize;
        }
        if n == 0 || 10 * arpabet >= 9 * n {
            PhoneSet::Arpabet
        } else if 20 * ipa >= n {
            PhoneSet::Ipa
        } else {
            PhoneSet::Sampa
        }
    }

    /// Lower-case name (`arpabet`, `ipa`, `sampa`).
    pub fn name(self) -> &'static str {
        match self {
            PhoneSet::Arpabet => "arpabet",
            PhoneSet::Ipa => "ipa",
            PhoneSet::Sampa => "sampa",
        }
    }

    /// The form labels of this set are compared in (see the variants). IPA labels are also
    /// put in Unicode's decomposed form (`ä` = `a` + diaeresis) with Praat's trigraphs
    /// replaced (`\sw` = `ə`).
    pub fn normalise(self, phone: &str) -> String {
        use unicode_normalization::UnicodeNormalization;
        match self {
            PhoneSet::Arpabet => normalise_phone(phone),
            PhoneSet::Ipa => praat_to_unicode(phone.trim())
                .nfd()
                .filter(|c| !matches!(c, 'ˈ' | 'ˌ'))
                .collect(),
            PhoneSet::Sampa => phone.trim().replace(['"', '%'], ""),
        }
    }

    /// Whether `phone` is a vowel. ARPAbet: one of [`ARPABET_VOWELS`]. IPA and SAMPA: a vowel
    /// symbol followed only by vowel symbols (diphthongs: `aɪ`, `eI`), the offglides `j` and
    /// `w` (`aj`, `ow`, as the Montreal Forced Aligner writes diphthongs) and modifiers, so a
    /// pause (`<p:>`, `sil`) and most words are not; words spelled like vowels (`a`, `I`,
    /// `you`) are.
    pub fn is_vowel(self, phone: &str) -> bool {
        let p = self.normalise(phone);
        let (letters, glides): (&str, &[char]) = match self {
            PhoneSet::Arpabet => return ARPABET_VOWELS.contains(&p.as_str()),
            PhoneSet::Ipa => (IPA_VOWEL_LETTERS, &['j', 'w']),
            PhoneSet::Sampa => (SAMPA_VOWEL_SYMBOLS, &['j', 'w']),
        };
        let p = p.trim_start_matches('\'');
        let mut symbols = p.chars().filter(|&c| !is_modifier(c, self));
        symbols.next().is_some_and(|c| letters.contains(c))
            && symbols.all(|c| letters.contains(c) || glides.contains(&c))
    }
}

/// Whether a single label is a vowel, its alphabet detected from it alone
/// ([`PhoneSet::detect`]). Labels of a file are better judged together, by
/// [`PhoneLabels::is_vowel`]: alone, SAMPA's `V` (ʌ) reads as ARPAbet's consonant.
pub fn is_vowel(phone: &str) -> bool {
    PhoneSet::detect([phone]).is_vowel(phone)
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

/// Names of the phone tier of a TextGrid, compared without case, in order of preference.
pub const PHONE_TIER_NAMES: [&str; 7] = [
    "phones", "phone", "phonemes", "phoneme", "segments", "segment", "mau",
];

impl PhoneLabels {
    /// Read a label file: a Festival `.lab`, or a Praat TextGrid with its phone tier chosen
    /// as the module docs say.
    pub fn read(path: &Path) -> Result<Self, LabelError> {
        Self::read_tier(path, None)
    }

    /// [`PhoneLabels::read`] with the TextGrid tier named (`tier`: an error for a `.lab`).
    pub fn read_tier(path: &Path, tier: Option<&str>) -> Result<Self, LabelError> {
        Self::from_bytes(Self::read_bytes(path)?, tier, path)
    }

    /// [`PhoneLabels::read_tier`], except that a Festival `.lab` is read as it is whatever
    /// `tier` says (for a folder of recordings where some have TextGrids and some `.lab`s).
    pub fn read_tier_of_textgrids(path: &Path, tier: Option<&str>) -> Result<Self, LabelError> {
        let bytes = Self::read_bytes(path)?;
        let tier = tier.filter(|_| super::textgrid::looks_like_textgrid(&bytes));
        Self::from_bytes(bytes, tier, path)
    }

    /// The labels in the bytes of a label file (either format, told apart by content;
    /// `tier` as for [`PhoneLabels::read_tier`]); `path` names it in messages.
    pub fn from_bytes(bytes: Vec<u8>, tier: Option<&str>, path: &Path) -> Result<Self, LabelError> {
        if super::textgrid::looks_like_textgrid(&bytes) {
            let grid = super::textgrid::TextGrid::parse_bytes(&bytes, path)?;
            return Self::from_textgrid(&grid, tier, path);
        }
        if let Some(name) = tier {
            return Err(LabelError::Tier {
                path: path.to_path_buf(),
                message: format!(
                    "a tier ({name:?}) was asked for, but this is not a Praat TextGrid (a \
                     Festival .lab has no tiers)"
                ),
            });
        }
        Self::parse_festival_bytes(bytes, path)
    }

    /// The phones of a TextGrid: the non-empty intervals of the tier named `tier` (exact
    /// name, else without case; an interval tier before a point tier of the same name), else
    /// of the phone tier ([`PHONE_TIER_NAMES`], also as the `SPEAKER - phones` tiers of the
    /// Montreal Forced Aligner's multi-speaker output: the first of them), else of the only
    /// interval tier.
    pub fn from_textgrid(
        grid: &super::textgrid::TextGrid,
        tier: Option<&str>,
        path: &Path,
    ) -> Result<Self, LabelError> {
        let refuse = |message: String| LabelError::Tier {
            path: path.to_path_buf(),
            message,
        };
        let names = grid.interval_tier_names();
        let listed = || {
            if names.is_empty() {
                "it has no interval tier".to_string()
            } else {
                format!("its interval tiers: {names:?}")
            }
        };
        let chosen = match tier {
            Some(name) => {
                // Interval tiers first, then exact names first.
                let mut ranked: Vec<&super::textgrid::Tier> = grid
                    .tiers
                    .iter()
                    .filter(|t| t.name.eq_ignore_ascii_case(name))
                    .collect();
                ranked.sort_by_key(|t| (t.intervals().is_none(), t.name != name));
                let found = ranked
                    .first()
                    .copied()
                    .ok_or_else(|| refuse(format!("no tier named {name:?} ({})", listed())))?;
                if found.intervals().is_none() {
                    return Err(refuse(format!(
                        "tier {name:?} is a point tier; phones are intervals ({})",
                        listed()
                    )));
                }
                found
            }
            None => {
                let called = |t: &super::textgrid::Tier, want: &str| {
                    let name = t.name.trim().to_lowercase();
                    name == want || name.ends_with(&format!(" - {want}"))
                };
                let by_name = PHONE_TIER_NAMES.iter().find_map(|want| {
                    grid.tiers
                        .iter()
                        .find(|t| t.intervals().is_some() && called(t, want))
                });
                let only = || {
                    let mut it = grid.tiers.iter().filter(|t| t.intervals().is_some());
                    match (it.next(), it.next()) {
                        (Some(t), None) => Some(t),
                        _ => None,
                    }
                };
                by_name.or_else(only).ok_or_else(|| {
                    refuse(format!(
                        "which tier holds the phones? None is called \"phones\" ({}); name \
                         it with --tier",
                        listed()
                    ))
                })?
            }
        };
        let segments: Vec<Segment> = chosen
            .intervals()
            .unwrap_or_default()
            .iter()
            .filter(|i| !i.text.trim().is_empty())
            .map(|i| Segment {
                start_s: i.start_s,
                end_s: i.end_s,
                phone: i.text.trim().to_string(),
            })
            .collect();
        if segments.is_empty() {
            return Err(refuse(format!(
                "tier {:?} has no labelled interval (all are empty)",
                chosen.name
            )));
        }
        if let Some(s) = segments.iter().find(|s| s.start_s < 0.0) {
            return Err(refuse(format!(
                "tier {:?}: interval {:?} starts at {} s, before the recording",
                chosen.name, s.phone, s.start_s
            )));
        }
        let mut labels = PhoneLabels::new(segments);
        labels.span_s = Some((chosen.start_s, chosen.end_s));
        Ok(labels)
    }

    fn read_bytes(path: &Path) -> Result<Vec<u8>, LabelError> {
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
        Ok(bytes)
    }

    fn parse_festival_bytes(bytes: Vec<u8>, path: &Path) -> Result<Self, LabelError> {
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
        Ok(PhoneLabels::new(segments))
    }

    /// The segment that contains time `t_s` (`start <= t < end`), if any.
    pub fn segment_at(&self, t_s: f64) -> Option<&Segment> {
        // Segments are sorted by their (non-decreasing) ends.
        let i = self.segments.partition_point(|s| s.end_s <= t_s);
        self.segments.get(i).filter(|s| s.start_s <= t_s)
    }

    /// Labels with their alphabet detected from all their phones.
    pub fn new(segments: Vec<Segment>) -> PhoneLabels {
        let phone_set = PhoneSet::detect(segments.iter().map(|s| s.phone.as_str()));
        PhoneLabels {
            segments,
            phone_set,
            span_s: None,
        }
    }

    /// Whether `phone` is a vowel of these labels' alphabet.
    pub fn is_vowel(&self, phone: &str) -> bool {
        self.phone_set.is_vowel(phone)
    }

    /// `phone` in the form these labels are compared in ([`PhoneSet::normalise`]).
    pub fn normalise(&self, phone: &str) -> String {
        self.phone_set.normalise(phone)
    }

    /// Whether any segment is a vowel.
    pub fn has_vowels(&self) -> bool {
        self.segments.iter().any(|s| self.is_vowel(&s.phone))
    }

    /// End of the last segment (s).
    pub fn end_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.end_s)
    }

    /// Where the labelled recording ends (s): the declared span's end (a TextGrid's, which
    /// holds its final pause), else the last segment's.
    pub fn declared_end_s(&self) -> f64 {
        self.span_s.map_or(self.end_s(), |(_, end)| end)
    }
}

/// Formants of one labelled segment, measured as phoneticians do: at the midpoint, and
/// averaged over the central half (which leaves out the transitions into the neighbours).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SegmentFormants {
    /// The phone as written in the label file.
    pub phone: String,
    /// Whether the phone is a vowel of the labels' alphabet ([`PhoneLabels::is_vowel`]).
    pub vowel: bool,
    /// Start of the segment (s), inclusive.
    pub start_s: f64,
    /// End of the segment (s), exclusive.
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
                vowel: labels.is_vowel(&s.phone),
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

/// A phone as a CSV field: as given, quoted when a comma, a quote or a line break would
/// break the row.
pub fn csv_phone(phone: &str) -> String {
    if phone.contains([',', '"', '\n', '\r']) {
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
