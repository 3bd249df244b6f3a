//! Shared pieces of the whitespace-separated text formats: data lines, fields, numbers.

use slam_core::Timestamp;

use crate::error::{DatasetError, malformed};

/// The data lines of `text` with their 1-based numbers: blank lines and lines whose first
/// non-blank character is `#` are skipped, and a UTF-8 byte-order mark is ignored.
pub(crate) fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines().enumerate().filter_map(|(index, raw)| {
        let line = raw.trim();
        (!line.is_empty() && !line.starts_with('#')).then_some((index + 1, line))
    })
}

/// Splits a data line into exactly `N` whitespace-separated fields.
pub(crate) fn fields<'a, const N: usize>(
    file: &str,
    line_no: usize,
    line: &'a str,
    format: &str,
) -> Result<[&'a str; N], DatasetError> {
    let mut out = [""; N];
    let mut count = 0;
    for field in line.split_whitespace() {
        if count < N {
            out[count] = field;
        }
        count += 1;
    }
    if count != N {
        return Err(malformed(
            file,
            line_no,
            format!("expected {N} whitespace-separated fields ({format}), found {count}"),
            line,
        ));
    }
    Ok(out)
}

/// Parses field `index` (0-based) named `name` as a finite `f64`.
pub(crate) fn number(
    file: &str,
    line_no: usize,
    line: &str,
    index: usize,
    name: &'static str,
    text: &str,
) -> Result<f64, DatasetError> {
    let value: f64 = text.parse().map_err(|_| {
        malformed(
            file,
            line_no,
            format!("field {} ({name}) = `{text}` is not a number", index + 1),
            line,
        )
    })?;
    if !value.is_finite() {
        return Err(DatasetError::NonFinite {
            file: file.to_owned(),
            line: line_no,
            field: index + 1,
            name,
            value,
        });
    }
    Ok(value)
}

/// Parses field `index` (0-based) as decimal seconds, keeping every digit
/// ([`Timestamp::parse_secs`]).
pub(crate) fn seconds(
    file: &str,
    line_no: usize,
    line: &str,
    index: usize,
    text: &str,
) -> Result<Timestamp, DatasetError> {
    Timestamp::parse_secs(text).map_err(|e| {
        malformed(file, line_no, format!("field {} (timestamp): {e}", index + 1), line)
    })
}

/// Checks that `t` increases over `prev`.
pub(crate) fn increasing(
    file: &str,
    line_no: usize,
    prev: Option<Timestamp>,
    t: Timestamp,
) -> Result<(), DatasetError> {
    match prev {
        Some(prev) if t <= prev => Err(DatasetError::NonMonotonicTime {
            file: file.to_owned(),
            line: line_no,
            prev,
            got: t,
        }),
        _ => Ok(()),
    }
}

/// Reads a whole file as UTF-8 text.
pub(crate) fn read_to_string(path: &std::path::Path) -> Result<String, DatasetError> {
    std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, &e))
}
