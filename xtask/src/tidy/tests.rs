//! Tidy on the real workspace, and each check on a synthetic workspace with one planted fault.

use serde_json::{Value, json};

use super::roles::{ROLES, Role};
use super::*;

/// The real workspace keeps every invariant.
#[test]
fn tidy_passes_on_this_workspace() {
    let root = crate::process::workspace_root();
    let workspace = gather(&root).expect("gather the workspace");
    let violations = check_all(&workspace);
    let listed: Vec<String> = violations.iter().map(ToString::to_string).collect();
    assert!(violations.is_empty(), "tidy violations:\n{}", listed.join("\n"));
}

/// The real `cargo metadata` output is read as expected (whatever the other checks find).
#[test]
fn real_metadata_is_read() {
    let root = crate::process::workspace_root();
    let workspace = gather(&root).expect("gather the workspace");
    let xtask = workspace.members.iter().find(|m| m.name == "xtask").expect("xtask is a member");
    assert_eq!(xtask.dir, "xtask");
    assert_eq!(xtask.crate_roots, ["xtask/src/main.rs"]);
    assert!(xtask.has_readme);
    assert!(xtask.dependencies.iter().any(|d| d.name == "anyhow" && !d.is_path));
    assert!(workspace.files.contains_key("xtask/src/tidy/tests.rs"));
    assert!(check_all(&workspace).iter().all(|v| !v.subject.starts_with("xtask")));
}

/// A package in the shape of `cargo metadata --format-version 1 --no-deps`, in `/ws`.
fn package(name: &str, dir: &str, deps: &[(&str, Option<&str>)], lib: bool) -> Value {
    let dependencies: Vec<Value> = deps
        .iter()
        .map(|(dep, kind)| {
            json!({
                "name": dep, "source": null, "req": "*", "kind": kind, "rename": null,
                "optional": false, "uses_default_features": true, "features": [], "target": null,
                "registry": null, "path": format!("/ws/crates/{dep}"),
            })
        })
        .chain(std::iter::once(json!({
            "name": "anyhow", "source": "registry+https://github.com/rust-lang/crates.io-index",
            "req": "^1", "kind": null, "rename": null, "optional": false,
            "uses_default_features": true, "features": [], "target": null, "registry": null,
        })))
        .collect();
    let (kind, file) = if lib { ("lib", "lib.rs") } else { ("bin", "main.rs") };
    let tests = json!({
        "kind": ["test"], "crate_types": ["bin"], "name": "it",
        "src_path": format!("/ws/{dir}/tests/it.rs"), "edition": "2024", "doctest": false,
        "test": true, "doc": false,
    });
    json!({
        "name": name, "version": "0.1.0", "id": format!("path+file:///ws/{dir}#{name}@0.1.0"),
        "source": null, "dependencies": dependencies,
        "targets": [{
            "kind": [kind], "crate_types": [kind], "name": name.replace('-', "_"),
            "src_path": format!("/ws/{dir}/src/{file}"), "edition": "2024", "doctest": lib,
            "test": true, "doc": true,
        }, tests],
        "features": {}, "manifest_path": format!("/ws/{dir}/Cargo.toml"), "edition": "2024",
        "metadata": null, "publish": [],
    })
}

/// Metadata of a workspace with every crate of the role table, each depending on what its role
/// allows: algorithm crates on slam-core and (dev) slam-testkit, slam-cli on all of them.
fn clean_metadata() -> Value {
    let mut packages = Vec::new();
    for (name, role) in ROLES {
        let dir =
            if *role == Role::Tooling { (*name).to_owned() } else { format!("crates/{name}") };
        let deps: Vec<(&str, Option<&str>)> = match role {
            Role::Core | Role::Tooling => vec![],
            Role::Algorithm => vec![("slam-core", None), ("slam-testkit", Some("dev"))],
            Role::TestKit => vec![("slam-core", None)],
            Role::CompositionRoot => ROLES
                .iter()
                .filter(|(_, r)| matches!(r, Role::Core | Role::Algorithm))
                .map(|(dep, _)| (*dep, None))
                .chain([("slam-testkit", Some("dev"))])
                .collect(),
        };
        packages.push(package(name, &dir, &deps, *role != Role::CompositionRoot));
    }
    metadata(packages)
}

/// The metadata document around `packages`.
fn metadata(packages: Vec<Value>) -> Value {
    let ids: Vec<Value> = packages.iter().map(|p| p["id"].clone()).collect();
    json!({
        "packages": packages, "workspace_members": ids, "workspace_default_members": ids,
        "resolve": null, "target_directory": "/ws/target", "version": 1,
        "workspace_root": "/ws", "metadata": null,
    })
}

