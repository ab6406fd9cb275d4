//! Readers and writers of XRMB pellet files.
//!
//! ## `.txy` (one file per task)
//! Plain text, one frame per line, 17 integers: the frame time in µs, then x, y in µm for the
//! pellets UL, LL, T1, T2, T3, T4, MNI, MNM ([`Pellet::ALL`] order). A pellet not tracked in a
//! frame has [`MISSING`] (1000000) in its columns; it is read as `None`, never as a number.
//! (A single 1000000 in one column of a pair is also read as missing: 1 m is no coordinate.)
//!
//! Reading is tolerant of: tabs or spaces between columns, trailing whitespace, CRLF line ends,
//! blank lines at the end, a UTF-8 byte-order mark. It is strict about: the column count (17), integer syntax, strictly
//! increasing times, blank lines inside the data, coordinates of 1 m or more (other than the
//! missing code; the writer refuses them too), and an empty file; every error names the line
//! number (1-based).
//!
//! ## `PAL.DAT`, `PHA.DAT` (one each per speaker)
//! Whitespace-separated `x y` pairs in µm, one pair per line in the released files (any
//! whitespace layout is accepted). `PAL.DAT` is the palate outline from a dental cast (9 to 52
//! points; fewer than 3 is an error), `PHA.DAT` two points of the posterior pharyngeal wall
//! (exactly 2).
//!
//! Everything returned is in **cm** and **s**.

use super::EvalError;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// A 2-D position, cm, XRMB/incisor frame.
pub type Point = [f64; 2];

/// The missing-data code of XRMB files (µm).
pub const MISSING: i64 = 1_000_000;
/// Frame interval of the released files, µs.
pub const FRAME_INTERVAL_US: i64 = 6866;
/// Columns of a `.txy` line.
pub const TXY_COLUMNS: usize = 17;
/// µm per cm.
pub const UM_PER_CM: f64 = 10_000.0;

/// The eight XRMB pellets, in file column order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Pellet {
    /// Upper lip (`.txy` columns 2-3, 1-based).
    UL,
    /// Lower lip (columns 4-5).
    LL,
    /// Tongue pellet nearest the tip (columns 6-7).
    T1,
    /// Second tongue pellet from the tip (columns 8-9).
    T2,
    /// Third tongue pellet from the tip (columns 10-11).
    T3,
    /// Tongue pellet furthest back, on the dorsum (columns 12-13).
    T4,
    /// Mandible at the lower incisors (columns 14-15).
    MNI,
    /// Mandible at the molars (columns 16-17).
    MNM,
}

impl Pellet {
    /// All pellets in file column order.
    pub const ALL: [Pellet; 8] = [
        Pellet::UL,
        Pellet::LL,
        Pellet::T1,
        Pellet::T2,
        Pellet::T3,
        Pellet::T4,
        Pellet::MNI,
        Pellet::MNM,
    ];
    /// The tongue pellets, tip to dorsum.
    pub const TONGUE: [Pellet; 4] = [Pellet::T1, Pellet::T2, Pellet::T3, Pellet::T4];

    /// Position in [`Pellet::ALL`] (and in a frame).
    pub fn index(self) -> usize {
        self as usize
    }
    /// The XRMB name (`"UL"` … `"MNM"`), used in reports, the CSV and the `points_mm` keys of
    /// an `invert --out` JSON.
    pub fn name(self) -> &'static str {
        match self {
            Pellet::UL => "UL",
            Pellet::LL => "LL",
            Pellet::T1 => "T1",
            Pellet::T2 => "T2",
            Pellet::T3 => "T3",
            Pellet::T4 => "T4",
            Pellet::MNI => "MNI",
            Pellet::MNM => "MNM",
        }
    }
    /// The pellet of a [`Pellet::name`] (exact, case-sensitive); `None` for any other string.
    pub fn from_name(name: &str) -> Option<Pellet> {
        Pellet::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// The trajectory of one pellet: times (s) and positions (cm, `None` = missing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PelletTrack {
    /// Which pellet.
    pub pellet: Pellet,
    /// Sample times, s; scoring requires them finite and strictly increasing.
    pub times_s: Vec<f64>,
    /// One position per time (same length as `times_s`), cm, `None` where missing.
    pub points: Vec<Option<Point>>,
}

/// The contents of a `.txy` file, in cm and s.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Txy {
    /// Frame times, s, strictly increasing.
    pub times_s: Vec<f64>,
    /// One array per frame, indexed by [`Pellet::index`].
    pub frames: Vec<[Option<Point>; 8]>,
}

impl Txy {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }
    /// `true` when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }
    /// The track of one pellet.
    pub fn track(&self, p: Pellet) -> PelletTrack {
        PelletTrack {
            pellet: p,
            times_s: self.times_s.clone(),
            points: self.frames.iter().map(|f| f[p.index()]).collect(),
        }
    }
    /// Fraction of pellet positions missing, over all frames and pellets.
    pub fn missing_fraction(&self) -> f64 {
        let total = self.frames.len() * 8;
        if total == 0 {
            return 0.0;
        }
        let missing: usize = self
            .frames
            .iter()
            .map(|f| f.iter().filter(|p| p.is_none()).count())
            .sum();
        missing as f64 / total as f64
    }
}

