//! Deskew against the simulator's truth on the fast scenario (10 Hz sweeps, turns of 3 rad/s,
//! in-place spins): each static return, deskewed to its sweep's stamp with the motion
//! `slam run` uses and placed with the true pose at the stamp, against the surface it hit.
//! The sweep as measured (every point taken at the stamp) is the baseline.

use slam_core::nalgebra::{Point2, Vector3};
use slam_core::{LieGroup, Se2, Se3, So3, StampedPose, SweepDeskewer, Timestamp};
use slam_pipeline::OdometryTrack;
use slam_sim::{Return, Scenario, SimConfig, Simulation};

fn lift(p: &Se2) -> Se3 {
    let t = p.translation();
    Se3::new(So3::exp(&Vector3::new(0.0, 0.0, p.angle_rad())), Vector3::new(t.x, t.y, 0.0))
}

fn quantile(v: &[f64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn fast_sweeps_deskewed_with_wheel_odometry_lie_on_their_surfaces() {
    let sim = Simulation::new(SimConfig { duration_s: 40.0, ..SimConfig::new(Scenario::Fast, 1) })
        .expect("valid");
    let mut track = OdometryTrack::new(1.0);
    for r in sim.odometry() {
        track.push(r.odometry.t, r.odometry.odom_from_base);
    }
    let mut deskewer = deskew::KnotDeskewer::default();
    let (mut raw_err, mut deskewed_err) = (Vec::new(), Vec::new());
    let mut out = Vec::new();
    // every tenth sweep of the 400, spins and corners included
    for index in (5..sim.n_sweeps()).step_by(10) {
        let sweep = sim.sweep(index).expect("exists");
        let scan = sweep.to_timed_scan().expect("finite");
        let stamp = scan.stamp;
        let (lo, hi) =
            scan.points.iter().fold((stamp, stamp), |(a, b), p| (a.min(p.t), b.max(p.t)));
        // the knots the pipeline makes from wheel odometry: the sweep's ends and the readings
        let pose = |t: Timestamp| track.pose_at(t).expect("odometry covers the sweep");
        let mut knots = vec![StampedPose { t: lo, pose: lift(&pose(lo)) }];
        knots
            .extend(track.readings_between(lo, hi).map(|(t, p)| StampedPose { t, pose: lift(&p) }));
        knots.push(StampedPose { t: hi, pose: lift(&pose(hi)) });
        deskewer.deskew(&scan, stamp, &knots, &mut out).expect("covered");
        let world_from_stamp = sim.route().state_at(stamp).world_from_body;
        let returns = sweep.beams.iter().filter(|b| matches!(b.measured, Return::Range(_)));
        for ((beam, p_raw), p_deskewed) in returns.zip(&scan.points).zip(&out) {
            if beam.hit.is_moving() {
                continue;
            }
            let t_s = beam.t.as_secs_f64();
            let on = |p: &slam_core::nalgebra::Point3<f64>| {
                let w = world_from_stamp.transform_point(&Point2::new(p.x, p.y));
                sim.world().distance_to_surface(&w, beam.hit, t_s).expect("a static hit")
            };
            raw_err.push(on(&p_raw.p_in_sensor));
            deskewed_err.push(on(p_deskewed));
        }
    }
    let q = |v: &[f64]| (quantile(v, 0.5), quantile(v, 0.9));
    let ((raw, raw90), (deskewed, deskewed90)) = (q(&raw_err), q(&deskewed_err));
    eprintln!(
        "distance to the surface hit, median / 90th percentile: as measured {raw:.4} / \
         {raw90:.4} m, deskewed {deskewed:.4} / {deskewed90:.4} m ({} returns)",
        raw_err.len()
    );
    assert!(deskewed < 0.02, "deskewed returns lie {deskewed} m (median) from their surfaces");
    // most returns lie on walls the skew slides them along; the tail is where it shows
    assert!(raw > deskewed && raw90 > 3.0 * deskewed90, "as measured: {raw} / {raw90} m");
}
