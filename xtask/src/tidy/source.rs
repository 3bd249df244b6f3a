//! Checks over source texts: crate docs, forbidden markers, file and process access in
//! `slam-core`, printing in library crates.

use std::collections::{BTreeMap, BTreeSet};

use super::roles::{Role, role_of};
use super::{Check, Member, Violation, Workspace};

/// Markers of unfinished work or debugging that no Rust file may contain. Each is split in two
/// so that this file does not contain it.
const FORBIDDEN_MARKERS: &[&str] = &[
    concat!("to", "do!("),
    concat!("unimple", "mented!("),
    concat!("db", "g!("),
    concat!("#[", "ignore"),
];

/// What `slam-core` must not mention: it opens no file, runs no process, reads no environment.
const CORE_IO: &[&str] =
    &["std::fs", "File::open", "File::create", "std::process", "std::net", "std::env::var"];

/// What library crates must not call: they report through return values, not by printing.
const PRINTING: &[&str] = &["println!(", "eprintln!(", "print!(", "eprint!("];

/// The attribute of test-only items.
const CFG_TEST: &str = "#[cfg(test)]";

/// The line that makes the README the crate doc, for a crate root next to `src/`'s parent.
pub(super) const README_DOC: &str = r#"#![doc = include_str!("../README.md")]"#;

/// Every member has a README.md, and each of its crate roots includes it as the crate doc.
pub(crate) fn check_docs(workspace: &Workspace) -> Vec<Violation> {
    let mut violations = Vec::new();
    for member in &workspace.members {
        if !member.has_readme {
            violations.push(Violation::new(
                Check::Docs,
                join(&member.dir, "README.md"),
                format!("`{}` has no README.md (it is the crate doc)", member.name),
            ));
        }
        for root in &member.crate_roots {
            let expected = readme_doc_line(&member.dir, root);
            let Some(text) = workspace.files.get(root) else {
                violations.push(Violation::new(
                    Check::Docs,
                    root,
                    format!("crate root of `{}` not found", member.name),
                ));
                continue;
            };
            let wanted = squeeze(&expected);
            if !text.lines().any(|line| squeeze(line) == wanted) {
                violations.push(Violation::new(
                    Check::Docs,
                    root,
                    format!("crate root must contain `{expected}`, so the README is the crate doc"),
                ));
            }
        }
    }
    violations
}

/// No Rust file contains a forbidden marker (see [`FORBIDDEN_MARKERS`]); one violation per line.
pub(crate) fn check_markers(files: &BTreeMap<String, String>) -> Vec<Violation> {
    let mut violations = Vec::new();
    for (path, text) in files {
        for (index, line) in text.lines().enumerate() {
            let found: Vec<&str> =
                FORBIDDEN_MARKERS.iter().copied().filter(|m| mentions(line, m)).collect();
            if !found.is_empty() {
                violations.push(Violation::new(
                    Check::Markers,
                    format!("{path}:{}", index + 1),
                    format!(
                        "contains {}: finish the work, use a finite test or a proptest, or \
                         remove the debugging aid",
                        quoted_list(&found)
                    ),
                ));
            }
        }
    }
    violations
}

/// `slam-core`'s `src/` mentions none of [`CORE_IO`] outside comment lines.
pub(crate) fn check_core_io(workspace: &Workspace) -> Vec<Violation> {
    let mut violations = Vec::new();
    let core = workspace.members.iter().filter(|m| role_of(&m.name) == Some(Role::Core));
    for member in core {
        for (path, text) in src_files(workspace, member) {
            for (index, line) in text.lines().enumerate() {
                if is_comment(line) {
                    continue;
                }
                let found: Vec<&str> =
                    CORE_IO.iter().copied().filter(|p| mentions(line, p)).collect();
                if !found.is_empty() {
                    violations.push(Violation::new(
                        Check::CoreIo,
                        format!("{path}:{}", index + 1),
                        format!(
                            "mentions {}: slam-core opens no file and runs no process; readers \
                             and writers belong in slam-datasets or slam-cli",
                            quoted_list(&found)
                        ),
                    ));
                }
            }
        }
    }
    violations
}

/// Library crates (every role but the composition root and tooling) do not print from `src/`,
/// except in comment lines and in `#[cfg(test)]` items and modules.
pub(crate) fn check_printing(workspace: &Workspace) -> Vec<Violation> {
    let mut violations = Vec::new();
    let libraries = workspace
        .members
        .iter()
        .filter(|m| matches!(role_of(&m.name), Some(Role::Core | Role::Algorithm | Role::TestKit)));
    for member in libraries {
        let files = src_files(workspace, member);
        let test_modules = test_module_prefixes(&files);
        for (path, text) in files {
            if test_modules.iter().any(|prefix| is_test_module_file(path, prefix)) {
                continue;
            }
            for (index, line) in non_test_lines(text) {
                let found: Vec<&str> =
                    PRINTING.iter().copied().filter(|p| mentions(line, p)).collect();
                if !found.is_empty() {
                    violations.push(Violation::new(
                        Check::Printing,
                        format!("{path}:{}", index + 1),
                        format!(
                            "library crate `{}` calls {}: return the information instead (only \
                             slam-cli and xtask print)",
                            member.name,
                            quoted_list(&found)
                        ),
                    ));
                }
            }
        }
    }
    violations
}

