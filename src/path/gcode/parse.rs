//! The modal interpreter: turns the words of each line into moves.

use nalgebra::Vector3;

use super::arc::{build_arc, ArcProblem, CentreSpec};
use super::codes::{
    classify_g, classify_letter, classify_m, GCode, Letter, MCode, Motion, Plane, MM,
};
use super::error::{one_based, one_line, GcodeError, Location};
use super::lexer::{lex_line, Word};
use super::program::{Move, MoveKind, Program, Spindle};

/// Largest accepted coordinate, offset or radius, in mm (100 m).
const MAX_COORD_MM: f64 = 1e5;
/// Largest accepted feed (mm/min; 1000 m/min) and spindle speed (rpm).
const MAX_FEED_MM_PER_MIN: f64 = 1e6;
const MAX_RPM: f64 = 1e6;
/// Moves shorter than this (m) are dropped: 1 nm is far below any
/// machine's resolution and above double-precision noise at 100 m.
const MIN_MOVE: f64 = 1e-9;

/// Modal state carried from line to line.
struct Modal {
    motion: Option<Motion>,
    plane: Plane,
    /// Metres per program unit.
    unit: f64,
    incremental: bool,
    feed: Option<f64>,
    rpm: Option<f64>,
    spindle: Spindle,
    /// Before the start point is known: the absolute X, Y, Z the rapids gave so far (CAM
    /// posts often give X Y on one line and Z on the next, after the tool length offset).
    start_axes: [Option<f64>; 3],
}

/// The words of one line, sorted by meaning.
#[derive(Default)]
struct LineWords<'w, 'a> {
    motion: Option<(Motion, &'w Word<'a>)>,
    plane: Option<(Plane, &'w Word<'a>)>,
    unit: Option<(f64, &'w Word<'a>)>,
    incremental: Option<(bool, &'w Word<'a>)>,
    spindle: Option<(Spindle, &'w Word<'a>)>,
    end: Option<&'w Word<'a>>,
    axes: [Option<&'w Word<'a>>; 3],
    offsets: [Option<&'w Word<'a>>; 3],
    radius: Option<&'w Word<'a>>,
    feed: Option<&'w Word<'a>>,
    speed: Option<&'w Word<'a>>,
    number: Option<&'w Word<'a>>,
    /// The line's axis words are not a move of the program (`G53`, `G28`, `G30`): skipped.
    skip_motion: bool,
}

/// Reads a program. See the module documentation for the subset.
pub fn parse_program(text: &str, file: &str) -> Result<Program, GcodeError> {
    // Windows editors and some CAM post-processors start the file with a byte-order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut modal = Modal {
        motion: None,
        plane: Plane::Xy,
        unit: MM,
        incremental: false,
        feed: None,
        rpm: None,
        spindle: Spindle::Off,
        start_axes: [None; 3],
    };
    let mut program = Program {
        moves: Vec::new(),
        warnings: Vec::new(),
        start: Vector3::zeros(),
        file: one_line(file),
    };
    // Programmed position (None until the first motion defines it) and the
    // end of the last kept move (differs by < MIN_MOVE after dropped moves).
    let mut programmed: Option<Vector3<f64>> = None;
    let mut tool = Vector3::zeros();
    let mut last_line = 1u32;
    for (index, raw) in text.split('\n').enumerate() {
        let line_no = one_based(index);
        if !raw.trim().is_empty() {
            last_line = line_no; // end-of-file errors name the last non-blank line
        }
        let raw = raw.strip_suffix('\r').unwrap_or(raw);
        let words = lex_line(raw, file, line_no)?;
        if words.is_empty() {
            continue;
        }
        let ctx = Ctx { file, line_no, raw };
        let line = sort_words(&words, &ctx, &mut program.warnings)?;
        let stop = line.end.is_some();
        ctx.apply(&line, &mut modal, &mut programmed, &mut tool, &mut program)?;
        if stop {
            break; // M2/M30: the rest of the file is ignored.
        }
    }
    let eof = Location::new(file, last_line, 1);
    if programmed.is_none() {
        return Err(GcodeError::EmptyProgram {
            at: eof,
            detail: "",
        });
    }
    if program.moves.is_empty() {
        return Err(GcodeError::EmptyProgram {
            at: eof,
            detail: " after the start point",
        });
    }
    Ok(program)
}

