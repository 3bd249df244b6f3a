//! Victoria Park (the ACFR car in Sydney's Victoria Park, as RFS-SLAM ships it): odometry
//! inputs, tree-trunk detections, GPS and the sensor sequence, as streaming records, in memory
//! ([`VictoriaPark`]) and as a [`SensorEvent`] stream ([`victoria_park_events`],
//! [`VictoriaPark::events`]).
//!
//! Files (whitespace-separated, times in seconds, read exactly):
//!
//! | file | columns | record | event |
//! |---|---|---|---|
//! | `inputs.dat` | `t v steer` (m/s, rad) | [`VpInput`] | `Odometry` |
//! | `measurements.dat` | `t range bearing diameter` (m, rad, m) | [`VpTree`] | `Detections`, one per distinct `t` |
//! | `gps.dat` | `t x y` (m, local frame) | [`VpGps`] | `Position` |
//! | `Sensors_manager.txt` | `t sensor index` (1 GPS, 2 odometry, 3 laser) | [`VpSensorEntry`] | none |
//!
//! * **Odometry**: the inputs are integrated with the Ackermann model of the shared README
//!   ([`AckermannVehicle`]): the speed `v` is measured at the rear left wheel, the centre of
//!   the rear axle moves at `v_c = v / (1 − tan(steer)·H/L)` and turns at
//!   `φ̇ = v_c·tan(steer)/L`. The base is the centre of the rear axle; its pose is dead-reckoned
//!   by [`DeadReckoning`] (each input held until the next, exact arcs), so `odom_from_base` is
//!   the accumulated pose and `forward_m_s`, `yaw_rate_rad_s` are `v_c`, `φ̇`. The README's
//!   equations for `ẋ, ẏ` are those of the laser point `(a, b)` of this same rigid motion.
//! * **Detections**: the rows of one time are one laser frame. The bearing is given in the laser
//!   frame over `0…π` with `π/2` straight ahead; the event's detections are in a sensor frame
//!   aligned with the vehicle, so their bearing is `bearing − π/2` (anticlockwise from the
//!   vehicle's x axis) and `base_from_sensor` is the translation `(a, b, 0)` = (3.78, 0.50, 0)
//!   m from the rear axle. The covariance is `diag(σ_r², σ_b²)` from [`VictoriaParkOptions`]
//!   (defaults 1 m, 1°: a nominal value, the file gives none); `extent_m` is the diameter.
//!   Frames in which the laser saw no tree are not in the file, so the stream has no empty
//!   detection sets.
//! * **GPS**: a `Position` fix `(x, y, 0)` with no covariance. The antenna sits near the laser,
//!   not at the base; no lever arm is applied. GPS has gaps of up to 58 s and outliers.
//! * **Sensor sequence**: `Sensors_manager.txt` indexes the ACFR `DRS.txt`/`GPS.txt`, not these
//!   files, and its laser index drifts from 4131 on, so it is read as records only and never
//!   used to pair sensors: the event stream merges the three files by time (ties: odometry,
//!   then detections, then GPS).
//!
//! Each file's times must not decrease (equal times are one frame); a row that goes back in
//! time is an error naming its line.

use std::f64::consts::FRAC_PI_2;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use slam_core::nalgebra::Vector3;
use slam_core::{PositionFix, Se3, SensorEvent, Timestamp};

use crate::error::{DatasetError, malformed};
use crate::frames::{DeadReckoning, Frames, range_bearing};
use crate::rows::TimedRows;
use crate::source::open_text;
use crate::stream::{EventStream, Merged, sort_events};

/// The car's geometry (the values RFS-SLAM uses; see the shared README).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AckermannVehicle {
    /// Wheelbase `L` (m).
    pub wheelbase_m: f64,
    /// `H`: lateral offset of the encoder wheel from the axle centre (m).
    pub encoder_offset_m: f64,
    /// `a`: the laser's distance ahead of the rear axle (m).
    pub laser_ahead_m: f64,
    /// `b`: the laser's distance left of the vehicle centre line (m).
    pub laser_left_m: f64,
}

impl Default for AckermannVehicle {
    fn default() -> Self {
        Self { wheelbase_m: 2.83, encoder_offset_m: 0.76, laser_ahead_m: 3.78, laser_left_m: 0.50 }
    }
}