/// The files of `member`'s `src/` directory.
fn src_files<'a>(workspace: &'a Workspace, member: &Member) -> Vec<(&'a str, &'a str)> {
    let prefix = join(&member.dir, "src/");
    workspace
        .files
        .iter()
        .filter(|(path, _)| path.starts_with(&prefix))
        .map(|(path, text)| (path.as_str(), text.as_str()))
        .collect()
}

/// Whether `line` contains `pattern` where it does not merely end a longer identifier
/// (`my_print!(` is not `print!(`, `eprintln!(` is not `println!(`).
fn mentions(line: &str, pattern: &str) -> bool {
    let starts_word = pattern.starts_with(|c: char| c.is_alphanumeric() || c == '_');
    line.match_indices(pattern).any(|(at, _)| {
        !starts_word || !line[..at].ends_with(|c: char| c.is_alphanumeric() || c == '_')
    })
}

/// Whether the line is a `//` comment (doc comments included).
fn is_comment(line: &str) -> bool {
    line.trim_start().starts_with("//")
}

/// The lines of `text` (index and text) that are not comments and not inside a `#[cfg(test)]`
/// item. Relies on rustfmt's layout: an item annotated `#[cfg(test)]` whose header ends in `{`
/// runs to the first line that is its indentation followed by `}`. A file with an inner
/// `#![cfg(test)]` has no such lines.
fn non_test_lines(text: &str) -> Vec<(usize, &str)> {
    if text.lines().any(|line| line.trim() == "#![cfg(test)]") {
        return Vec::new();
    }
    let mut lines = Vec::new();
    let mut state = TestRegion::Outside;
    for (index, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        match &state {
            TestRegion::Outside => {
                if let Some(rest) = trimmed.strip_prefix(CFG_TEST) {
                    // The item may follow on the same line: `#[cfg(test)] mod tests;`.
                    let rest = rest.trim();
                    state = if rest.is_empty() {
                        TestRegion::Attribute
                    } else {
                        header_end(rest, &line[..line.len() - line.trim_start().len()])
                    };
                } else if !is_comment(line) {
                    lines.push((index, line));
                }
            }
            TestRegion::Attribute => {
                if trimmed.starts_with("#[") || is_comment(line) || trimmed.is_empty() {
                    continue;
                }
                let indent = &line[..line.len() - line.trim_start().len()];
                state = header_end(trimmed, indent);
            }
            TestRegion::Header { indent } => {
                state = header_end(trimmed, indent);
            }
            TestRegion::Body { closing } => {
                if line.trim_end() == closing {
                    state = TestRegion::Outside;
                }
            }
        }
    }
    lines
}

/// The state after a line of a `#[cfg(test)]` item's header (`indent` is the header's).
fn header_end(trimmed: &str, indent: &str) -> TestRegion {
    if trimmed.ends_with('{') {
        TestRegion::Body { closing: format!("{indent}}}") }
    } else if trimmed.ends_with(';') {
        TestRegion::Outside
    } else {
        TestRegion::Header { indent: indent.to_owned() }
    }
}

/// Where [`non_test_lines`] is relative to `#[cfg(test)]` items.
enum TestRegion {
    /// In ordinary code.
    Outside,
    /// After `#[cfg(test)]`, before the item it annotates.
    Attribute,
    /// In the header of a `#[cfg(test)]` item that has not yet opened its body.
    Header {
        /// The indentation of the header.
        indent: String,
    },
    /// In the body of a `#[cfg(test)]` item, up to the line `closing`.
    Body {
        /// The line that ends the body: the header's indentation and `}`.
        closing: String,
    },
}

/// The module paths (without `.rs`) of the out-of-line modules declared `#[cfg(test)] mod x;`
/// in `files`: `crates/a/src/tests` for `mod tests;` in `crates/a/src/lib.rs`.
fn test_module_prefixes(files: &[(&str, &str)]) -> BTreeSet<String> {
    let mut prefixes = BTreeSet::new();
    for (path, text) in files {
        let mut after_cfg_test = false;
        for line in text.lines() {
            let mut trimmed = line.trim();
            if let Some(rest) = trimmed.strip_prefix(CFG_TEST) {
                after_cfg_test = true;
                trimmed = rest.trim();
                if trimmed.is_empty() {
                    continue;
                }
            }
            if after_cfg_test && (trimmed.starts_with("#[") || is_comment(line)) {
                continue;
            }
            if after_cfg_test && let Some(name) = out_of_line_module(trimmed) {
                prefixes.insert(join(&module_dir(path), name));
            }
            after_cfg_test = false;
        }
    }
    prefixes
}

