//! `cargo xtask tidy`: the architecture invariants of architecture.md §3, checked mechanically.
//!
//! The checks are pure functions over a [`Workspace`] (crates, dependencies, manifests and source
//! texts), so the tests can run them on synthetic workspaces; [`gather()`] builds the real one from
//! `cargo metadata`, the manifests and the Rust files of the repository.

mod deps;
mod gather;
mod manifest;
mod metadata;
mod roles;
mod source;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::fmt;

use anyhow::{Result, bail};

pub(crate) use gather::gather;
pub(crate) use metadata::parse_metadata;

/// Everything the checks look at.
#[derive(Clone, Debug, Default)]
pub(crate) struct Workspace {
    /// The workspace members.
    pub(crate) members: Vec<Member>,
    /// The Rust files of the repository and the crate roots, by path relative to the workspace
    /// root (with `/` separators), with their contents.
    pub(crate) files: BTreeMap<String, String>,
    /// The top `README.md`, if there is one.
    pub(crate) readme: Option<String>,
    /// `docs/results/gate.json`, if there is one.
    pub(crate) gate_results: Option<String>,
}

/// One workspace member.
#[derive(Clone, Debug)]
pub(crate) struct Member {
    /// The package name.
    pub(crate) name: String,
    /// Its directory relative to the workspace root, with `/` separators (`""` for the root).
    pub(crate) dir: String,
    /// Its dependencies of every kind, as `cargo metadata` lists them.
    pub(crate) dependencies: Vec<Dependency>,
    /// Its crate roots relative to the workspace root: the library's, or each binary's when
    /// there is no library.
    pub(crate) crate_roots: Vec<String>,
    /// Its parsed `Cargo.toml` (empty until [`gather()`] fills it in).
    pub(crate) manifest: toml::Table,
    /// Whether `README.md` exists in its directory.
    pub(crate) has_readme: bool,
}

/// One dependency of a member.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Dependency {
    /// The name of the package depended on (not the `package = ...` rename).
    pub(crate) name: String,
    /// Normal, dev or build.
    pub(crate) kind: DepKind,
    /// Whether it is a path dependency (no registry or git source), which is how workspace
    /// members depend on each other.
    pub(crate) is_path: bool,
}

/// The kind of a dependency.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum DepKind {
    /// `[dependencies]`.
    Normal,
    /// `[dev-dependencies]`.
    Dev,
    /// `[build-dependencies]`.
    Build,
}

impl fmt::Display for DepKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Normal => "normal dependency",
            Self::Dev => "dev-dependency",
            Self::Build => "build-dependency",
        })
    }
}

/// Which check found a violation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Check {
    /// Every member has a role in the role table.
    Roles,
    /// Flat `crates/`, folder name == package name.
    Layout,
    /// The dependency rules between workspace members.
    Deps,
    /// Lints, package fields and dependency versions inherited from the workspace.
    Manifest,
    /// A README.md that is the crate doc.
    Docs,
    /// No unfinished-work or debugging markers in any Rust file.
    Markers,
    /// `slam-core` opens no file and runs no process.
    CoreIo,
    /// Library crates do not print.
    Printing,
    /// The README's accuracy table is generated from docs/results/gate.json.
    GateTable,
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Roles => "roles",
            Self::Layout => "layout",
            Self::Deps => "deps",
            Self::Manifest => "manifest",
            Self::Docs => "docs",
            Self::Markers => "markers",
            Self::CoreIo => "core-io",
            Self::Printing => "printing",
            Self::GateTable => "gate-table",
        })
    }
}

/// One broken invariant.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Violation {
    /// The check that found it.
    pub(crate) check: Check,
    /// What is wrong: a crate, a dependency edge (`a -> b (dev-dependency)`) or `file:line`.
    pub(crate) subject: String,
    /// The rule that is broken and what to do.
    pub(crate) message: String,
}

impl Violation {
    /// A violation found by `check` at `subject`.
    pub(crate) fn new(
        check: Check,
        subject: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self { check, subject: subject.into(), message: message.into() }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}] {}: {}", self.check, self.subject, self.message)
    }
}

/// Runs every check on `workspace`; the violations in a stable order (by check, then subject).
pub(crate) fn check_all(workspace: &Workspace) -> Vec<Violation> {
    let mut violations = Vec::new();
    violations.extend(check_roles(&workspace.members));
    violations.extend(deps::check(&workspace.members));
    for member in &workspace.members {
        violations.extend(manifest::check(member));
    }
    violations.extend(source::check_docs(workspace));
    violations.extend(source::check_markers(&workspace.files));
    violations.extend(source::check_core_io(workspace));
    violations.extend(source::check_printing(workspace));
    violations.extend(check_gate_table(workspace));
    violations.sort();
    violations.dedup();
    violations
}

/// Every member must be in the role table and live where its name says.
fn check_roles(members: &[Member]) -> Vec<Violation> {
    let mut violations = Vec::new();
    for member in members {
        let role = roles::role_of(&member.name);
        if role.is_none() {
            violations.push(Violation::new(
                Check::Roles,
                &member.name,
                format!(
                    "workspace member has no role: add it to the role table `ROLES` in {}",
                    roles::ROLES_FILE
                ),
            ));
        }
        let expected = roles::expected_dir(&member.name, role);
        if member.dir != expected {
            violations.push(Violation::new(
                Check::Layout,
                &member.name,
                format!(
                    "lives in `{}/` but must live in `{expected}/` (flat crates/, folder name == \
                     package name)",
                    member.dir
                ),
            ));
        }
    }
    violations
}

/// The block between the accuracy-gate markers of the top README, if it has them, must be the
/// table `cargo xtask gate table docs/results/gate.json` prints.
fn check_gate_table(workspace: &Workspace) -> Option<Violation> {
    let readme = workspace.readme.as_deref()?;
    let err = crate::gate::check_readme(readme, workspace.gate_results.as_deref()).err()?;
    Some(Violation::new(Check::GateTable, crate::gate::README_FILE, format!("{err:#}")))
}

/// `cargo xtask tidy`: gathers the workspace, runs every check, prints every violation on
/// stdout; an error if there is any.
pub(crate) fn run() -> Result<()> {
    let root = crate::process::workspace_root();
    let workspace = gather(&root)?;
    let violations = check_all(&workspace);
    if violations.is_empty() {
        eprintln!(
            "tidy: {} workspace members, {} Rust files: no violations",
            workspace.members.len(),
            workspace.files.len()
        );
        return Ok(());
    }
    for violation in &violations {
        println!("{violation}");
    }
    bail!(
        "tidy found {} violation(s) in {} workspace members and {} Rust files",
        violations.len(),
        workspace.members.len(),
        workspace.files.len()
    )
}
