//! `slam eval ape|rpe|relations|kitti`: trajectory metrics through the eval crate (architecture.md §7).
//!
//! Trajectory files are read by content: a `.g2o` file is a pose graph whose vertex `i` becomes
//! the pose at `i` seconds (as `../shared/tools/reference/gen_g2o.py --gt-tum` stamps its
//! ground truth), so `slam optimize --out` results can be evaluated directly; otherwise the first
//! data line decides: 8 fields TUM (`t tx ty tz qx qy qz qw`), 12 fields KITTI (frame `k` at `k`
//! seconds). `--format` overrides the guess. Relations files are Kümmerle et al.'s
//! `t1 t2 x y z roll pitch yaw`.
//!
//! JSON keys: APE and RPE `rmse, mean, median, std, min, max, sse, n` plus `relation, unit, align,
//! n_to_align, scale, alignment, reference_poses, estimate_poses, associated` (RPE also
//! `n_pairs, delta, delta_unit, all_pairs`; APE with `--accuracy-trans-m` also
//! `processing_accuracy`); relations `trans_mean, trans_std, rot_mean_deg, rot_std_deg, n` plus
//! the squared variants and the matching counts; kitti `t_err_percent, r_err_deg_per_m, segments,
//! per_length`. `--report DIR` also writes `report.json`,
//! `report.md` and the pictures (`trajectory.png/.svg`, `error.png/.svg`) there.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use eval::plot::{FigureOptions, error_figure, trajectory_figure};
use eval::report::{pose_error_json, relations_json, relations_markdown, statistics_markdown};
use eval::{
    AlignOptions, Alignment, ApeOptions, AssociationOptions, PoseErrorResult, PoseRelation,
    Relation, RelationMatching, RpeDelta, RpeOptions,
};
use serde_json::{Value, json};
use slam_core::nalgebra::Vector3;
use slam_core::{Se3, So3, StampedPose, TimeDelta, Timestamp, Trajectory};

/// `slam eval ...`.
#[derive(Debug, Subcommand)]
pub(crate) enum EvalCommand {
    /// Absolute pose error (evo's APE).
    Ape(ApeArgs),
    /// Relative pose error (evo's RPE).
    Rpe(RpeArgs),
    /// Kümmerle et al. 2009 relations error.
    Relations(RelationsArgs),
    /// KITTI odometry metric (segments of 100-800 m; %, deg/m), frame by frame.
    Kitti(KittiArgs),
}

impl EvalCommand {
    /// The subcommand as typed.
    pub(crate) fn name(&self) -> &'static str {
        match self {
            Self::Ape(_) => "eval ape",
            Self::Rpe(_) => "eval rpe",
            Self::Relations(_) => "eval relations",
            Self::Kitti(_) => "eval kitti",
        }
    }
}

/// Trajectory file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Format {
    /// By extension (`.g2o`) or field count (8 TUM, 12 KITTI).
    Auto,
    /// TUM `t tx ty tz qx qy qz qw`.
    Tum,
    /// KITTI row-major 3×4 poses, frame k at k s.
    Kitti,
    /// g2o pose graph, vertex i at i s.
    G2o,
}

/// Trajectory alignment.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum AlignArg {
    /// None.
    None,
    /// First pose onto first pose.
    Origin,
    /// Scale only.
    Scale,
    /// Planar rigid (x, y, yaw).
    Se2,
    /// Rigid.
    Se3,
    /// Similarity (rigid and scale).
    Sim3,
}

/// Pose relation.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum RelationArg {
    /// Translation, m (evo's trans_part).
    Trans,
    /// ‖R(E) − I‖_F (evo's rot_part).
    Rot,
    /// ‖E − I‖_F (evo's full).
    Full,
    /// Rotation angle, degrees.
    AngleDeg,
    /// Rotation angle, radians.
    AngleRad,
    /// Difference of distances, m.
    PointDistance,
}

/// Unit of the RPE delta.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum DeltaUnit {
    /// Frames.
    F,
    /// Metres of path.
    M,
    /// Degrees of rotation.
    Deg,
    /// Radians of rotation.
    Rad,
}

