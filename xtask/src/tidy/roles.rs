//! The role of every workspace crate: the one table the dependency rules are stated over.

use std::fmt;

/// What a workspace crate is for; the dependency rules are stated over roles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Role {
    /// `slam-core`: vocabulary and interfaces; depends on no workspace crate.
    Core,
    /// An algorithm or library crate: depends on `slam-core` only (and `slam-testkit` as a
    /// dev-dependency), never on another algorithm crate.
    Algorithm,
    /// `slam-testkit`: dev-only test helpers; depends on `slam-core` only and is only ever a
    /// dev-dependency.
    TestKit,
    /// `slam-cli`: the composition root that wires the algorithm crates together.
    CompositionRoot,
    /// `xtask`: project automation; depends on no workspace crate.
    Tooling,
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Core => "core",
            Self::Algorithm => "algorithm crate",
            Self::TestKit => "dev-only test kit",
            Self::CompositionRoot => "composition root",
            Self::Tooling => "tooling",
        })
    }
}

/// Every workspace crate and its role. A new crate is added here, in the same change that adds
/// it to the workspace.
pub(crate) const ROLES: &[(&str, Role)] = &[
    ("slam-core", Role::Core),
    ("imu-preint", Role::Algorithm),
    ("deskew", Role::Algorithm),
    ("rfs-cbmember", Role::Algorithm),
    ("pgo-core", Role::Algorithm),
    ("lidar-odometry", Role::Algorithm),
    ("slam-pipeline", Role::Algorithm),
    ("eval", Role::Algorithm),
    ("slam-datasets", Role::Algorithm),
    ("slam-sim", Role::Algorithm),
    ("slam-testkit", Role::TestKit),
    ("slam-cli", Role::CompositionRoot),
    ("xtask", Role::Tooling),
];

/// Where [`ROLES`] is, for the message that asks to extend it.
pub(crate) const ROLES_FILE: &str = file!();

/// The role of the crate `name`, if it is in [`ROLES`].
pub(crate) fn role_of(name: &str) -> Option<Role> {
    ROLES.iter().find(|(crate_name, _)| *crate_name == name).map(|(_, role)| *role)
}

/// The directory, relative to the workspace root, where the crate `name` must live: flat
/// `crates/`, folder name == package name; `xtask` at the root.
pub(crate) fn expected_dir(name: &str, role: Option<Role>) -> String {
    if role == Some(Role::Tooling) { name.to_owned() } else { format!("crates/{name}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn role_table_has_no_duplicates_and_names_this_file() {
        for (index, (name, _)) in ROLES.iter().enumerate() {
            assert!(
                ROLES[index + 1..].iter().all(|(other, _)| other != name),
                "`{name}` is in the role table twice"
            );
        }
        assert_eq!(role_of("xtask"), Some(Role::Tooling));
        assert_eq!(role_of("slam-utils"), None);
        assert!(ROLES_FILE.ends_with("roles.rs"), "{ROLES_FILE}");
        assert!(crate::process::workspace_root().join(ROLES_FILE).is_file(), "{ROLES_FILE}");
    }
}
