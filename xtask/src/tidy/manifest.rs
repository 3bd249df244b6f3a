//! Member manifests inherit from the workspace: lints, `version`/`edition`/`rust-version`, and
//! every dependency (so each external version is written once, in the root `Cargo.toml`).

use toml::{Table, Value};

use super::{Check, Member, Violation};

/// The package fields that must be `field.workspace = true`.
const INHERITED_FIELDS: &[&str] = &["version", "edition", "rust-version"];

/// The dependency tables of a manifest (cargo still accepts the underscore spellings).
const DEPENDENCY_TABLES: &[&str] = &[
    "dependencies",
    "dev-dependencies",
    "build-dependencies",
    "dev_dependencies",
    "build_dependencies",
];

/// Checks the manifest of `member`.
pub(crate) fn check(member: &Member) -> Vec<Violation> {
    let path = if member.dir.is_empty() {
        "Cargo.toml".to_owned()
    } else {
        format!("{}/Cargo.toml", member.dir)
    };
    let manifest = &member.manifest;
    let mut violations = Vec::new();
    let mut violation = |message: String| {
        violations.push(Violation::new(Check::Manifest, &path, message));
    };

    let lints_inherited = manifest
        .get("lints")
        .and_then(Value::as_table)
        .is_some_and(|lints| lints.get("workspace") == Some(&Value::Boolean(true)));
    if !lints_inherited {
        violation("must have `[lints]` with `workspace = true`".to_owned());
    }

    let package = manifest.get("package").and_then(Value::as_table);
    for field in INHERITED_FIELDS {
        if !package.and_then(|p| p.get(*field)).is_some_and(is_inherited) {
            violation(format!("`package.{field}` must be `{field}.workspace = true`"));
        }
    }

    for (table_name, deps) in dependency_tables(manifest) {
        for (dep, spec) in deps {
            if !is_inherited(spec) {
                violation(format!(
                    "dependency `{dep}` in `[{table_name}]` must be `{dep} = {{ workspace = true }}` \
                     (add its version or path to `[workspace.dependencies]` in the root Cargo.toml)"
                ));
            }
        }
    }
    violations
}

/// Whether a field or dependency specification is a table with `workspace = true`.
fn is_inherited(value: &Value) -> bool {
    value.as_table().is_some_and(|t| t.get("workspace") == Some(&Value::Boolean(true)))
}

/// Every dependency table of `manifest` with its name as written in messages, including the
/// target-specific ones (`target.'cfg(unix)'.dependencies`).
fn dependency_tables(manifest: &Table) -> Vec<(String, &Table)> {
    let mut tables = Vec::new();
    for name in DEPENDENCY_TABLES {
        if let Some(table) = manifest.get(*name).and_then(Value::as_table) {
            tables.push(((*name).to_owned(), table));
        }
    }
    let targets = manifest.get("target").and_then(Value::as_table).into_iter().flatten();
    for (target, spec) in targets {
        for name in DEPENDENCY_TABLES {
            if let Some(table) = spec.get(*name).and_then(Value::as_table) {
                tables.push((format!("target.'{target}'.{name}"), table));
            }
        }
    }
    tables
}
