//! Parser tests: the acceptance program and a table of malformed programs.

use nalgebra::Vector3;
use std::f64::consts::{FRAC_PI_2, PI};

use super::{parse_program, GcodeError, MoveKind, Spindle};

/// Lines, both arc directions in I/J and R form (positive and negative R),
/// a rapid, a plunge, both comment kinds, N numbers, a G20 inch section, a
/// G91 incremental section, and text after M30.
pub(super) const ACCEPTANCE: &str = "%
(millsim acceptance program)
N10 G21 G90 G17 G94 ; metric, absolute, XY plane
N20 G0 X0 Y0 Z10
N30 M3 S12000 T1 M6
N40 G1 Z0 F300 (plunge)
N50 X50 F1200
N60 G3 X60 Y10 I0 J10 (ccw quarter, centre 50 10, tangent to N50)
N70 G1 Y40
N80 G2 X50 Y50 R10 (cw quarter, centre 60 50)
N90 G3 X40 Y50 R-10 (ccw long arc, 300 degrees)
g2 x40 y30 i0 j-10 ; cw half circle, no N: labelled with its file line 12
N110 G20 G1 X1. Y1. F40 (inch: 25.4 mm, 1016 mm/min)
N120 G91 X.5 ; incremental +12.7 mm
N130 G2 X0.5 Y-0.5 I0 J-0.5 (cw quarter, r 12.7 mm, tangent to N120)
N140 G90 G21 G0 Z10
N150 M5
N160 M30
G1 X999 this is ignored ###
%
";

fn mm(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z) * 1e-3
}

/// Geometry tolerance 1e-12 m: mm→m conversion and the arc construction
/// are a handful of double operations on values below 0.1 m.
const GEOM: f64 = 1e-12;

#[test]
fn acceptance_program_geometry() {
    let p = parse_program(ACCEPTANCE, "acc.nc").unwrap();
    assert_eq!(p.start, mm(0., 0., 10.));
    assert_eq!(p.warnings.len(), 2, "{:?}", p.warnings);
    assert!(
        p.warnings[0].starts_with("acc.nc:5:15: ignored `T1`"),
        "{}",
        p.warnings[0]
    );
    assert!(p.warnings[1].starts_with("acc.nc:5:18: ignored `M6`"));
    let labels: Vec<u32> = p.moves.iter().map(|m| m.label).collect();
    assert_eq!(labels, vec![40, 50, 60, 70, 80, 90, 12, 110, 120, 130, 140]);
    let lines: Vec<u32> = p.moves.iter().map(|m| m.file_line).collect();
    assert_eq!(lines, vec![6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]);
    let ends = [
        mm(0., 0., 0.),
        mm(50., 0., 0.),
        mm(60., 10., 0.),
        mm(60., 40., 0.),
        mm(50., 50., 0.),
        mm(40., 50., 0.),
        mm(40., 30., 0.),
        mm(25.4, 25.4, 0.),
        mm(38.1, 25.4, 0.),
        mm(50.8, 12.7, 0.),
        mm(50.8, 12.7, 10.),
    ];
    let mut previous = p.start;
    for (m, end) in p.moves.iter().zip(ends) {
        assert_eq!(m.start, previous, "moves are chained exactly");
        assert!(
            (m.end - end).norm() < GEOM,
            "N{}: {:?} vs {:?}",
            m.label,
            m.end,
            end
        );
        previous = m.end;
        assert_eq!(m.spindle, Spindle::Clockwise);
        assert_eq!(m.spindle_rpm, Some(12000.0));
    }
    let feeds: Vec<Option<f64>> = p.moves.iter().map(|m| m.feed_m_per_s).collect();
    let f300 = Some(0.3 / 60.0);
    let f1200 = Some(1.2 / 60.0);
    let f40in = Some(40.0 * 0.0254 / 60.0);
    assert_eq!(
        feeds,
        vec![f300, f1200, f1200, f1200, f1200, f1200, f1200, f40in, f40in, f40in, None]
    );
    assert!(matches!(p.moves[0].kind, MoveKind::Linear));
    assert!(matches!(p.moves[10].kind, MoveKind::Rapid));
    // (move, centre, radius, sweep, clockwise)
    let arcs = [
        (2, mm(50., 10., 0.), 10e-3, FRAC_PI_2, false),
        (4, mm(60., 50., 0.), 10e-3, FRAC_PI_2, true),
        (
            5,
            mm(45., 50. + 75f64.sqrt(), 0.),
            10e-3,
            5.0 * PI / 3.0,
            false,
        ),
        (6, mm(40., 40., 0.), 10e-3, PI, true),
        (9, mm(38.1, 12.7, 0.), 12.7e-3, FRAC_PI_2, true),
    ];
    for (index, centre, radius, sweep, cw) in arcs {
        let m = &p.moves[index];
        let MoveKind::Arc {
            centre: c,
            normal,
            clockwise,
            radius: r,
            sweep_rad,
        } = m.kind
        else {
            panic!("move {index} is not an arc: {:?}", m.kind);
        };
        assert!((c - centre).norm() < GEOM, "N{}: centre {c:?}", m.label);
        assert!((r - radius).abs() < GEOM);
        assert!(
            (sweep_rad - sweep).abs() < 1e-9,
            "N{}: sweep {sweep_rad}",
            m.label
        );
        assert_eq!(clockwise, cw);
        assert_eq!(normal, Vector3::z());
        assert!((m.length() - radius * sweep).abs() < 1e-9);
    }
}