/// The line being read, for messages.
struct Ctx<'a> {
    file: &'a str,
    line_no: u32,
    raw: &'a str,
}

impl Ctx<'_> {
    fn at(&self, word: &Word) -> Location {
        Location::new(self.file, self.line_no, word.column)
    }

    fn line_text(&self) -> String {
        one_line(self.raw.trim())
    }

    /// Value of a length word in metres, range-checked.
    fn length(&self, word: &Word, unit: f64) -> Result<f64, GcodeError> {
        let metres = word.value * unit;
        if metres.abs() > MAX_COORD_MM * MM {
            return Err(GcodeError::OutOfRange {
                at: self.at(word),
                text: one_line(word.text),
                limit: "coordinates, offsets and radii must be within ±100000 mm",
            });
        }
        Ok(metres)
    }

    /// Applies one line to the modal state, in the RS-274 order: units,
    /// distance mode, plane, feed, speed, spindle, motion, program end.
    fn apply(
        &self,
        line: &LineWords,
        modal: &mut Modal,
        programmed: &mut Option<Vector3<f64>>,
        tool: &mut Vector3<f64>,
        program: &mut Program,
    ) -> Result<(), GcodeError> {
        if let Some((unit, _)) = line.unit {
            modal.unit = unit;
        }
        if let Some((incremental, _)) = line.incremental {
            modal.incremental = incremental;
        }
        if let Some((plane, _)) = line.plane {
            modal.plane = plane;
        }
        if let Some(f) = line.feed {
            if !(f.value > 0.0) {
                return Err(GcodeError::BadFeed {
                    at: self.at(f),
                    text: one_line(f.text),
                });
            }
            if f.value * modal.unit / MM > MAX_FEED_MM_PER_MIN {
                return Err(GcodeError::OutOfRange {
                    at: self.at(f),
                    text: one_line(f.text),
                    limit: "feed must be at most 1000000 mm/min",
                });
            }
            modal.feed = Some(f.value * modal.unit / 60.0);
        }
        if let Some(s) = line.speed {
            if !(0.0..=MAX_RPM).contains(&s.value) {
                return Err(GcodeError::OutOfRange {
                    at: self.at(s),
                    text: one_line(s.text),
                    limit: "spindle speed must be within 0..1000000 rpm",
                });
            }
            modal.rpm = Some(s.value);
        }
        if let Some((spindle, _)) = line.spindle {
            modal.spindle = spindle;
        }
        if let Some((motion, _)) = line.motion {
            modal.motion = Some(motion);
        }
        if line.skip_motion {
            return Ok(()); // its modal words are applied above, its axes are not a move
        }
        let geometry = line.axes.iter().chain(&line.offsets).chain([&line.radius]);
        let Some(first) = geometry.flatten().next() else {
            return Ok(()); // no motion on this line
        };
        let anchor = line.motion.map_or(*first, |(_, w)| w);
        let Some(motion) = modal.motion else {
            return Err(GcodeError::NoMotionMode {
                at: self.at(first),
                text: one_line(first.text),
            });
        };
        let is_arc = matches!(motion, Motion::ArcCw | Motion::ArcCcw);
        if !is_arc {
            if let Some(w) = line.offsets.iter().chain([&line.radius]).flatten().next() {
                return Err(GcodeError::ArcWordWithoutArc {
                    at: self.at(w),
                    text: one_line(w.text),
                });
            }
        }
        if motion != Motion::Rapid && modal.feed.is_none() {
            return Err(GcodeError::NoFeed {
                at: self.at(anchor),
                text: self.line_text(),
            });
        }
        // Before the start point: the axes the rapids gave so far, the others unknown (0 here,
        // never used: the start waits for them).
        let base = programmed.unwrap_or_else(|| {
            Vector3::from_iterator(modal.start_axes.iter().map(|a| a.unwrap_or(0.0)))
        });
        let mut target = base;
        for (axis, word) in line.axes.iter().enumerate() {
            let (Some(word), Some(slot)) = (word, target.get_mut(axis)) else {
                continue;
            };
            let value = self.length(word, modal.unit)?;
            *slot = if modal.incremental {
                *slot + value
            } else {
                value
            };
            if slot.abs() > MAX_COORD_MM * MM {
                return Err(GcodeError::OutOfRange {
                    at: self.at(word),
                    text: one_line(word.text),
                    limit: "the resulting position must be within ±100000 mm",
                });
            }
        }
        if programmed.is_none() {
            let reason = if is_arc {
                Some("it is an arc")
            } else if modal.incremental {
                Some("it is incremental (G91)")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(GcodeError::StartUndefined {
                    at: self.at(anchor),
                    text: self.line_text(),
                    reason,
                });
            }
            for ((known, word), value) in modal.start_axes.iter_mut().zip(&line.axes).zip(&target) {
                if known.is_some() || word.is_some() {
                    *known = Some(*value);
                }
            }
            let [Some(x), Some(y), Some(z)] = modal.start_axes else {
                if motion == Motion::Rapid {
                    return Ok(()); // the start waits for the axes still missing
                }
                return Err(GcodeError::StartUndefined {
                    at: self.at(anchor),
                    text: self.line_text(),
                    reason:
                        "it is a feed move and the lines up to it do not give all of X, Y and Z",
                });
            };
            let start = Vector3::new(x, y, z);
            *programmed = Some(start);
            *tool = start;
            program.start = start;
            return Ok(());
        }
        let kind = match motion {
            Motion::Rapid => MoveKind::Rapid,
            Motion::Linear => MoveKind::Linear,
            Motion::ArcCw | Motion::ArcCcw => {
                self.arc(line, modal, motion == Motion::ArcCw, *tool, target, anchor)?
            }
        };
        if motion != Motion::Rapid && modal.spindle != Spindle::Off && modal.rpm == Some(0.0) {
            return Err(GcodeError::StoppedSpindle {
                at: self.at(anchor),
                text: self.line_text(),
            });
        }
        *programmed = Some(target);
        let mv = Move {
            kind,
            start: *tool,
            end: target,
            feed_m_per_s: if motion == Motion::Rapid {
                None
            } else {
                modal.feed
            },
            spindle_rpm: modal.rpm,
            spindle: modal.spindle,
            label: match line.number {
                Some(n) => n.value as u32, // checked integral and in range
                None => self.line_no,
            },
            file_line: self.line_no,
        };
        if mv.length() >= MIN_MOVE {
            *tool = target;
            program.moves.push(mv);
        }
        Ok(())
    }

    /// Builds the arc of a G2/G3 line.
    fn arc(
        &self,
        line: &LineWords,
        modal: &Modal,
        clockwise: bool,
        start: Vector3<f64>,
        end: Vector3<f64>,
        anchor: &Word,
    ) -> Result<MoveKind, GcodeError> {
        let normal_axis = modal.plane.normal_axis();
        let mut offset = Vector3::zeros();
        let mut any_offset = None;
        for (axis, word) in line.offsets.iter().enumerate() {
            let (Some(word), Some(slot)) = (word, offset.get_mut(axis)) else {
                continue;
            };
            if axis == normal_axis {
                return Err(GcodeError::ArcWordOutOfPlane {
                    at: self.at(word),
                    text: one_line(word.text),
                    plane: modal.plane.name(),
                    allowed: modal.plane.offset_letters(),
                });
            }
            *slot = self.length(word, modal.unit)?;
            any_offset = any_offset.or(Some(word));
        }
        let spec = match (any_offset, line.radius) {
            (Some(_), Some(r)) => {
                return Err(GcodeError::ArcRAndOffsets {
                    at: self.at(r),
                    text: self.line_text(),
                });
            }
            (Some(_), None) => CentreSpec::Offset(offset),
            (None, Some(r)) => CentreSpec::Radius(self.length(r, modal.unit)?),
            (None, None) => {
                return Err(GcodeError::ArcMissingCentre {
                    at: self.at(anchor),
                    text: self.line_text(),
                });
            }
        };
        let mut normal = Vector3::zeros();
        if let Some(n) = normal.get_mut(normal_axis) {
            *n = 1.0;
        }
        let at = self.at(anchor);
        let text = self.line_text();
        let mm = |m: f64| m / MM;
        let geometry = build_arc(normal, clockwise, start, end, spec).map_err(|p| match p {
            ArcProblem::ZeroRadius => GcodeError::ArcZeroRadius { at, text },
            ArcProblem::RFullCircle => GcodeError::ArcRFullCircle { at, text },
            ArcProblem::EndNotOnCircle {
                r_start,
                r_end,
                tolerance,
            } => GcodeError::ArcEndNotOnCircle {
                at,
                text,
                r_start_mm: mm(r_start),
                r_end_mm: mm(r_end),
                tolerance_mm: mm(tolerance),
            },
            ArcProblem::RadiusTooSmall { radius, half_chord } => GcodeError::ArcRadiusTooSmall {
                at,
                text,
                radius_mm: mm(radius),
                half_chord_mm: mm(half_chord),
            },
        })?;
        Ok(MoveKind::Arc {
            centre: geometry.centre,
            normal,
            clockwise,
            radius: geometry.radius,
            sweep_rad: geometry.sweep,
        })
    }
}