/// Reference and estimate files and their association.
#[derive(Debug, Args)]
pub(crate) struct PairArgs {
    /// Reference trajectory (TUM, KITTI or g2o).
    pub(crate) reference: PathBuf,
    /// Estimated trajectory (TUM, KITTI or g2o).
    pub(crate) estimate: PathBuf,
    /// File format of both.
    #[arg(long, value_enum, default_value = "auto")]
    pub(crate) format: Format,
    /// Largest time difference of associated poses, s (evo's --t_max_diff).
    #[arg(long, default_value_t = 0.01)]
    pub(crate) t_max_diff: f64,
    /// Added to the estimate's times before association, s (evo's --t_offset).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(crate) t_offset: f64,
    /// Alignment before comparison.
    #[arg(long, value_enum, default_value = "none")]
    pub(crate) align: AlignArg,
    /// Estimate the alignment from the first N associated poses only.
    #[arg(long)]
    pub(crate) n_to_align: Option<usize>,
    /// What is compared.
    #[arg(long, value_enum, default_value = "trans")]
    pub(crate) relation: RelationArg,
    /// Write report.json, report.md and the pictures into this folder.
    #[arg(long)]
    pub(crate) report: Option<PathBuf>,
}

/// Arguments of `slam eval ape`.
#[derive(Debug, Args)]
pub(crate) struct ApeArgs {
    /// Files, association, alignment.
    #[command(flatten)]
    pub(crate) pair: PairArgs,
    /// Also report the processing accuracy: the share of poses within this translation error, m
    /// (and --accuracy-rot-deg).
    #[arg(long)]
    pub(crate) accuracy_trans_m: Option<f64>,
    /// Rotation tolerance of the processing accuracy, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub(crate) accuracy_rot_deg: f64,
}

/// Arguments of `slam eval rpe`.
#[derive(Debug, Args)]
pub(crate) struct RpeArgs {
    /// Files, association, alignment.
    #[command(flatten)]
    pub(crate) pair: PairArgs,
    /// Spacing of the compared pairs (in --delta-unit; frames must be a whole number).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) delta: f64,
    /// Unit of --delta.
    #[arg(long, value_enum, default_value = "f")]
    pub(crate) delta_unit: DeltaUnit,
    /// Every pair at the delta instead of consecutive ones (the TUM benchmark's choice).
    #[arg(long)]
    pub(crate) all_pairs: bool,
    /// Relative tolerance of metre and angle deltas.
    #[arg(long, default_value_t = 0.1)]
    pub(crate) delta_tol: f64,
    /// Choose the pairs on the reference instead of the estimate.
    #[arg(long)]
    pub(crate) pairs_from_reference: bool,
}

/// How relation stamps are matched.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum MatchArg {
    /// The nearest estimate pose within --tolerance.
    Exact,
    /// As exact, else interpolated between the estimate poses around the stamp.
    Interpolate,
}

/// Arguments of `slam eval relations`.
#[derive(Debug, Args)]
pub(crate) struct RelationsArgs {
    /// Relations file (t1 t2 x y z roll pitch yaw).
    pub(crate) relations: PathBuf,
    /// Estimated trajectory (TUM, KITTI or g2o).
    pub(crate) estimate: PathBuf,
    /// File format of the estimate.
    #[arg(long, value_enum, default_value = "auto")]
    pub(crate) format: Format,
    /// How relation stamps are matched to the estimate.
    #[arg(long = "match", value_enum, default_value = "exact")]
    pub(crate) matching: MatchArg,
    /// Largest time difference of an exact match, s.
    #[arg(long, default_value_t = 1e-6)]
    pub(crate) tolerance: f64,
    /// Score only the relations whose two stamps are less than this apart, s (e.g. 2: the
    /// front end's local accuracy, without the relations across loops).
    #[arg(long)]
    pub(crate) max_span: Option<f64>,
    /// Score only the relations whose two stamps are at least this apart, s.
    #[arg(long)]
    pub(crate) min_span: Option<f64>,
    /// Write report.json and report.md into this folder.
    #[arg(long)]
    pub(crate) report: Option<PathBuf>,
}

