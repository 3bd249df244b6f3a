//! Reading the output of `cargo metadata --format-version 1 --no-deps` into [`Member`]s.

use std::path::Path;

use anyhow::{Context as _, Result, bail};
use serde::Deserialize;

use super::{DepKind, Dependency, Member};

/// The part of `cargo metadata` output that tidy reads.
#[derive(Deserialize)]
struct Metadata {
    /// Every package (with `--no-deps`: the workspace members).
    packages: Vec<Package>,
    /// The package ids of the workspace members.
    workspace_members: Vec<String>,
    /// The absolute path of the workspace root.
    workspace_root: String,
}

/// One package of the metadata.
#[derive(Deserialize)]
struct Package {
    /// The package name.
    name: String,
    /// The package id.
    id: String,
    /// The absolute path of its `Cargo.toml`.
    manifest_path: String,
    /// Its dependencies.
    dependencies: Vec<PackageDependency>,
    /// Its build targets.
    targets: Vec<Target>,
}

/// One dependency of a package.
#[derive(Deserialize)]
struct PackageDependency {
    /// The name of the package depended on.
    name: String,
    /// Its source (`registry+...`, `git+...`), `None` for a path dependency.
    source: Option<String>,
    /// `None` (normal), `"dev"` or `"build"`.
    kind: Option<String>,
}

/// One build target of a package.
#[derive(Deserialize)]
struct Target {
    /// Its kinds: `lib`, `bin`, `test`, `bench`, `example`, `custom-build`, ...
    kind: Vec<String>,
    /// The absolute path of its root source file.
    src_path: String,
}

/// The library kinds of a target.
const LIB_KINDS: &[&str] = &["lib", "rlib", "dylib", "cdylib", "staticlib", "proc-macro"];

/// Parses `cargo metadata --format-version 1` JSON into the workspace members (their manifests
/// left empty and `has_readme` false), in the order cargo lists them.
pub(crate) fn parse_metadata(json: &str) -> Result<Vec<Member>> {
    let metadata: Metadata =
        serde_json::from_str(json).context("could not parse the `cargo metadata` output")?;
    let root = Path::new(&metadata.workspace_root);
    let mut members = Vec::new();
    for package in metadata.packages {
        if !metadata.workspace_members.contains(&package.id) {
            continue;
        }
        let manifest = Path::new(&package.manifest_path);
        let dir = manifest.parent().unwrap_or(root);
        let dir = relative(root, dir)
            .with_context(|| format!("workspace member `{}` is outside the root", package.name))?;
        let dependencies = package
            .dependencies
            .into_iter()
            .map(|dep| {
                let kind = match dep.kind.as_deref() {
                    None | Some("normal") => DepKind::Normal,
                    Some("dev") => DepKind::Dev,
                    Some("build") => DepKind::Build,
                    Some(other) => bail!(
                        "`{}` -> `{}`: unknown dependency kind `{other}` in cargo metadata",
                        package.name,
                        dep.name
                    ),
                };
                Ok(Dependency { name: dep.name, kind, is_path: dep.source.is_none() })
            })
            .collect::<Result<Vec<_>>>()?;
        let is_lib = |target: &&Target| target.kind.iter().any(|k| LIB_KINDS.contains(&k.as_str()));
        let is_bin = |target: &&Target| target.kind.iter().any(|k| k == "bin");
        let roots: Vec<&Target> = if package.targets.iter().any(|t| is_lib(&t)) {
            package.targets.iter().filter(is_lib).collect()
        } else {
            package.targets.iter().filter(is_bin).collect()
        };
        let crate_roots = roots
            .into_iter()
            .map(|target| relative(root, Path::new(&target.src_path)))
            .collect::<Result<Vec<_>>>()
            .with_context(|| format!("a crate root of `{}` is outside the root", package.name))?;
        members.push(Member {
            name: package.name,
            dir,
            dependencies,
            crate_roots,
            manifest: toml::Table::new(),
            has_readme: false,
        });
    }
    Ok(members)
}

/// `path` relative to `root`, with `/` separators.
fn relative(root: &Path, path: &Path) -> Result<String> {
    let rel = path
        .strip_prefix(root)
        .with_context(|| format!("`{}` is not inside `{}`", path.display(), root.display()))?;
    let parts: Vec<_> = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect();
    Ok(parts.join("/"))
}