/// Sorts a line's words by meaning; checks repeats, modal-group conflicts
/// and refused codes; records warnings for ignored words.
fn sort_words<'w, 'a>(
    words: &'w [Word<'a>],
    ctx: &Ctx,
    warnings: &mut Vec<String>,
) -> Result<LineWords<'w, 'a>, GcodeError> {
    let mut line = LineWords::default();
    let refuse = |w: &Word, (reason, fix): (&'static str, &'static str)| GcodeError::Unsupported {
        at: ctx.at(w),
        text: one_line(w.text),
        reason,
        fix,
    };
    for w in words {
        let mut warn = |why: &str| {
            warnings.push(format!(
                "{}: ignored `{}`: {}",
                ctx.at(w),
                one_line(w.text),
                why
            ));
        };
        match w.letter {
            'G' => match classify_g(w.value).map_err(|r| refuse(w, r))? {
                GCode::Motion(m) => modal_slot(&mut line.motion, m, w, ctx)?,
                GCode::Plane(p) => modal_slot(&mut line.plane, p, w, ctx)?,
                GCode::Units(u) => modal_slot(&mut line.unit, u, w, ctx)?,
                GCode::Incremental(i) => modal_slot(&mut line.incremental, i, w, ctx)?,
                GCode::NoOp => {}
                GCode::Ignored(why) => warn(why),
                GCode::SkipMotion(why) => {
                    warn(why);
                    line.skip_motion = true;
                }
            },
            'M' => match classify_m(w.value).map_err(|r| refuse(w, r))? {
                MCode::Spindle(s) => modal_slot(&mut line.spindle, s, w, ctx)?,
                MCode::End => {
                    if let Some(prev) = line.end {
                        return Err(conflict(w, prev, ctx));
                    }
                    line.end = Some(w);
                }
                MCode::Ignored(why) => warn(why),
            },
            letter => {
                let slot = match classify_letter(letter) {
                    Letter::Axis(i) => line.axes.get_mut(i),
                    Letter::Offset(i) => line.offsets.get_mut(i),
                    Letter::Radius => Some(&mut line.radius),
                    Letter::Feed => Some(&mut line.feed),
                    Letter::Speed => Some(&mut line.speed),
                    Letter::LineNumber => {
                        if w.value.fract() != 0.0 || !(0.0..=f64::from(u32::MAX)).contains(&w.value)
                        {
                            return Err(GcodeError::MalformedNumber {
                                at: ctx.at(w),
                                text: one_line(w.text),
                                reason: "a line number must be a whole number from 0 to 4294967295",
                            });
                        }
                        Some(&mut line.number)
                    }
                    Letter::Ignored(why) => {
                        warn(why);
                        None
                    }
                    Letter::Refused(r) => return Err(refuse(w, r)),
                    Letter::Unknown => {
                        return Err(GcodeError::UnknownWord {
                            at: ctx.at(w),
                            text: one_line(w.text),
                        });
                    }
                };
                if let Some(slot) = slot {
                    if slot.is_some() {
                        return Err(GcodeError::RepeatedWord {
                            at: ctx.at(w),
                            text: one_line(w.text),
                            letter,
                        });
                    }
                    *slot = Some(w);
                }
            }
        }
    }
    Ok(line)
}

fn conflict(w: &Word, prev: &Word, ctx: &Ctx) -> GcodeError {
    GcodeError::ModalConflict {
        at: ctx.at(w),
        text: one_line(w.text),
        other: one_line(prev.text),
    }
}

/// Fills a modal-group slot; a second code of the same group is an error.
fn modal_slot<'w, 'a, T>(
    slot: &mut Option<(T, &'w Word<'a>)>,
    value: T,
    w: &'w Word<'a>,
    ctx: &Ctx,
) -> Result<(), GcodeError> {
    if let Some((_, prev)) = slot {
        return Err(conflict(w, prev, ctx));
    }
    *slot = Some((value, w));
    Ok(())
}