/// Arguments of `slam eval kitti`.
#[derive(Debug, Args)]
pub(crate) struct KittiArgs {
    /// Ground-truth poses (KITTI, or any trajectory file: its poses in order).
    pub(crate) reference: PathBuf,
    /// Estimated poses, one per ground-truth pose.
    pub(crate) estimate: PathBuf,
    /// File format of both.
    #[arg(long, value_enum, default_value = "auto")]
    pub(crate) format: Format,
    /// Write report.json and report.md into this folder.
    #[arg(long)]
    pub(crate) report: Option<PathBuf>,
}

/// Runs an eval subcommand; the JSON report.
pub(crate) fn run(command: &EvalCommand) -> Result<Value> {
    match command {
        EvalCommand::Ape(args) => run_ape(args),
        EvalCommand::Rpe(args) => run_rpe(args),
        EvalCommand::Relations(args) => run_relations(args),
        EvalCommand::Kitti(args) => run_kitti(args),
    }
}

/// Reads a trajectory file in `format` (module docs).
pub(crate) fn read_trajectory(path: &Path, format: Format) -> Result<Trajectory<Se3>> {
    let format = match format {
        Format::Auto => guess_format(path)?,
        f => f,
    };
    let name = path.display().to_string();
    Ok(match format {
        Format::Tum | Format::Auto => slam_datasets::read_tum(path)?,
        Format::Kitti => {
            let poses = slam_datasets::read_kitti(path)?;
            slam_datasets::kitti_trajectory(&poses, None, &name)?
        }
        Format::G2o => {
            let graph = pgo_core::g2o::read_g2o_file(path, &pgo_core::g2o::ReadOptions::default())?;
            let mut poses = Vec::new();
            for (&id, vertex) in &graph.vertices {
                let pose = if let Some(p) = vertex.as_se3() {
                    *p
                } else if let Some(p) = vertex.as_se2() {
                    Se3::new(
                        So3::rz(p.angle_rad()),
                        Vector3::new(p.translation().x, p.translation().y, 0.0),
                    )
                } else {
                    continue; // landmarks
                };
                poses.push(StampedPose {
                    t: Timestamp::from_nanos(i64::from(id) * 1_000_000_000),
                    pose,
                });
            }
            if poses.is_empty() {
                bail!(
                    "{name}: the graph has no pose vertices (VERTEX_SE2 / VERTEX_SE3:QUAT lines)"
                );
            }
            Trajectory::from_poses(poses)?
        }
    })
}

/// `.g2o` by extension, else 8 fields TUM, 12 KITTI.
fn guess_format(path: &Path) -> Result<Format> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("g2o")) {
        return Ok(Format::G2o);
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let first = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.trim().trim_start_matches('\u{feff}')))
        .find(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    match first.map(|(k, l)| (k, l.split_whitespace().count())) {
        Some((_, 8)) => Ok(Format::Tum),
        Some((_, 12)) => Ok(Format::Kitti),
        Some((line, n)) => bail!(
            "{}: line {line} has {n} fields; expected 8 (TUM: t tx ty tz qx qy qz qw) or 12 \
             (KITTI: row-major 3×4 pose), or pass --format",
            path.display()
        ),
        None => bail!("{}: no poses in the file", path.display()),
    }
}

fn seconds(what: &str, s: f64) -> Result<TimeDelta> {
    TimeDelta::try_from_secs_f64(s).with_context(|| format!("{what} = {s} s"))
}

fn align_options(pair: &PairArgs) -> AlignOptions {
    let kind = match pair.align {
        AlignArg::None => Alignment::None,
        AlignArg::Origin => Alignment::Origin,
        AlignArg::Scale => Alignment::ScaleOnly,
        AlignArg::Se2 => Alignment::Se2,
        AlignArg::Se3 => Alignment::Se3,
        AlignArg::Sim3 => Alignment::Sim3,
    };
    AlignOptions { kind, n_to_align: pair.n_to_align }
}

