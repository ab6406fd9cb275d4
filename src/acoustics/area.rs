//! Area functions: the vocal tract as a chain of cylindrical sections, glottis to lips, with
//! optional closed side branches (e.g. the piriform fossae).
//!
//! An [`AreaFunction`] is always valid once constructed: 1 to [`MAX_SECTIONS`] sections,
//! every length in (0, [`MAX_SECTION_LENGTH_CM`]] cm, every area in
//! [0, [`MAX_SECTION_AREA_CM2`]] cm², a total length of at most [`MAX_TRACT_LENGTH_CM`]; side
//! branches are held to the same bounds. The bounds are far beyond any vocal tract: they catch
//! unit mistakes and corrupt numbers, and keep the solvers' grids (cells of the synthesiser
//! and of the lossless reference) a sane size. An area of exactly 0 is a closure (e.g. a stop
//! consonant): it is valid input, and the solvers report no formants through it.

use std::path::Path;

use crate::error::compact_number;

/// Largest section length of an area function (cm).
pub const MAX_SECTION_LENGTH_CM: f64 = 100.0;
/// Largest section area of an area function (cm²).
pub const MAX_SECTION_AREA_CM2: f64 = 1000.0;
/// Most sections of an area function or side branch, and of [`AreaFunction::resample`].
pub const MAX_SECTIONS: usize = 10_000;
/// Largest total length of an area function or side branch (cm).
pub const MAX_TRACT_LENGTH_CM: f64 = 1000.0;

use super::AcousticsError;

/// One cylindrical section of a tube.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// Length along the centreline (cm), > 0.
    pub length_cm: f64,
    /// Cross-sectional area (cm^2), >= 0 (0 = closure).
    pub area_cm2: f64,
}

impl Section {
    /// A section of `length_cm` (cm) and `area_cm2` (cm²), unchecked: the bounds are
    /// enforced when it goes into an [`AreaFunction`] ([`AreaFunction::new`]).
    pub fn new(length_cm: f64, area_cm2: f64) -> Section {
        Section {
            length_cm,
            area_cm2,
        }
    }
}

/// A side branch closed at its far end (a Helmholtz-like cavity such as a piriform fossa).
#[derive(Debug, Clone, PartialEq)]
pub struct SideBranch {
    /// Where the branch opens into the main tract, as a distance from the glottis (cm),
    /// 0 <= position < total length of the main tract.
    pub position_cm: f64,
    /// The branch's own sections, from its opening (entrance) to its closed end.
    pub sections: Vec<Section>,
}

impl SideBranch {
    /// One piriform fossa as a rough default: a 1.8 cm long closed tube of 0.5 cm^2 opening
    /// 2 cm above the glottis. A closed 1.8 cm tube has its quarter-wave resonance, i.e. the
    /// antiresonance it puts into H(f), near 4.9 kHz, the region where Dang & Honda (1997,
    /// JASA 101, 456-465) measured the piriform fossa zeros (about 4-5 kHz). Two of these (left
    /// and right) model the bilateral fossae.
    pub fn piriform_fossa() -> SideBranch {
        SideBranch {
            position_cm: 2.0,
            sections: vec![Section::new(0.45, 0.5); 4],
        }
    }

    /// Total length of the branch (cm).
    pub fn length_cm(&self) -> f64 {
        self.sections.iter().map(|s| s.length_cm).sum()
    }
}

/// A vocal-tract area function: sections from the glottis (index 0) to the lips (last), plus
/// side branches. Construct with [`AreaFunction::new`] or [`AreaFunction::uniform_sections`];
/// both validate.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaFunction {
    sections: Vec<Section>,
    branches: Vec<SideBranch>,
}

fn check_count(count: usize, what: &str) -> Result<(), AcousticsError> {
    if count == 0 {
        return Err(AcousticsError::Empty(what.to_string()));
    }
    if count > MAX_SECTIONS {
        return Err(AcousticsError::TooManySections {
            what: what.to_string(),
            count,
        });
    }
    Ok(())
}

fn check_sections(sections: &[Section], what: &str) -> Result<(), AcousticsError> {
    check_count(sections.len(), what)?;
    for (i, s) in sections.iter().enumerate() {
        if !(s.length_cm.is_finite() && s.length_cm > 0.0 && s.length_cm <= MAX_SECTION_LENGTH_CM) {
            return Err(AcousticsError::InvalidLength {
                what: what.to_string(),
                section: i,
                value: s.length_cm,
            });
        }
        if !(s.area_cm2.is_finite() && (0.0..=MAX_SECTION_AREA_CM2).contains(&s.area_cm2)) {
            return Err(AcousticsError::InvalidArea {
                what: what.to_string(),
                section: i,
                value: s.area_cm2,
            });
        }
    }
    let total: f64 = sections.iter().map(|s| s.length_cm).sum();
    if total > MAX_TRACT_LENGTH_CM {
        return Err(AcousticsError::TooLong {
            what: what.to_string(),
            length_cm: total,
        });
    }
    Ok(())
}

