//! Test-only readers of the two text formats the tests use. `eval` may not depend on
//! `slam-datasets`, not even as a dev-dependency (architecture.md §3: no algorithm crate depends
//! on another), so the tests carry these few lines; `slam-cli`'s tests run the same fixtures
//! through `slam-datasets`' readers.

#![allow(dead_code)]

use slam_core::nalgebra::Vector3;
use slam_core::{LieGroup, Se3, So3, StampedPose, Timestamp, Trajectory};

/// Reads a TUM file (`t tx ty tz qx qy qz qw`, `#` comments).
pub(crate) fn read_tum(path: &std::path::Path) -> Trajectory<Se3> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut poses = Vec::new();
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 8, "{line}");
        let v: Vec<f64> = f[1..].iter().map(|x| x.parse().unwrap()).collect();
        let rotation = So3::from_quaternion_wxyz(v[6], v[3], v[4], v[5]).unwrap();
        poses.push(StampedPose {
            t: Timestamp::parse_secs(f[0]).unwrap(),
            pose: Se3::new(rotation, Vector3::new(v[0], v[1], v[2])),
        });
    }
    Trajectory::from_poses(poses).unwrap()
}

/// Reads a relations file (`t1 t2 x y z roll pitch yaw`) as `(t1, t2, pose of t2 in t1)`.
pub(crate) fn read_relations(path: &std::path::Path) -> Vec<(Timestamp, Timestamp, Se3)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(f.len(), 8, "{line}");
            let v: Vec<f64> = f[2..].iter().map(|x| x.parse().unwrap()).collect();
            let r = So3::rz(v[5]).compose(&So3::ry(v[4])).compose(&So3::rx(v[3]));
            (
                Timestamp::parse_secs(f[0]).unwrap(),
                Timestamp::parse_secs(f[1]).unwrap(),
                Se3::new(r, Vector3::new(v[0], v[1], v[2])),
            )
        })
        .collect()
}
