//! The one validation toolkit for the files a user writes (fleets, fault plans): one
//! error shape naming the file, the line and column, and the key; the TOML-span
//! helpers that find them; what a number must be ([`Bound`]) and its unit from its
//! key ([`unit_of`]); and the [`Checker`] that collects every error of a file and
//! reports the earliest. `fleet.rs` and `faults/check.rs` add their own checks to it.

use std::fmt;
use std::ops::Range;

use toml::Spanned;

/// An invalid or unreadable input file (a fleet, a fault plan). Displays as
/// `{file}:{line}:{column}: {key}: {message}`, leaving out the parts that are unknown
/// (a syntax error has no key; "no cars" has no line; a sweep setting has no line).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct InputError {
    pub file: String,
    /// 1-based.
    pub line: Option<usize>,
    /// 1-based, in characters.
    pub column: Option<usize>,
    /// Dotted key path, arrays by 0-based index: `car[3].overrides.a_max_mps2`,
    /// `scheduled[2].to_s`.
    pub key: Option<String>,
    pub message: String,
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        if let Some(key) = &self.key {
            write!(f, ": {key}")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl InputError {
    pub(crate) fn at(
        text: &str,
        file: &str,
        span: Option<Range<usize>>,
        key: Option<String>,
        message: String,
    ) -> Self {
        let (line, column) = match span {
            Some(span) => {
                let (line, column) = line_column(text, span.start);
                (Some(line), Some(column))
            }
            None => (None, None),
        };
        InputError {
            file: file.to_string(),
            line,
            column,
            key,
            message,
        }
    }
}

/// 1-based line and character column of a byte offset.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = before.matches('\n').count() + 1;
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

// ---------------------------------------------------------------------------------
// Errors from toml and serde: map the span back to a key path.

pub(crate) fn toml_error(error: &toml::de::Error, text: &str, file: &str) -> InputError {
    let mut message = error.message().trim_end().to_string();
    let span = error.span();
    // The parser says only "duplicate key"; name it (the document has no tree yet, so
    // there is no key path).
    if message == "duplicate key"
        && let Some(name) = span.as_ref().and_then(|s| text.get(s.clone()))
    {
        message = format!("duplicate key `{name}`: each key may appear once per table");
    }
    let mut key = span.as_ref().and_then(|span| key_path_at(text, span));
    // serde reports a missing key at the table that lacks it: add the key's name.
    if let Some(missing) = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next())
    {
        key = Some(match key {
            Some(table) if !table.is_empty() => format!("{table}.{missing}"),
            _ => missing.to_string(),
        });
    }
    InputError::at(text, file, span, key.filter(|k| !k.is_empty()), message)
}

/// The key path of the node of the document whose span is `span` (a key, a value or a
/// table header), or failing that the innermost one containing its start. `None` for a
/// document that does not parse (a syntax error has no key).
pub(crate) fn key_path_at(text: &str, span: &Range<usize>) -> Option<String> {
    let root = toml::de::DeTable::parse(text).ok()?;
    let exact = |s: &Range<usize>| s == span;
    let inside = |s: &Range<usize>| s.start <= span.start && span.start < s.end;
    let found = find_in_table(root.get_ref(), "", &exact);
    // An empty span that matches nothing is the document itself (a key missing at the
    // top level); do not attribute it to whatever starts there.
    if found.is_some() || span.is_empty() {
        found
    } else {
        find_in_table(root.get_ref(), "", &inside)
    }
}

pub(crate) fn find_in_table(
    table: &toml::de::DeTable<'_>,
    prefix: &str,
    hit: &dyn Fn(&Range<usize>) -> bool,
) -> Option<String> {
    for (key, value) in table.iter() {
        let path = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        if let Some(deeper) = find_in_value(value, &path, hit) {
            return Some(deeper);
        }
        if hit(&key.span()) || hit(&value.span()) {
            return Some(path);
        }
    }
    None
}

pub(crate) fn find_in_value(
    value: &Spanned<toml::de::DeValue<'_>>,
    path: &str,
    hit: &dyn Fn(&Range<usize>) -> bool,
) -> Option<String> {
    match value.get_ref() {
        toml::de::DeValue::Table(table) => find_in_table(table, path, hit),
        toml::de::DeValue::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
            let path = format!("{path}[{i}]");
            find_in_value(item, &path, hit).or_else(|| hit(&item.span()).then_some(path))
        }),
        _ => None,
    }
}

/// What a number must be, beyond finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    Any,
    Positive,
    NonNegative,
    /// In [0, 1].
    Probability,
    /// Nakagami m >= 0.5.
    NakagamiM,
    /// A latency in [0, `MAX_LATENCY_MS`].
    Latency,
}

