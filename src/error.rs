//! Top-level error: one variant per pipeline layer.

/// Any error vtinv reports to a user. The CLI prints it and exits with code 2.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// From the articulatory model ([`crate::model`]): speaker, parameters, activations, a
    /// diverged simulation.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// From the target controller ([`crate::control`]), e.g. an invalid target sequence.
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    /// From the acoustics ([`crate::acoustics`]): area functions, tube files, settings.
    #[error(transparent)]
    Acoustics(#[from] crate::acoustics::AcousticsError),
    /// From the signal analysis ([`crate::analysis`]): WAV input, analysis settings, labels.
    #[error(transparent)]
    Analysis(#[from] crate::analysis::AnalysisError),
    /// From the codebook layer ([`crate::codebook`]), e.g. a file that is not a valid codebook.
    #[error(transparent)]
    Codebook(#[from] crate::codebook::CodebookError),
    /// From the evaluation against X-ray microbeam data ([`crate::eval`]), e.g. an XRMB
    /// file that does not parse.
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    /// From the inverse solver ([`crate::inverse`]).
    #[error(transparent)]
    Inverse(#[from] crate::inverse::InverseError),
    /// A file that could not be read or written ([`crate::io`]).
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// A command-line argument that parses but makes no sense (e.g. a negative duration).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// A number for an error message: as given when it is of everyday size, in scientific
/// notation otherwise (`1e300` is not printed as 301 digits).
pub fn compact_number(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-4..1e7).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// [`compact_number`] for a value shown with `digits` decimals when of everyday size.
pub fn compact_fixed(v: f64, digits: usize) -> String {
    if v.is_finite() && v.abs() >= 1e7 {
        format!("{v:e}")
    } else {
        format!("{v:.digits$}")
    }
}

/// Longest piece of a user's input an error message quotes (characters).
pub const MAX_QUOTED_CHARS: usize = 80;

/// A piece of a user's input for an error message: as given when short, else its first
/// [`MAX_QUOTED_CHARS`] characters and how many more there were (a 1 MB name is not echoed);
/// control characters escaped (`\u{1b}`), so that no input drives the terminal.
pub fn quoted_input(text: &str) -> String {
    let escaped = |s: &mut dyn Iterator<Item = char>| -> String {
        s.flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<char>>()
            } else {
                vec![c]
            }
        })
        .collect()
    };
    let n = text.chars().count();
    if n <= MAX_QUOTED_CHARS {
        escaped(&mut text.chars())
    } else {
        let head = escaped(&mut text.chars().take(MAX_QUOTED_CHARS));
        format!("{head}... ({} more characters)", n - MAX_QUOTED_CHARS)
    }
}

/// A parser's error message with each of its lines clipped by [`quoted_input`] (parsers such
/// as the TOML reader quote the offending line whole, however long).
pub fn clipped_lines(message: &str) -> String {
    message
        .lines()
        .map(quoted_input_line)
        .collect::<Vec<_>>()
        .join("\n")
}

fn quoted_input_line(line: &str) -> String {
    // Twice the quote limit: a parser's own lines (position markers, explanations) stay whole.
    if line.chars().count() <= 2 * MAX_QUOTED_CHARS {
        line.to_string()
    } else {
        quoted_input(line)
    }
}

#[cfg(test)]
mod tests {
    use super::compact_number;

    #[test]
    fn long_inputs_are_clipped_in_messages() {
        assert_eq!(super::quoted_input("abc"), "abc");
        assert_eq!(super::quoted_input("a\u{1b}[31m"), "a\\u{1b}[31m");
        let long = "x".repeat(1000);
        let q = super::quoted_input(&long);
        assert!(
            q.starts_with(&"x".repeat(80)) && q.ends_with("(920 more characters)"),
            "{q}"
        );
        let m = super::clipped_lines(&format!("line 1\n{long}\n   ^"));
        assert_eq!(m.lines().count(), 3);
        assert!(m.len() < 200, "{m}");
    }

    #[test]
    fn huge_and_tiny_numbers_are_short() {
        assert_eq!(compact_number(1e300), "1e300");
        assert_eq!(compact_number(-2.5e-9), "-2.5e-9");
        assert_eq!(compact_number(5000.0), "5000");
        assert_eq!(compact_number(0.0), "0");
        assert_eq!(compact_number(f64::NAN), "NaN");
    }
}