#[test]
fn planes_helix_and_modal_repeat() {
    let text = "G0 X10 Y0 Z0\nG18 G2 X0 Z10 I-10 F100\nG19 G3 Y10 Z20 J10 K0\nG17 G3 X10 Y0 I0 J-10 Z5\nX0 Y-10 I-10 J0 Z6\n";
    let p = parse_program(text, "planes.nc").unwrap();
    let normals: Vec<Vector3<f64>> = p
        .moves
        .iter()
        .filter_map(|m| match m.kind {
            MoveKind::Arc { normal, .. } => Some(normal),
            _ => None,
        })
        .collect();
    assert_eq!(
        normals,
        vec![Vector3::y(), Vector3::x(), Vector3::z(), Vector3::z()]
    );
    // G18 clockwise from +X to +Z is a quarter (seen from +Y).
    let MoveKind::Arc { sweep_rad, .. } = p.moves[0].kind else {
        panic!()
    };
    assert!((sweep_rad - FRAC_PI_2).abs() < 1e-9);
    // G19 counter-clockwise (seen from +X) from -Y to +Z is three quarters.
    let MoveKind::Arc { sweep_rad, .. } = p.moves[1].kind else {
        panic!()
    };
    assert!((sweep_rad - 3.0 * FRAC_PI_2).abs() < 1e-9);
    // Helical arc from Z 20 to Z 5: the midpoint is halfway down.
    let helix = &p.moves[2];
    let mid = helix.point_at(helix.length() / 2.0);
    assert!((mid.position.z - 12.5e-3).abs() < GEOM);
    // The last line repeats the modal G3.
    let MoveKind::Arc { clockwise, .. } = p.moves[3].kind else {
        panic!()
    };
    assert!(!clockwise);
    assert!((p.moves[3].end - mm(0., -10., 6.)).norm() < GEOM);
}

#[test]
fn zero_length_moves_dropped_and_feed_only_lines() {
    let text = "G0 X0 Y0 Z0\nG1 X0 F100\nF200\nG1 X1\nX1\nM2\n";
    let p = parse_program(text, "z.nc").unwrap();
    assert_eq!(p.moves.len(), 1);
    assert_eq!(p.moves[0].feed_m_per_s, Some(0.2 / 60.0));
    assert_eq!(p.moves[0].label, 4);
}

#[test]
fn a_byte_order_mark_before_the_program_is_not_a_word() {
    let text = "G0 X0 Y0 Z0\nG1 X1 F100\n";
    let plain = parse_program(text, "p.nc").unwrap();
    let marked = parse_program(&format!("\u{feff}{text}"), "p.nc").unwrap();
    assert_eq!(marked.moves.len(), plain.moves.len());
    assert_eq!(marked.moves[0].end, plain.moves[0].end);
}

#[test]
fn full_circle_with_offsets() {
    let p = parse_program("G0 X0 Y0 Z0\nG2 I5 F100\nG0 Z1\n", "c.nc").unwrap();
    let MoveKind::Arc {
        sweep_rad, radius, ..
    } = p.moves[0].kind
    else {
        panic!()
    };
    assert!((sweep_rad - 2.0 * PI).abs() < 1e-12);
    assert!((radius - 5e-3).abs() < GEOM);
}

macro_rules! case {
    ($src:expr, $kind:ident, $place:expr, $snippet:expr) => {
        (
            $src,
            (|e: &GcodeError| matches!(e, GcodeError::$kind { .. })) as fn(&GcodeError) -> bool,
            stringify!($kind),
            $place,
            $snippet,
        )
    };
}

