//! The shared datasets (`$SLAM_DATA`, by default `../shared/datasets` beside the checkout) as
//! tests find them.
//!
//! A test that needs a dataset asks [`dataset`] for it and skips, printing the returned
//! [`Skip`], when it is absent, so that the suite runs on a machine without the data:
//!
//! ```no_run
//! let root = match slam_testkit::dataset("g2o") {
//!     Ok(root) => root,
//!     Err(skip) => return eprintln!("{skip}"),
//! };
//! # let _ = root;
//! ```
//! Where the data must be there
//! (CI: `cargo xtask ci` sets `SLAM_REQUIRE_DATA=1`) a missing dataset is a failure instead,
//! so that a test cannot pass by skipping.

use std::path::PathBuf;

/// The datasets directory: `$SLAM_DATA` if set, else `../shared/datasets` relative to the
/// workspace root (found from this crate's manifest directory).
pub fn data_root() -> PathBuf {
    match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    }
}

/// Why a test that needs a dataset is skipped: the dataset is not where it was looked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Skip {
    /// The dataset asked for, relative to the root.
    pub relative: String,
    /// The root it was looked for under.
    pub root: PathBuf,
}

impl std::fmt::Display for Skip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "skipped: no {} under {} (set SLAM_DATA)", self.relative, self.root.display())
    }
}

/// The dataset root if `relative` (a file or directory under it, e.g. `"g2o"` or
/// `"imu/imu_seed0_10s.csv"`) exists there; otherwise the [`Skip`] to print.
///
/// # Panics
///
/// If the dataset is missing and the environment variable `SLAM_REQUIRE_DATA` is set (to
/// anything but `0`): a run that requires the data must not pass by skipping.
pub fn dataset(relative: &str) -> Result<PathBuf, Skip> {
    let root = data_root();
    if root.join(relative).exists() {
        return Ok(root);
    }
    let required = std::env::var_os("SLAM_REQUIRE_DATA").is_some_and(|v| v != "0");
    assert!(
        !required,
        "dataset {relative} not found under {} (SLAM_REQUIRE_DATA is set; set SLAM_DATA)",
        root.display()
    );
    Err(Skip { relative: relative.to_owned(), root })
}