fn relation(r: RelationArg) -> PoseRelation {
    match r {
        RelationArg::Trans => PoseRelation::TranslationPart,
        RelationArg::Rot => PoseRelation::RotationPart,
        RelationArg::Full => PoseRelation::FullTransformation,
        RelationArg::AngleDeg => PoseRelation::RotationAngleDeg,
        RelationArg::AngleRad => PoseRelation::RotationAngleRad,
        RelationArg::PointDistance => PoseRelation::PointDistance,
    }
}

fn association(pair: &PairArgs) -> Result<AssociationOptions> {
    Ok(AssociationOptions {
        max_diff: seconds("--t-max-diff", pair.t_max_diff)?,
        offset: seconds("--t-offset", pair.t_offset)?,
    })
}

fn read_pair(pair: &PairArgs) -> Result<(Trajectory<Se3>, Trajectory<Se3>)> {
    Ok((
        read_trajectory(&pair.reference, pair.format)?,
        read_trajectory(&pair.estimate, pair.format)?,
    ))
}

/// Writes `report.json`, `report.md` and the pictures of a pose-error result.
fn write_pose_report(
    dir: &Path,
    title: &str,
    result: &PoseErrorResult,
    json: &Value,
    unit: &str,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(json)?)?;
    let md = format!("# {title}\n\n{}", statistics_markdown(&[(title, &result.stats)], unit));
    std::fs::write(dir.join("report.md"), md)?;
    let xy = |p: &Se3| (p.translation().x, p.translation().y);
    let reference: Vec<(f64, f64)> = result.reference.iter().map(xy).collect();
    let estimate: Vec<(f64, f64)> = result.estimate_aligned.iter().map(xy).collect();
    let options = FigureOptions { title: title.to_owned(), ..FigureOptions::default() };
    trajectory_figure(&reference, &estimate, result.pairs.is_empty(), &options)?
        .write(&dir.join("trajectory"))?;
    let t0 = result.stamps.first().copied().unwrap_or_default();
    let t: Vec<f64> = result.stamps.iter().map(|t| t.seconds_since(t0)).collect();
    let label = if unit.is_empty() { title.to_owned() } else { format!("{title} ({unit})") };
    error_figure(&t, &result.errors, &label, &options)?.write(&dir.join("error"))?;
    Ok(())
}

fn run_ape(args: &ApeArgs) -> Result<Value> {
    let (reference, estimate) = read_pair(&args.pair)?;
    let rel = relation(args.pair.relation);
    let align = align_options(&args.pair);
    let options = ApeOptions { relation: rel, align, association: association(&args.pair)? };
    let result = eval::ape(&reference, &estimate, &options)?;
    let mut v = pose_error_json(&result, rel, &align);
    if let Some(trans_tol_m) = args.accuracy_trans_m {
        let a = eval::processing_accuracy(
            &result.reference,
            &result.estimate_aligned,
            trans_tol_m,
            args.accuracy_rot_deg.to_radians(),
        )?;
        v["processing_accuracy"] = json!({
            "share": a.share, "n_within": a.n_within, "n": a.n,
            "trans_tol_m": a.trans_tol_m, "rot_tol_deg": args.accuracy_rot_deg,
            "definition": "share of associated poses with translation error <= trans_tol_m and rotation error <= rot_tol_deg after the stated alignment",
        });
    }
    if let Some(dir) = &args.pair.report {
        write_pose_report(dir, "APE", &result, &v, rel.unit())?;
        v["report_dir"] = json!(dir.display().to_string());
    }
    Ok(v)
}

