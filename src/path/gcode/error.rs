//! The error type of the G-code module. Every message is one line that names
//! `file:line:column`, what is wrong, the offending text and, where there is
//! one, the fix.

use std::fmt;

/// A place in an input file: 1-based line and column (columns count
/// characters, not bytes).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    pub file: String,
    pub line: u32,
    pub column: u32,
}

impl Location {
    /// Builds a location; the file name is made printable on one line.
    pub fn new(file: &str, line: u32, column: u32) -> Self {
        Self {
            file: one_line(file),
            line,
            column,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.column)
    }
}

/// Makes text printable on one line: control characters (CR, tab, ...) and
/// Unicode line separators are escaped, and text longer than 80 characters is
/// cut with an ellipsis. Every text taken from an input goes through this
/// before it is stored in an error or warning.
pub(super) fn one_line(text: &str) -> String {
    const MAX_CHARS: usize = 80;
    let mut out = String::with_capacity(text.len().min(4 * MAX_CHARS));
    for (n, c) in text.chars().enumerate() {
        if n >= MAX_CHARS {
            out.push('…');
            break;
        }
        if c.is_control() || c == '\u{2028}' || c == '\u{2029}' {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Converts a 0-based count to a 1-based `u32` line or column number,
/// saturating (no input has four billion lines, but no input may panic).
pub(super) fn one_based(n: usize) -> u32 {
    u32::try_from(n.saturating_add(1)).unwrap_or(u32::MAX)
}

/// Everything that can go wrong when reading a program or a pose table, or
/// when timing a program.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GcodeError {
    #[error("{at}: unknown word `{text}`; fix: remove it (supported: G0-G3 G17-G21 G90 G91 G94 X Y Z I J K R F S M2 M3 M5 M30 N, comments)")]
    UnknownWord { at: Location, text: String },

    #[error("{at}: unsupported code `{text}`: {reason}; fix: {fix}")]
    Unsupported {
        at: Location,
        text: String,
        reason: &'static str,
        fix: &'static str,
    },

    #[error("{at}: malformed number in `{text}`: {reason}; fix: write a plain decimal such as 1.5, -0.25, .5 or 3")]
    MalformedNumber {
        at: Location,
        text: String,
        reason: &'static str,
    },

    #[error(
        "{at}: `{text}`: the letter {letter} appears twice on one line; fix: keep one of them"
    )]
    RepeatedWord {
        at: Location,
        text: String,
        letter: char,
    },

    #[error("{at}: `{text}` conflicts with `{other}` on the same line (same modal group); fix: keep one of them")]
    ModalConflict {
        at: Location,
        text: String,
        other: String,
    },

    #[error("{at}: `{text}` but no motion mode is active; fix: add G0, G1, G2 or G3 on this or an earlier line")]
    NoMotionMode { at: Location, text: String },

    #[error("{at}: feed move `{text}` without a feed rate; fix: add F<units per minute> on this or an earlier line")]
    NoFeed { at: Location, text: String },

    #[error(
        "{at}: feed `{text}` must be greater than zero; fix: give a positive F in units per minute"
    )]
    BadFeed { at: Location, text: String },

    #[error(
        "{at}: value `{text}` out of range: {limit}; fix: check the units (G20/G21) and the number"
    )]
    OutOfRange {
        at: Location,
        text: String,
        limit: &'static str,
    },

    #[error("{at}: feed move `{text}` with the spindle on at S0: the tool would be fed into the part standing still; fix: give the spindle speed, S above 0, before it")]
    StoppedSpindle { at: Location, text: String },

    #[error("{at}: the first motion `{text}` cannot define the start point: {reason}; fix: begin with `G0 X.. Y.. Z..` in G90")]
    StartUndefined {
        at: Location,
        text: String,
        reason: &'static str,
    },

    #[error("{at}: arc `{text}`: end point is not on the arc's circle (start radius {r_start_mm:.6} mm, end radius {r_end_mm:.6} mm, tolerance {tolerance_mm:.6} mm); fix: correct I/J/K or the end point")]
    ArcEndNotOnCircle {
        at: Location,
        text: String,
        r_start_mm: f64,
        r_end_mm: f64,
        tolerance_mm: f64,
    },

    #[error("{at}: arc `{text}`: radius {radius_mm:.6} mm is smaller than half the chord ({half_chord_mm:.6} mm); fix: use a larger R or correct the end point")]
    ArcRadiusTooSmall {
        at: Location,
        text: String,
        radius_mm: f64,
        half_chord_mm: f64,
    },

    #[error("{at}: arc `{text}`: R form with the end point equal to the start point is undefined; fix: program a full circle with I/J/K")]
    ArcRFullCircle { at: Location, text: String },

    #[error("{at}: arc `{text}` has zero radius (below 1 µm); fix: give the centre offset I/J/K or a non-zero R")]
    ArcZeroRadius { at: Location, text: String },

    #[error("{at}: arc offset `{text}` is not in the selected plane {plane}; fix: use {allowed} or select the right plane (G17/G18/G19)")]
    ArcWordOutOfPlane {
        at: Location,
        text: String,
        plane: &'static str,
        allowed: &'static str,
    },

    #[error("{at}: arc word `{text}` without arc motion; fix: remove it or use G2/G3")]
    ArcWordWithoutArc { at: Location, text: String },

    #[error("{at}: arc `{text}` gives both R and I/J/K; fix: keep either R or I/J/K")]
    ArcRAndOffsets { at: Location, text: String },

    #[error("{at}: arc `{text}` has neither I/J/K nor R; fix: give the centre offset I/J/K or the radius R")]
    ArcMissingCentre { at: Location, text: String },

    #[error("{at}: comment `{text}` is not closed; fix: add `)` on the same line")]
    UnclosedComment { at: Location, text: String },

    #[error("{at}: the program has no motion{detail}; fix: add G0/G1/G2/G3 moves")]
    EmptyProgram { at: Location, detail: &'static str },

    #[error("motion limits: `{field}` is {value}, it must be {rule}; fix: set a finite positive value (see MotionLimits::default)")]
    InvalidLimit {
        field: &'static str,
        value: f64,
        rule: &'static str,
    },

    #[error("{at}: cannot time move `{text}`: {reason}")]
    Planning {
        at: Location,
        text: String,
        reason: &'static str,
    },

    #[error("{at}: CSV header `{text}`: {reason}; fix: start the file with `t,x,y,z` or `t,x,y,z,i,j,k`")]
    CsvHeader {
        at: Location,
        text: String,
        reason: &'static str,
    },

    #[error("{at}: CSV value `{text}`: {reason}")]
    CsvValue {
        at: Location,
        text: String,
        reason: &'static str,
    },

    #[error("{at}: CSV time `{text}` s is not after the previous row's {previous} s; fix: times must be strictly increasing")]
    CsvTimeOrder {
        at: Location,
        text: String,
        previous: f64,
    },
}

