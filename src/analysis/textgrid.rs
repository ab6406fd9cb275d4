//! Praat TextGrid files, the annotation format of Praat, the Montreal Forced Aligner, WebMAUS
//! and most phonetics tools: the text formats ("long", as Praat's *Save as text file* writes,
//! and "short", *Save as short text file*), in UTF-8, UTF-16 (with its byte-order mark, as
//! Praat writes files holding non-ASCII labels) or Latin-1 (older Praat versions). Binary
//! and chronological TextGrids are recognised and refused (with the advice to save them as
//! text files). The text is tokenized as it is read, so memory stays near the file's size
//! plus what the tiers hold.
//!
//! Both text formats are read by one rule, Praat's own: the file is a sequence of numbers,
//! quoted strings (`""` inside one is a quote) and `<flags>`; everything else (the long
//! format's `xmin =`, `item [1]:`, `intervals: size =`) is a label and skipped, as are
//! comments from `!` to the end of a line. Praat writes strings, not labels, where text
//! matters, so a label can never be mistaken for a phone.
//!
//! Times are seconds. Interval tiers are checked: finite times, no interval ending before it
//! starts, intervals in time order and not overlapping. Counts are checked against what
//! follows, so a truncated file is refused at its end, not read short.

use std::path::{Path, PathBuf};

use super::labels::LabelError;

/// One interval of an interval tier.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    /// Start (s, the interval's xmin).
    pub start_s: f64,
    /// End (s, xmax); not before `start_s`.
    pub end_s: f64,
    /// The label as written (quotes undone, not trimmed); empty for an unlabelled stretch.
    pub text: String,
}

/// One point of a point tier (Praat's `TextTier`).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Time of the point (s).
    pub time_s: f64,
    /// The point's label as written.
    pub mark: String,
}

/// What a tier holds.
#[derive(Debug, Clone, PartialEq)]
pub enum TierContent {
    /// An `IntervalTier`: intervals in time order, not overlapping.
    Intervals(Vec<Interval>),
    /// A `TextTier`: points in file order.
    Points(Vec<Point>),
}

/// A named tier.
#[derive(Debug, Clone, PartialEq)]
pub struct Tier {
    /// The tier's name as written (e.g. `phones`, `words`).
    pub name: String,
    /// Start of the tier's time domain (s, its xmin).
    pub start_s: f64,
    /// End of the tier's time domain (s, its xmax).
    pub end_s: f64,
    /// Its intervals or points.
    pub content: TierContent,
}

impl Tier {
    /// The intervals, if this is an interval tier.
    pub fn intervals(&self) -> Option<&[Interval]> {
        match &self.content {
            TierContent::Intervals(v) => Some(v),
            TierContent::Points(_) => None,
        }
    }
}

/// A parsed TextGrid.
#[derive(Debug, Clone, PartialEq)]
pub struct TextGrid {
    /// Start of the TextGrid's time domain (s, its xmin).
    pub start_s: f64,
    /// End of its time domain (s, xmax); not before `start_s`.
    pub end_s: f64,
    /// The tiers in file order (empty when the file has `<absent>` tiers).
    pub tiers: Vec<Tier>,
}

/// Whether `bytes` start like a TextGrid (text in any of the encodings read, Praat's
/// chronological format, or binary), so that a label reader can tell it from a Festival
/// `.lab` file by content, not by name. Only the first bytes are looked at.
pub fn looks_like_textgrid(bytes: &[u8]) -> bool {
    if bytes.starts_with(BINARY_MAGIC) {
        return true;
    }
    let head = &bytes[..bytes.len().min(256)];
    let text = match head {
        [0xFE, 0xFF, rest @ ..] => utf16_lossy(rest, true),
        [0xFF, 0xFE, rest @ ..] => utf16_lossy(rest, false),
        _ => String::from_utf8_lossy(head).into_owned(),
    };
    let text = text.trim_start_matches('\u{feff}').trim_start();
    text.starts_with("File type") || text.starts_with(CHRONOLOGICAL_MAGIC)
}

/// The start of a binary Praat file.
const BINARY_MAGIC: &[u8] = b"ooBinaryFile";
/// The start of Praat's chronological TextGrid format (one line per event, all tiers mixed).
const CHRONOLOGICAL_MAGIC: &str = "\"Praat chronological TextGrid text file\"";

/// The UTF-16 code units of `bytes` (a trailing odd byte ignored).
fn utf16_units(bytes: &[u8], big_endian: bool) -> impl Iterator<Item = u16> + '_ {
    bytes.chunks_exact(2).map(move |c| {
        if big_endian {
            u16::from_be_bytes([c[0], c[1]])
        } else {
            u16::from_le_bytes([c[0], c[1]])
        }
    })
}

