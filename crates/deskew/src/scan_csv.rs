//! The `t,x,y,z` CSV of `slam deskew` (architecture.md §7): parsing text and writing the
//! deskewed rows back with the same columns in the same order.
//!
//! * The first line that is neither blank nor a `#` comment is the header. It names the
//!   columns (case-insensitive, surrounding spaces ignored) and must contain `t`, `x`, `y` and
//!   `z`, in any order; other columns (intensity, ring, ...) are carried through unchanged.
//!   Without a `t` column the sweep has no per-point times: [`CsvError::MissingTimes`].
//! * Every other non-blank, non-comment line is a row with as many comma-separated fields as
//!   the header. `t` is decimal seconds, read exactly to the nanosecond
//!   ([`Timestamp::parse_secs`]); `x, y, z` are finite numbers (metres).
//! * Writing keeps each row's text and replaces only its `x, y, z` fields, formatted as the
//!   shortest decimal that reads back to the same `f64`; blank and comment lines are dropped.
//!
//! Every error names the 1-based line and the offending text; nothing panics on any input.

use core::fmt::Write as _;

use slam_core::Timestamp;

use crate::error::CsvError;

/// A parsed scan; it borrows the text so that the rows can be written back.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvScan<'a> {
    header: &'a str,
    /// Field indices of `t, x, y, z`.
    columns: [usize; 4],
    n_fields: usize,
    rows: Vec<&'a str>,
    /// 1-based line of every row.
    pub lines: Vec<usize>,
    /// Every row's time.
    pub times: Vec<Timestamp>,
    /// Every row's `x, y, z`.
    pub points: Vec<[f64; 3]>,
}

const NAMES: [&str; 4] = ["t", "x", "y", "z"];

/// Parses `text` ([module docs](self)).
pub fn parse(text: &str) -> Result<CsvScan<'_>, CsvError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).filter(|(_, l)| {
        let l = l.trim();
        !l.is_empty() && !l.starts_with('#')
    });
    let (header_line, header) = lines.next().ok_or(CsvError::NoHeader)?;
    let names: Vec<String> = header.split(',').map(|f| f.trim().to_ascii_lowercase()).collect();
    for (i, name) in names.iter().enumerate() {
        if names[..i].contains(name) {
            return Err(CsvError::DuplicateColumn { line: header_line, name: name.clone() });
        }
    }
    let mut columns = [0; 4];
    for (slot, name) in columns.iter_mut().zip(NAMES) {
        *slot = match names.iter().position(|n| n == name) {
            Some(i) => i,
            None if name == "t" => return Err(CsvError::MissingTimes { line: header_line }),
            None => return Err(CsvError::MissingColumn { line: header_line, name }),
        };
    }
    let mut scan = CsvScan {
        header,
        columns,
        n_fields: names.len(),
        rows: Vec::new(),
        lines: Vec::new(),
        times: Vec::new(),
        points: Vec::new(),
    };
    for (line, row) in lines {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != scan.n_fields {
            return Err(CsvError::FieldCount {
                line,
                expected: scan.n_fields,
                found: fields.len(),
            });
        }
        let t_text = fields[columns[0]];
        let t = Timestamp::parse_secs(t_text).map_err(|e| CsvError::BadTime {
            line,
            text: t_text.to_owned(),
            reason: e.to_string(),
        })?;
        let mut xyz = [0.0; 3];
        for (k, value) in xyz.iter_mut().enumerate() {
            let column = NAMES[k + 1];
            let text = fields[columns[k + 1]];
            let v: f64 = text.parse().map_err(|_| CsvError::BadNumber {
                line,
                column,
                text: text.to_owned(),
            })?;
            if !v.is_finite() {
                return Err(CsvError::NonFinite { line, column, text: text.to_owned() });
            }
            *value = v;
        }
        scan.rows.push(row);
        scan.lines.push(line);
        scan.times.push(t);
        scan.points.push(xyz);
    }
    if scan.rows.is_empty() {
        return Err(CsvError::NoPoints);
    }
    Ok(scan)
}

impl CsvScan<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether there are no rows (never, for a parsed scan).
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The scan as CSV text with every row's `x, y, z` replaced by `points` (one per row, in
    /// row order; extra points are ignored, missing ones keep the row's own values).
    pub fn write(&self, points: &[[f64; 3]]) -> String {
        let mut out = String::with_capacity(self.header.len() + 1 + self.rows.len() * 64);
        out.push_str(self.header.trim_end());
        out.push('\n');
        for (i, row) in self.rows.iter().enumerate() {
            let Some(p) = points.get(i) else {
                out.push_str(row.trim_end());
                out.push('\n');
                continue;
            };
            for (k, field) in row.split(',').enumerate() {
                if k > 0 {
                    out.push(',');
                }
                match self.columns[1..].iter().position(|&c| c == k) {
                    Some(axis) => {
                        let _ = write!(out, "{}", p[axis]);
                    }
                    None => out.push_str(field.trim()),
                }
            }
            out.push('\n');
        }
        out
    }
}
