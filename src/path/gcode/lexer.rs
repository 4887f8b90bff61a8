//! Splits one line of G-code into words (`letter number`), dropping
//! comments, blank lines and `%` tape markers.

use super::error::{one_based, one_line, GcodeError, Location};

/// One word of a line: an upper-case letter and its number.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Word<'a> {
    /// Upper-case ASCII letter.
    pub letter: char,
    /// The number as written (finite, in the program's units).
    pub value: f64,
    /// The word as written, e.g. `G 1` or `x-1.5`.
    pub text: &'a str,
    /// 1-based character column of the letter.
    pub column: u32,
}

/// Reads the words of one line (`line_no` 1-based, for messages).
pub(super) fn lex_line<'a>(
    line: &'a str,
    file: &str,
    line_no: u32,
) -> Result<Vec<Word<'a>>, GcodeError> {
    let mut words = Vec::new();
    // A `%` line marks the start or end of the tape; it carries no words.
    if line.trim_start().starts_with('%') {
        return Ok(words);
    }
    let chars: Vec<(usize, char)> = line.char_indices().collect();
    let byte_at = |i: usize| chars.get(i).map_or(line.len(), |&(b, _)| b);
    let slice = |from: usize, to: usize| line.get(byte_at(from)..byte_at(to)).unwrap_or("");
    let at = |i: usize| Location::new(file, line_no, one_based(i));
    // End (exclusive) of the run of characters that belong to one token, for
    // messages about a malformed token.
    let run_end = |from: usize| {
        let mut k = from;
        while let Some(&(_, c)) = chars.get(k) {
            if c.is_whitespace() || c == '(' || c == ';' {
                break;
            }
            k += 1;
        }
        k.max(from + 1)
    };
    let char_at = |i: usize| chars.get(i).map(|&(_, c)| c);
    let skip_space = |mut i: usize| {
        while char_at(i).is_some_and(char::is_whitespace) {
            i += 1;
        }
        i
    };

    let mut i = 0;
    while let Some(c) = char_at(i) {
        if c.is_whitespace() {
            i += 1;
        } else if c == '(' {
            // Comment up to the first `)`; comments do not nest.
            match chars.iter().skip(i).position(|&(_, d)| d == ')') {
                Some(k) => i += k + 1,
                None => {
                    return Err(GcodeError::UnclosedComment {
                        at: at(i),
                        text: one_line(slice(i, chars.len())),
                    });
                }
            }
        } else if c == ';' {
            break;
        } else if c.is_ascii_alphabetic() {
            let start = i;
            let mut k = skip_space(i + 1);
            let mut number = String::new();
            if let Some(sign @ ('+' | '-')) = char_at(k) {
                number.push(sign);
                k = skip_space(k + 1);
            }
            let mut digits = 0usize;
            while let Some(d) = char_at(k).filter(char::is_ascii_digit) {
                number.push(d);
                digits += 1;
                k += 1;
            }
            if char_at(k) == Some('.') {
                number.push('.');
                k += 1;
                while let Some(d) = char_at(k).filter(char::is_ascii_digit) {
                    number.push(d);
                    digits += 1;
                    k += 1;
                }
            }
            let malformed = |reason: &'static str| GcodeError::MalformedNumber {
                at: at(start),
                text: one_line(slice(start, run_end(start))),
                reason,
            };
            if digits == 0 {
                return Err(malformed("a letter must be followed by a number"));
            }
            match char_at(k) {
                Some('.') => return Err(malformed("more than one decimal point")),
                Some('+' | '-') => return Err(malformed("sign inside a number")),
                Some('e' | 'E')
                    if char_at(k + 1)
                        .is_some_and(|d| d.is_ascii_digit() || d == '+' || d == '-') =>
                {
                    return Err(malformed("exponent notation is not G-code"));
                }
                _ => {}
            }
            let value: f64 = number
                .parse()
                .map_err(|_| malformed("not a decimal number"))?;
            if !value.is_finite() {
                return Err(malformed("number too large"));
            }
            words.push(Word {
                letter: c.to_ascii_uppercase(),
                value,
                text: slice(start, k),
                column: one_based(start),
            });
            i = k;
        } else {
            return Err(GcodeError::UnknownWord {
                at: at(i),
                text: one_line(slice(i, run_end(i))),
            });
        }
    }
    Ok(words)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lex(line: &str) -> Result<Vec<(char, f64, u32)>, GcodeError> {
        Ok(lex_line(line, "t.nc", 1)?
            .into_iter()
            .map(|w| (w.letter, w.value, w.column))
            .collect())
    }

    #[test]
    fn words_numbers_comments() {
        let w = lex("n10 G 1 x-1.5 Y.5 z1. F+3 (comment) S 100 ; rest G2").unwrap();
        assert_eq!(
            w,
            vec![
                ('N', 10.0, 1),
                ('G', 1.0, 5),
                ('X', -1.5, 9),
                ('Y', 0.5, 15),
                ('Z', 1.0, 19),
                ('F', 3.0, 23),
                ('S', 100.0, 37),
            ]
        );
        assert_eq!(lex("G1X1Y2").unwrap().len(), 3);
        assert_eq!(lex("X - 2").unwrap(), vec![('X', -2.0, 1)]);
        assert!(lex("% tape").unwrap().is_empty());
        assert!(lex("   ").unwrap().is_empty());
        assert!(lex("(only a comment)").unwrap().is_empty());
        let texts: Vec<&str> = lex_line("G 1 x-1.5", "f", 1)
            .unwrap()
            .iter()
            .map(|w| w.text)
            .collect();
        assert_eq!(texts, vec!["G 1", "x-1.5"]);
    }

    #[test]
    fn malformed_tokens() {
        for bad in ["X", "X1.2.3", "XNaN", "X1e5", "X-", "X.", "X1-2", "G1 X+-1"] {
            match lex(bad) {
                Err(GcodeError::MalformedNumber { .. }) => {}
                other => panic!("{bad}: {other:?}"),
            }
        }
        let huge = format!("X1{}", "0".repeat(400));
        assert!(matches!(
            lex(&huge),
            Err(GcodeError::MalformedNumber { .. })
        ));
        assert!(matches!(lex("G1 #1"), Err(GcodeError::UnknownWord { .. })));
        match lex("G1 (open") {
            Err(GcodeError::UnclosedComment { at, .. }) => assert_eq!(at.column, 4),
            other => panic!("{other:?}"),
        }
    }
}
