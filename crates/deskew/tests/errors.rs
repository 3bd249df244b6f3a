//! Bad input is a typed error naming the offending point or value; nothing panics, and an
//! in-place buffer is untouched when the call fails.

mod common;

use common::sweep;
use deskew::{
    ConstantVelocity, ConstantVelocityError, DeskewConfig, DeskewError, Deskewer, Interpolation,
    PointTimes, Reference, Sampling, Span,
};
use proptest::prelude::*;
use slam_core::nalgebra::Vector6;
use slam_core::{LieGroup, Se3, TimeDelta, Timestamp};

const START: Timestamp = Timestamp::from_nanos(5_000_000_000);
type Error = DeskewError<ConstantVelocityError>;

fn deskewer(config: DeskewConfig) -> Deskewer<ConstantVelocity> {
    let twist = Vector6::new(0.1, 0.0, 0.4, 5.0, 0.0, 0.0);
    Deskewer::new(
        ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic).unwrap(),
        config,
    )
}

fn table_and_exact() -> [DeskewConfig; 2] {
    [DeskewConfig::default(), DeskewConfig { sampling: Sampling::PerPoint, ..Default::default() }]
}

#[test]
fn shape_errors() {
    for config in table_and_exact() {
        let d = deskewer(config);
        let mut none: Vec<[f64; 3]> = vec![];
        assert_eq!(d.deskew_in_place(&mut none, PointTimes::Absolute(&[])), Err(Error::EmptySweep));
        let mut pts = vec![[1.0, 2.0, 3.0]; 3];
        assert_eq!(
            d.deskew_in_place(&mut pts, PointTimes::Missing),
            Err(Error::MissingTimestamps { n_points: 3 })
        );
        let msg = d.deskew_in_place(&mut pts, PointTimes::Missing).unwrap_err().to_string();
        assert!(msg.contains("no per-point timestamps") && msg.contains("TimeSynthesis"), "{msg}");
        assert_eq!(
            d.deskew_in_place(&mut pts, PointTimes::Absolute(&[START; 2])),
            Err(Error::LengthMismatch { n_points: 3, n_times: 2 })
        );
        let mut out = vec![[0.0; 3]; 4];
        assert_eq!(
            d.deskew_into(&pts, PointTimes::Absolute(&[START; 3]), &mut out),
            Err(Error::OutputLength { n_points: 3, n_out: 4 })
        );
    }
}

#[test]
fn non_finite_coordinates_and_times_name_the_point() {
    let (mut points, times) = sweep(20_000, 50.0, START, 100_000_000, 1);
    points[12_345][1] = f64::NAN;
    let original = points.clone();
    for config in table_and_exact() {
        let d = deskewer(config);
        let got = d.deskew_in_place(&mut points, PointTimes::Absolute(&times));
        assert!(
            matches!(got, Err(Error::NonFiniteCoordinate { point_idx: 12_345, .. })),
            "{got:?}"
        );
        assert_eq!(format!("{:?}", points), format!("{:?}", original), "the buffer was changed");
        let mut out = vec![[0.0; 3]; points.len()];
        for got in [
            d.deskew_into(&points, PointTimes::Absolute(&times), &mut out),
            d.par_deskew_into(&points, PointTimes::Absolute(&times), &mut out),
        ] {
            assert!(
                matches!(got, Err(Error::NonFiniteCoordinate { point_idx: 12_345, .. })),
                "{got:?}"
            );
        }
    }
    // Infinite, in f32 storage.
    let mut pts32 = vec![[1.0f32, 2.0, 3.0]; 10];
    pts32[7][2] = f32::INFINITY;
    let offs = [0.0f32; 10];
    let got = deskewer(DeskewConfig::default())
        .deskew_in_place(&mut pts32, PointTimes::OffsetsF32 { base: START, offsets_s: &offs });
    assert_eq!(got, Err(Error::NonFiniteCoordinate { point_idx: 7, value: f64::INFINITY }));
    // Times.
    let mut pts = vec![[1.0, 2.0, 3.0]; 10];
    let mut offs = [0.01f32; 10];
    offs[4] = f32::NAN;
    let got = deskewer(DeskewConfig::default())
        .deskew_in_place(&mut pts, PointTimes::OffsetsF32 { base: START, offsets_s: &offs });
    assert!(matches!(got, Err(Error::NonFiniteTime { point_idx: 4, .. })), "{got:?}");
    let offs64 = [0.0, 1e12, 0.0];
    let got = deskewer(DeskewConfig::default())
        .deskew_in_place(&mut pts[..3], PointTimes::OffsetsF64 { base: START, offsets_s: &offs64 });
    assert!(matches!(got, Err(Error::TimeOutOfRange { point_idx: 1, .. })), "{got:?}");
}