impl AckermannVehicle {
    /// Speed of the rear-axle centre, `v / (1 − tan(steer)·H/L)`.
    pub fn centre_speed(&self, v_m_s: f64, steer_rad: f64) -> f64 {
        v_m_s / (1.0 - steer_rad.tan() * self.encoder_offset_m / self.wheelbase_m)
    }
    /// Yaw rate `v_c·tan(steer)/L`.
    pub fn yaw_rate(&self, v_m_s: f64, steer_rad: f64) -> f64 {
        self.centre_speed(v_m_s, steer_rad) * steer_rad.tan() / self.wheelbase_m
    }
    /// The laser's pose on the base (translation `(a, b, 0)`, no rotation: bearings are turned
    /// to the vehicle frame).
    pub fn base_from_laser(&self) -> Se3 {
        Se3::from_translation(Vector3::new(self.laser_ahead_m, self.laser_left_m, 0.0))
    }
}

/// How the files become events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VictoriaParkOptions {
    /// The vehicle model.
    pub vehicle: AckermannVehicle,
    /// Range standard deviation of a tree detection (m).
    pub range_sigma_m: f64,
    /// Bearing standard deviation of a tree detection (rad).
    pub bearing_sigma_rad: f64,
}

impl Default for VictoriaParkOptions {
    fn default() -> Self {
        Self {
            vehicle: AckermannVehicle::default(),
            range_sigma_m: 1.0,
            bearing_sigma_rad: 1f64.to_radians(),
        }
    }
}

/// A row of `inputs.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpInput {
    /// 1-based line.
    pub line: usize,
    /// Time.
    pub t: Timestamp,
    /// Speed at the encoder wheel (m/s).
    pub speed_m_s: f64,
    /// Steering angle (rad).
    pub steer_rad: f64,
}

/// A row of `measurements.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpTree {
    /// 1-based line.
    pub line: usize,
    /// Time of the laser frame.
    pub t: Timestamp,
    /// Range (m).
    pub range_m: f64,
    /// Bearing in the laser frame, `0…π`, `π/2` straight ahead (rad).
    pub bearing_rad: f64,
    /// Trunk diameter (m).
    pub diameter_m: f64,
}

impl VpTree {
    /// Bearing anticlockwise from the vehicle's x axis: `bearing − π/2`.
    pub fn vehicle_bearing_rad(&self) -> f64 {
        self.bearing_rad - FRAC_PI_2
    }
}

/// A row of `gps.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpGps {
    /// 1-based line.
    pub line: usize,
    /// Time.
    pub t: Timestamp,
    /// East-ish coordinate in the local frame (m).
    pub x_m: f64,
    /// North-ish coordinate (m).
    pub y_m: f64,
}

/// A sensor of `Sensors_manager.txt`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VpSensor {
    /// 1: GPS.
    Gps,
    /// 2: odometry.
    Odometry,
    /// 3: laser.
    Laser,
}

/// A row of `Sensors_manager.txt`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VpSensorEntry {
    /// 1-based line.
    pub line: usize,
    /// Time.
    pub t: Timestamp,
    /// Which sensor.
    pub sensor: VpSensor,
    /// 1-based index into that sensor's ACFR file (not into these files).
    pub index: usize,
}

/// Streams `inputs.dat` rows from a reader (`file` names it in errors).
pub fn vp_inputs_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<VpInput, DatasetError>> + Send {
    TimedRows::whitespace(reader, file.into(), ["v", "steer"], "t v steer").map(|r| {
        r.map(|(line, t, [speed_m_s, steer_rad])| VpInput { line, t, speed_m_s, steer_rad })
    })
}

/// Streams `measurements.dat` rows from a reader.
pub fn vp_trees_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<VpTree, DatasetError>> + Send {
    let file = file.into();
    let name = file.clone();
    TimedRows::whitespace(
        reader,
        file,
        ["range", "bearing", "diameter"],
        "t range bearing diameter",
    )
    .map(move |r| {
        let (line, t, [range_m, bearing_rad, diameter_m]) = r?;
        if range_m < 0.0 || diameter_m < 0.0 {
            return Err(malformed(
                &name,
                line,
                format!("a negative range ({range_m}) or diameter ({diameter_m})"),
                "",
            ));
        }
        Ok(VpTree { line, t, range_m, bearing_rad, diameter_m })
    })
}

