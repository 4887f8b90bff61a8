//! The XML text the emitters write: escaping of strings, formatting of numbers, and a small
//! writer of indented elements.
//!
//! Numbers: [`fmt_f64`] writes the shortest decimal string that parses back to the same
//! `f64` (Rust's `{}` for magnitudes in `[1e-5, 1e16)`, its `{:e}` elsewhere, both of which
//! print the shortest round-trip digits). Every conforming decimal-to-binary parser
//! (`strtod`, Python's `float`, Rust's `str::parse`, the parsers of MuJoCo and urdfdom)
//! rounds correctly, so the emitted model carries exactly our numbers: nothing is lost in
//! the file. The output depends on the value only, so emission is deterministic.

use super::EmitError;
use std::fmt::Write as _;

/// Magnitudes written in plain decimal notation; outside it the exponent form is shorter.
const PLAIN_MIN: f64 = 1e-5;
const PLAIN_MAX: f64 = 1e16;

/// The shortest decimal text of `x` that parses back to exactly `x`, or `None` for a NaN
/// or an infinity (which neither MJCF nor URDF can carry). Both zeros are written `0`.
pub fn fmt_f64(x: f64) -> Option<String> {
    if !x.is_finite() {
        return None;
    }
    if x == 0.0 {
        return Some("0".to_string());
    }
    let magnitude = x.abs();
    Some(if (PLAIN_MIN..PLAIN_MAX).contains(&magnitude) {
        format!("{x}")
    } else {
        format!("{x:e}")
    })
}

/// Numbers separated by single spaces (the MJCF and URDF form of a vector).
pub fn fmt_f64s(values: &[f64]) -> Option<String> {
    let mut text = String::new();
    for (i, value) in values.iter().enumerate() {
        if i > 0 {
            text.push(' ');
        }
        text.push_str(&fmt_f64(*value)?);
    }
    Some(text)
}

/// Escapes a string for an attribute value in double quotes (or for text content).
///
/// `& < > " '` become entities; tab, line feed and carriage return become character
/// references, since a parser would otherwise normalise them to spaces in an attribute.
/// Other control characters cannot appear in XML 1.0 at all: they are an error.
pub fn escape(text: &str) -> Result<String, EmitError> {
    let mut escaped = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&apos;"),
            '\t' => escaped.push_str("&#9;"),
            '\n' => escaped.push_str("&#10;"),
            '\r' => escaped.push_str("&#13;"),
            c if (c as u32) < 0x20 || c == '\u{fffe}' || c == '\u{ffff}' => {
                return Err(EmitError::BadName {
                    name: text.to_string(),
                    reason: format!("character U+{:04X} cannot appear in XML", c as u32),
                })
            }
            c => escaped.push(c),
        }
    }
    Ok(escaped)
}

/// One element's start tag being built: attributes in the order they are added.
/// The first non-finite number is kept and reported when the element is written, with the
/// element, its name and the attribute.
#[derive(Debug)]
pub struct Element {
    tag: &'static str,
    name: Option<String>,
    owner: Option<String>,
    attributes: Vec<(&'static str, String)>,
    error: Option<EmitError>,
}

impl Element {
    pub fn new(tag: &'static str) -> Self {
        Self {
            tag,
            name: None,
            owner: None,
            attributes: Vec::new(),
            error: None,
        }
    }

    /// A string attribute (escaped when written).
    pub fn attr(mut self, key: &'static str, value: impl Into<String>) -> Self {
        let value = value.into();
        if key == "name" {
            self.name = Some(value.clone());
        }
        self.attributes.push((key, value));
        self
    }

    /// Names what the element belongs to in error messages (`body 'link3'`), for
    /// elements without a name of their own.
    pub fn of(mut self, owner: impl Into<String>) -> Self {
        self.owner = Some(owner.into());
        self
    }

    /// A number attribute.
    pub fn num(self, key: &'static str, value: f64) -> Self {
        self.nums(key, &[value])
    }

    /// A vector attribute: numbers separated by spaces.
    pub fn nums(mut self, key: &'static str, values: &[f64]) -> Self {
        match fmt_f64s(values) {
            Some(text) => self.attributes.push((key, text)),
            None => {
                if self.error.is_none() {
                    let mut element = match &self.name {
                        Some(name) => format!("<{} name=\"{name}\">", self.tag),
                        None => format!("<{}>", self.tag),
                    };
                    if let Some(owner) = &self.owner {
                        element.push_str(&format!(" of {owner}"));
                    }
                    self.error = Some(EmitError::NotFinite {
                        element,
                        attribute: key.to_string(),
                        values: values.to_vec(),
                    });
                }
            }
        }
        self
    }

    fn start_tag(self) -> Result<(String, &'static str), EmitError> {
        if let Some(error) = self.error {
            return Err(error);
        }
        let mut text = format!("<{}", self.tag);
        for (key, value) in &self.attributes {
            write!(text, " {key}=\"{}\"", escape(value)?).expect("writing to a String");
        }
        Ok((text, self.tag))
    }
}

/// An indented XML document, two spaces per level, one element per line, `\n` line ends.
#[derive(Debug, Default)]
pub struct XmlWriter {
    text: String,
    open: Vec<&'static str>,
}

impl XmlWriter {
    pub fn new() -> Self {
        Self::default()
    }

