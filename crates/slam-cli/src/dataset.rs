//! `slam dataset info PATH`: what a dataset holds (architecture.md §7), its kind detected from
//! the content by slam-datasets.

use anyhow::{Context, Result};
use serde_json::{Value, json};
use slam_datasets::dataset_info;

use crate::cli::DatasetInfoArgs;

/// Counts the dataset's messages; the JSON has the §7 keys (`kind, scans, odometry, imu,
/// duration_s`) plus `detections` (detection frames, empty ones included where the source
/// has them), `positions`, `skipped` (messages of unknown kinds) and the
/// first and last sensor times.
pub(crate) fn info(args: &DatasetInfoArgs) -> Result<Value> {
    let info = dataset_info(&args.path)
        .with_context(|| format!("reading the dataset at {}", args.path.display()))?;
    Ok(json!({
        "path": args.path.display().to_string(),
        "kind": info.kind.name(),
        "scans": info.scans,
        "odometry": info.odometry,
        "imu": info.imu,
        "detections": info.detections,
        "positions": info.positions,
        "skipped": info.skipped,
        "duration_s": info.duration_s(),
        "first_t": info.first.map(|t| t.to_string()),
        "last_t": info.last.map(|t| t.to_string()),
    }))
}