/// The largest latency (ms) a fault plan may give: a message held longer is lost, not
/// late, and every receiver sizes its hold buffers by the largest latency (at 1e12
/// ms, 604 GB each).
pub const MAX_LATENCY_MS: f64 = 10_000.0;

impl Bound {
    /// What is wrong with `v` (its unit from its key, with a leading space), if
    /// anything.
    pub fn problem(self, v: f64, unit: &str) -> Option<String> {
        if !v.is_finite() {
            return Some(format!("must be a finite number, got {v}"));
        }
        match self {
            Bound::Positive if v <= 0.0 => Some(format!("must be greater than 0, got {v}{unit}")),
            Bound::NonNegative | Bound::Latency if v < 0.0 => {
                Some(format!("must not be negative, got {v}{unit}"))
            }
            Bound::Probability if !(0.0..=1.0).contains(&v) => {
                Some(format!("must be a probability between 0 and 1, got {v}"))
            }
            Bound::NakagamiM if v < 0.5 => Some(format!(
                "must be at least 0.5 (the Nakagami shape parameter), got {v}"
            )),
            Bound::Latency if v > MAX_LATENCY_MS => Some(format!(
                "must be between 0 and {MAX_LATENCY_MS} ms (a message held longer is \
                 lost, not late), got {v}{unit}"
            )),
            _ => None,
        }
    }
}

/// The unit of a key, from its suffix (`_mps2` is m/s^2), with a leading space; empty
/// for dimensionless keys.
pub fn unit_of(key: &str) -> &'static str {
    // Longest suffixes first: `_n_per_mps2` also ends in `_mps2`, `_per_m` in `_m`.
    const UNITS: [(&str, &str); 11] = [
        ("_n_per_mps2", " N/(m/s)^2"),
        ("_n_per_mps", " N/(m/s)"),
        ("_per_m", " 1/m"),
        ("_mps3", " m/s^3"),
        ("_mps2", " m/s^2"),
        ("_mps", " m/s"),
        ("_kg", " kg"),
        ("_ms", " ms"),
        ("_n", " N"),
        ("_m", " m"),
        ("_s", " s"),
    ];
    UNITS
        .iter()
        .find(|(suffix, _)| key.ends_with(suffix))
        .map_or("", |(_, unit)| unit)
}

/// Collects every semantic error of one file with its position; the one earliest in
/// the file wins. Checks that depend on other values only run when those values are
/// valid, so a reported error is never a consequence of another.
pub(crate) struct Checker<'a> {
    pub(crate) text: &'a str,
    pub(crate) file: &'a str,
    pub(crate) errors: Vec<InputError>,
    /// Where keys of interest are (`car[2].id`): for errors found later, against
    /// another file (a fault plan's car that is not in the fleet).
    pub(crate) places: Vec<(String, usize, usize)>,
}

impl<'a> Checker<'a> {
    pub(crate) fn new(text: &'a str, file: &'a str) -> Self {
        Self {
            text,
            file,
            errors: Vec::new(),
            places: Vec::new(),
        }
    }

    pub(crate) fn fail(&mut self, span: Option<Range<usize>>, key: &str, message: String) {
        let error = InputError::at(self.text, self.file, span, Some(key.to_string()), message);
        self.errors.push(error);
    }

    /// The error earliest in the file; errors without a place ("no cars") come last.
    pub(crate) fn first_error(&mut self) -> Option<InputError> {
        let place = |e: &InputError| (e.line.unwrap_or(usize::MAX), e.column.unwrap_or(0));
        self.errors.sort_by_key(place);
        (!self.errors.is_empty()).then(|| self.errors.remove(0))
    }

    pub(crate) fn place(&mut self, key: String, span: Range<usize>) {
        let (line, column) = line_column(self.text, span.start);
        self.places.push((key, line, column));
    }

    /// Checks that `value` is finite and within `bound`; returns whether it is.
    pub(crate) fn check(&mut self, key: &str, value: &Spanned<f64>, bound: Bound) -> bool {
        match bound.problem(*value.get_ref(), unit_of(key)) {
            Some(message) => {
                self.fail(Some(value.span()), key, message);
                false
            }
            None => true,
        }
    }

    /// Checks that `value` is finite and within `bound`; returns the value.
    pub(crate) fn number(&mut self, key: &str, value: &Spanned<f64>, bound: Bound) -> f64 {
        self.check(key, value, bound);
        *value.get_ref()
    }

    pub(crate) fn opt_number(
        &mut self,
        key: &str,
        value: &Option<Spanned<f64>>,
        bound: Bound,
    ) -> Option<f64> {
        value.as_ref().map(|v| self.number(key, v, bound))
    }
}