/// Streams `gps.dat` rows from a reader.
pub fn vp_gps_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<VpGps, DatasetError>> + Send {
    TimedRows::whitespace(reader, file.into(), ["x", "y"], "t x y")
        .map(|r| r.map(|(line, t, [x_m, y_m])| VpGps { line, t, x_m, y_m }))
}

/// Streams `Sensors_manager.txt` rows from a reader.
pub fn vp_sensors_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<VpSensorEntry, DatasetError>> + Send {
    let file = file.into();
    let name = file.clone();
    TimedRows::whitespace(reader, file, ["sensor", "index"], "t sensor index").map(move |r| {
        let (line, t, [sensor, index]) = r?;
        let sensor = match sensor {
            1.0 => VpSensor::Gps,
            2.0 => VpSensor::Odometry,
            3.0 => VpSensor::Laser,
            other => {
                return Err(malformed(
                    &name,
                    line,
                    format!("sensor {other} is not 1 (GPS), 2 (odometry) or 3 (laser)"),
                    "",
                ));
            }
        };
        if index < 1.0 || index.fract() != 0.0 || index > 1e15 {
            return Err(malformed(
                &name,
                line,
                format!("index {index} is not a 1-based integer"),
                "",
            ));
        }
        Ok(VpSensorEntry { line, t, sensor, index: index as usize })
    })
}

/// The four files of a Victoria Park folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VictoriaParkPaths {
    /// `inputs.dat`.
    pub inputs: PathBuf,
    /// `measurements.dat`.
    pub measurements: PathBuf,
    /// `gps.dat`.
    pub gps: PathBuf,
    /// `Sensors_manager.txt` (optional).
    pub sensors: PathBuf,
}

impl VictoriaParkPaths {
    /// The files of the folder `dir`.
    pub fn new(dir: &Path) -> Self {
        Self {
            inputs: dir.join("inputs.dat"),
            measurements: dir.join("measurements.dat"),
            gps: dir.join("gps.dat"),
            sensors: dir.join("Sensors_manager.txt"),
        }
    }
    /// Whether `dir` holds the three data files.
    pub fn is_victoria_park(dir: &Path) -> bool {
        let p = Self::new(dir);
        p.inputs.is_file() && p.measurements.is_file() && p.gps.is_file()
    }
}

/// Streams `inputs.dat`.
pub fn vp_inputs(
    path: &Path,
) -> Result<impl Iterator<Item = Result<VpInput, DatasetError>> + Send + use<>, DatasetError> {
    let (source, _) = open_text(path)?;
    Ok(vp_inputs_from(source, path.display().to_string()))
}

/// Streams `measurements.dat`.
pub fn vp_trees(
    path: &Path,
) -> Result<impl Iterator<Item = Result<VpTree, DatasetError>> + Send + use<>, DatasetError> {
    let (source, _) = open_text(path)?;
    Ok(vp_trees_from(source, path.display().to_string()))
}

/// Streams `gps.dat`.
pub fn vp_gps(
    path: &Path,
) -> Result<impl Iterator<Item = Result<VpGps, DatasetError>> + Send + use<>, DatasetError> {
    let (source, _) = open_text(path)?;
    Ok(vp_gps_from(source, path.display().to_string()))
}

/// Streams `Sensors_manager.txt`.
pub fn vp_sensors(
    path: &Path,
) -> Result<impl Iterator<Item = Result<VpSensorEntry, DatasetError>> + Send + use<>, DatasetError>
{
    let (source, _) = open_text(path)?;
    Ok(vp_sensors_from(source, path.display().to_string()))
}

fn odometry_events<'a>(
    inputs: impl Iterator<Item = Result<VpInput, DatasetError>> + Send + 'a,
    vehicle: AckermannVehicle,
) -> EventStream<'a> {
    let mut dr = DeadReckoning::new();
    Box::new(inputs.map(move |r| {
        let i = r?;
        let v = vehicle.centre_speed(i.speed_m_s, i.steer_rad);
        let w = vehicle.yaw_rate(i.speed_m_s, i.steer_rad);
        Ok(SensorEvent::Odometry(dr.step(i.t, v, w)))
    }))
}

