//! Building the real [`Workspace`]: `cargo metadata`, the member manifests and READMEs, and the
//! Rust files of the repository.

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::path::Path;

use anyhow::{Context as _, Result};

use super::{Workspace, parse_metadata};
use crate::process;

/// Gathers the workspace rooted at `root`.
pub(crate) fn gather(root: &Path) -> Result<Workspace> {
    let json = process::stdout_of(&mut process::cargo(
        root,
        ["metadata", "--format-version", "1", "--no-deps", "--locked"],
    ))?;
    let mut members = parse_metadata(&json)?;
    for member in &mut members {
        let manifest_path = root.join(&member.dir).join("Cargo.toml");
        let text = std::fs::read_to_string(&manifest_path)
            .with_context(|| format!("could not read {}", manifest_path.display()))?;
        member.manifest =
            text.parse().with_context(|| format!("could not parse {}", manifest_path.display()))?;
        member.has_readme = root.join(&member.dir).join("README.md").is_file();
    }

    let mut files = BTreeMap::new();
    let crate_roots = members.iter().flat_map(|m| m.crate_roots.iter().cloned());
    for path in rust_files(root)?.into_iter().chain(crate_roots) {
        if files.contains_key(&path) {
            continue;
        }
        match std::fs::read_to_string(root.join(&path)) {
            Ok(text) => {
                files.insert(path, text);
            }
            // Deleted but still in the index, or a crate root that does not exist (which the
            // docs check reports).
            Err(err) if err.kind() == ErrorKind::NotFound => {}
            Err(err) => return Err(err).with_context(|| format!("could not read {path}")),
        }
    }
    let readme = read_optional(&root.join(crate::gate::README_FILE))?;
    let gate_results = read_optional(&root.join(crate::gate::RESULTS_FILE))?;
    Ok(Workspace { members, files, readme, gate_results })
}

/// The text of `path`, `None` if it does not exist.
fn read_optional(path: &Path) -> Result<Option<String>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(Some(text)),
        Err(err) if err.kind() == ErrorKind::NotFound => Ok(None),
        Err(err) => Err(err).with_context(|| format!("could not read {}", path.display())),
    }
}

/// The Rust files of the repository relative to `root`: the files git tracks plus the untracked
/// ones it does not ignore (so new files are checked before their first commit); outside a git
/// repository, every `.rs` file under `crates/` and `xtask/` except in `target/` and hidden
/// folders.
fn rust_files(root: &Path) -> Result<Vec<String>> {
    let mut command = process::git(
        root,
        ["ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", "*.rs"],
    );
    let listed = command.stderr(std::process::Stdio::null()).output();
    if let Ok(output) = listed
        && output.status.success()
    {
        let text = String::from_utf8(output.stdout).context("`git ls-files` printed non-UTF-8")?;
        let mut paths: Vec<String> =
            text.split('\0').filter(|p| !p.is_empty()).map(str::to_owned).collect();
        paths.sort();
        paths.dedup();
        return Ok(paths);
    }
    let mut paths = Vec::new();
    for top in ["crates", "xtask"] {
        walk(root, top, &mut paths)?;
    }
    paths.sort();
    Ok(paths)
}

/// Adds the `.rs` files under `root/rel` (recursively, skipping `target/` and hidden folders)
/// to `paths`, relative to `root` with `/` separators.
fn walk(root: &Path, rel: &str, paths: &mut Vec<String>) -> Result<()> {
    let dir = root.join(rel);
    let entries = match std::fs::read_dir(&dir) {
        Ok(entries) => entries,
        Err(err) if err.kind() == ErrorKind::NotFound => return Ok(()),
        Err(err) => return Err(err).with_context(|| format!("could not list {}", dir.display())),
    };
    for entry in entries {
        let entry = entry.with_context(|| format!("could not list {}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let child = format!("{rel}/{name}");
        let file_type = entry.file_type().with_context(|| format!("could not stat {child}"))?;
        if file_type.is_dir() {
            if name != "target" && !name.starts_with('.') {
                walk(root, &child, paths)?;
            }
        } else if name.ends_with(".rs") {
            paths.push(child);
        }
    }
    Ok(())
}