/// Adds the path dependency `from -> to` of `kind` (`None`, `"dev"`, `"build"`) to `metadata`.
fn add_dependency(metadata: &mut Value, from: &str, to: &str, kind: Option<&str>) {
    let packages = metadata["packages"].as_array_mut().expect("packages");
    let package = packages.iter_mut().find(|p| p["name"] == from).expect("package `from`");
    let deps = package["dependencies"].as_array_mut().expect("dependencies");
    deps.push(json!({
        "name": to, "source": null, "req": "*", "kind": kind, "rename": null, "optional": false,
        "uses_default_features": true, "features": [], "target": null, "registry": null,
        "path": format!("/ws/crates/{to}"),
    }));
}

/// A workspace from `metadata` whose manifests, READMEs and crate roots are all in order.
fn workspace(metadata: &Value) -> Workspace {
    let mut members = parse_metadata(&metadata.to_string()).expect("parse the metadata");
    let mut files = BTreeMap::new();
    for member in &mut members {
        member.manifest = clean_manifest(member).parse().expect("parse the manifest");
        member.has_readme = true;
        for root in &member.crate_roots {
            let text = format!("{}\n\n//! More.\n\npub fn f() {{}}\n", source::README_DOC);
            files.insert(root.clone(), text);
        }
    }
    Workspace { members, files, ..Workspace::default() }
}

/// A manifest for `member` that inherits everything.
fn clean_manifest(member: &Member) -> String {
    let mut text = format!(
        "[package]\nname = \"{}\"\nversion.workspace = true\nedition.workspace = true\n\
         rust-version.workspace = true\n\n[lints]\nworkspace = true\n",
        member.name
    );
    for (kind, table) in [(DepKind::Normal, "dependencies"), (DepKind::Dev, "dev-dependencies")] {
        text.push_str(&format!("\n[{table}]\n"));
        for dep in member.dependencies.iter().filter(|d| d.kind == kind) {
            text.push_str(&format!("{} = {{ workspace = true }}\n", dep.name));
        }
    }
    text
}

/// The (check, subject) of each violation.
fn found(workspace: &Workspace) -> Vec<(Check, String)> {
    check_all(workspace).into_iter().map(|v| (v.check, v.subject)).collect()
}

/// The only violation in `workspace`; fails unless there is exactly one.
fn only_violation(workspace: &Workspace) -> Violation {
    let violations = check_all(workspace);
    assert_eq!(violations.len(), 1, "expected exactly one violation, got {violations:#?}");
    violations.into_iter().next().expect("one violation")
}

/// The only violation after adding `from -> to` (of `kind`) to the clean workspace.
fn dependency_violation(from: &str, to: &str, kind: Option<&str>) -> Violation {
    let mut metadata = clean_metadata();
    add_dependency(&mut metadata, from, to, kind);
    only_violation(&workspace(&metadata))
}

#[test]
fn clean_synthetic_workspace_has_no_violations() {
    assert_eq!(found(&workspace(&clean_metadata())), []);
}

#[test]
fn metadata_is_read_into_members() {
    let members = parse_metadata(&clean_metadata().to_string()).expect("parse");
    assert_eq!(members.len(), ROLES.len());
    let cli = members.iter().find(|m| m.name == "slam-cli").expect("slam-cli");
    assert_eq!(cli.dir, "crates/slam-cli");
    assert_eq!(cli.crate_roots, ["crates/slam-cli/src/main.rs"]);
    let xtask = members.iter().find(|m| m.name == "xtask").expect("xtask");
    assert_eq!(xtask.dir, "xtask");
    assert_eq!(xtask.crate_roots, ["xtask/src/lib.rs"]);
    let deskew = members.iter().find(|m| m.name == "deskew").expect("deskew");
    let deps: Vec<_> = deskew.dependencies.iter().map(|d| (d.name.as_str(), d.kind)).collect();
    assert_eq!(
        deps,
        [
            ("slam-core", DepKind::Normal),
            ("slam-testkit", DepKind::Dev),
            ("anyhow", DepKind::Normal)
        ]
    );
    assert!(!deskew.dependencies[2].is_path);
}

