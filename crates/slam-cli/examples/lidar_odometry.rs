//! Throw-away driver: runs `lidar-odometry`'s front end (no loop closure) over a CARMEN log and
//! writes the trajectory of every scan as TUM, stamped with the scan's `ipc_timestamp`, for
//! `slam eval relations`.
//!
//! ```text
//! cargo run -p slam-cli --release --example lidar_odometry -- LOG.clf.bz2 OUT.tum [--no-odom] [--loops] [--pgo] [--drift SIGMA_PER_M] [--config FILE.toml]
//! ```
//! Prints one JSON object: scans, keyframes, fallbacks (and their reasons), duration_s, wall_s,
//! scans_per_s, realtime_factor. `--loops` also runs the loop detector on every keyframe
//! (without closing the loops: there is no back end here) and counts candidates, closures,
//! their time and how far each closure is from the odometry's relative pose. `--pgo` also
//! closes them in one batch optimisation at the end. `--drift F` passes the detector a position
//! σ of `F` times the distance travelled since the last accepted closure (heading σ a tenth of
//! it, in rad), as a back end's marginals would.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;

use lidar_odometry::{LidarConfig, LidarOdometry, LoopDetector};
use slam_core::nalgebra::{Point2, Vector3};
use slam_core::{LaserOdometry, LieGroup, LoopCloser, Se2, Se3, SensorEvent, So3, Trajectory};
use slam_datasets::{CarmenOptions, carmen_events, write_tum};