impl AreaFunction {
    /// A validated area function without side branches.
    pub fn new(sections: Vec<Section>) -> Result<AreaFunction, AcousticsError> {
        check_sections(&sections, "area function")?;
        Ok(AreaFunction {
            sections,
            branches: Vec::new(),
        })
    }

    /// Sections of equal length `section_length_cm` with the given areas (glottis first).
    pub fn uniform_sections(
        section_length_cm: f64,
        areas_cm2: &[f64],
    ) -> Result<AreaFunction, AcousticsError> {
        // Before the copy: a huge slice must not be doubled just to be refused.
        check_count(areas_cm2.len(), "area function")?;
        AreaFunction::new(
            areas_cm2
                .iter()
                .map(|&a| Section::new(section_length_cm, a))
                .collect(),
        )
    }

    /// A uniform tube of `n` sections (total length `length_cm`, area `area_cm2`).
    pub fn uniform_tube(
        length_cm: f64,
        area_cm2: f64,
        n: usize,
    ) -> Result<AreaFunction, AcousticsError> {
        // Before `vec!`: an absurd `n` must not allocate.
        check_count(n, "area function")?;
        AreaFunction::uniform_sections(length_cm / n as f64, &vec![area_cm2; n])
    }

    /// Add a side branch (validated: its sections, and 0 <= position < total length).
    pub fn with_side_branch(mut self, branch: SideBranch) -> Result<AreaFunction, AcousticsError> {
        let index = self.branches.len();
        check_sections(&branch.sections, &format!("side branch {index}"))?;
        let total = self.total_length_cm();
        if !branch.position_cm.is_finite()
            || branch.position_cm < 0.0
            || branch.position_cm >= total
        {
            return Err(AcousticsError::SideBranch {
                index,
                message: format!(
                    "position {} cm is outside the main tract [0, {total}) cm",
                    compact_number(branch.position_cm)
                ),
            });
        }
        self.branches.push(branch);
        Ok(self)
    }

    /// The sections, glottis first.
    pub fn sections(&self) -> &[Section] {
        &self.sections
    }

    /// The side branches.
    pub fn side_branches(&self) -> &[SideBranch] {
        &self.branches
    }

    /// Number of sections of the main tract.
    pub fn len(&self) -> usize {
        self.sections.len()
    }

    /// Always false (an area function has at least one section); for clippy's sake.
    pub fn is_empty(&self) -> bool {
        self.sections.is_empty()
    }

    /// Total length of the main tract (cm).
    pub fn total_length_cm(&self) -> f64 {
        self.sections.iter().map(|s| s.length_cm).sum()
    }

    /// Smallest area of the main tract (cm^2).
    pub fn min_area_cm2(&self) -> f64 {
        self.sections
            .iter()
            .map(|s| s.area_cm2)
            .fold(f64::INFINITY, f64::min)
    }

    /// True if some main-tract section has area exactly 0 (no flow reaches the lips).
    pub fn is_closed(&self) -> bool {
        self.sections.iter().any(|s| s.area_cm2 == 0.0)
    }

    /// Area at the lip end (cm^2).
    pub fn lip_area_cm2(&self) -> f64 {
        self.sections.last().map(|s| s.area_cm2).unwrap_or(0.0)
    }

    /// Air volume of the main tract (cm^3).
    pub fn volume_cm3(&self) -> f64 {
        self.sections.iter().map(|s| s.length_cm * s.area_cm2).sum()
    }

    /// Resample to `n_sections` sections of equal length, keeping the total length and the
    /// volume of every stretch: each new area is the length-weighted mean of the old areas it
    /// covers. A new section that overlaps a closure (area 0) is itself a closure, so a
    /// closed tract stays closed (a mean would open it). Side branches are kept unchanged
    /// (their positions are distances, which do not change). `n_sections` must be 1 to
    /// [`MAX_SECTIONS`].
    pub fn resample(&self, n_sections: usize) -> Result<AreaFunction, AcousticsError> {
        if !(1..=MAX_SECTIONS).contains(&n_sections) {
            return Err(AcousticsError::InvalidSettings(format!(
                "n_sections: cannot resample to {n_sections} sections (must be 1 to at most \
                 {MAX_SECTIONS})"
            )));
        }
        Ok(self.resample_unchecked(n_sections))
    }