#[test]
fn malformed_programs() {
    const S: &str = "G0 X0 Y0 Z0\n";
    let cases = [
        case!(format!("{S}G1 X1 E5\n"), UnknownWord, "bad.nc:2:7", "`E5`"),
        case!(
            format!("{S}G1 X1 #5 F100\n"),
            UnknownWord,
            "bad.nc:2:7",
            "`#5`"
        ),
        case!(
            format!("{S}G1 X1.2.3 F100\n"),
            MalformedNumber,
            "bad.nc:2:4",
            "X1.2.3"
        ),
        case!(
            format!("{S}G1 X1e3 F100\n"),
            MalformedNumber,
            "bad.nc:2:4",
            "X1e3"
        ),
        case!(
            format!("{S}G1 XNaN F100\n"),
            MalformedNumber,
            "bad.nc:2:4",
            "XNaN"
        ),
        case!(
            "N1.5 G0 X0 Y0 Z0\n".to_string(),
            MalformedNumber,
            "bad.nc:1:1",
            "N1.5"
        ),
        case!(format!("{S}G1 X10\n"), NoFeed, "bad.nc:2:1", "G1 X10"),
        case!(format!("{S}G1 X10 F0\n"), BadFeed, "bad.nc:2:8", "F0"),
        case!(format!("{S}G1 X10 F-5\n"), BadFeed, "bad.nc:2:8", "F-5"),
        case!(
            format!("{S}G2 X10 Y1 I5 J0 F100\n"),
            ArcEndNotOnCircle,
            "bad.nc:2:1",
            "tolerance 0.002000 mm"
        ),
        case!(
            format!("{S}G2 X0 Y0 R5 F100\n"),
            ArcRFullCircle,
            "bad.nc:2:1",
            "I/J/K"
        ),
        case!(
            format!("{S}G2 X10 R2 F100\n"),
            ArcRadiusTooSmall,
            "bad.nc:2:1",
            "half the chord"
        ),
        case!(
            format!("{S}G2 X0 Y0 I0 J0 F100\n"),
            ArcZeroRadius,
            "bad.nc:2:1",
            "zero radius"
        ),
        case!(
            format!("{S}G2 X10 I5 K1 F100\n"),
            ArcWordOutOfPlane,
            "bad.nc:2:11",
            "`K1`"
        ),
        case!(
            format!("{S}G18 G2 X10 I5 J1 F100\n"),
            ArcWordOutOfPlane,
            "bad.nc:2:15",
            "G18"
        ),
        case!(
            format!("{S}G1 X10 I5 F100\n"),
            ArcWordWithoutArc,
            "bad.nc:2:8",
            "`I5`"
        ),
        case!(
            format!("{S}G2 X10 I5 R5 F100\n"),
            ArcRAndOffsets,
            "bad.nc:2:11",
            "both R"
        ),
        case!(
            format!("{S}G2 X10 Y0 F100\n"),
            ArcMissingCentre,
            "bad.nc:2:1",
            "neither"
        ),
        case!(
            format!("{S}G41 D1 G1 X10 F100\n"),
            Unsupported,
            "bad.nc:2:1",
            "compensation"
        ),
        case!(
            format!("{S}G44 H1 Z5\n"),
            Unsupported,
            "bad.nc:2:1",
            "length offset"
        ),
        case!(
            format!("{S}G81 X1 Y1 Z-1 R1 F100\n"),
            Unsupported,
            "bad.nc:2:1",
            "canned"
        ),
        case!(
            "G93\nG0 X0 Y0 Z0\n".to_string(),
            Unsupported,
            "bad.nc:1:1",
            "G94"
        ),
        case!(format!("{S}G92 X0\n"), Unsupported, "bad.nc:2:1", "`G92`"),
        case!(format!("{S}G4 P1\n"), Unsupported, "bad.nc:2:1", "dwell"),
        case!(format!("{S}G90.1\n"), Unsupported, "bad.nc:2:1", "G91.1"),
        case!(format!("{S}M98 P100\n"), Unsupported, "bad.nc:2:1", "`M98`"),
        case!(format!("{S}S2000 M4\n"), Unsupported, "bad.nc:2:7", "M4"),
        case!(
            format!("{S}S0 M3\nG1 X10 F300\n"),
            StoppedSpindle,
            "bad.nc:3:1",
            "S0"
        ),
        case!(
            "G0 X0 Y0 Z0 A10\n".to_string(),
            Unsupported,
            "bad.nc:1:13",
            "3-axis"
        ),
        case!(
            format!("{S}G0 G1 X1 F100\n"),
            ModalConflict,
            "bad.nc:2:4",
            "`G0`"
        ),
        case!(
            format!("{S}G20 G21\n"),
            ModalConflict,
            "bad.nc:2:5",
            "`G20`"
        ),
        case!(format!("{S}M3 M5\n"), ModalConflict, "bad.nc:2:4", "`M3`"),
        case!(
            format!("{S}G1 X1 X2 F100\n"),
            RepeatedWord,
            "bad.nc:2:7",
            "letter X"
        ),
        case!(
            "G0 X0 Y0 Z0 (start\n".to_string(),
            UnclosedComment,
            "bad.nc:1:13",
            "(start"
        ),
        case!(
            "(nothing)\n%\n\n".to_string(),
            EmptyProgram,
            "bad.nc:2:1",
            "no motion"
        ),
        case!(
            "G0 X0 Y0 Z10\nM30\n".to_string(),
            EmptyProgram,
            "bad.nc:2:1",
            "after the start"
        ),
        case!(
            format!("{S}G1 X200000 F100\n"),
            OutOfRange,
            "bad.nc:2:4",
            "X200000"
        ),
        case!(
            "G20 G0 X0 Y0 Z0\nG1 X4000 F10\n".to_string(),
            OutOfRange,
            "bad.nc:2:4",
            "G20"
        ),
        case!("S-100\n".to_string(), OutOfRange, "bad.nc:1:1", "S-100"),
        case!(
            "G0 X0 Y0\nG1 X1 F100\n".to_string(),
            StartUndefined,
            "bad.nc:2:1",
            "all of X, Y and Z"
        ),
        case!(
            "G91 G0 X0 Y0 Z0\n".to_string(),
            StartUndefined,
            "bad.nc:1:5",
            "G91"
        ),
        case!(
            "G2 X1 Y0 Z0 I1 F100\n".to_string(),
            StartUndefined,
            "bad.nc:1:1",
            "arc"
        ),
        case!("X1 Y1 Z1\n".to_string(), NoMotionMode, "bad.nc:1:1", "`X1`"),
    ];
    assert!(cases.len() >= 20);
    for (src, is_kind, kind, place, snippet) in &cases {
        let err = match parse_program(src, "bad.nc") {
            Ok(p) => panic!("{src:?} parsed: {p:?}"),
            Err(e) => e,
        };
        assert!(is_kind(&err), "{src:?}: expected {kind}, got {err:?}");
        let shown = err.to_string();
        assert!(!shown.contains('\n') && !shown.contains('\r'), "{shown}");
        assert!(
            shown.starts_with(place),
            "{src:?}: expected {place}: {shown}"
        );
        assert!(
            shown.contains(snippet),
            "{src:?}: expected {snippet:?} in: {shown}"
        );
        assert!(
            shown.contains("fix:") || matches!(err, GcodeError::Planning { .. }),
            "{shown}"
        );
    }
}