#[test]
fn span_and_model_interval_errors() {
    let times = [
        START,
        Timestamp::from_nanos(START.as_nanos() + 50_000_000),
        Timestamp::from_nanos(START.as_nanos() + 90_000_000),
    ];
    let mut pts = vec![[1.0, 2.0, 3.0]; 3];
    let end = Timestamp::from_nanos(START.as_nanos() + 60_000_000);
    let d =
        deskewer(DeskewConfig { span: Span::Given { start: START, end }, ..Default::default() });
    assert_eq!(
        d.deskew_in_place(&mut pts, PointTimes::Absolute(&times)),
        Err(Error::OutsideSpan { point_idx: 2, t: times[2], start: START, end })
    );
    let d = deskewer(DeskewConfig {
        span: Span::Given { start: end, end: START },
        ..Default::default()
    });
    assert_eq!(
        d.deskew_in_place(&mut pts, PointTimes::Absolute(&times)),
        Err(Error::BadSpan { start: end, end: START })
    );

    // A model valid over [START, end]: the last point lies beyond it.
    let twist = Vector6::new(0.0, 0.0, 0.4, 5.0, 0.0, 0.0);
    let model = ConstantVelocity::from_body_twist(&twist, START, Interpolation::Geodesic)
        .unwrap()
        .with_interval(START, end)
        .unwrap();
    for sampling in [Sampling::default(), Sampling::PerPoint] {
        let d = Deskewer::new(model, DeskewConfig { sampling, ..Default::default() });
        let got = d.deskew_in_place(&mut pts, PointTimes::Absolute(&times));
        assert!(
            matches!(got, Err(Error::OutsideModelInterval { what: "the reference time", .. })),
            "{got:?}"
        );
        let d = Deskewer::new(
            model,
            DeskewConfig { reference: Reference::Start, sampling, ..Default::default() },
        );
        let got = d.deskew_in_place(&mut pts, PointTimes::Absolute(&times));
        assert!(
            matches!(
                got,
                Err(Error::OutsideModelInterval { what: "the sweep end", point_idx: Some(2), .. })
            ),
            "{got:?}"
        );
        let msg = got.unwrap_err().to_string();
        assert!(msg.contains("point 2") && msg.contains("never extrapolates"), "{msg}");
    }
}

#[test]
fn table_errors() {
    let times = [START, Timestamp::from_nanos(START.as_nanos() + 100_000_000)];
    let mut pts = vec![[1.0, 2.0, 3.0]; 2];
    let d = deskewer(DeskewConfig {
        sampling: Sampling::Table { segment: TimeDelta::ZERO },
        ..Default::default()
    });
    assert_eq!(
        d.deskew_in_place(&mut pts, PointTimes::Absolute(&times)),
        Err(Error::BadSegment { segment: TimeDelta::ZERO })
    );
    let d = deskewer(DeskewConfig {
        sampling: Sampling::Table { segment: TimeDelta::from_nanos(1) },
        ..Default::default()
    });
    assert!(matches!(
        d.deskew_in_place(&mut pts, PointTimes::Absolute(&times)),
        Err(Error::TooManySegments { .. })
    ));
    assert_eq!(pts, vec![[1.0, 2.0, 3.0]; 2]);
}

#[test]
fn constant_velocity_errors() {
    let bad = Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert_eq!(
        ConstantVelocity::from_body_twist(&bad, START, Interpolation::Geodesic),
        Err(ConstantVelocityError::NonFinite { what: "the twist" })
    );
    assert_eq!(
        ConstantVelocity::from_relative_motion(
            &Se3::identity(),
            START,
            START,
            Interpolation::Geodesic
        ),
        Err(ConstantVelocityError::NonPositiveDuration { start: START, end: START })
    );
    let m = ConstantVelocity::from_body_twist(&Vector6::zeros(), START, Interpolation::Geodesic)
        .unwrap();
    let before = Timestamp::from_nanos(START.as_nanos() - 1);
    assert_eq!(
        m.with_interval(START, before),
        Err(ConstantVelocityError::BadInterval { start: START, end: before })
    );
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1e3..1e3f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e300),
        1 => Just(1e300),
    ]
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(256))]

    /// Any input: an Ok or an Err, never a panic; an Err leaves the buffer unchanged.
    #[test]
    fn nothing_panics(
        coords in proptest::collection::vec((any_f64(), any_f64(), any_f64()), 0..40),
        offsets in proptest::collection::vec(any_f64(), 0..40),
        twist in proptest::array::uniform6(any_f64()),
        segment_ns in -10i64..10_000_000,
        reference in prop_oneof![Just(Reference::Start), Just(Reference::Mid), Just(Reference::End), (-1_000_000_000i64..1_000_000_000).prop_map(|d| Reference::At(Timestamp::from_nanos(START.as_nanos() + d)))],
        exact in any::<bool>(),
        planar in any::<bool>(),
    ) {
        let sampling = if exact { Sampling::PerPoint } else { Sampling::Table { segment: TimeDelta::from_nanos(segment_ns) } };
        let config = DeskewConfig { reference, sampling, ..Default::default() };
        let Ok(model) = ConstantVelocity::from_body_twist(&Vector6::from_row_slice(&twist), START, Interpolation::Geodesic) else {
            return Ok(());
        };
        let d = Deskewer::new(model, config);
        let times = PointTimes::OffsetsF64 { base: START, offsets_s: &offsets };
        if planar {
            let mut pts: Vec<[f32; 2]> = coords.iter().map(|c| [c.0 as f32, c.1 as f32]).collect();
            let before = pts.clone();
            if d.deskew_in_place(&mut pts, times).is_err() {
                prop_assert_eq!(format!("{pts:?}"), format!("{before:?}"));
            }
        } else {
            let mut pts: Vec<[f64; 3]> = coords.iter().map(|c| [c.0, c.1, c.2]).collect();
            let before = pts.clone();
            if d.par_deskew_in_place(&mut pts, times).is_err() {
                prop_assert_eq!(format!("{pts:?}"), format!("{before:?}"));
            }
            let mut out = pts.clone();
            let _ = d.reskew_into(&before, times, &mut out);
        }
    }
}
