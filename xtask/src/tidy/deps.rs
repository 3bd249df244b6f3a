//! The dependency rules between workspace members (architecture.md §3), over every dependency
//! kind.

use std::collections::BTreeSet;

use super::roles::{Role, role_of};
use super::{Check, DepKind, Member, Violation};

/// The rule that `slam-testkit` is only ever a dev-dependency.
const TESTKIT_DEV_ONLY: &str = "slam-testkit is dev-only: it may only ever be a dev-dependency";

/// Checks every dependency of every member on another member; one violation per broken edge
/// (`from -> to`, kind). Members without a role are reported by the role check and skipped here.
pub(crate) fn check(members: &[Member]) -> Vec<Violation> {
    let names: BTreeSet<&str> = members.iter().map(|m| m.name.as_str()).collect();
    let mut edges = BTreeSet::new();
    for member in members {
        for dep in &member.dependencies {
            if dep.is_path && names.contains(dep.name.as_str()) && dep.name != member.name {
                edges.insert((member.name.as_str(), dep.name.as_str(), dep.kind));
            }
        }
    }
    let mut violations = Vec::new();
    for (from, to, kind) in edges {
        let (Some(from_role), Some(to_role)) = (role_of(from), role_of(to)) else {
            continue;
        };
        if let Some(rule) = broken_rule(from, from_role, to_role, kind) {
            violations.push(Violation::new(Check::Deps, format!("{from} -> {to} ({kind})"), rule));
        }
    }
    violations
}

/// The rule that a dependency of `from` (with role `from_role`) on a crate with role `to_role`
/// breaks, if any.
fn broken_rule(from: &str, from_role: Role, to_role: Role, kind: DepKind) -> Option<&'static str> {
    use Role::{Algorithm, CompositionRoot, Core, TestKit, Tooling};
    let testkit_misuse = to_role == TestKit && kind != DepKind::Dev;
    match (from_role, to_role) {
        // slam-core's integration tests use the test kit (which depends on slam-core); a
        // dev-dependency cannot leak into the library, so this is the one edge allowed.
        (Core, TestKit) if kind == DepKind::Dev => None,
        (Core, _) => Some(
            "slam-core depends on no workspace crate, except slam-testkit as a dev-dependency \
             (it holds the vocabulary and interfaces only)",
        ),
        (Tooling, _) => Some("xtask depends on no workspace crate (it runs the `slam` binary)"),
        (TestKit, Core) => None,
        (TestKit, _) => Some("slam-testkit depends only on slam-core"),
        (_, TestKit) if testkit_misuse => Some(TESTKIT_DEV_ONLY),
        (Algorithm, Core | TestKit) => None,
        (Algorithm, Algorithm | CompositionRoot | Tooling) => Some(match from {
            "slam-pipeline" => "slam-pipeline depends on slam-core only (architecture.md §3)",
            "eval" => {
                "eval evaluates any trajectory file; it never depends on the algorithm crates \
                 (architecture.md §3)"
            }
            _ if to_role == Algorithm => {
                "no algorithm crate depends on another algorithm crate, not even as a \
                 dev-dependency; only slam-cli wires them together (architecture.md §3)"
            }
            _ => {
                "algorithm crates depend only on slam-core, plus slam-testkit as a \
                 dev-dependency (architecture.md §3)"
            }
        }),
        (CompositionRoot, Tooling) => Some("slam-cli may depend on any crate except xtask"),
        (CompositionRoot, _) => None,
    }
}