fn se2_of(base_from_sensor: &Se3) -> Se2 {
    let t = base_from_sensor.translation();
    let r = base_from_sensor.rotation().matrix();
    Se2::new(t.x, t.y, r[(1, 0)].atan2(r[(0, 0)]))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!(
            "usage: lidar_odometry LOG OUT.tum [--no-odom] [--loops] [--pgo] [--drift SIGMA_PER_M] [--config FILE.toml]"
        );
    }
    let log = PathBuf::from(&args[0]);
    let out = PathBuf::from(&args[1]);
    let use_odom = !args.iter().any(|a| a == "--no-odom");
    let pgo = args.iter().any(|a| a == "--pgo");
    let loops = pgo || args.iter().any(|a| a == "--loops");
    let drift_per_m: Option<f64> = match args.iter().position(|a| a == "--drift") {
        Some(i) => Some(args.get(i + 1).context("--drift needs σ per metre")?.parse()?),
        None => None,
    };
    let mut travelled_m = 0.0f64;
    let config: LidarConfig = match args.iter().position(|a| a == "--config") {
        Some(i) => {
            let path = args.get(i + 1).context("--config needs a file")?;
            toml::from_str(&std::fs::read_to_string(path)?)?
        }
        None => LidarConfig::default(),
    };
    let events: Vec<SensorEvent> = carmen_events(&log, CarmenOptions::default())?
        .collect::<Result<_, _>>()
        .with_context(|| format!("reading {}", log.display()))?;
    let mut odo = LidarOdometry::new(config.odometry)?;
    let mut detector = LoopDetector::new(config.loop_closure)?;
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    let (mut closures, mut tried, mut loop_s) = (0usize, 0usize, 0.0f64);
    let mut closure_gaps_m: Vec<f64> = Vec::new();
    let mut loop_reasons: BTreeMap<String, usize> = BTreeMap::new();
    // for --pgo: keyframe poses (odometry frame), each scan's keyframe and pose relative to it,
    // and the closures found
    let mut kf_poses: Vec<Se2> = Vec::new();
    let mut scan_rel: Vec<(slam_core::Timestamp, usize, Se2, Se2)> = Vec::new();
    let mut all_closures = Vec::new();
    let mut traj = Trajectory::new();
    let (mut scans, mut keyframes, mut fallbacks) = (0usize, 0usize, 0usize);
    let mut last_odom: Option<Se2> = None;
    let mut first_t = None;
    let mut last_t = None;
    let started = Instant::now();
    for event in &events {
        let SensorEvent::Scan(scan) = event else { continue };
        let points: Vec<Point2<f64>> = scan
            .scan
            .points
            .iter()
            .map(|p| Point2::new(p.p_in_sensor.x, p.p_in_sensor.y))
            .collect();
        let b = se2_of(&scan.base_from_sensor);
        let guess = match (use_odom, last_odom, scan.odom_from_base) {
            (true, Some(prev), Some(cur)) => {
                Some(b.inverse().compose(&prev.inverse().compose(&cur)).compose(&b))
            }
            _ => None,
        };
        last_odom = scan.odom_from_base;
        let up = odo.process(scan.scan.stamp, &points, guess.as_ref())?;
        scans += 1;
        keyframes += usize::from(up.keyframe);
        fallbacks += usize::from(up.registration.is_none() && scans > 1);
        if let Some(r) = &up.fallback_reason {
            let key: String = r.split([':', '(']).next().unwrap_or("").chars().take(30).collect();
            *reasons.entry(key).or_insert(0) += 1;
        }
        if up.keyframe {
            if let Some(last) = kf_poses.last() {
                travelled_m += last.inverse().compose(&up.world_from_sensor).translation().norm();
            }
            kf_poses.push(up.world_from_sensor);
        }
        if let Some(kf) = kf_poses.last() {
            scan_rel.push((
                scan.scan.stamp,
                kf_poses.len() - 1,
                kf.inverse().compose(&up.world_from_sensor),
                b,
            ));
        }
        if loops && up.keyframe {
            let t0 = Instant::now();
            let id = keyframes as u64;
            detector.add_keyframe(
                id,
                scan.scan.stamp,
                &odo.preprocess(&points),
                &up.world_from_sensor,
            )?;
            // the uncertainty a back end would give: σ grows with the distance travelled
            // since the last accepted closure (`--drift σ_per_m`)
            let cov = drift_per_m.map(|f| {
                let s = f * travelled_m;
                slam_core::nalgebra::DMatrix::from_diagonal(
                    &slam_core::nalgebra::DVector::from_vec(vec![
                        s * s,
                        s * s,
                        (0.1 * s) * (0.1 * s),
                    ]),
                )
            });
            let found = match &cov {
                Some(c) => detector.detect(id, c)?,
                None => detector.detect(id, &())?,
            };
            if !found.is_empty() {
                travelled_m = 0.0;
            }
            tried += detector.last_reports().len();
            for r in detector.last_reports() {
                let key = match (&r.rejected, r.score) {
                    (None, _) => "accepted".to_string(),
                    (Some(why), _) if why.starts_with("correlative") => {
                        format!("score {:.1}", (r.score.unwrap_or(0.0) * 10.0).floor() / 10.0)
                    }
                    (Some(why), _) => why.split(' ').take(2).collect::<Vec<_>>().join(" "),
                };
                *loop_reasons.entry(key).or_insert(0) += 1;
            }
            for c in &found {
                // how far the closure is from what the odometry says (drift, or a false closure)
                let odo_rel =
                    detector.pose(c.matched).map(|m| m.inverse().compose(&up.world_from_sensor));
                if let Some(o) = odo_rel {
                    closure_gaps_m
                        .push(o.inverse().compose(&c.matched_from_query).translation().norm());
                }
            }
            closures += found.len();
            all_closures.extend(found);
            loop_s += t0.elapsed().as_secs_f64();
        }
        let base = up.world_from_sensor.compose(&b.inverse());
        let xyt = base.to_xytheta();
        let t = scan.scan.stamp;
        first_t.get_or_insert(t);
        if last_t.is_some_and(|l| t <= l) {
            continue; // a repeated stamp: the relations cannot tell the two apart
        }
        last_t = Some(t);
        traj.push(t, Se3::new(So3::rz(xyt.z), Vector3::new(xyt.x, xyt.y, 0.0)))?;
    }
    let mut pgo_s = 0.0;
    if pgo {
        let t0 = Instant::now();
        traj = optimise(&kf_poses, &scan_rel, &all_closures)?;
        pgo_s = t0.elapsed().as_secs_f64();
    }
    let wall_s = started.elapsed().as_secs_f64();
    write_tum(&out, &traj)?;
    let duration_s = match (first_t, last_t) {
        (Some(a), Some(b)) => b.seconds_since(a),
        _ => 0.0,
    };
    println!(
        "{}",
        serde_json::json!({
            "log": log.display().to_string(),
            "scans": scans,
            "keyframes": keyframes,
            "fallbacks": fallbacks,
            "duration_s": duration_s,
            "wall_s": wall_s,
            "scans_per_s": scans as f64 / wall_s,
            "realtime_factor": duration_s / wall_s,
            "fallback_reasons": reasons,
            "loop_candidates_tried": tried,
            "loop_closures": closures,
            "loop_outcomes": loop_reasons,
            "loop_s": loop_s,
            "pgo_s": pgo_s,
            "closure_gap_m_max": closure_gaps_m.iter().cloned().fold(0.0, f64::max),
            "closure_gap_m_mean": closure_gaps_m.iter().sum::<f64>() / closure_gaps_m.len().max(1) as f64,
        })
    );
    Ok(())
}

