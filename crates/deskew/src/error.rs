//! The error types of `deskew`, one per domain. Every variant carries the offending value (and
//! the index of the offending point or the line of the offending row) and says what to do.

use slam_core::{TimeDelta, Timestamp};

/// ` (point 17)` or nothing, for messages.
fn point_suffix(point_idx: &Option<usize>) -> String {
    point_idx.map_or_else(String::new, |i| format!(" (point {i})"))
}

/// Why a sweep could not be deskewed. `E` is the motion model's own error type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeskewError<E> {
    /// No points.
    #[error("the sweep has no points; there is nothing to deskew")]
    EmptySweep,
    /// The sweep carries no per-point times.
    #[error(
        "the sweep of {n_points} points has no per-point timestamps; deskew needs them: \
         synthesise them from the beam index or the azimuth (TimeSynthesis) or skip deskew"
    )]
    MissingTimestamps {
        /// Number of points.
        n_points: usize,
    },
    /// The time column does not have one entry per point.
    #[error("{n_points} points but {n_times} times; give exactly one time per point")]
    LengthMismatch {
        /// Number of points.
        n_points: usize,
        /// Number of times.
        n_times: usize,
    },
    /// The output buffer does not have one slot per point.
    #[error("{n_points} points but an output buffer of {n_out}; give one slot per point")]
    OutputLength {
        /// Number of points.
        n_points: usize,
        /// Length of the output buffer.
        n_out: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point {point_idx} has a non-finite coordinate ({value}); drop it before deskewing")]
    NonFiniteCoordinate {
        /// Index of the point.
        point_idx: usize,
        /// The offending coordinate.
        value: f64,
    },
    /// A time offset is NaN or infinite.
    #[error(
        "point {point_idx} has a non-finite time offset ({value_s} s); drop it before deskewing"
    )]
    NonFiniteTime {
        /// Index of the point.
        point_idx: usize,
        /// The offending offset (s).
        value_s: f64,
    },
    /// A time offset does not fit i64 nanoseconds when added to its base.
    #[error(
        "point {point_idx}'s time offset {offset_s} s from {base} is outside the range of i64 \
         nanoseconds; check the offsets' unit"
    )]
    TimeOutOfRange {
        /// Index of the point.
        point_idx: usize,
        /// The base time.
        base: Timestamp,
        /// The offending offset (s).
        offset_s: f64,
    },
    /// A point's time lies outside the sweep span given in the configuration.
    #[error(
        "point {point_idx}'s time {t} is outside the given sweep span [{start}, {end}]; widen the \
         span or let it be taken from the points (Span::FromPoints)"
    )]
    OutsideSpan {
        /// Index of the point.
        point_idx: usize,
        /// Its time.
        t: Timestamp,
        /// Span start.
        start: Timestamp,
        /// Span end.
        end: Timestamp,
    },
    /// A given sweep span whose end precedes its start.
    #[error("the sweep span [{start}, {end}] ends before it starts")]
    BadSpan {
        /// Span start.
        start: Timestamp,
        /// Span end.
        end: Timestamp,
    },
    /// A non-positive table segment.
    #[error("the pose-table segment must be positive, got {segment}")]
    BadSegment {
        /// The configured segment.
        segment: TimeDelta,
    },
    /// The pose table would be too long.
    #[error(
        "the sweep span {span} over segments of {segment} needs {n_segments} table segments \
         (more than {max}); use longer segments or check the time unit"
    )]
    TooManySegments {
        /// The span.
        span: TimeDelta,
        /// The configured segment.
        segment: TimeDelta,
        /// Segments needed.
        n_segments: u128,
        /// The limit.
        max: usize,
    },
    /// A time the deskew needs lies outside the motion model's interval.
    #[error(
        "{what}{} {t} is outside the motion model's interval [{start}, {end}]; give the model \
         data covering the whole sweep and the reference time (it never extrapolates)",
        point_suffix(.point_idx)
    )]
    OutsideModelInterval {
        /// Which time: `the reference time`, `the sweep start` or `the sweep end`.
        what: &'static str,
        /// The point whose time it is, if it is a point's.
        point_idx: Option<usize>,
        /// The time.
        t: Timestamp,
        /// Model interval start.
        start: Timestamp,
        /// Model interval end.
        end: Timestamp,
    },
    /// The motion model failed.
    #[error("the motion model has no pose at {t}: {source}")]
    Model {
        /// The time asked for.
        t: Timestamp,
        /// The model's error.
        #[source]
        source: E,
    },
    /// The motion model returned a pose with a NaN or infinite entry.
    #[error("the motion model returned a non-finite pose at {t}; check its inputs")]
    NonFinitePose {
        /// The time asked for.
        t: Timestamp,
    },
}