/// UTF-16 text from bytes (a trailing odd byte ignored, unpaired surrogates replaced).
fn utf16_lossy(bytes: &[u8], big_endian: bool) -> String {
    char::decode_utf16(utf16_units(bytes, big_endian))
        .map(|r| r.unwrap_or(char::REPLACEMENT_CHARACTER))
        .collect()
}

/// The text of a TextGrid file: UTF-16 by its byte-order mark, else UTF-8 (borrowed), else
/// Latin-1 (every byte a character). None for UTF-16 with an odd byte count or unpaired
/// surrogates.
fn decode(bytes: &[u8]) -> Option<std::borrow::Cow<'_, str>> {
    use std::borrow::Cow;
    let utf16 = |big_endian: bool| -> Option<Cow<'_, str>> {
        let body = &bytes[2..];
        if !body.len().is_multiple_of(2) {
            return None;
        }
        char::decode_utf16(utf16_units(body, big_endian))
            .collect::<Result<String, _>>()
            .ok()
            .map(Cow::Owned)
    };
    if bytes.starts_with(&[0xFE, 0xFF]) {
        return utf16(true);
    }
    if bytes.starts_with(&[0xFF, 0xFE]) {
        return utf16(false);
    }
    match std::str::from_utf8(bytes) {
        Ok(s) => Some(Cow::Borrowed(s)),
        Err(_) => Some(Cow::Owned(bytes.iter().map(|&b| b as char).collect())),
    }
}

/// A token of Praat's text format.
#[derive(Debug, Clone, PartialEq)]
enum Token {
    Number(f64),
    Text(String),
    Flag(String),
    /// A bare word where the long format puts a value (after `=`): never valid data, kept
    /// so that the message names it instead of a later token.
    Word(String),
}