impl GcodeError {
    /// Where the error is, if it comes from an input file.
    pub fn location(&self) -> Option<&Location> {
        use GcodeError::*;
        match self {
            UnknownWord { at, .. }
            | Unsupported { at, .. }
            | MalformedNumber { at, .. }
            | RepeatedWord { at, .. }
            | ModalConflict { at, .. }
            | NoMotionMode { at, .. }
            | NoFeed { at, .. }
            | BadFeed { at, .. }
            | OutOfRange { at, .. }
            | StoppedSpindle { at, .. }
            | StartUndefined { at, .. }
            | ArcEndNotOnCircle { at, .. }
            | ArcRadiusTooSmall { at, .. }
            | ArcRFullCircle { at, .. }
            | ArcZeroRadius { at, .. }
            | ArcWordOutOfPlane { at, .. }
            | ArcWordWithoutArc { at, .. }
            | ArcRAndOffsets { at, .. }
            | ArcMissingCentre { at, .. }
            | UnclosedComment { at, .. }
            | EmptyProgram { at, .. }
            | Planning { at, .. }
            | CsvHeader { at, .. }
            | CsvValue { at, .. }
            | CsvTimeOrder { at, .. } => Some(at),
            InvalidLimit { .. } => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_escapes_controls_and_truncates() {
        assert_eq!(one_line("a\rb\u{2028}c\td"), "a\\rb\\u{2028}c\\td");
        let long: String = std::iter::repeat_n('x', 200).collect();
        let cut = one_line(&long);
        assert_eq!(cut.chars().count(), 81);
        assert!(cut.ends_with('…'));
    }

    #[test]
    fn location_displays_file_line_column() {
        let at = Location::new("a\nb.nc", 3, 7);
        assert_eq!(at.to_string(), "a\\nb.nc:3:7");
    }
}