/// Lines of a text with their 1-based numbers, CR stripped, trailing blank lines removed.
fn data_lines(text: &str) -> Vec<(usize, &str)> {
    let mut lines: Vec<(usize, &str)> = text
        .split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
        .collect();
    while lines.last().is_some_and(|(_, l)| l.trim().is_empty()) {
        lines.pop();
    }
    lines
}

/// A coordinate (µm): beyond ±1 m it is no pellet or palate position but a corrupted value,
/// which would otherwise reach the alignment and the scores as a huge number.
/// The missing code is allowed in `.txy` columns only (it means nothing in an outline).
fn check_coordinate(
    path: &Path,
    line: usize,
    column: usize,
    v: i64,
    missing_allowed: bool,
) -> Result<i64, EvalError> {
    if !(missing_allowed && v == MISSING) && v.unsigned_abs() >= MISSING as u64 {
        return Err(EvalError::CoordinateRange {
            path: path.to_path_buf(),
            line,
            column,
            value: v,
        });
    }
    Ok(v)
}

fn parse_int(path: &Path, line: usize, column: usize, s: &str) -> Result<i64, EvalError> {
    // Integers only: optional sign and digits (no decimal point, no exponent).
    let digits = s.strip_prefix(['-', '+']).unwrap_or(s);
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(EvalError::NotANumber {
            path: path.to_path_buf(),
            line,
            column,
            value: s.to_string(),
        });
    }
    s.parse::<i64>().map_err(|_| EvalError::IntegerOutOfRange {
        path: path.to_path_buf(),
        line,
        column,
        value: s.to_string(),
    })
}

/// Parse `.txy` text; `path` is used in error messages only.
pub fn parse_txy(text: &str, path: &Path) -> Result<Txy, EvalError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let lines = data_lines(text);
    if lines.is_empty() {
        return Err(EvalError::Empty {
            path: path.to_path_buf(),
            what: "frames",
        });
    }
    let mut txy = Txy {
        times_s: Vec::with_capacity(lines.len()),
        frames: Vec::with_capacity(lines.len()),
    };
    let mut prev: Option<i64> = None;
    let mut vals = [0i64; TXY_COLUMNS];
    for (line, l) in lines {
        if l.trim().is_empty() {
            return Err(EvalError::BlankLine {
                path: path.to_path_buf(),
                line,
            });
        }
        let mut n = 0;
        for tok in l.split_ascii_whitespace() {
            if n < TXY_COLUMNS {
                vals[n] = parse_int(path, line, n + 1, tok)?;
                if n > 0 {
                    check_coordinate(path, line, n + 1, vals[n], true)?;
                }
            }
            n += 1;
        }
        if n != TXY_COLUMNS {
            return Err(EvalError::ColumnCount {
                path: path.to_path_buf(),
                line,
                expected: TXY_COLUMNS,
                found: n,
            });
        }
        let t = vals[0];
        if let Some(p) = prev {
            if t <= p {
                return Err(EvalError::TimeNotIncreasing {
                    path: path.to_path_buf(),
                    line,
                    time_us: t,
                    previous_us: p,
                });
            }
        }
        prev = Some(t);
        let mut frame = [None; 8];
        for (k, f) in frame.iter_mut().enumerate() {
            let x = vals[1 + 2 * k];
            let y = vals[2 + 2 * k];
            if x != MISSING && y != MISSING {
                *f = Some([x as f64 / UM_PER_CM, y as f64 / UM_PER_CM]);
            }
        }
        txy.times_s.push(t as f64 * 1e-6);
        txy.frames.push(frame);
    }
    Ok(txy)
}

/// Read a `.txy` file.
pub fn read_txy(path: &Path) -> Result<Txy, EvalError> {
    let text = crate::io::read_text(path)?;
    parse_txy(&text, path)
}

/// Parse whitespace-separated `x y` pairs (µm) into points (cm).
fn parse_points(text: &str, path: &Path) -> Result<Vec<Point>, EvalError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut vals: Vec<(usize, i64)> = Vec::new();
    for (line, l) in data_lines(text) {
        for (c, tok) in l.split_ascii_whitespace().enumerate() {
            let v = parse_int(path, line, c + 1, tok)?;
            vals.push((line, check_coordinate(path, line, c + 1, v, false)?));
        }
    }
    if vals.len() % 2 == 1 {
        return Err(EvalError::OddValues {
            path: path.to_path_buf(),
            line: vals.last().map(|v| v.0).unwrap_or(0),
        });
    }
    Ok(vals
        .chunks_exact(2)
        .map(|p| [p[0].1 as f64 / UM_PER_CM, p[1].1 as f64 / UM_PER_CM])
        .collect())
}