#[test]
fn algorithm_crate_depending_on_another_is_reported() {
    let violation = dependency_violation("deskew", "imu-preint", None);
    assert_eq!(violation.check, Check::Deps);
    assert_eq!(violation.subject, "deskew -> imu-preint (normal dependency)");
    assert!(violation.message.contains("no algorithm crate depends on another"), "{violation}");
}

#[test]
fn algorithm_dev_dependency_on_another_is_reported() {
    let violation = dependency_violation("pgo-core", "lidar-odometry", Some("dev"));
    assert_eq!(violation.subject, "pgo-core -> lidar-odometry (dev-dependency)");
    assert!(violation.message.contains("not even as a dev-dependency"), "{violation}");
}

#[test]
fn pipeline_and_eval_violations_use_their_own_wording() {
    let violation = dependency_violation("slam-pipeline", "deskew", None);
    assert_eq!(violation.subject, "slam-pipeline -> deskew (normal dependency)");
    assert!(violation.message.starts_with("slam-pipeline depends on slam-core only"));
    let violation = dependency_violation("eval", "pgo-core", Some("dev"));
    assert_eq!(violation.subject, "eval -> pgo-core (dev-dependency)");
    assert!(violation.message.contains("it never depends on the algorithm crates"));
}

#[test]
fn core_depending_on_a_workspace_crate_is_reported() {
    let violation = dependency_violation("slam-core", "slam-testkit", None);
    assert_eq!(violation.subject, "slam-core -> slam-testkit (normal dependency)");
    assert!(violation.message.starts_with("slam-core depends on no workspace crate"));
    let violation = dependency_violation("slam-core", "deskew", Some("dev"));
    assert_eq!(violation.subject, "slam-core -> deskew (dev-dependency)");
    assert!(violation.message.starts_with("slam-core depends on no workspace crate"));
}

#[test]
fn core_may_dev_depend_on_the_testkit() {
    let mut metadata = clean_metadata();
    add_dependency(&mut metadata, "slam-core", "slam-testkit", Some("dev"));
    assert_eq!(found(&workspace(&metadata)), []);
}

#[test]
fn testkit_as_normal_dependency_is_reported() {
    let violation = dependency_violation("slam-cli", "slam-testkit", None);
    assert_eq!(violation.subject, "slam-cli -> slam-testkit (normal dependency)");
    assert!(violation.message.contains("dev-only"), "{violation}");
    let violation = dependency_violation("rfs-cbmember", "slam-testkit", Some("build"));
    assert_eq!(violation.subject, "rfs-cbmember -> slam-testkit (build-dependency)");
    assert!(violation.message.contains("dev-only"), "{violation}");
}

#[test]
fn testkit_depending_on_an_algorithm_crate_is_reported() {
    let violation = dependency_violation("slam-testkit", "slam-sim", None);
    assert_eq!(violation.subject, "slam-testkit -> slam-sim (normal dependency)");
    assert!(violation.message.starts_with("slam-testkit depends only on slam-core"));
}

#[test]
fn xtask_depending_on_a_workspace_crate_is_reported() {
    let violation = dependency_violation("xtask", "slam-core", None);
    assert_eq!(violation.subject, "xtask -> slam-core (normal dependency)");
    assert!(violation.message.starts_with("xtask depends on no workspace crate"));
    let violation = dependency_violation("slam-cli", "xtask", Some("dev"));
    assert_eq!(violation.subject, "slam-cli -> xtask (dev-dependency)");
    let violation = dependency_violation("slam-datasets", "slam-cli", None);
    assert_eq!(violation.subject, "slam-datasets -> slam-cli (normal dependency)");
    assert!(violation.message.starts_with("algorithm crates depend only on slam-core"));
}

#[test]
fn registry_crate_named_like_a_member_is_not_a_workspace_dependency() {
    let mut metadata = clean_metadata();
    add_dependency(&mut metadata, "slam-core", "eval", None);
    let packages = metadata["packages"].as_array_mut().expect("packages");
    let core = packages.iter_mut().find(|p| p["name"] == "slam-core").expect("slam-core");
    let deps = core["dependencies"].as_array_mut().expect("dependencies");
    let eval = deps.last_mut().expect("the added dependency");
    eval["source"] = json!("registry+https://github.com/rust-lang/crates.io-index");
    eval["path"] = Value::Null;
    assert_eq!(found(&workspace(&metadata)), []);
}