fn run_rpe(args: &RpeArgs) -> Result<Value> {
    let (reference, estimate) = read_pair(&args.pair)?;
    let rel = relation(args.pair.relation);
    let align = align_options(&args.pair);
    let delta = match args.delta_unit {
        DeltaUnit::F => {
            if args.delta.fract() != 0.0 || args.delta < 1.0 || !args.delta.is_finite() {
                bail!("--delta {} must be a whole number of frames (at least 1)", args.delta);
            }
            RpeDelta::Frames(args.delta as usize)
        }
        DeltaUnit::M => RpeDelta::Meters(args.delta),
        DeltaUnit::Deg => RpeDelta::Degrees(args.delta),
        DeltaUnit::Rad => RpeDelta::Radians(args.delta),
    };
    let options = RpeOptions {
        relation: rel,
        delta,
        all_pairs: args.all_pairs,
        rel_delta_tol: args.delta_tol,
        pairs_from_reference: args.pairs_from_reference,
        align,
        association: association(&args.pair)?,
    };
    let result = eval::rpe(&reference, &estimate, &options)?;
    let mut v = pose_error_json(&result, rel, &align);
    v["delta"] = json!(args.delta);
    v["delta_unit"] = json!(format!("{:?}", args.delta_unit).to_lowercase());
    v["all_pairs"] = json!(args.all_pairs);
    if let Some(dir) = &args.pair.report {
        write_pose_report(dir, "RPE", &result, &v, rel.unit())?;
        v["report_dir"] = json!(dir.display().to_string());
    }
    Ok(v)
}

fn run_relations(args: &RelationsArgs) -> Result<Value> {
    let records = slam_datasets::read_relations(&args.relations)?;
    let estimate = read_trajectory(&args.estimate, args.format)?;
    let tolerance = seconds("--tolerance", args.tolerance)?;
    let matching = match args.matching {
        MatchArg::Exact => RelationMatching::Exact { tolerance },
        MatchArg::Interpolate => RelationMatching::Interpolate { tolerance },
    };
    let span = |name: &str, value: Option<f64>| -> Result<Option<f64>> {
        match value {
            Some(v) if !(v.is_finite() && v >= 0.0) => {
                bail!("{name} must be a non-negative number of seconds, got {v}")
            }
            other => Ok(other),
        }
    };
    let (min_span, max_span) =
        (span("--min-span", args.min_span)?, span("--max-span", args.max_span)?);
    let in_span = |s: f64| min_span.is_none_or(|m| s >= m) && max_span.is_none_or(|m| s < m);
    let relations: Vec<Relation> = records
        .iter()
        .filter(|r| in_span(r.t_to.seconds_since(r.t_from).abs()))
        .map(|r| Relation { t_from: r.t_from, t_to: r.t_to, from_from_to: r.from_from_to })
        .collect();
    if relations.is_empty() {
        bail!(
            "no relation of {} ({} in all) has a span in the range given by --min-span / --max-span",
            args.relations.display(),
            records.len()
        );
    }
    let result = eval::relations_error(&relations, &estimate, matching)?;
    let mut v = relations_json(&result);
    v["matching"] = json!(matching.to_string());
    if min_span.is_some() || max_span.is_some() {
        v["span_s"] = json!({ "min": min_span, "max": max_span });
        v["n_outside_span"] = json!(records.len() - relations.len());
    }
    if let Some(dir) = &args.report {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&v)?)?;
        let name = args.estimate.display().to_string();
        std::fs::write(
            dir.join("report.md"),
            format!("# Relations error\n\n{}", relations_markdown(&[(&name, &result)])),
        )?;
        v["report_dir"] = json!(dir.display().to_string());
    }
    Ok(v)
}

fn run_kitti(args: &KittiArgs) -> Result<Value> {
    let poses = |path: &Path| -> Result<Vec<Se3>> {
        Ok(read_trajectory(path, args.format)?.iter().map(|p| p.pose).collect())
    };
    let result = eval::kitti_odometry(&poses(&args.reference)?, &poses(&args.estimate)?)?;
    let v = eval::report::kitti_json(&result);
    if let Some(dir) = &args.report {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&v)?)?;
        std::fs::write(
            dir.join("report.md"),
            format!("# KITTI odometry error\n\n{}", eval::report::kitti_markdown(&result)),
        )?;
    }
    Ok(v)
}