/// Errors of the constant-velocity motion model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConstantVelocityError {
    /// A NaN or infinite input.
    #[error("{what} has a non-finite component; give finite values")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// A relative motion over an empty or negative duration.
    #[error(
        "the relative motion is over [{start}, {end}], which is not a positive duration; give \
         the times of the two poses it was measured between"
    )]
    NonPositiveDuration {
        /// Start.
        start: Timestamp,
        /// End.
        end: Timestamp,
    },
    /// An interval whose end precedes its start.
    #[error("the interval [{start}, {end}] ends before it starts")]
    BadInterval {
        /// Start.
        start: Timestamp,
        /// End.
        end: Timestamp,
    },
    /// A time outside the model's interval.
    #[error("time {t} is outside the model's interval [{start}, {end}]")]
    OutsideInterval {
        /// The time asked for.
        t: Timestamp,
        /// Start.
        start: Timestamp,
        /// End.
        end: Timestamp,
    },
}

/// Errors of time synthesis from the beam index or the azimuth.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthesisError {
    /// Too few points for the rule.
    #[error("{n_points} point(s); the rule needs at least {needed}")]
    TooFewPoints {
        /// Number of points.
        n_points: usize,
        /// Needed.
        needed: usize,
    },
    /// A non-positive period or firing interval.
    #[error("the {what} must be positive, got {value}")]
    NonPositive {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: TimeDelta,
    },
    /// Zero beams per firing.
    #[error("beams_per_firing must be at least 1")]
    ZeroBeams,
    /// A coordinate is NaN or infinite (the azimuth rule reads them).
    #[error("point {point_idx} has a non-finite coordinate ({value}); drop it first")]
    NonFiniteCoordinate {
        /// Index of the point.
        point_idx: usize,
        /// The offending coordinate.
        value: f64,
    },
    /// A synthesised time beyond the range of i64 nanoseconds.
    #[error("point {point_idx}'s synthesised time overflows i64 nanoseconds")]
    Overflow {
        /// Index of the point.
        point_idx: usize,
    },
}

/// Errors reading a `t,x,y,z` CSV scan. Lines are 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvError {
    /// No header line.
    #[error("no header line; the first line must name the columns, e.g. `t,x,y,z`")]
    NoHeader,
    /// The header has no `t` column: the sweep has no per-point times.
    #[error(
        "line {line}: the header has no `t` column, so the sweep has no per-point timestamps; \
         deskew needs one time per point (seconds)"
    )]
    MissingTimes {
        /// The header's line.
        line: usize,
    },
    /// The header lacks a coordinate column.
    #[error("line {line}: the header has no `{name}` column; it must name t, x, y and z")]
    MissingColumn {
        /// The header's line.
        line: usize,
        /// The missing column.
        name: &'static str,
    },
    /// A column named twice.
    #[error("line {line}: the header names column `{name}` twice")]
    DuplicateColumn {
        /// The header's line.
        line: usize,
        /// The column.
        name: String,
    },
    /// A row with the wrong number of fields.
    #[error(
        "line {line}: expected {expected} comma-separated fields as in the header, found {found}"
    )]
    FieldCount {
        /// The row's line.
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A coordinate that is not a number.
    #[error("line {line}: column {column} = `{text}` is not a number")]
    BadNumber {
        /// The row's line.
        line: usize,
        /// The column.
        column: &'static str,
        /// The field.
        text: String,
    },
    /// A coordinate that is NaN or infinite.
    #[error("line {line}: column {column} = `{text}` is not finite")]
    NonFinite {
        /// The row's line.
        line: usize,
        /// The column.
        column: &'static str,
        /// The field.
        text: String,
    },
    /// A time that is not a decimal number of seconds.
    #[error("line {line}: column t = `{text}` is not a time in seconds ({reason})")]
    BadTime {
        /// The row's line.
        line: usize,
        /// The field.
        text: String,
        /// Why.
        reason: String,
    },
    /// A header but no data rows.
    #[error("no data rows after the header; the sweep has no points")]
    NoPoints,
}
