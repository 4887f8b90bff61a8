//! Seeded mutation fuzzing: parse + plan + sample never panic, and every
//! error and warning displays as one line.

use std::panic::{catch_unwind, AssertUnwindSafe};

use super::parse_tests::ACCEPTANCE;
use super::{parse_pose_csv, parse_program, plan_program, sample_csv, MotionLimits};

/// xorshift64* (Vigna): small, deterministic, good enough for mutations.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform-ish in 0..n (n > 0); the modulo bias is irrelevant here.
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

const CHARS: &[char] = &[
    'G', 'X', 'Y', 'Z', 'I', 'J', 'K', 'R', 'F', 'N', 'M', 'S', 'T', 'E', 'P', 'g', 'x', '0', '1',
    '2', '5', '9', '.', '-', '+', ' ', '\t', '\n', '\r', '(', ')', ';', '%', '#', 'é', '\u{2028}',
    '\0',
];

const TOKENS: &[&str] = &[
    "G0",
    "G1",
    "G2",
    "G3",
    "G17",
    "G18",
    "G19",
    "G20",
    "G21",
    "G90",
    "G91",
    "G91.1",
    "G94",
    "G4",
    "G41",
    "G64",
    "M3",
    "M5",
    "M30",
    "M2",
    "R-3",
    "R0",
    "R1e3",
    "I0",
    "J-5",
    "K5",
    "F0",
    "F.001",
    "F1e9",
    "F99999",
    "X1e400",
    "Z-.001",
    "X0",
    "Y0",
    "Z0",
    "X.0000001",
    "N4294967296",
    "N-1",
    "S99999999",
    "(",
    ")",
    ";",
    "%",
    "T1",
    "I99999",
    "R-0.0001",
    "X99999.9",
    "G2 I1",
    "G3 R-1",
];

fn mutate(rng: &mut Rng, text: &str) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..=rng.below(4) {
        let len = chars.len();
        let at = rng.below(len + 1);
        match rng.below(8) {
            0 if at < len => chars[at] = *rng.pick(CHARS),
            1 if at < len => {
                chars.remove(at);
            }
            2 => chars.insert(at, *rng.pick(CHARS)),
            3 => {
                for (k, c) in rng.pick(TOKENS).chars().enumerate() {
                    chars.insert(at + k, c);
                }
            }
            4 => chars.truncate(at),
            _ => {
                // Line operations: duplicate, delete or swap lines.
                let s: String = chars.iter().collect();
                let mut lines: Vec<&str> = s.split('\n').collect();
                let (i, j) = (rng.below(lines.len()), rng.below(lines.len()));
                match rng.below(3) {
                    0 => lines.insert(j, lines[i]),
                    1 => {
                        lines.remove(i);
                    }
                    _ => lines.swap(i, j),
                }
                chars = lines.join("\n").chars().collect();
            }
        }
    }
    chars.into_iter().collect()
}

/// Returns a description of the first broken promise, if any.
fn exercise(text: &str) -> Result<bool, String> {
    let one_line = |s: &str| !s.contains(['\n', '\r', '\u{2028}', '\u{2029}']);
    match parse_program(text, "fuzz.nc") {
        Err(e) => {
            let shown = e.to_string();
            if !one_line(&shown) || !shown.starts_with("fuzz.nc:") {
                return Err(format!("bad error display: {shown:?}"));
            }
            Ok(false)
        }
        Ok(program) => {
            if let Some(w) = program.warnings.iter().find(|w| !one_line(w)) {
                return Err(format!("bad warning: {w:?}"));
            }
            match plan_program(&program, &MotionLimits::default()) {
                Err(e) => {
                    let shown = e.to_string();
                    if one_line(&shown) {
                        Ok(true)
                    } else {
                        Err(format!("bad plan error {shown:?}"))
                    }
                }
                Ok(timed) => {
                    let d = timed.duration();
                    if !(d > 0.0 && d.is_finite()) {
                        return Err(format!("duration {d}"));
                    }
                    for k in -1..=11 {
                        let s = timed.at(d * f64::from(k) / 10.0);
                        if !s
                            .position
                            .iter()
                            .chain(s.velocity.iter())
                            .all(|c| c.is_finite())
                        {
                            return Err(format!("non-finite sample at {k}"));
                        }
                    }
                    let csv = sample_csv(&timed, d / 40.0);
                    if csv.lines().count() < 3 {
                        return Err("short csv".into());
                    }
                    Ok(true)
                }
            }
        }
    }
}

#[test]
fn mutated_programs_never_panic() {
    let seeds = [
        ACCEPTANCE,
        "G0 X0 Y0 Z5\nG1 Z0 F100\nG2 X10 Y0 R5\nG3 X0 R-5\nM30\n",
        "G21 G90\nG0 X0 Y0 Z0\nG18 G2 X10 Z0 I5 K0 F200\nG19 G3 Y10 Z10 J0 K10\nG91 G1 X-1 Y-1 Z-1\n",
        "%\nN1 G20 G0 X0 Y0 Z1\nN2 G1 X1 F10\nN3 G2 X1 Y0 I.5 Z.5\n%\n",
    ];
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut parsed, mut failures) = (0, Vec::new());
    for n in 0..2000 {
        let seed = rng_pick_seed(&mut rng, &seeds);
        let text = mutate(&mut rng, seed);
        match catch_unwind(AssertUnwindSafe(|| exercise(&text))) {
            Ok(Ok(true)) => parsed += 1,
            Ok(Ok(false)) => {}
            Ok(Err(why)) => failures.push(format!("#{n}: {why}: {text:?}")),
            Err(_) => failures.push(format!("#{n}: panic: {text:?}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures, first: {}",
        failures.len(),
        failures[0]
    );
    // Both outcomes must be exercised for the test to mean anything.
    assert!(parsed > 100 && parsed < 1900, "parsed {parsed} of 2000");
}

fn rng_pick_seed<'a>(rng: &mut Rng, seeds: &[&'a str]) -> &'a str {
    seeds[rng.below(seeds.len())]
}

#[test]
fn mutated_pose_tables_never_panic() {
    let seed = "t,x,y,z,i,j,k\n0,0,0,0,0,0,1\n0.5,1,2,3,0,1,1\n1,2,2,2,1,0,0\n2,5,0,1,0,0,1\n";
    let mut rng = Rng(12345);
    for n in 0..500 {
        let text = mutate(&mut rng, seed);
        let outcome = catch_unwind(AssertUnwindSafe(|| match parse_pose_csv(&text, "p.csv") {
            Ok(table) => {
                let (t0, t1) = table.time_range();
                (0..=20).all(|k| {
                    let s = table.at(t0 + (t1 - t0) * f64::from(k) / 20.0);
                    s.position.iter().all(|c| c.is_finite())
                })
            }
            Err(e) => !e.to_string().contains('\n'),
        }));
        assert!(matches!(outcome, Ok(true)), "#{n}: {text:?}");
    }
}