    fn indent(&mut self) {
        for _ in 0..self.open.len() {
            self.text.push_str("  ");
        }
    }

    /// `<?xml version="1.0" encoding="utf-8"?>`
    pub fn declaration(&mut self) {
        self.text
            .push_str("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n");
    }

    /// A comment; `--` inside it is broken up, since XML forbids it in comments.
    pub fn comment(&mut self, comment: &str) {
        self.indent();
        let safe = comment.replace("--", "- -");
        let safe = if safe.ends_with('-') {
            format!("{safe} ")
        } else {
            safe
        };
        writeln!(self.text, "<!-- {safe} -->").expect("writing to a String");
    }

    /// A start tag; close it with [`XmlWriter::close`].
    pub fn open(&mut self, element: Element) -> Result<(), EmitError> {
        let (start, tag) = element.start_tag()?;
        self.indent();
        self.text.push_str(&start);
        self.text.push_str(">\n");
        self.open.push(tag);
        Ok(())
    }

    /// An empty element `<tag .../>`.
    pub fn empty(&mut self, element: Element) -> Result<(), EmitError> {
        let (start, _) = element.start_tag()?;
        self.indent();
        self.text.push_str(&start);
        self.text.push_str("/>\n");
        Ok(())
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(tag) = self.open.pop() {
            self.indent();
            writeln!(self.text, "</{tag}>").expect("writing to a String");
        }
    }

    /// Closes what is still open and returns the document.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn round_trips(x: f64) {
        let text = fmt_f64(x).expect("finite");
        let back: f64 = text.parse().expect("parses");
        // Bitwise, except that -0 is written as 0 on purpose.
        if x == 0.0 {
            assert_eq!(back.to_bits(), 0, "{x:e} -> {text}");
        } else {
            assert_eq!(back.to_bits(), x.to_bits(), "{x:e} -> {text}");
        }
    }

    #[test]
    fn numbers_round_trip_exactly() {
        let edges = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1.0 / 3.0,
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_1_SQRT_2,
            6.123233995736766e-17, // cos(pi/2) in f64
            1e-5,
            9.999999999999999e-6,
            1e16,
            9999999999999998.0,
            f64::MIN_POSITIVE,
            5e-324, // smallest subnormal
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            0.5145,
            107.464105457,
            -0.015737765261,
        ];
        for x in edges {
            round_trips(x);
        }
        // Seeded random bit patterns over the whole finite range, and values of the sizes
        // the models hold (millimetres to kilograms*metres^2).
        let mut rng = ChaCha8Rng::seed_from_u64(20240601);
        let mut tested = 0;
        while tested < 200_000 {
            let x = f64::from_bits(rng.random::<u64>());
            if x.is_finite() {
                round_trips(x);
                tested += 1;
            }
        }
        for _ in 0..200_000 {
            let x: f64 = rng.random_range(-2000.0..2000.0);
            round_trips(x);
            round_trips(x * 1e-6);
        }
    }

    #[test]
    fn number_text_is_short_and_plain_where_it_can_be() {
        assert_eq!(fmt_f64(0.5145).unwrap(), "0.5145");
        assert_eq!(fmt_f64(-0.0).unwrap(), "0");
        assert_eq!(fmt_f64(1.0).unwrap(), "1");
        assert_eq!(fmt_f64(-9.81).unwrap(), "-9.81");
        assert_eq!(
            fmt_f64(6.123233995736766e-17).unwrap(),
            "6.123233995736766e-17"
        );
        assert_eq!(fmt_f64(2.5e20).unwrap(), "2.5e20");
        assert_eq!(fmt_f64(f64::NAN), None);
        assert_eq!(fmt_f64(f64::INFINITY), None);
        assert_eq!(fmt_f64s(&[1.0, -0.25, 3e-7]).unwrap(), "1 -0.25 3e-7");
    }

    #[test]
    fn strings_are_escaped() {
        assert_eq!(
            escape(r#"a&b<c>d"e'f"#).unwrap(),
            "a&amp;b&lt;c&gt;d&quot;e&apos;f"
        );
        assert_eq!(escape("tab\there\nnl").unwrap(), "tab&#9;here&#10;nl");
        assert_eq!(escape("ünïcødé").unwrap(), "ünïcødé");
        assert!(escape("bell\u{7}").is_err());
    }

    #[test]
    fn writer_indents_and_reports_non_finite_numbers() {
        let mut w = XmlWriter::new();
        w.open(Element::new("a").attr("name", "x&y")).unwrap();
        w.empty(Element::new("b").nums("pos", &[1.0, 2.0, 0.5]))
            .unwrap();
        w.comment("no -- here");
        let text = w.finish();
        assert_eq!(
            text,
            "<a name=\"x&amp;y\">\n  <b pos=\"1 2 0.5\"/>\n  <!-- no - - here -->\n</a>\n"
        );
        let mut w = XmlWriter::new();
        let error = w
            .empty(
                Element::new("body")
                    .attr("name", "link3")
                    .nums("pos", &[0.0, f64::NAN, 1.0]),
            )
            .unwrap_err();
        let message = error.to_string();
        assert!(
            message.contains("link3") && message.contains("pos"),
            "{message}"
        );
    }
}
