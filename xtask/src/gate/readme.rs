//! The accuracy table of the top `README.md`: the block between [`BEGIN`] and [`END`] is
//! generated from `docs/results/gate.json`, never typed by hand.

use anyhow::{Result, bail};

/// The line that opens the generated block.
pub(crate) const BEGIN: &str = "<!-- accuracy-gate:begin -->";

/// The line that closes it.
pub(crate) const END: &str = "<!-- accuracy-gate:end -->";

/// Where the block's content is in `readme`: the byte range between the end of the [`BEGIN`]
/// line and the start of the [`END`] line; `None` without markers. An error when only one marker
/// is there, either is there twice or they are in the wrong order.
fn block(readme: &str) -> Result<Option<std::ops::Range<usize>>> {
    let begins: Vec<usize> = readme.match_indices(BEGIN).map(|(i, _)| i).collect();
    let ends: Vec<usize> = readme.match_indices(END).map(|(i, _)| i).collect();
    match (begins.as_slice(), ends.as_slice()) {
        ([], []) => Ok(None),
        ([begin], [end]) if begin < end => {
            let after_begin = begin + BEGIN.len();
            let start =
                readme[after_begin..].find('\n').map_or(after_begin, |i| after_begin + i + 1);
            Ok(Some(start.min(*end)..*end))
        }
        ([_], [_]) => bail!("`{END}` comes before `{BEGIN}`"),
        _ => bail!(
            "needs exactly one `{BEGIN}` line and one `{END}` line after it (found {} and {})",
            begins.len(),
            ends.len()
        ),
    }
}

/// Checks that the generated block of `readme`, if it has one, is `table`; the error says what
/// differs and how to regenerate it. Surrounding blank lines do not count.
pub(crate) fn check(readme: &str, table: &str) -> Result<()> {
    let Some(range) = block(readme)? else {
        return Ok(());
    };
    let written = readme[range].trim();
    if written == table.trim() {
        return Ok(());
    }
    let first_difference =
        written.lines().zip(table.trim().lines()).position(|(a, b)| a != b).map_or_else(
            || "one has more lines".to_owned(),
            |i| format!("line {} of the block differs", i + 1),
        );
    bail!(
        "the block between `{BEGIN}` and `{END}` is not the table of docs/results/gate.json \
         ({first_difference}): regenerate it with `cargo xtask gate --write-readme` instead of \
         editing it"
    )
}

/// `readme` with its generated block replaced by `table`; an error when it has no markers.
pub(crate) fn rewrite(readme: &str, table: &str) -> Result<String> {
    let Some(range) = block(readme)? else {
        bail!("has no `{BEGIN}` and `{END}` lines: add them where the table goes");
    };
    let mut out = String::with_capacity(readme.len() + table.len());
    out.push_str(&readme[..range.start]);
    if !out.ends_with('\n') {
        out.push('\n');
    }
    out.push_str(table.trim_end());
    out.push('\n');
    out.push_str(&readme[range.end..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The generated table in these tests.
    const TABLE: &str = "| case | value |\n|---|---|\n| intel | 0.0133 |\n";

    /// A README with `block` between the markers.
    fn readme(block: &str) -> String {
        format!("# title\n\ntext\n\n{BEGIN}\n{block}{END}\n\nmore text\n")
    }

    #[test]
    fn a_readme_without_markers_passes() {
        check("# title\n\nno table here\n", TABLE).unwrap();
    }

    #[test]
    fn the_generated_block_passes() {
        check(&readme(TABLE), TABLE).unwrap();
        check(&readme(&format!("\n{TABLE}\n")), TABLE).unwrap();
    }

    #[test]
    fn a_hand_edited_table_is_reported() {
        let edited = TABLE.replace("0.0133", "0.0120");
        let message = format!("{:#}", check(&readme(&edited), TABLE).unwrap_err());
        assert!(message.contains("line 3 of the block differs"), "{message}");
        assert!(message.contains("cargo xtask gate --write-readme"), "{message}");
        let message = format!("{:#}", check(&readme(""), TABLE).unwrap_err());
        assert!(message.contains("one has more lines"), "{message}");
    }

    #[test]
    fn broken_markers_are_reported() {
        let only_begin = format!("{BEGIN}\n{TABLE}");
        assert!(check(&only_begin, TABLE).is_err());
        let reversed = format!("{END}\n{TABLE}{BEGIN}\n");
        assert!(format!("{:#}", check(&reversed, TABLE).unwrap_err()).contains("comes before"));
        let twice = format!("{}{}", readme(TABLE), readme(TABLE));
        assert!(format!("{:#}", check(&twice, TABLE).unwrap_err()).contains("found 2 and 2"));
    }

    #[test]
    fn rewrite_replaces_only_the_block() {
        let old = readme("| stale |\n");
        let new = rewrite(&old, TABLE).unwrap();
        assert_eq!(new, readme(TABLE));
        check(&new, TABLE).unwrap();
        assert_eq!(rewrite(&new, TABLE).unwrap(), new, "rewriting is idempotent");
        let empty = format!("a\n{BEGIN}\n{END}\nb\n");
        assert_eq!(rewrite(&empty, TABLE).unwrap(), format!("a\n{BEGIN}\n{TABLE}{END}\nb\n"));
        assert!(rewrite("no markers\n", TABLE).is_err());
    }
}