/// The module name of a `mod name;` declaration (any visibility).
fn out_of_line_module(trimmed: &str) -> Option<&str> {
    let rest = trimmed.strip_suffix(';')?;
    let rest = rest.split_once("mod ").filter(|(vis, _)| vis.is_empty() || vis.starts_with("pub"));
    let name = rest?.1.trim();
    name.chars().all(|c| c.is_alphanumeric() || c == '_').then_some(name)
}

/// The directory that holds the child modules of the module in file `path`: its own directory
/// for `lib.rs`, `main.rs` and `mod.rs`, else a directory named after the file.
fn module_dir(path: &str) -> String {
    let (dir, file) = path.rsplit_once('/').unwrap_or(("", path));
    match file {
        "lib.rs" | "main.rs" | "mod.rs" => dir.to_owned(),
        _ => join(dir, file.strip_suffix(".rs").unwrap_or(file)),
    }
}

/// Whether `path` is the file of the module `prefix` or inside its directory.
fn is_test_module_file(path: &str, prefix: &str) -> bool {
    path == format!("{prefix}.rs") || path.starts_with(&format!("{prefix}/"))
}

/// The `#![doc = include_str!(...)]` line expected in `root`, a crate root of the member in
/// `dir`: the README path is relative to the root file's directory.
fn readme_doc_line(dir: &str, root: &str) -> String {
    let prefix = if dir.is_empty() { String::new() } else { format!("{dir}/") };
    let depth = root.strip_prefix(&prefix).unwrap_or(root).matches('/').count();
    if depth == 1 {
        README_DOC.to_owned()
    } else {
        format!(r#"#![doc = include_str!("{}README.md")]"#, "../".repeat(depth))
    }
}

/// `text` without whitespace, to compare lines whatever their spacing.
fn squeeze(text: &str) -> String {
    text.chars().filter(|c| !c.is_whitespace()).collect()
}

/// `dir/name`, or `name` when `dir` is the root (`""`).
fn join(dir: &str, name: &str) -> String {
    if dir.is_empty() { name.to_owned() } else { format!("{dir}/{name}") }
}

/// The items as "`a`, `b`".
fn quoted_list(items: &[&str]) -> String {
    items.iter().map(|item| format!("`{item}`")).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mentions_respects_identifier_starts() {
        assert!(mentions("    println!(\"x\");", "println!("));
        assert!(!mentions("    eprintln!(\"x\");", "println!("));
        assert!(mentions("    eprintln!(\"x\");", "eprintln!("));
        assert!(!mentions("my_print!(x)", "print!("));
        assert!(mentions("let f = std::fs::read(p);", "std::fs"));
        assert!(mentions(concat!("#[", "ignore = \"slow\"]"), concat!("#[", "ignore")));
    }

    #[test]
    fn cfg_test_items_are_skipped() {
        let text = "fn a() {\n    x();\n}\n\n#[cfg(test)]\nmod tests {\n    fn b() {\n        \
                    y();\n    }\n}\nfn c() {}\n#[cfg(test)]\nfn helper(\n    z: u8,\n) {\n    \
                    w();\n}\n// comment\nfn d() {}\n";
        let kept: Vec<usize> = non_test_lines(text).into_iter().map(|(i, _)| i + 1).collect();
        assert_eq!(kept, [1, 2, 3, 4, 11, 19]);
        assert!(non_test_lines("#![cfg(test)]\nfn a() {}\n").is_empty());
        let same_line =
            "#[cfg(test)] use x;\nfn a() {}\n#[cfg(test)] mod t {\n    b();\n}\nfn c() {}\n";
        let kept: Vec<usize> = non_test_lines(same_line).into_iter().map(|(i, _)| i + 1).collect();
        assert_eq!(kept, [2, 6]);
    }

    #[test]
    fn out_of_line_test_modules_are_found() {
        let lib = "mod a;\n#[cfg(test)]\nmod tests;\n#[cfg(test)] mod more;\n";
        let inner = "#[cfg(test)]\n#[allow(dead_code)]\npub(crate) mod checks;\n";
        let files = [("crates/k/src/lib.rs", lib), ("crates/k/src/inner.rs", inner)];
        let prefixes: Vec<String> = test_module_prefixes(&files).into_iter().collect();
        assert_eq!(
            prefixes,
            ["crates/k/src/inner/checks", "crates/k/src/more", "crates/k/src/tests"]
        );
        assert!(is_test_module_file("crates/k/src/tests.rs", "crates/k/src/tests"));
        assert!(is_test_module_file("crates/k/src/tests/data.rs", "crates/k/src/tests"));
        assert!(!is_test_module_file("crates/k/src/testsuite.rs", "crates/k/src/tests"));
    }

    #[test]
    fn readme_doc_line_follows_the_crate_root_depth() {
        assert_eq!(readme_doc_line("crates/a", "crates/a/src/lib.rs"), README_DOC);
        assert_eq!(
            readme_doc_line("crates/a", "crates/a/src/bin/tool.rs"),
            r#"#![doc = include_str!("../../README.md")]"#
        );
    }
}