/// One batch pose-graph optimisation at the end (a stand-in for the pipeline's back end):
/// keyframe chain from the odometry, loop closures with a Cauchy kernel, every scan placed
/// relative to its keyframe.
fn optimise(
    kf_poses: &[Se2],
    scan_rel: &[(slam_core::Timestamp, usize, Se2, Se2)],
    closures: &[slam_core::LoopClosure<Se2>],
) -> Result<Trajectory<Se3>> {
    use pgo_core::{BetweenFactor, Optimizer, OptimizerOptions};
    use slam_core::{FactorGraph, Key, NoiseModel, RobustKernel, Values};
    let key = |i: usize| Key::<Se2>::new(b'x', i as u32);
    let mut values = Values::new();
    let mut graph = FactorGraph::new();
    for (i, p) in kf_poses.iter().enumerate() {
        values.insert(key(i), *p)?;
        if i > 0 {
            let z = kf_poses[i - 1].inverse().compose(p);
            let noise = NoiseModel::from_sigmas(&[0.02, 0.02, 0.005])?;
            graph.add(BetweenFactor::new(key(i - 1), key(i), z, noise)?);
        }
    }
    for c in closures {
        let info = slam_core::nalgebra::DMatrix::from_fn(3, 3, |r, k| {
            0.5 * (c.information[(r, k)] + c.information[(k, r)])
        });
        let noise = NoiseModel::from_information(info)?;
        let f = BetweenFactor::new(
            key(c.matched as usize - 1),
            key(c.query as usize - 1),
            c.matched_from_query,
            noise,
        )?
        .with_kernel(RobustKernel::cauchy(1.0)?);
        graph.add(f);
    }
    let opt = Optimizer::new(OptimizerOptions { parallel: false, ..OptimizerOptions::default() })
        .with_fixed([key(0).id()]);
    let report = opt.run(&graph, &mut values)?;
    eprintln!(
        "pgo: cost {} -> {} in {} iterations",
        report.initial_cost, report.final_cost, report.iterations
    );
    let mut traj = Trajectory::new();
    let mut last_t = None;
    for (t, kf, rel, b) in scan_rel {
        if last_t.is_some_and(|l| *t <= l) {
            continue;
        }
        last_t = Some(*t);
        let x = values.get(key(*kf))?.compose(rel).compose(&b.inverse());
        let xyt = x.to_xytheta();
        traj.push(*t, Se3::new(So3::rz(xyt.z), Vector3::new(xyt.x, xyt.y, 0.0)))?;
    }
    Ok(traj)
}
