//! Time: [`Timestamp`] is i64 nanoseconds on some clock, [`TimeDelta`] a signed difference.
//! `f64` seconds appear only inside the maths (`dt_s`), obtained with [`Timestamp::seconds_since`].

use core::fmt;

use crate::error::TimeError;

const NANOS_PER_SEC: i64 = 1_000_000_000;

/// A point in time as integer nanoseconds (since an epoch the data source defines, usually the
/// Unix epoch). Totally ordered, exact, and ±292 years of range.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(transparent))]
pub struct Timestamp(i64);

/// A signed time difference in integer nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(transparent))]
pub struct TimeDelta(i64);

/// Rounds seconds to the nearest nanosecond, splitting off the integer part first so that the
/// fraction is converted without the rounding of `s · 1e9` at large epochs.
fn secs_to_nanos(s: f64) -> Result<i64, TimeError> {
    if !s.is_finite() {
        return Err(TimeError::NonFinite(s));
    }
    // i64::MAX ns ≈ 9.223e9 s; stay strictly inside.
    if s.abs() >= 9.2e9 {
        return Err(TimeError::OutOfRange(s));
    }
    let whole = s.trunc();
    let frac_ns = ((s - whole) * 1e9).round();
    Ok(whole as i64 * NANOS_PER_SEC + frac_ns as i64)
}

impl Timestamp {
    /// The earliest representable time.
    pub const MIN: Timestamp = Timestamp(i64::MIN);
    /// The latest representable time.
    pub const MAX: Timestamp = Timestamp(i64::MAX);

    /// From integer nanoseconds.
    pub const fn from_nanos(ns: i64) -> Self {
        Self(ns)
    }
    /// Integer nanoseconds.
    pub const fn as_nanos(self) -> i64 {
        self.0
    }
    /// From seconds, rounded to the nearest nanosecond. Errors on NaN, ±∞ and values outside
    /// the i64 range. An `f64` holds a Unix-epoch time only to about 0.1 µs; parse decimal text
    /// with [`Timestamp::parse_secs`] to keep every digit.
    pub fn try_from_secs_f64(s: f64) -> Result<Self, TimeError> {
        secs_to_nanos(s).map(Self)
    }
    /// Seconds as `f64` (exact to the nanosecond only within about ±104 days of the epoch).
    pub fn as_secs_f64(self) -> f64 {
        let whole = self.0.div_euclid(NANOS_PER_SEC);
        let frac = self.0.rem_euclid(NANOS_PER_SEC);
        whole as f64 + frac as f64 * 1e-9
    }
    /// Parses decimal seconds (`"1234567890.123456789"`, `"-0.5"`, `"12"`, `"1.5e3"`) exactly:
    /// plain decimal text is converted digit by digit, rounding half away from zero below the
    /// nanosecond; exponent notation goes through `f64`.
    pub fn parse_secs(text: &str) -> Result<Self, TimeError> {
        let err = |reason| TimeError::Parse { text: text.to_owned(), reason };
        let t = text.trim();
        if t.contains(['e', 'E']) {
            let v: f64 = t.parse().map_err(|_| err("not a number"))?;
            return Self::try_from_secs_f64(v);
        }
        let (neg, body) = match t.as_bytes().first() {
            Some(b'-') => (true, &t[1..]),
            Some(b'+') => (false, &t[1..]),
            Some(_) => (false, t),
            None => return Err(err("empty")),
        };
        let (int_part, frac_part) = body.split_once('.').unwrap_or((body, ""));
        if int_part.is_empty() && frac_part.is_empty() {
            return Err(err("no digits"));
        }
        if !int_part.bytes().chain(frac_part.bytes()).all(|b| b.is_ascii_digit()) {
            return Err(err("unexpected character"));
        }
        let secs: i64 = if int_part.is_empty() {
            0
        } else {
            int_part.parse().map_err(|_| err("integer part out of range"))?
        };
        let mut ns: i64 = 0;
        let digits = frac_part.as_bytes();
        for k in 0..9 {
            ns = ns * 10 + digits.get(k).map_or(0, |d| i64::from(d - b'0'));
        }
        if digits.get(9).is_some_and(|d| *d >= b'5') {
            ns += 1;
        }
        let total = secs
            .checked_mul(NANOS_PER_SEC)
            .and_then(|s| s.checked_add(ns))
            .ok_or_else(|| err("out of range of i64 nanoseconds"))?;
        Ok(Self(if neg { -total } else { total }))
    }

    /// `self + d`, or `None` on overflow.
    pub fn checked_add(self, d: TimeDelta) -> Option<Self> {
        self.0.checked_add(d.0).map(Self)
    }
    /// `self − d`, or `None` on overflow.
    pub fn checked_sub(self, d: TimeDelta) -> Option<Self> {
        self.0.checked_sub(d.0).map(Self)
    }
    /// `self − earlier` as a [`TimeDelta`], or `None` on overflow.
    pub fn checked_since(self, earlier: Timestamp) -> Option<TimeDelta> {
        self.0.checked_sub(earlier.0).map(TimeDelta)
    }
    /// `self − earlier` in seconds (computed in i128, so it never overflows; exact for spans
    /// up to 2⁵³ ns ≈ 104 days). This is how `dt_s` enters the maths.
    pub fn seconds_since(self, earlier: Timestamp) -> f64 {
        (i128::from(self.0) - i128::from(earlier.0)) as f64 * 1e-9
    }
}

impl TimeDelta {
    /// Zero.
    pub const ZERO: TimeDelta = TimeDelta(0);
    /// From integer nanoseconds.
    pub const fn from_nanos(ns: i64) -> Self {
        Self(ns)
    }
    /// From integer milliseconds, or `None` on overflow.
    pub fn checked_from_millis(ms: i64) -> Option<Self> {
        ms.checked_mul(1_000_000).map(Self)
    }
    /// Integer nanoseconds.
    pub const fn as_nanos(self) -> i64 {
        self.0
    }
    /// From seconds, rounded to the nearest nanosecond (errors as
    /// [`Timestamp::try_from_secs_f64`]).
    pub fn try_from_secs_f64(s: f64) -> Result<Self, TimeError> {
        secs_to_nanos(s).map(Self)
    }
    /// Seconds as `f64`.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
    /// `self + other`, or `None` on overflow.
    pub fn checked_add(self, other: TimeDelta) -> Option<Self> {
        self.0.checked_add(other.0).map(Self)
    }
    /// `self · k`, or `None` on overflow.
    pub fn checked_mul(self, k: i64) -> Option<Self> {
        self.0.checked_mul(k).map(Self)
    }
    /// `−self`, or `None` for `i64::MIN` ns.
    pub fn checked_neg(self) -> Option<Self> {
        self.0.checked_neg().map(Self)
    }
    /// Absolute value, or `None` for `i64::MIN` ns.
    pub fn checked_abs(self) -> Option<Self> {
        self.0.checked_abs().map(Self)
    }
}

/// Seconds with nine decimals (`1234.000000500`).
impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let abs = self.0.unsigned_abs();
        write!(f, "{sign}{}.{:09}", abs / 1_000_000_000, abs % 1_000_000_000)
    }
}

/// Seconds with nine decimals and a unit (`0.050000000 s`).
impl fmt::Display for TimeDelta {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} s", Timestamp(self.0))
    }
}