/// Praat text split into tokens on demand (see the module docs): memory stays that of the
/// text itself, whatever the file holds.
struct Tokens<'a> {
    text: &'a str,
    /// Byte position of the next character to read.
    pos: usize,
    /// Line of `pos`.
    line: usize,
    /// Whether the last thing read on this line was an `=` (a long-format value follows).
    after_equals: bool,
    /// The next token, when looked at, with its line.
    peeked: Option<(Token, usize)>,
    path: PathBuf,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, path: &Path) -> Tokens<'a> {
        Tokens {
            text,
            pos: 0,
            line: 1,
            after_equals: false,
            peeked: None,
            path: path.to_path_buf(),
        }
    }

    fn error(&self, line: usize, message: String) -> LabelError {
        LabelError::Line {
            path: self.path.clone(),
            line,
            message,
        }
    }

    fn peek_char(&self) -> Option<char> {
        self.text[self.pos..].chars().next()
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.peek_char()?;
        self.pos += c.len_utf8();
        if c == '\n' {
            self.line += 1;
        }
        Some(c)
    }

    /// The next token from the text (None at its end).
    fn scan(&mut self) -> Result<Option<(Token, usize)>, LabelError> {
        while let Some(c) = self.peek_char() {
            let follows_equals = self.after_equals;
            if c == '\n' || !c.is_whitespace() {
                self.after_equals = c == '=';
            }
            let line = self.line;
            match c {
                '!' => {
                    while self.peek_char().is_some_and(|c| c != '\n') {
                        self.bump();
                    }
                }
                '"' => {
                    self.bump();
                    let mut s = String::new();
                    loop {
                        match self.bump() {
                            None => {
                                return Err(self.error(
                                    line,
                                    "a string opened here is never closed (a missing `\"`)".into(),
                                ))
                            }
                            Some('"') if self.peek_char() == Some('"') => {
                                self.bump();
                                s.push('"');
                            }
                            Some('"') => break,
                            // A line break inside a label is "\n" whatever the file's ends.
                            Some('\r') if self.peek_char() == Some('\n') => {}
                            Some(ch) => s.push(ch),
                        }
                    }
                    return Ok(Some((Token::Text(s), line)));
                }
                '<' => {
                    self.bump();
                    let mut flag = String::new();
                    loop {
                        match self.bump() {
                            Some('>') => return Ok(Some((Token::Flag(flag), line))),
                            Some('\n') | None => {
                                return Err(
                                    self.error(line, "a `<` flag is not closed by `>`".into())
                                )
                            }
                            Some(ch) => flag.push(ch),
                        }
                    }
                }
                '[' => {
                    // Array indices of the long format (`item [1]:`): labels, not data.
                    while self.peek_char().is_some_and(|c| c != ']' && c != '\n') {
                        self.bump();
                    }
                    if self.peek_char() == Some(']') {
                        self.bump();
                    }
                }
                c if c.is_ascii_digit() || c == '-' || c == '+' || c == '.' => {
                    let start = self.pos;
                    while self
                        .peek_char()
                        .is_some_and(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+'))
                    {
                        self.bump();
                    }
                    let word = &self.text[start..self.pos];
                    let v: f64 = word
                        .parse()
                        .map_err(|_| self.error(line, format!("{word:?} is not a number")))?;
                    return Ok(Some((Token::Number(v), line)));
                }
                c if c.is_alphabetic() || c == '_' => {
                    let start = self.pos;
                    while self
                        .peek_char()
                        .is_some_and(|c| c.is_alphanumeric() || c == '_')
                    {
                        self.bump();
                    }
                    if follows_equals {
                        let word = self.text[start..self.pos].to_string();
                        return Ok(Some((Token::Word(word), line)));
                    }
                }
                _ => {
                    self.bump();
                }
            }
        }
        Ok(None)
    }

    fn peek(&mut self) -> Result<Option<&(Token, usize)>, LabelError> {
        if self.peeked.is_none() {
            self.peeked = self.scan()?;
        }
        Ok(self.peeked.as_ref())
    }

    /// Line of the next token (the end of the file when there is none).
    fn line(&mut self) -> Result<usize, LabelError> {
        let end = self.line;
        Ok(self.peek()?.map_or(end, |t| t.1))
    }

    fn take(&mut self, what: &str) -> Result<(Token, usize), LabelError> {
        self.peek()?;
        match self.peeked.take() {
            Some(t) => Ok(t),
            None => Err(self.error(
                self.line,
                format!("the file ends where {what} was expected (truncated?)"),
            )),
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, LabelError> {
        match self.take(what)? {
            (Token::Number(v), _) => Ok(v),
            (other, line) => Err(self.error(
                line,
                format!("{what} should be a number, found {}", describe(&other)),
            )),
        }
    }

    /// A time (s): a finite number.
    fn time(&mut self, what: &str) -> Result<(f64, usize), LabelError> {
        let line = self.line()?;
        let v = self.number(what)?;
        if !v.is_finite() {
            return Err(self.error(line, format!("{what} {v} is not a time")));
        }
        Ok((v, line))
    }

    /// A count (a whole number), and the capacity to reserve for it: no more than the
    /// bytes left could hold (each item takes at least `bytes_each`), so that a wrong count
    /// cannot allocate much; a count larger than the file holds is found where it ends.
    fn count(&mut self, what: &str, bytes_each: usize) -> Result<(usize, usize), LabelError> {
        let line = self.line()?;
        let v = self.number(what)?;
        if !(v >= 0.0 && v.fract() == 0.0 && v < 1e15) {
            return Err(self.error(line, format!("{what} {v} is not a count")));
        }
        let n = v as usize;
        let left = self.text.len() - self.pos;
        Ok((n, n.min(left / bytes_each.max(1))))
    }

    fn text(&mut self, what: &str) -> Result<(String, usize), LabelError> {
        match self.take(what)? {
            (Token::Text(s), line) => Ok((s, line)),
            (other, line) => Err(self.error(
                line,
                format!(
                    "{what} should be a quoted string, found {}",
                    describe(&other)
                ),
            )),
        }
    }
}

fn describe(t: &Token) -> String {
    match t {
        Token::Number(v) => format!("the number {v}"),
        Token::Text(s) => format!("the string {s:?}"),
        Token::Flag(f) => format!("<{f}>"),
        Token::Word(w) => format!("the word {w:?}"),
    }
}

impl TextGrid {
    /// Parse the bytes of a TextGrid file; `path` names it in messages.
    pub fn parse_bytes(bytes: &[u8], path: &Path) -> Result<TextGrid, LabelError> {
        if bytes.starts_with(BINARY_MAGIC) {
            return Err(LabelError::Line {
                path: path.to_path_buf(),
                line: 1,
                message: "a binary Praat file; save the TextGrid as a text file in Praat \
                          (Save as text file) and read that"
                    .into(),
            });
        }
        let text = decode(bytes).ok_or_else(|| LabelError::Line {
            path: path.to_path_buf(),
            line: 1,
            message: "starts with a UTF-16 byte-order mark but is not valid UTF-16".into(),
        })?;
        Self::parse(&text, path)
    }

    /// Parse the text of a TextGrid (long or short text format).
    pub fn parse(text: &str, path: &Path) -> Result<TextGrid, LabelError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        if text.trim_start().starts_with(CHRONOLOGICAL_MAGIC) {
            return Err(LabelError::Line {
                path: path.to_path_buf(),
                line: 1,
                message: "Praat's chronological TextGrid format; save the TextGrid as a text \
                          file in Praat (Save as text file) and read that"
                    .into(),
            });
        }
        let mut t = Tokens::new(text, path);
        let (file_type, line) = t.text("the file type (\"ooTextFile\")")?;
        if !file_type.starts_with("ooTextFile") {
            return Err(t.error(
                line,
                format!("file type {file_type:?}, expected \"ooTextFile\" (not a Praat text file)"),
            ));
        }
        let (class, line) = t.text("the object class (\"TextGrid\")")?;
        if class != "TextGrid" {
            return Err(t.error(line, format!("a Praat {class:?} object, not a TextGrid")));
        }
        let (start_s, _) = t.time("the TextGrid's xmin")?;
        let (end_s, line) = t.time("the TextGrid's xmax")?;
        if end_s < start_s {
            return Err(t.error(line, format!("xmax {end_s} is before xmin {start_s}")));
        }
        let has_tiers = match t.take("<exists> or <absent>")? {
            (Token::Flag(f), _) if f == "exists" => true,
            (Token::Flag(f), _) if f == "absent" => false,
            (other, line) => {
                return Err(t.error(
                    line,
                    format!("expected <exists> or <absent>, found {}", describe(&other)),
                ))
            }
        };
        let mut tiers = Vec::new();
        if has_tiers {
            let (n, _) = t.count("the number of tiers", 1)?;
            for k in 1..=n {
                tiers.push(parse_tier(&mut t, k)?);
            }
        }
        if t.peek()?.is_some() {
            let (tok, line) = t.take("")?;
            return Err(t.error(
                line,
                format!(
                    "{} after the last tier (a tier count too small?)",
                    describe(&tok)
                ),
            ));
        }
        Ok(TextGrid {
            start_s,
            end_s,
            tiers,
        })
    }

    /// The interval tiers' names, in file order.
    pub fn interval_tier_names(&self) -> Vec<&str> {
        self.tiers
            .iter()
            .filter(|t| t.intervals().is_some())
            .map(|t| t.name.as_str())
            .collect()
    }
}

fn parse_tier(t: &mut Tokens<'_>, k: usize) -> Result<Tier, LabelError> {
    let (class, class_line) = t.text(&format!("tier {k}'s class"))?;
    let (name, _) = t.text(&format!("tier {k}'s name"))?;
    let (start_s, _) = t.time(&format!("tier {k}'s xmin"))?;
    let (end_s, _) = t.time(&format!("tier {k}'s xmax"))?;
    let content = match class.as_str() {
        "IntervalTier" => {
            let (n, capacity) =
                // An interval takes at least `0 0 ""` and separators: 7 bytes.
                t.count(&format!("the interval count of tier {k} ({name:?})"), 7)?;
            let mut intervals: Vec<Interval> = Vec::with_capacity(capacity);
            for j in 1..=n {
                let what = |field: &str| format!("interval {j}'s {field} in tier {name:?}");
                let (a, line) = t.time(&what("xmin"))?;
                let (b, _) = t.time(&what("xmax"))?;
                let (text, _) = t.text(&what("text"))?;
                if b < a {
                    return Err(t.error(
                        line,
                        format!(
                            "interval {j} of tier {name:?} ends ({b} s) before it starts ({a} s)"
                        ),
                    ));
                }
                if let Some(prev) = intervals.last() {
                    // Praat writes a boundary as the same number twice; allow rounding.
                    if a < prev.end_s - 1e-9 * prev.end_s.abs().max(1.0) {
                        return Err(t.error(
                            line,
                            format!(
                                "interval {j} of tier {name:?} starts at {a} s, before the \
                                 previous one ends ({} s): intervals must be in time order",
                                prev.end_s
                            ),
                        ));
                    }
                }
                intervals.push(Interval {
                    start_s: a,
                    end_s: b,
                    text,
                });
            }
            TierContent::Intervals(intervals)
        }
        "TextTier" => {
            let (n, capacity) = t.count(&format!("the point count of tier {k} ({name:?})"), 4)?;
            let mut points = Vec::with_capacity(capacity);
            for j in 1..=n {
                let (time_s, _) = t.time(&format!("point {j}'s time in tier {name:?}"))?;
                let (mark, _) = t.text(&format!("point {j}'s mark in tier {name:?}"))?;
                points.push(Point { time_s, mark });
            }
            TierContent::Points(points)
        }
        other => {
            return Err(t.error(
                class_line,
                format!("tier {k} has class {other:?}; expected \"IntervalTier\" or \"TextTier\""),
            ))
        }
    };
    Ok(Tier {
        name,
        start_s,
        end_s,
        content,
    })
}
