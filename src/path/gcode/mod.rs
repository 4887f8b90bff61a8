//! G-code (RS-274 / ISO 6983 subset, 3 axes) reading and timing, and CSV
//! tool-pose tables.
//!
//! # Supported subset
//! - Motion: `G0` rapid, `G1` line, `G2`/`G3` arcs (clockwise /
//!   counter-clockwise seen from the positive end of the plane normal, as in
//!   LinuxCNC), with `I J K` centre offsets (always incremental from the arc
//!   start, i.e. G91.1, which is accepted) or `R` (positive: the shorter
//!   arc, negative: the longer). A full circle needs `I J K` (end = start).
//!   Helical arcs (motion along the normal) are allowed. `G00`, `g1`,
//!   `G 1` are all fine.
//! - Modal settings: `G17 G18 G19` (XY, ZX, YZ; normals +Z, +Y, +X),
//!   `G20` inch / `G21` mm, `G90`/`G91` absolute/incremental, `G94` feed per
//!   minute (the only feed mode), `F` feed in units/min, `S` spindle rpm,
//!   `M3 M4 M5` spindle. Motion mode, plane, units, distance mode, feed,
//!   speed and spindle state persist; a line with only coordinates repeats
//!   the modal motion. Within a line the order is: units, distance mode,
//!   plane, F, S, spindle, motion, program end. `F` is converted to m/s
//!   with the units in force on its line and keeps that physical value
//!   after a later G20/G21.
//! - `N` line numbers, `(...)` and `;` comments, `%` tape-marker lines,
//!   blank lines, CR-LF line ends, numbers such as `1.`, `.5`, `-0.25`, `+3`.
//! - `M2`/`M30` end the program: the rest of the file is not read at all.
//!
//! # Warnings and errors
//! Words that do not change the geometry or timing are ignored with a
//! warning (`Program::warnings`, each `file:line:column: ignored `word`:
//! why`): `T`, `H`, `D`, `O`, `M0 M1 M6 M7 M8 M9 M48 M49`, `G40 G43 G49 G54..G59
//! G59.x G61 G61.1 G64 G80 G98 G99 G15 G50 G69` (`G43`: the program's Z is
//! taken as the tool tip's, which is what the offset makes it). The axis
//! words of a `G53` (machine coordinates), `G28` or `G30` (reference return)
//! line are skipped with a warning, its other words apply: a robot cell has
//! no machine frame. Everything else is an
//! error ([`GcodeError`], one line naming `file:line:column`, the problem,
//! the offending text and the fix): cutter compensation `G41/G42` and the
//! length offsets `G43.1 G43.2 G44` (they move the path by values we do not know),
//! canned cycles `G73..G89`, `G93/G95` feed modes, `G4` dwell (its `P`
//! units differ between controllers), `G28.1/G30.1/G92/G10/G52`, `G90.1`,
//! `A B C U V W`, `P Q L`, unknown letters and codes, malformed numbers
//! (including exponents, NaN and overflow), a letter twice on a line, two
//! codes of one modal group on a line, feed moves without a feed, `F <= 0`,
//! values beyond ±100000 mm, unclosed comments, arc problems (below), and
//! a program without motion.
//!
//! # Start point
//! The position before a program is unknown, so the first motions define
//! it: `G0` lines in `G90` give the axes one or more at a time (CAM posts
//! give X Y, then Z with the length offset), and the start point is where
//! all of `X`, `Y` and `Z` are known; a `G1` giving all three defines it
//! too. An arc, `G91`, or a feed move before all three are known is
//! [`GcodeError::StartUndefined`], naming the line. Those lines take no
//! time: [`Program::start`] is the point they define and the first [`Move`]
//! starts there.
//!
//! # Arcs
//! With `I J K` the distance from the centre to the end point may differ
//! from the start radius by at most max(0.002 mm, 1e-6 · radius) (LinuxCNC
//! uses 0.002 mm; see `arc::ARC_ABS_TOLERANCE` for why); the centre is then
//! moved onto the chord's perpendicular bisector so that the arc passes
//! exactly through both points. An `R` smaller than half the chord by more
//! than that tolerance is an error. Offsets outside the plane (`K` in
//! G17), arc words with `G0/G1`, `R` with `I J K`, neither, radii below
//! 1 µm and `R` arcs with end = start are errors.
//!
//! # Units
//! Inside, everything is SI: metres, seconds, m/s, m/s², radians; mm and
//! inch exist only in the parser (and in the CSV files). Moves shorter than
//! 1 nm are dropped (a line that only changes the feed is fine).
//!
//! # Timing
//! [`plan_program`] travels each move at its feed (rapids at
//! [`MotionLimits::rapid_feed_m_per_s`], which also caps every feed) with a
//! jerk-limited S-curve speed profile: the tangential jerk is ±max_jerk or
//! 0, the tangential acceleration is continuous and within the limit. The
//! speed is zero at the start, at the end and at every corner (direction
//! change > `corner_tolerance_rad`: exact stop); at smoother junctions it is
//! the lower of the two moves' caps, lowered further where a move is too
//! short to reach or leave it. On arcs the speed is capped so that the
//! centripetal acceleration is at most max_acceleration/√2 and the
//! tangential limit is reduced so that both together stay within
//! max_acceleration. The jerk limit is on the path (tangential) jerk; on
//! arcs the Cartesian jerk also has curvature terms (v³/r², and a step of
//! the centripetal acceleration where a line meets an arc tangentially),
//! which a G-code path with curvature jumps cannot avoid without stopping.
//! A junction that keeps its speed turns the velocity by up to
//! `corner_tolerance_rad` at once (the price of not stopping there).
//! A short move gets a lower peak speed, still within both limits.
//! [`TimedProgram::at`] is allocation-free and O(log n).
//!
//! # Pose tables
//! [`parse_pose_csv`] reads `t,x,y,z[,i,j,k]` and [`PoseTable::at`]
//! interpolates with a natural cubic spline (see [`csv_poses`]).

// Negated float comparisons (`!(x > 0.0)`) are deliberate throughout: they
// also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod arc;
mod codes;
pub mod csv_poses;
mod error;
mod lexer;
mod parse;
mod program;
mod sample;
mod schedule;
mod scurve;

#[cfg(test)]
mod fuzz_tests;
#[cfg(test)]
mod parse_tests;
#[cfg(test)]
mod schedule_tests;

pub use csv_poses::{parse_pose_csv, PoseSample, PoseTable};
pub use error::{GcodeError, Location};
pub use parse::parse_program;
pub use program::{Move, MoveKind, PathPoint, Program, Spindle};
pub use sample::{sample_csv, MAX_SAMPLE_ROWS};
pub use schedule::{plan_program, MotionLimits, MoveTiming, ProgramSample, TimedProgram};
