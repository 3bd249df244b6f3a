//! Reports: the `slam eval` JSON keys and the Markdown tables (the paper's Table 3 among them).

use eval::report::{
    Table3Row, kitti_markdown, relations_json, relations_markdown, statistics_json,
    statistics_markdown, table3_markdown,
};
use eval::{Relation, RelationMatching, Statistics, kitti_odometry, relations_error};
use slam_core::nalgebra::Vector3;
use slam_core::{Se3, StampedPose, Timestamp, Trajectory};

#[test]
fn statistics_json_has_the_contract_keys_and_markdown_has_one_row_per_result() {
    let s = Statistics::from_errors(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!((s.median, s.rmse, s.sse, s.n), (2.5, (7.5f64).sqrt(), 30.0, 4));
    assert!((s.std - 1.25f64.sqrt()).abs() < 1e-15);
    let v = statistics_json(&s);
    for key in ["rmse", "mean", "median", "std", "min", "max", "sse", "n"] {
        assert!(v.get(key).is_some(), "{key}");
    }
    let md = statistics_markdown(&[("lloa", &s), ("full", &s)], "m");
    assert_eq!(md.lines().count(), 4);
    assert!(md.contains("| lloa | 2.7386 | 2.5000 |"), "{md}");
    let t3 = table3_markdown(
        &[
            Table3Row { method: "lloa".into(), stats: s, running_time_s: Some(21.0) },
            Table3Row { method: "full".into(), stats: s, running_time_s: None },
        ],
        "m",
    );
    assert!(t3.starts_with("| method | RMSE (m) | SSE (m²) | SD (m) | running time (s) |"), "{t3}");
    assert!(t3.contains("| lloa | 2.7386 | 30.0000 | 1.1180 | 21.00 |"), "{t3}");
    assert!(t3.contains("| full | 2.7386 | 30.0000 | 1.1180 | – |"), "{t3}");
    assert!(Statistics::from_errors(&[]).is_err());
    assert!(Statistics::from_errors(&[1.0, f64::NAN]).is_err());
}

#[test]
fn relations_and_kitti_reports() {
    let poses: Vec<StampedPose<Se3>> = (0..5)
        .map(|k| StampedPose {
            t: Timestamp::from_nanos(k * 1_000_000_000),
            pose: Se3::from_translation(Vector3::new(k as f64, 0.0, 0.0)),
        })
        .collect();
    let traj = Trajectory::from_poses(poses).unwrap();
    let rel = [Relation {
        t_from: Timestamp::from_nanos(0),
        t_to: Timestamp::from_nanos(1_000_000_000),
        from_from_to: Se3::from_translation(Vector3::new(1.1, 0.0, 0.0)),
    }];
    let r = relations_error(&rel, &traj, RelationMatching::default()).unwrap();
    assert!((r.trans_mean - 0.1).abs() < 1e-12);
    let v = relations_json(&r);
    for key in ["trans_mean", "trans_std", "rot_mean_deg", "rot_std_deg", "n"] {
        assert!(v.get(key).is_some(), "{key}");
    }
    assert!(relations_markdown(&[("est", &r)]).contains("| est | 0.1000 ± 0.0000 |"));
    let gt: Vec<Se3> =
        (0..300).map(|k| Se3::from_translation(Vector3::new(k as f64, 0.0, 0.0))).collect();
    let k = kitti_odometry(&gt, &gt).unwrap();
    let md = kitti_markdown(&k);
    assert!(md.contains("| 100 | 0.0000 |") && md.contains("| all |"), "{md}");
}
