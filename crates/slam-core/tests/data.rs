//! Sensor data and trajectories: validation errors name the offending element; trajectory
//! lookups and interpolation.

use nalgebra::{Matrix2, Matrix3, Point3, Vector2, Vector3};
use slam_core::sensor::validate_imu_samples;
use slam_core::{
    DataError, Detection, ImuBias, ImuSample, LieGroup, Measurement, Se2, Se3, So3, StampedPose,
    TimedPoint, TimedScan, Timestamp, Trajectory,
};

fn ts(ns: i64) -> Timestamp {
    Timestamp::from_nanos(ns)
}

fn imu(t: i64) -> ImuSample {
    ImuSample { t: ts(t), accel_m_s2: Vector3::new(0.0, 0.0, 9.81), gyro_rad_s: Vector3::zeros() }
}

#[test]
fn imu_samples_are_validated() {
    validate_imu_samples(&[imu(0), imu(5), imu(10)]).unwrap();
    assert_eq!(
        validate_imu_samples(&[imu(0), imu(5), imu(5)]).unwrap_err(),
        DataError::NonMonotonicTime { what: "IMU samples", index: 2, prev: ts(5), got: ts(5) }
    );
    let mut bad = imu(7);
    bad.gyro_rad_s.y = f64::NAN;
    assert_eq!(
        validate_imu_samples(&[imu(0), bad]).unwrap_err(),
        DataError::NonFinite { what: "IMU sample", index: 1 }
    );
    let msg =
        DataError::NonMonotonicTime { what: "IMU samples", index: 2, prev: ts(5), got: ts(5) }
            .to_string();
    assert!(msg.contains("index 2") && msg.contains("0.000000005"), "{msg}");
}

#[test]
fn bias_vector_order_is_acc_then_gyro() {
    let b = ImuBias::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0));
    assert_eq!(b.to_vector().as_slice(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(ImuBias::from_vector(&b.to_vector()), b);
    let (a, g) = b.correct(&imu(0));
    assert_eq!(a, Vector3::new(-1.0, -2.0, 9.81 - 3.0));
    assert_eq!(g, Vector3::new(-4.0, -5.0, -6.0));
}

#[test]
fn scans_are_validated_and_spanned() {
    let p = |t, x| TimedPoint { t: ts(t), p_in_sensor: Point3::new(x, 0.0, 0.0) };
    let scan = TimedScan::new(ts(0), vec![p(30, 1.0), p(10, 2.0), p(20, 3.0)]).unwrap();
    assert_eq!(scan.time_span().unwrap(), (ts(10), ts(30)));
    assert_eq!(scan.len(), 3);
    let empty = TimedScan::new(ts(0), vec![]).unwrap();
    assert!(empty.is_empty());
    assert_eq!(empty.time_span().unwrap_err(), DataError::Empty { what: "scan" });
    assert_eq!(
        TimedScan::new(ts(0), vec![p(0, 1.0), p(1, f64::INFINITY)]).unwrap_err(),
        DataError::NonFinite { what: "scan point", index: 1 }
    );
}

#[test]
fn detections_are_validated() {
    let ok = Measurement::RangeBearing {
        range_m: 5.0,
        bearing_rad: 0.3,
        covariance: Matrix2::identity() * 0.01,
    };
    Detection::new(ts(0), ok, Some(0.4)).unwrap();
    let neg = Measurement::RangeBearing {
        range_m: -1.0,
        bearing_rad: 0.3,
        covariance: Matrix2::identity(),
    };
    assert!(Detection::new(ts(0), neg, None).is_err());
    let not_pd = Measurement::Position2 {
        p_in_sensor: Vector2::new(1.0, 2.0),
        covariance: Matrix2::new(1.0, 2.0, 2.0, 1.0),
    };
    assert_eq!(
        Detection::new(ts(0), not_pd, None).unwrap_err(),
        DataError::NotPositiveDefinite { what: "detection" }
    );
    let asym = Measurement::Position3 {
        p_in_sensor: Vector3::zeros(),
        covariance: Matrix3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
    };
    assert!(Detection::new(ts(0), asym, None).is_err());
    assert!(Detection::new(ts(0), ok, Some(f64::NAN)).is_err());
}

#[test]
fn trajectories_keep_time_order() {
    let mut traj = Trajectory::<Se2>::new();
    traj.push(ts(0), Se2::identity()).unwrap();
    traj.push(ts(100), Se2::new(1.0, 0.0, 0.0)).unwrap();
    assert_eq!(
        traj.push(ts(100), Se2::identity()).unwrap_err(),
        DataError::NonMonotonicTime { what: "trajectory", index: 2, prev: ts(100), got: ts(100) }
    );
    let poses = vec![
        StampedPose { t: ts(5), pose: Se3::identity() },
        StampedPose { t: ts(1), pose: Se3::identity() },
    ];
    assert!(Trajectory::from_poses(poses).is_err());
    assert_eq!(
        Trajectory::<Se3>::new().time_span().unwrap_err(),
        DataError::Empty { what: "trajectory" }
    );
}

#[test]
fn nearest_and_interpolate() {
    let a = Se3::identity();
    let b = Se3::new(So3::rz(1.0), Vector3::new(2.0, 0.0, 0.0));
    let traj = Trajectory::from_poses(vec![
        StampedPose { t: ts(0), pose: a },
        StampedPose { t: ts(1000), pose: b },
        StampedPose { t: ts(3000), pose: b },
    ])
    .unwrap();
    assert_eq!(traj.nearest_index(ts(400), 500), Some(0));
    assert_eq!(traj.nearest_index(ts(500), 500), Some(0)); // tie goes to the earlier pose
    assert_eq!(traj.nearest_index(ts(600), 500), Some(1));
    assert_eq!(traj.nearest_index(ts(2000), 500), None);
    assert_eq!(traj.nearest_index(ts(-10), 10), Some(0));
    assert_eq!(traj.nearest_index(ts(9000), 10), None);
    // Exact at the stamps, geodesic in between.
    assert_eq!(traj.interpolate(ts(1000)).unwrap(), b);
    let mid = traj.interpolate(ts(500)).unwrap();
    assert!(mid.between(&a.interpolate(&b, 0.5)).log().norm() < 1e-15);
    assert!((mid.rotation().angle_rad() - 0.5).abs() < 1e-15);
    assert!(matches!(traj.interpolate(ts(3001)), Err(DataError::OutOfSpan { .. })));
    assert!(matches!(traj.interpolate(ts(-1)), Err(DataError::OutOfSpan { .. })));
}
