//! The one rule for every name that becomes part of a path: the scenario `name` (the output
//! sub-folder), run labels (the CSV file stems) and each folder of a file's `output`.
//!
//! A path name is 1 to [`PATH_NAME_MAX`] characters from `A-Z a-z 0-9 . _ -`, the first a
//! letter or a digit. So it is never empty, `.` or `..`, never absolute, holds no separator,
//! space or control character, never starts like an option (`-x`) or a hidden file (`.x`),
//! and means the same file on every file system colift writes to.

/// Longest path name, in characters (bytes: the characters allowed are ASCII).
pub const PATH_NAME_MAX: usize = 64;

/// Longest `output` folder of a scenario file, in characters.
pub const OUTPUT_MAX: usize = 255;

/// Whether `name` obeys the path-name rule ([`path_name_rule`]).
pub fn is_path_name(name: &str) -> bool {
    let mut chars = name.chars();
    let Some(first) = chars.next() else {
        return false;
    };
    name.len() <= PATH_NAME_MAX
        && first.is_ascii_alphanumeric()
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// The path-name rule in words, for messages.
pub fn path_name_rule() -> String {
    format!(
        "1 to {PATH_NAME_MAX} characters from A-Z a-z 0-9 . _ -, the first a letter or digit \
         (it names a file or folder: no '/', spaces, control characters, '.' or '..')"
    )
}

/// Whether `output` is a relative folder of path names joined by `/` (at most
/// [`OUTPUT_MAX`] characters): a scenario file writes under the working directory only.
pub fn is_output_folder(output: &str) -> bool {
    output.len() <= OUTPUT_MAX && output.split('/').all(is_path_name)
}

/// The `output` rule in words, for messages.
pub fn output_rule() -> String {
    format!(
        "a relative folder of at most {OUTPUT_MAX} characters, path names joined by '/', each \
         {}; a folder elsewhere is given on the command line (--out)",
        path_name_rule()
    )
}

/// `value` quoted for a message, cut to [`PATH_NAME_MAX`] characters (control characters
/// escaped), with its length when cut.
pub fn quoted(value: &str) -> String {
    let n = value.chars().count();
    if n <= PATH_NAME_MAX {
        format!("{value:?}")
    } else {
        let head: String = value.chars().take(PATH_NAME_MAX).collect();
        format!("{head:?}... ({n} characters)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_accepts_the_builtin_names_and_rejects_escapes() {
        for good in [
            "fig5",
            "lqr-r0.004-sat",
            "mpc_2",
            "A",
            &"a".repeat(PATH_NAME_MAX),
        ] {
            assert!(is_path_name(good), "{good}");
        }
        let long = "a".repeat(PATH_NAME_MAX + 1);
        for bad in [
            "", ".", "..", "../x", "/abs", "x y", "x/y", "x\\y", "-x", ".x", "a\0b", "a\nb", "é",
            &long,
        ] {
            assert!(!is_path_name(bad), "{bad:?}");
        }
        assert!(is_output_folder("out") && is_output_folder("results/run-1"));
        for bad in ["", "/tmp", "../out", "out/", "a//b", "a/./b", "a/../b"] {
            assert!(!is_output_folder(bad), "{bad:?}");
        }
    }
}
