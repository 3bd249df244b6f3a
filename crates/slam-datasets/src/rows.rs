//! Streaming rows of the numeric column files (Victoria Park, MR.CLAM, IMU CSV): a time in the
//! first column, read exactly, then `M` finite numbers; times checked not to decrease (or,
//! where the format says so, to increase); errors naming the file and line.

use std::io::BufRead;

use slam_core::Timestamp;

use crate::error::{DatasetError, malformed};
use crate::source::Lines;
use crate::text::{number, seconds};

/// How the columns are separated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Separator {
    /// Any run of whitespace.
    Whitespace,
    /// A comma (fields trimmed).
    Comma,
}

/// How successive times must compare.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Order {
    /// `t[k] ≥ t[k−1]` (several rows may share a time: one sensor frame).
    NonDecreasing,
    /// `t[k] > t[k−1]`.
    Increasing,
}

/// One row: its 1-based line, its time, its other columns.
pub(crate) type Row<const M: usize> = (usize, Timestamp, [f64; M]);

/// The rows of a file of `1 + M` columns named `names` (the first the time).
pub(crate) struct TimedRows<R, const M: usize> {
    lines: Lines<R>,
    names: [&'static str; M],
    format: &'static str,
    separator: Separator,
    order: Order,
    header: Option<&'static [&'static str]>,
    prev: Option<Timestamp>,
    seen_data: bool,
}

impl<R: BufRead, const M: usize> TimedRows<R, M> {
    pub(crate) fn new(
        lines: Lines<R>,
        names: [&'static str; M],
        format: &'static str,
        separator: Separator,
        order: Order,
    ) -> Self {
        Self { lines, names, format, separator, order, header: None, prev: None, seen_data: false }
    }

    /// Whitespace-separated rows with non-decreasing times read from `reader` (`file` names it
    /// in errors): the layout of the Victoria Park and MR.CLAM files.
    pub(crate) fn whitespace(
        reader: R,
        file: String,
        names: [&'static str; M],
        format: &'static str,
    ) -> Self {
        Self::new(
            Lines::new(reader, file),
            names,
            format,
            Separator::Whitespace,
            Order::NonDecreasing,
        )
    }

    /// Accepts (and skips) a first data line equal, ignoring case, to `header`.
    pub(crate) fn with_header(mut self, header: &'static [&'static str]) -> Self {
        self.header = Some(header);
        self
    }
}

impl<R: BufRead, const M: usize> Iterator for TimedRows<R, M> {
    type Item = Result<Row<M>, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let (line_no, raw, file) = match self.lines.next_line()? {
                Ok(x) => x,
                Err(e) => return Some(Err(e)),
            };
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let collected: Vec<&str> = match self.separator {
                Separator::Whitespace => line.split_whitespace().collect(),
                Separator::Comma => line.split(',').map(str::trim).collect(),
            };
            let count = collected.len();
            if !self.seen_data {
                self.seen_data = true;
                if let Some(header) = self.header
                    && collected.len() == header.len()
                    && collected.iter().zip(header).all(|(a, b)| a.eq_ignore_ascii_case(b))
                {
                    continue;
                }
            }
            if collected.len() != M + 1 {
                return Some(Err(malformed(
                    file,
                    line_no,
                    format!(
                        "expected {} {} fields ({}), found {}",
                        M + 1,
                        match self.separator {
                            Separator::Whitespace => "whitespace-separated",
                            Separator::Comma => "comma-separated",
                        },
                        self.format,
                        count
                    ),
                    line,
                )));
            }
            let t = match seconds(file, line_no, line, 0, collected[0]) {
                Ok(t) => t,
                Err(e) => return Some(Err(e)),
            };
            let mut v = [0.0; M];
            for k in 0..M {
                match number(file, line_no, line, k + 1, self.names[k], collected[k + 1]) {
                    Ok(x) => v[k] = x,
                    Err(e) => return Some(Err(e)),
                }
            }
            if let Some(prev) = self.prev {
                let bad = match self.order {
                    Order::NonDecreasing => t < prev,
                    Order::Increasing => t <= prev,
                };
                if bad {
                    return Some(Err(DatasetError::NonMonotonicTime {
                        file: file.to_owned(),
                        line: line_no,
                        prev,
                        got: t,
                    }));
                }
            }
            self.prev = Some(t);
            return Some(Ok((line_no, t, v)));
        }
    }
}