    /// [`AreaFunction::resample`] without the cap, for the synthesiser's cells (their count
    /// follows from the bounded length and the cell size, and may exceed [`MAX_SECTIONS`]).
    /// `n_sections` must be >= 1.
    pub(crate) fn resample_unchecked(&self, n_sections: usize) -> AreaFunction {
        let total = self.total_length_cm();
        let dx = total / n_sections as f64;
        let mut out = Vec::with_capacity(n_sections);
        // Walk both partitions at once: `pos` is the start of the current old section.
        let mut j = 0usize;
        let mut pos = 0.0;
        for i in 0..n_sections {
            let a = i as f64 * dx;
            let b = if i + 1 == n_sections {
                total
            } else {
                (i + 1) as f64 * dx
            };
            let mut acc = 0.0;
            let mut covered = 0.0;
            let mut closed = false;
            while j < self.sections.len() {
                let s = self.sections[j];
                let end = pos + s.length_cm;
                let overlap = end.min(b) - pos.max(a);
                // Overlaps of rounding size (1e-12 of a cell) are not overlaps.
                if overlap > 1e-12 * dx {
                    acc += overlap * s.area_cm2;
                    covered += overlap;
                    if s.area_cm2 == 0.0 {
                        closed = true;
                    }
                }
                if end <= b + 1e-12 * dx && j + 1 < self.sections.len() {
                    pos = end;
                    j += 1;
                } else {
                    break;
                }
            }
            let area = if closed || covered <= 0.0 {
                0.0
            } else {
                acc / covered
            };
            out.push(Section::new(b - a, area));
        }
        AreaFunction {
            sections: out,
            branches: self.branches.clone(),
        }
    }

    /// Parse the `vtinv tube` CSV format: one section per row `length_cm,area_cm2`, glottis
    /// first. Blank lines and `#` comments (whole-line or trailing) are ignored; the first
    /// non-comment line may be a header (it is skipped if it contains a letter and none of its
    /// fields is a number). Errors name the 1-based line number.
    pub fn from_csv_str(text: &str) -> Result<AreaFunction, AcousticsError> {
        // A spreadsheet's UTF-8 byte-order mark is not part of the first row.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut sections = Vec::new();
        let mut seen_first = false;
        for (index, raw) in text.lines().enumerate() {
            let line_no = index + 1;
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let first = !seen_first;
            seen_first = true;
            let fields: Vec<&str> = line.split([',', ';', '\t']).map(str::trim).collect();
            let parsed = if fields.len() == 2 {
                match (fields[0].parse::<f64>(), fields[1].parse::<f64>()) {
                    (Ok(l), Ok(a)) => Some((l, a)),
                    _ => None,
                }
            } else {
                None
            };
            match parsed {
                Some((length, area)) => {
                    let section = sections.len();
                    // The bounds of `AreaFunction::new`, checked here to name the line.
                    if !length.is_finite() || length <= 0.0 || length > MAX_SECTION_LENGTH_CM {
                        return Err(AcousticsError::Csv {
                            line: line_no,
                            message: format!(
                                "section {section}: length must be in (0, {MAX_SECTION_LENGTH_CM}] cm, got {}",
                                compact_number(length)
                            ),
                        });
                    }
                    if !area.is_finite() || !(0.0..=MAX_SECTION_AREA_CM2).contains(&area) {
                        return Err(AcousticsError::Csv {
                            line: line_no,
                            message: format!(
                                "section {section}: area must be in [0, {MAX_SECTION_AREA_CM2}] cm^2, got {}",
                                compact_number(area)
                            ),
                        });
                    }
                    sections.push(Section::new(length, area));
                }
                // A header names columns: a first row with a number in it is a broken row.
                None if first
                    && line.chars().any(|c| c.is_alphabetic())
                    && !fields.iter().any(|f| f.parse::<f64>().is_ok()) => {}
                None => {
                    return Err(AcousticsError::Csv {
                        line: line_no,
                        message: format!(
                            "expected `length_cm,area_cm2` (two numbers), got `{line}`"
                        ),
                    })
                }
            }
        }
        if sections.is_empty() {
            return Err(AcousticsError::Empty(
                "area function (no sections in the CSV)".into(),
            ));
        }
        AreaFunction::new(sections)
    }

    /// Read a CSV file in the [`AreaFunction::from_csv_str`] format.
    pub fn read_csv(path: &Path) -> Result<AreaFunction, crate::Error> {
        let text = crate::io::read_text(path)?;
        AreaFunction::from_csv_str(&text).map_err(|e| match e {
            AcousticsError::Csv { line, message } => AcousticsError::CsvFile {
                path: path.to_path_buf(),
                line,
                message,
            }
            .into(),
            AcousticsError::Empty(what) => AcousticsError::EmptyFile {
                path: path.to_path_buf(),
                what,
            }
            .into(),
            other => other.into(),
        })
    }