#[test]
fn a_cam_posts_preamble_starts_where_its_rapids_give_all_three_axes() {
    // As a Fanuc-style post writes it: a machine-coordinate retract, X Y first, then Z with
    // the tool length offset; a reference return with G91 at the end.
    let text = "G90 G94 G17 G21\nG53 G0 Z0.\nT1 M6\nS1000 M3\nG54\nG0 X-20. Y-10.\n\
                G43 Z15. H1\nG1 Z-2. F300.\nX10.\nG28 G91 Z0.\nG90\nG0 Z20.\nM30\n";
    let p = parse_program(text, "cam.nc").unwrap();
    assert!(
        (p.start - mm(-20., -10., 15.)).norm() < GEOM,
        "{:?}",
        p.start
    );
    // The plunge, the cut and the final rapid; nothing for G53 or G28.
    assert_eq!(p.moves.len(), 3);
    assert!((p.moves[0].end - mm(-20., -10., -2.)).norm() < GEOM);
    assert!((p.moves[1].end - mm(10., -10., -2.)).norm() < GEOM);
    // G28's G91 applied (modal) and cancelled by G90 before the last rapid: Z20 absolute.
    assert!((p.moves[2].end - mm(10., -10., 20.)).norm() < GEOM);
    for (word, line) in [("G53", 2), ("G43", 7), ("G28", 10)] {
        assert!(
            p.warnings
                .iter()
                .any(|w| w.starts_with(&format!("cam.nc:{line}:")) && w.contains(word)),
            "{word}: {:?}",
            p.warnings
        );
    }
}

#[test]
fn feed_units_follow_the_line_and_persist() {
    // F on a G20 line is inch/min; it keeps its physical value after G21.
    let p = parse_program("G0 X0 Y0 Z0\nG20 G1 X1 F10\nG21 X50\n", "u.nc").unwrap();
    let f = 10.0 * 0.0254 / 60.0;
    assert_eq!(p.moves[0].feed_m_per_s, Some(f));
    assert_eq!(p.moves[1].feed_m_per_s, Some(f));
    assert!((p.moves[1].end.x - 0.05).abs() < GEOM);
}

#[test]
fn crlf_and_whitespace() {
    let p = parse_program("%\r\nG0 X0 Y0 Z0\r\n  g 1 x - 1.5 f 100 \r\n%\r\n", "w.nc").unwrap();
    assert!((p.moves[0].end.x + 1.5e-3).abs() < GEOM);
}
