//! `Timestamp` and `TimeDelta`: exact conversions, decimal parsing, checked arithmetic.

use proptest::prelude::*;
use slam_core::{TimeDelta, TimeError, Timestamp};

#[test]
fn decimal_seconds_parse_exactly() {
    let cases = [
        ("1234567890.123456789", 1_234_567_890_123_456_789),
        ("0.5", 500_000_000),
        ("12", 12_000_000_000),
        ("-0.5", -500_000_000),
        ("+3.25", 3_250_000_000),
        (".25", 250_000_000),
        ("7.", 7_000_000_000),
        ("1.0000000005", 1_000_000_001), // half rounds away from zero
        ("1.00000000049", 1_000_000_000),
        ("-1.0000000005", -1_000_000_001),
        ("1.5e3", 1_500_000_000_000),
        ("  42.000000001 ", 42_000_000_001),
    ];
    for (text, ns) in cases {
        assert_eq!(Timestamp::parse_secs(text).expect(text).as_nanos(), ns, "{text}");
    }
    for bad in ["", "abc", "1.2.3", "1,5", "-", ".", "12a", "1e", "99999999999999999999"] {
        assert!(matches!(Timestamp::parse_secs(bad), Err(TimeError::Parse { .. })), "{bad:?}");
    }
}

#[test]
fn float_seconds_are_checked() {
    assert_eq!(Timestamp::try_from_secs_f64(1.5).unwrap().as_nanos(), 1_500_000_000);
    assert_eq!(Timestamp::try_from_secs_f64(-0.25).unwrap().as_nanos(), -250_000_000);
    assert!(matches!(Timestamp::try_from_secs_f64(f64::NAN), Err(TimeError::NonFinite(_))));
    assert!(matches!(Timestamp::try_from_secs_f64(f64::INFINITY), Err(TimeError::NonFinite(_))));
    assert!(matches!(Timestamp::try_from_secs_f64(1e10), Err(TimeError::OutOfRange(_))));
    // The integer part is split off first: a Unix-epoch time keeps its microseconds.
    let t = Timestamp::try_from_secs_f64(1_700_000_000.000_123).unwrap();
    assert!((t.as_nanos() - 1_700_000_000_000_123_000).abs() < 300, "{t}");
}

#[test]
fn arithmetic_is_checked() {
    let t = Timestamp::from_nanos(10);
    let d = TimeDelta::from_nanos(5);
    assert_eq!(t.checked_add(d), Some(Timestamp::from_nanos(15)));
    assert_eq!(t.checked_sub(d), Some(Timestamp::from_nanos(5)));
    assert_eq!(Timestamp::MAX.checked_add(d), None);
    assert_eq!(Timestamp::MIN.checked_sub(d), None);
    assert_eq!(Timestamp::MAX.checked_since(Timestamp::MIN), None);
    assert_eq!(Timestamp::from_nanos(3).checked_since(t), Some(TimeDelta::from_nanos(-7)));
    // seconds_since never overflows, even across the whole range.
    let span = Timestamp::MAX.seconds_since(Timestamp::MIN);
    assert!((span - 1.8446744073709552e10).abs() < 1.0);
    assert_eq!(TimeDelta::checked_from_millis(i64::MAX), None);
    assert_eq!(TimeDelta::from_nanos(i64::MIN).checked_neg(), None);
    assert_eq!(TimeDelta::from_nanos(-4).checked_abs(), Some(TimeDelta::from_nanos(4)));
}

#[test]
fn display_has_nine_decimals() {
    assert_eq!(Timestamp::from_nanos(1_234_000_000_500).to_string(), "1234.000000500");
    assert_eq!(Timestamp::from_nanos(-1).to_string(), "-0.000000001");
    assert_eq!(Timestamp::MIN.to_string(), "-9223372036.854775808");
    assert_eq!(TimeDelta::from_nanos(50_000_000).to_string(), "0.050000000 s");
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]
    /// Display then parse is the identity on every representable time.
    #[test]
    fn display_parse_round_trip(ns in (i64::MIN + 1)..=i64::MAX) {
        let t = Timestamp::from_nanos(ns);
        prop_assert_eq!(Timestamp::parse_secs(&t.to_string()).unwrap(), t);
    }

    /// Seconds of moderate size convert to the nearest nanosecond.
    #[test]
    fn float_conversion_rounds_to_nearest(ns in -100_000_000_000_000i64..100_000_000_000_000) {
        let t = Timestamp::from_nanos(ns);
        let back = Timestamp::try_from_secs_f64(t.as_secs_f64()).unwrap();
        prop_assert!((back.as_nanos() - ns).abs() <= 1, "{} -> {}", ns, back.as_nanos());
    }

    /// `seconds_since` is exact for spans below 2⁵³ ns.
    #[test]
    fn seconds_since_is_exact(a in -1_000_000_000_000_000i64..1_000_000_000_000_000, d in 0i64..(1 << 52)) {
        let t0 = Timestamp::from_nanos(a);
        let t1 = Timestamp::from_nanos(a + d);
        prop_assert_eq!(t1.seconds_since(t0), d as f64 * 1e-9);
    }
}