fn detection_events<'a>(
    trees: impl Iterator<Item = Result<VpTree, DatasetError>> + Send + 'a,
    file: String,
    options: VictoriaParkOptions,
) -> EventStream<'a> {
    let detections = trees.map(move |r| {
        let tree = r?;
        range_bearing(
            &file,
            tree.line,
            tree.t,
            tree.range_m,
            tree.vehicle_bearing_rad(),
            options.range_sigma_m,
            options.bearing_sigma_rad,
            Some(tree.diameter_m),
        )
    });
    Box::new(Frames::new(detections, options.vehicle.base_from_laser()))
}

fn gps_event(g: &VpGps) -> SensorEvent {
    SensorEvent::Position(PositionFix {
        t: g.t,
        position_m: Vector3::new(g.x_m, g.y_m, 0.0),
        covariance: None,
    })
}

/// Streams the time-ordered events of the Victoria Park folder `dir` (see the module
/// documentation).
pub fn victoria_park_events(
    dir: &Path,
    options: VictoriaParkOptions,
) -> Result<Merged<'static>, DatasetError> {
    let p = VictoriaParkPaths::new(dir);
    let odometry = odometry_events(vp_inputs(&p.inputs)?, options.vehicle);
    let detections =
        detection_events(vp_trees(&p.measurements)?, p.measurements.display().to_string(), options);
    let gps: EventStream<'static> = Box::new(vp_gps(&p.gps)?.map(|r| r.map(|g| gps_event(&g))));
    Ok(Merged::new(vec![odometry, detections, gps]))
}

/// A Victoria Park folder in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct VictoriaPark {
    /// `inputs.dat`.
    pub inputs: Vec<VpInput>,
    /// `measurements.dat`.
    pub trees: Vec<VpTree>,
    /// `gps.dat`.
    pub gps: Vec<VpGps>,
    /// `Sensors_manager.txt` (empty when the folder has none).
    pub sensors: Vec<VpSensorEntry>,
    /// The name `measurements.dat` had, for errors.
    measurements_file: String,
}

impl VictoriaPark {
    /// Reads the folder `dir`; the first bad row is the error.
    pub fn read(dir: &Path) -> Result<Self, DatasetError> {
        let p = VictoriaParkPaths::new(dir);
        let sensors = if p.sensors.is_file() {
            vp_sensors(&p.sensors)?.collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        Ok(Self {
            inputs: vp_inputs(&p.inputs)?.collect::<Result<_, _>>()?,
            trees: vp_trees(&p.measurements)?.collect::<Result<_, _>>()?,
            gps: vp_gps(&p.gps)?.collect::<Result<_, _>>()?,
            sensors,
            measurements_file: p.measurements.display().to_string(),
        })
    }

    /// Parses the three data files' text (no sensor sequence), for fixtures; errors name the
    /// files `inputs.dat`, `measurements.dat`, `gps.dat`.
    pub fn parse(inputs: &str, measurements: &str, gps: &str) -> Result<Self, DatasetError> {
        Ok(Self {
            inputs: vp_inputs_from(inputs.as_bytes(), "inputs.dat").collect::<Result<_, _>>()?,
            trees: vp_trees_from(measurements.as_bytes(), "measurements.dat")
                .collect::<Result<_, _>>()?,
            gps: vp_gps_from(gps.as_bytes(), "gps.dat").collect::<Result<_, _>>()?,
            sensors: Vec::new(),
            measurements_file: "measurements.dat".to_owned(),
        })
    }

    /// The number of laser frames (distinct detection times).
    pub fn frames(&self) -> usize {
        self.trees.iter().enumerate().filter(|(k, t)| *k == 0 || self.trees[k - 1].t != t.t).count()
    }

    /// The events, sorted by time (ties: odometry, detections, GPS). Errors only if a
    /// detection is rejected (which [`VictoriaPark::read`] already checked).
    pub fn events(&self, options: &VictoriaParkOptions) -> Result<Vec<SensorEvent>, DatasetError> {
        let mut all: Vec<(usize, SensorEvent)> = Vec::new();
        for e in odometry_events(self.inputs.iter().map(|i| Ok(*i)), options.vehicle) {
            all.push((0, e?));
        }
        let trees = self.trees.iter().map(|t| Ok(*t));
        for e in detection_events(trees, self.measurements_file.clone(), *options) {
            all.push((1, e?));
        }
        all.extend(self.gps.iter().map(|g| (2, gps_event(g))));
        Ok(sort_events(all))
    }
}