/// Parse `PAL.DAT` text (at least 3 points).
pub fn parse_pal(text: &str, path: &Path) -> Result<Vec<Point>, EvalError> {
    let pts = parse_points(text, path)?;
    if pts.is_empty() {
        return Err(EvalError::Empty {
            path: path.to_path_buf(),
            what: "palate points",
        });
    }
    if pts.len() < 3 {
        return Err(EvalError::PointCount {
            path: path.to_path_buf(),
            found: pts.len(),
            expected: "a palate outline needs at least 3",
        });
    }
    Ok(pts)
}

/// Parse `PHA.DAT` text (exactly 2 points).
pub fn parse_pha(text: &str, path: &Path) -> Result<[Point; 2], EvalError> {
    let pts = parse_points(text, path)?;
    if pts.is_empty() {
        return Err(EvalError::Empty {
            path: path.to_path_buf(),
            what: "pharyngeal wall points",
        });
    }
    if pts.len() != 2 {
        return Err(EvalError::PointCount {
            path: path.to_path_buf(),
            found: pts.len(),
            expected: "PHA.DAT must hold exactly 2",
        });
    }
    Ok([pts[0], pts[1]])
}

/// Read `PAL.DAT`.
pub fn read_pal(path: &Path) -> Result<Vec<Point>, EvalError> {
    parse_pal(&crate::io::read_text(path)?, path)
}

/// Read `PHA.DAT`.
pub fn read_pha(path: &Path) -> Result<[Point; 2], EvalError> {
    parse_pha(&crate::io::read_text(path)?, path)
}

fn to_um(v_cm: f64, what: &dyn Fn() -> String) -> Result<i64, EvalError> {
    let um = (v_cm * UM_PER_CM).round();
    if !um.is_finite() || um.abs() >= MISSING as f64 {
        return Err(EvalError::OutOfRange {
            what: what(),
            value_cm: v_cm,
        });
    }
    Ok(um as i64)
}

fn write_text(path: &Path, text: &str) -> Result<(), EvalError> {
    crate::io::write_atomic(path, |w| -> Result<(), EvalError> {
        w.write_all(text.as_bytes())
            .map_err(|e| EvalError::Io(crate::io::IoError::write(path, e)))
    })
}

/// Format a [`Txy`] as `.txy` text (tabs, LF, µs and µm rounded to integers).
pub fn format_txy(txy: &Txy) -> Result<String, EvalError> {
    use std::fmt::Write as _;
    if txy.times_s.len() != txy.frames.len() {
        return Err(EvalError::Xrmb(format!(
            "{} times for {} frames",
            txy.times_s.len(),
            txy.frames.len()
        )));
    }
    let mut s = String::with_capacity(txy.len() * 120);
    let mut prev: Option<i64> = None;
    for (i, (t, f)) in txy.times_s.iter().zip(&txy.frames).enumerate() {
        let tu = (t * 1e6).round();
        if !tu.is_finite() || tu.abs() > 9.0e15 {
            return Err(EvalError::Xrmb(format!(
                "frame {i}: time {t} s cannot be written"
            )));
        }
        let tu = tu as i64;
        if prev.is_some_and(|p| tu <= p) {
            return Err(EvalError::Xrmb(format!(
                "frame {i}: time {t} s does not increase after rounding to microseconds"
            )));
        }
        prev = Some(tu);
        let _ = write!(s, "{tu}");
        for (k, p) in f.iter().enumerate() {
            match p {
                Some([x, y]) => {
                    let what = || format!("frame {i} pellet {}", Pellet::ALL[k].name());
                    let _ = write!(s, "\t{}\t{}", to_um(*x, &what)?, to_um(*y, &what)?);
                }
                None => {
                    let _ = write!(s, "\t{MISSING}\t{MISSING}");
                }
            }
        }
        s.push('\n');
    }
    Ok(s)
}

/// Write a `.txy` file atomically.
pub fn write_txy(path: &Path, txy: &Txy) -> Result<(), EvalError> {
    let text = format_txy(txy)?;
    write_text(path, &text)
}

fn format_points(points: &[Point], what: &str) -> Result<String, EvalError> {
    let mut s = String::new();
    for (i, p) in points.iter().enumerate() {
        let w = || format!("{what} point {i}");
        s.push_str(&format!("{} {}\n", to_um(p[0], &w)?, to_um(p[1], &w)?));
    }
    Ok(s)
}

/// Write `PAL.DAT` (at least 3 points).
pub fn write_pal(path: &Path, points: &[Point]) -> Result<(), EvalError> {
    if points.len() < 3 {
        return Err(EvalError::PointCount {
            path: path.to_path_buf(),
            found: points.len(),
            expected: "a palate outline needs at least 3",
        });
    }
    write_text(path, &format_points(points, "palate")?)
}

/// Write `PHA.DAT`.
pub fn write_pha(path: &Path, points: &[Point; 2]) -> Result<(), EvalError> {
    write_text(path, &format_points(points, "pharynx")?)
}
