//! What each G code, M code and letter means in the supported subset: a
//! modal setting, a harmless word (warning) or a word that would change the
//! geometry or timing (error).

use super::program::Spindle;

/// The modal motion mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Motion {
    Rapid,
    Linear,
    ArcCw,
    ArcCcw,
}

/// Plane select: G17 (XY), G18 (ZX), G19 (YZ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Plane {
    Xy,
    Zx,
    Yz,
}

impl Plane {
    /// Index (0 = X, 1 = Y, 2 = Z) of the plane normal; the arc direction is
    /// seen from its positive end.
    pub fn normal_axis(self) -> usize {
        match self {
            Plane::Xy => 2,
            Plane::Zx => 1,
            Plane::Yz => 0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Plane::Xy => "G17 (XY)",
            Plane::Zx => "G18 (ZX)",
            Plane::Yz => "G19 (YZ)",
        }
    }

    /// The centre-offset letters allowed in this plane.
    pub fn offset_letters(self) -> &'static str {
        match self {
            Plane::Xy => "I and J",
            Plane::Zx => "I and K",
            Plane::Yz => "J and K",
        }
    }
}

/// What a G code does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum GCode {
    Motion(Motion),
    Plane(Plane),
    /// Length unit in metres: G20 inch, G21 mm.
    Units(f64),
    /// G90 (false) or G91 (true).
    Incremental(bool),
    /// G94, G91.1: already how this reader works.
    NoOp,
    /// Harmless here: ignored with this warning text.
    Ignored(&'static str),
    /// A move in the machine's frame (`G53`) or to its reference point (`G28`, `G30`),
    /// frames a robot cell does not have: the line's axis words are skipped, with this
    /// warning; its other words apply.
    SkipMotion(&'static str),
}

/// Why a code is refused, and the fix.
pub(super) type Refusal = (&'static str, &'static str);

/// Metres per inch and per millimetre.
pub(super) const INCH: f64 = 0.0254;
pub(super) const MM: f64 = 0.001;

/// Classifies a G number (`G64.1` is 64.1).
pub(super) fn classify_g(value: f64) -> Result<GCode, Refusal> {
    const UNKNOWN: Refusal = ("unknown G code", "remove it");
    let tenths = (value * 10.0).round();
    if !(0.0..=10_000.0).contains(&tenths) || (value * 10.0 - tenths).abs() > 1e-6 {
        return Err(UNKNOWN);
    }
    // The range check above makes the conversion exact.
    let code = tenths as u32;
    const COMP: Refusal = (
        "cutter radius compensation changes the tool path",
        "post-process with compensation off so that the program is the tool-centre path",
    );
    const LENGTH: Refusal = (
        "tool length offsets shift Z by a value this reader does not know",
        "post-process without G43 or apply the offset in the coordinates",
    );
    const CYCLE: Refusal = (
        "canned cycles are not supported",
        "post-process with cycles expanded into G0/G1 moves",
    );
    const COORD: Refusal = (
        "coordinate-system changes and reference moves are not supported",
        "remove it; the program is read in one fixed program frame",
    );
    Ok(match code {
        0 => GCode::Motion(Motion::Rapid),
        10 => GCode::Motion(Motion::Linear),
        20 => GCode::Motion(Motion::ArcCw),
        30 => GCode::Motion(Motion::ArcCcw),
        170 => GCode::Plane(Plane::Xy),
        180 => GCode::Plane(Plane::Zx),
        190 => GCode::Plane(Plane::Yz),
        200 => GCode::Units(INCH),
        210 => GCode::Units(MM),
        900 => GCode::Incremental(false),
        910 => GCode::Incremental(true),
        940 | 911 => GCode::NoOp,
        400 => {
            GCode::Ignored("cutter compensation cancel has no effect (compensation is never on)")
        }
        490 => GCode::Ignored("length offset cancel has no effect (Z is always the tool tip's)"),
        // With the offset on, the program's Z is the tool tip's: how this reader takes every
        // program (the tip is the scenario's tool tip). Its H word is ignored with it.
        430 => GCode::Ignored("tool length offset: Z is taken as the tool tip's, as the offset makes it"),
        530 => GCode::SkipMotion(
            "move in machine coordinates skipped: the robot cell has no machine frame; the next move starts where the tool is",
        ),
        280 | 300 => GCode::SkipMotion(
            "reference-point return skipped: the robot cell has no machine reference; the next move starts where the tool is",
        ),
        540 | 550 | 560 | 570 | 580 | 590 | 591 | 592 | 593 => {
            GCode::Ignored("work offset ignored: coordinates are taken as program coordinates")
        }
        800 => GCode::Ignored("canned cycle cancel has no effect (cycles are never on)"),
        610 | 611 | 640 => {
            GCode::Ignored("path control mode ignored: the planner always stops exactly at corners")
        }
        980 | 990 => GCode::Ignored("canned cycle return mode has no effect"),
        500 | 690 | 150 => GCode::Ignored("scaling/rotation/polar cancel has no effect"),
        40 => {
            return Err((
                "dwell is not supported (its P/X units differ between controllers)",
                "remove the dwell; it does not move the tool",
            ));
        }
        410 | 411 | 420 | 421 => return Err(COMP),
        431 | 432 | 440 => return Err(LENGTH),
        730 | 740 | 760 | 810..=890 => return Err(CYCLE),
        930 => {
            return Err((
                "inverse-time feed (G93) is not supported",
                "use G94 feed per minute",
            ))
        }
        950 => {
            return Err((
                "feed per revolution (G95) is not supported",
                "use G94 feed per minute",
            ))
        }
        901 => {
            return Err((
                "absolute arc centres (G90.1) are not supported",
                "use incremental I/J/K (G91.1, the default)",
            ))
        }
        100 | 281 | 301 | 920..=923 | 520 => return Err(COORD),
        50 | 51 | 52 | 53 | 70 | 80 | 330 | 331 | 380..=385 | 510 | 160 | 680 => {
            return Err((
                "this G code changes the geometry and is not in the supported subset",
                "post-process to plain G0/G1/G2/G3 moves",
            ));
        }
        _ => return Err(UNKNOWN),
    })
}

/// What an M code does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum MCode {
    Spindle(Spindle),
    End,
    Ignored(&'static str),
}

pub(super) fn classify_m(value: f64) -> Result<MCode, Refusal> {
    const UNKNOWN: Refusal = (
        "unknown or unsupported M code (subprograms, I/O and the like are not supported)",
        "remove it",
    );
    if !(0.0..=1000.0).contains(&value) || value.fract() != 0.0 {
        return Err(UNKNOWN);
    }
    // Integral and in range: the conversion is exact.
    Ok(match value as u32 {
        3 => MCode::Spindle(Spindle::Clockwise),
        // The cutting model is a right-hand end mill turning clockwise (seen from the
        // spindle): turned the other way it would rub, not cut, and no model of that exists.
        4 => {
            return Err((
                "M4 (counter-clockwise spindle) is not modelled: the cutting model is a \
                 right-hand end mill turning clockwise",
                "write M3",
            ))
        }
        5 => MCode::Spindle(Spindle::Off),
        2 | 30 => MCode::End,
        0 | 1 => MCode::Ignored("program stop ignored: the operator pause is not timed"),
        6 => MCode::Ignored("tool change ignored: the tool is not modelled here"),
        7..=9 => MCode::Ignored("coolant ignored"),
        48 | 49 => MCode::Ignored("override switch ignored"),
        _ => return Err(UNKNOWN),
    })
}

/// What a letter other than G and M is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Letter {
    /// X, Y, Z: index 0..3.
    Axis(usize),
    /// I, J, K: index 0..3.
    Offset(usize),
    Radius,
    Feed,
    Speed,
    LineNumber,
    Ignored(&'static str),
    Refused(Refusal),
    Unknown,
}

pub(super) fn classify_letter(letter: char) -> Letter {
    match letter {
        'X' => Letter::Axis(0),
        'Y' => Letter::Axis(1),
        'Z' => Letter::Axis(2),
        'I' => Letter::Offset(0),
        'J' => Letter::Offset(1),
        'K' => Letter::Offset(2),
        'R' => Letter::Radius,
        'F' => Letter::Feed,
        'S' => Letter::Speed,
        'N' => Letter::LineNumber,
        'T' => Letter::Ignored("tool select ignored: the tool is not modelled here"),
        'H' => Letter::Ignored("length offset number ignored (Z is always the tool tip's)"),
        'D' => Letter::Ignored("radius offset number ignored (G41/G42 are not supported)"),
        'O' => Letter::Ignored("program number ignored"),
        'A' | 'B' | 'C' | 'U' | 'V' | 'W' => Letter::Refused((
            "extra or rotary axes are not supported (3-axis subset)",
            "post-process for a 3-axis X Y Z machine",
        )),
        'P' | 'Q' | 'L' => Letter::Refused((
            "P/Q/L words belong to dwells, cycles and subprograms, which are not supported",
            "remove the word and the code it belongs to",
        )),
        _ => Letter::Unknown,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g_codes() {
        assert_eq!(classify_g(1.0), Ok(GCode::Motion(Motion::Linear)));
        assert_eq!(classify_g(0.0), Ok(GCode::Motion(Motion::Rapid)));
        assert_eq!(classify_g(91.1), Ok(GCode::NoOp));
        assert!(matches!(classify_g(64.0), Ok(GCode::Ignored(_))));
        assert!(matches!(classify_g(43.0), Ok(GCode::Ignored(_))));
        for skipped in [53.0, 28.0, 30.0] {
            assert!(
                matches!(classify_g(skipped), Ok(GCode::SkipMotion(_))),
                "G{skipped}"
            );
        }
        for refused in [
            4.0, 41.0, 42.0, 43.1, 44.0, 81.0, 89.0, 93.0, 95.0, 28.1, 92.0, 90.1, 1.5, -1.0, 1e9,
        ] {
            assert!(classify_g(refused).is_err(), "G{refused}");
        }
    }

    #[test]
    fn m_codes() {
        assert_eq!(classify_m(3.0), Ok(MCode::Spindle(Spindle::Clockwise)));
        assert_eq!(classify_m(30.0), Ok(MCode::End));
        assert!(matches!(classify_m(8.0), Ok(MCode::Ignored(_))));
        assert!(classify_m(98.0).is_err());
        assert!(classify_m(3.5).is_err());
    }
}