#[test]
fn unknown_member_is_reported() {
    let mut metadata = clean_metadata();
    let utils = package("slam-utils", "crates/slam-utils", &[("slam-core", None)], true);
    metadata["packages"].as_array_mut().expect("packages").push(utils);
    let metadata = self::metadata(metadata["packages"].as_array().expect("packages").clone());
    let violation = only_violation(&workspace(&metadata));
    assert_eq!(violation.check, Check::Roles);
    assert_eq!(violation.subject, "slam-utils");
    assert!(violation.message.contains("add it to the role table"), "{violation}");
    assert!(violation.message.contains("xtask/src/tidy/roles.rs"), "{violation}");
}

#[test]
fn member_outside_its_folder_is_reported() {
    let mut metadata = clean_metadata();
    let packages = metadata["packages"].as_array_mut().expect("packages");
    packages.retain(|p| p["name"] != "eval");
    packages.push(package("eval", "crates/evaluation", &[("slam-core", None)], true));
    let metadata = self::metadata(packages.clone());
    let violation = only_violation(&workspace(&metadata));
    assert_eq!((violation.check, violation.subject.as_str()), (Check::Layout, "eval"));
}

#[test]
fn missing_readme_include_is_reported() {
    let mut workspace = workspace(&clean_metadata());
    workspace.files.insert("crates/deskew/src/lib.rs".to_owned(), "//! Deskew.\n".to_owned());
    let violation = only_violation(&workspace);
    assert_eq!(violation.check, Check::Docs);
    assert_eq!(violation.subject, "crates/deskew/src/lib.rs");
    assert!(violation.message.contains(r#"include_str!("../README.md")"#), "{violation}");
}

#[test]
fn missing_readme_is_reported() {
    let mut workspace = workspace(&clean_metadata());
    let member = workspace.members.iter_mut().find(|m| m.name == "slam-cli").expect("slam-cli");
    member.has_readme = false;
    let violation = only_violation(&workspace);
    assert_eq!(
        (violation.check, violation.subject.as_str()),
        (Check::Docs, "crates/slam-cli/README.md")
    );
}

#[test]
fn planted_markers_are_reported_with_their_lines() {
    let mut workspace = workspace(&clean_metadata());
    let debug = concat!("    db", "g!(x);");
    let text = format!("fn f(x: u8) {{\n    let _ = x;\n{debug}\n}}\n");
    workspace.files.insert("crates/eval/tests/it.rs".to_owned(), text);
    let violation = only_violation(&workspace);
    assert_eq!(violation.check, Check::Markers);
    assert_eq!(violation.subject, "crates/eval/tests/it.rs:3");

    let mut others = self::workspace(&clean_metadata());
    let text =
        format!("{}\n{}\nfn t() {{}}\n", concat!("// to", "do!()"), concat!("#[", "ignore]"));
    others.files.insert("xtask/src/x.rs".to_owned(), text);
    let subjects: Vec<_> = found(&others).into_iter().map(|(_, subject)| subject).collect();
    assert_eq!(subjects, ["xtask/src/x.rs:1", "xtask/src/x.rs:2"]);
}

#[test]
fn core_file_access_is_reported() {
    let mut workspace = workspace(&clean_metadata());
    let text =
        "//! Core.\n/// Never uses std::fs.\npub fn f() {\n    let _ = std::fs::read(\"x\");\n}\n";
    workspace.files.insert("crates/slam-core/src/io.rs".to_owned(), text.to_owned());
    let violation = only_violation(&workspace);
    assert_eq!(violation.check, Check::CoreIo);
    assert_eq!(violation.subject, "crates/slam-core/src/io.rs:4");
    assert!(violation.message.contains("`std::fs`"), "{violation}");
    // The same text in another crate is fine.
    let mut workspace = self::workspace(&clean_metadata());
    workspace.files.insert("crates/slam-datasets/src/io.rs".to_owned(), text.to_owned());
    assert_eq!(found(&workspace), []);
}

#[test]
fn printing_in_library_crates_is_reported() {
    let text = "pub fn f() {\n    println!(\"x\");\n}\n\n#[cfg(test)]\nmod tests {\n    \
                #[test]\n    fn t() {\n        eprintln!(\"fine\");\n    }\n}\n";
    let mut workspace = workspace(&clean_metadata());
    workspace.files.insert("crates/pgo-core/src/solve.rs".to_owned(), text.to_owned());
    workspace.files.insert("crates/slam-cli/src/run.rs".to_owned(), text.to_owned());
    workspace.files.insert("crates/pgo-core/tests/it.rs".to_owned(), text.to_owned());
    workspace.files.insert("crates/pgo-core/src/tests.rs".to_owned(), text.to_owned());
    let lib = format!("{}\n#[cfg(test)]\nmod tests;\n", source::README_DOC);
    workspace.files.insert("crates/pgo-core/src/lib.rs".to_owned(), lib);
    let violation = only_violation(&workspace);
    assert_eq!(violation.check, Check::Printing);
    assert_eq!(violation.subject, "crates/pgo-core/src/solve.rs:2");
}

#[test]
fn manifests_that_do_not_inherit_are_reported() {
    let mut workspace = workspace(&clean_metadata());
    let member = workspace.members.iter_mut().find(|m| m.name == "slam-sim").expect("slam-sim");
    member.manifest = "[package]\nname = \"slam-sim\"\nversion = \"0.2.0\"\n\
                       edition.workspace = true\n\n[dependencies]\nslam-core = { path = \"../slam-core\" }\n\
                       rand = \"0.9\"\nserde = { workspace = true, features = [\"derive\"] }\n\n\
                       [target.'cfg(unix)'.dev-dependencies]\nlibc = \"0.2\"\n"
        .parse()
        .expect("manifest");
    let violations = check_all(&workspace);
    let messages: Vec<&str> = violations.iter().map(|v| v.message.as_str()).collect();
    assert!(violations.iter().all(|v| v.check == Check::Manifest), "{violations:#?}");
    assert!(violations.iter().all(|v| v.subject == "crates/slam-sim/Cargo.toml"));
    assert_eq!(messages.len(), 6, "{messages:#?}");
    for expected in [
        "must have `[lints]` with `workspace = true`",
        "`package.version` must be `version.workspace = true`",
        "`package.rust-version` must be `rust-version.workspace = true`",
        "dependency `slam-core` in `[dependencies]` must be",
        "dependency `rand` in `[dependencies]` must be",
        "dependency `libc` in `[target.'cfg(unix)'.dev-dependencies]` must be",
    ] {
        assert!(
            messages.iter().any(|m| m.starts_with(expected)),
            "no `{expected}` in {messages:#?}"
        );
    }
}

#[test]
fn violations_are_all_reported_together() {
    let mut metadata = clean_metadata();
    add_dependency(&mut metadata, "deskew", "imu-preint", None);
    add_dependency(&mut metadata, "xtask", "slam-core", Some("build"));
    let mut workspace = workspace(&metadata);
    workspace.files.insert("crates/deskew/src/lib.rs".to_owned(), String::new());
    let subjects = found(&workspace);
    assert_eq!(
        subjects,
        [
            (Check::Deps, "deskew -> imu-preint (normal dependency)".to_owned()),
            (Check::Deps, "xtask -> slam-core (build-dependency)".to_owned()),
            (Check::Docs, "crates/deskew/src/lib.rs".to_owned()),
        ]
    );
}

#[test]
fn hand_edited_accuracy_table_in_the_readme_is_reported() {
    let results = r#"{"git_commit": "abc", "limits_file": "limits.toml", "config": null,
        "passed": true, "wall_s": 1.0, "self_test": null, "cases": [{"name": "office",
        "dataset": "sim:office", "relations": null, "status": "pass", "message": null,
        "metrics": {"ate_rmse_m": {"value": 0.04, "max": 0.05, "measured": 0.04, "note": null,
        "ok": true}}, "run": null}]}"#;
    let table = crate::gate::table_of(results, "gate.json").expect("render");
    assert!(table.contains("| office | `sim:office` | 0.0400 ≤ 0.0500 | - | - | ok |"), "{table}");
    let mut workspace = workspace(&clean_metadata());
    workspace.gate_results = Some(results.to_owned());
    let block = |table: &str| {
        format!("# x\n\n<!-- accuracy-gate:begin -->\n{table}<!-- accuracy-gate:end -->\n")
    };
    workspace.readme = Some("# no table\n".to_owned());
    assert_eq!(found(&workspace), []);
    workspace.readme = Some(block(&table));
    assert_eq!(found(&workspace), []);

    workspace.readme = Some(block(&table.replace("0.0400", "0.0300")));
    let violation = only_violation(&workspace);
    assert_eq!((violation.check, violation.subject.as_str()), (Check::GateTable, "README.md"));
    assert!(violation.message.contains("cargo xtask gate --write-readme"), "{violation}");

    workspace.readme = Some(block(&table));
    workspace.gate_results = None;
    let violation = only_violation(&workspace);
    assert!(violation.message.contains("docs/results/gate.json does not exist"), "{violation}");
}