    /// Parse a table of vowel area functions in the format of the reference files
    /// (`tests/data/fant1960_area_functions.csv`, `story2008_area_functions.csv`): `#` comments,
    /// a header line starting with `vowel`, then rows `label,section_length_cm,areas` with the
    /// areas space separated, glottis first.
    pub fn parse_vowel_table(text: &str) -> Result<Vec<(String, AreaFunction)>, AcousticsError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut out = Vec::new();
        for (index, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with("vowel") {
                continue;
            }
            let bad = |message: String| AcousticsError::Csv {
                line: index + 1,
                message,
            };
            let mut fields = line.splitn(3, ',');
            let (label, length, areas) = match (fields.next(), fields.next(), fields.next()) {
                (Some(a), Some(b), Some(c)) => (a.trim(), b.trim(), c),
                _ => {
                    return Err(bad(format!(
                        "expected `vowel,section_length_cm,areas`, got `{line}`"
                    )))
                }
            };
            let length: f64 = length
                .parse()
                .map_err(|_| bad(format!("bad section length `{length}`")))?;
            let areas: Vec<f64> = areas
                .split_whitespace()
                .map(|a| a.parse::<f64>().map_err(|_| bad(format!("bad area `{a}`"))))
                .collect::<Result<_, _>>()?;
            let af =
                AreaFunction::uniform_sections(length, &areas).map_err(|e| bad(e.to_string()))?;
            out.push((label.to_string(), af));
        }
        Ok(out)
    }

    /// The CSV text of this area function (main tract only), readable by `from_csv_str`.
    pub fn to_csv_string(&self) -> String {
        let mut s = String::from("length_cm,area_cm2\n");
        for sec in &self.sections {
            s.push_str(&format!("{},{}\n", sec.length_cm, sec.area_cm2));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_rejects_bad_sections() {
        assert!(AreaFunction::new(vec![]).is_err());
        assert!(AreaFunction::new(vec![Section::new(0.0, 1.0)]).is_err());
        assert!(AreaFunction::new(vec![Section::new(-1.0, 1.0)]).is_err());
        assert!(AreaFunction::new(vec![Section::new(1.0, -0.1)]).is_err());
        assert!(AreaFunction::new(vec![Section::new(1.0, f64::NAN)]).is_err());
        assert!(AreaFunction::new(vec![Section::new(f64::INFINITY, 1.0)]).is_err());
        let closed =
            AreaFunction::new(vec![Section::new(1.0, 0.0), Section::new(1.0, 2.0)]).unwrap();
        assert!(closed.is_closed());
        let af = AreaFunction::uniform_tube(17.5, 3.0, 10).unwrap();
        assert!(af
            .clone()
            .with_side_branch(SideBranch::piriform_fossa())
            .is_ok());
        let bad = SideBranch {
            position_cm: 20.0,
            sections: vec![Section::new(1.0, 1.0)],
        };
        assert!(af.with_side_branch(bad).is_err());
    }

    #[test]
    fn resample_keeps_length_volume_and_closures() {
        let af = AreaFunction::new(vec![
            Section::new(0.7, 1.0),
            Section::new(1.3, 4.0),
            Section::new(0.25, 0.5),
            Section::new(2.0, 2.0),
        ])
        .unwrap();
        for n in [1, 3, 7, 40, 101] {
            let r = af.resample(n).unwrap();
            assert_eq!(r.len(), n);
            assert!((r.total_length_cm() - af.total_length_cm()).abs() < 1e-12);
            assert!((r.volume_cm3() - af.volume_cm3()).abs() < 1e-9, "n={n}");
        }
        let closed = AreaFunction::new(vec![
            Section::new(8.0, 2.0),
            Section::new(0.1, 0.0),
            Section::new(8.0, 2.0),
        ])
        .unwrap();
        for n in [3, 10, 44] {
            assert!(closed.resample(n).unwrap().is_closed(), "n={n}");
        }
    }

    #[test]
    fn csv_parsing() {
        let af =
            AreaFunction::from_csv_str("# tract\nlength_cm,area_cm2\n0.5, 2.0\n0.5,3 # note\n\n")
                .unwrap();
        assert_eq!(af.len(), 2);
        assert_eq!(af.sections()[1].area_cm2, 3.0);
        let e = AreaFunction::from_csv_str("0.5,1\n0.5,x\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(AreaFunction::from_csv_str("").is_err());
        assert!(AreaFunction::from_csv_str("# only\n").is_err());
        assert!(AreaFunction::from_csv_str("0.5,-1\n")
            .unwrap_err()
            .to_string()
            .contains("area"));
        assert!(AreaFunction::from_csv_str("0,1\n")
            .unwrap_err()
            .to_string()
            .contains("length"));
        let rt = AreaFunction::from_csv_str(&af.to_csv_string()).unwrap();
        assert_eq!(rt, af);
    }
}
