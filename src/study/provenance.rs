//! Where a report came from: colift's version and git commit, the compiler, the command
//! line and the date. The commit and the compiler's version are read at build time
//! (`build.rs`: `git rev-parse HEAD`, `rustc --version`; `unknown` without them); the
//! command line and the date when the study runs. Everything else in a report is a
//! function of the code and its inputs, so two runs differ only here and in the timing.

use serde::Serialize;

/// The provenance of one run of the study.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Provenance {
    /// colift's version (`CARGO_PKG_VERSION`).
    pub colift_version: &'static str,
    /// The git commit colift was built from, or `unknown`.
    pub git_commit: &'static str,
    /// The compiler that built it (`rustc --version`), or `unknown`.
    pub rustc: &'static str,
    /// The command line of the process, its program named by its file name.
    pub command_line: String,
    /// When it ran: `YYYY-MM-DD HH:MM UTC`.
    pub date: String,
}

/// Markers around the provenance lines of REPORT.md (the lines two runs may differ in).
pub const PROVENANCE_BEGIN: &str = "<!-- provenance: differs between runs -->";
/// End of the provenance lines of REPORT.md.
pub const PROVENANCE_END: &str = "<!-- /provenance -->";

impl Provenance {
    /// This build, this process, now.
    pub fn current() -> Provenance {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Provenance {
            colift_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("COLIFT_GIT_COMMIT"),
            rustc: env!("COLIFT_RUSTC_VERSION"),
            command_line: command_line(std::env::args()),
            date: utc_date(secs),
        }
    }

    /// The lines of REPORT.md's header, between [`PROVENANCE_BEGIN`] and [`PROVENANCE_END`].
    pub fn markdown(&self) -> String {
        format!(
            "{PROVENANCE_BEGIN}\n\
             - colift {} (git commit `{}`), built by {}\n\
             - command: `{}`\n\
             - date: {}\n\
             {PROVENANCE_END}\n",
            self.colift_version, self.git_commit, self.rustc, self.command_line, self.date
        )
    }
}

/// The arguments joined by spaces, the program by its file name, an argument with a space
/// or a quote (or empty) in single quotes.
pub fn command_line(args: impl IntoIterator<Item = String>) -> String {
    args.into_iter()
        .enumerate()
        .map(|(i, a)| {
            let a = if i == 0 {
                std::path::Path::new(&a)
                    .file_name()
                    .map_or(a.clone(), |f| f.to_string_lossy().into_owned())
            } else {
                a
            };
            if a.is_empty() || a.contains(|c: char| c.is_whitespace() || c == '\'' || c == '"') {
                format!("'{}'", a.replace('\'', r"'\''"))
            } else {
                a
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `secs` after the Unix epoch as `YYYY-MM-DD HH:MM UTC` (the proleptic Gregorian calendar;
/// days to civil date by Hinnant's algorithm: eras of 146097 days, years from March).
pub fn utc_date(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let (hour, minute) = ((secs % 86_400) / 3600, (secs % 3600) / 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02} {hour:02}:{minute:02} UTC")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_of_known_instants() {
        assert_eq!(utc_date(0), "1970-01-01 00:00 UTC");
        // 2000-02-29 (a leap day of a century divisible by 400) 12:34.
        assert_eq!(utc_date(951_827_640), "2000-02-29 12:34 UTC");
        // 2026-12-13 05:07.
        assert_eq!(utc_date(1_797_138_420), "2026-12-13 05:07 UTC");
        assert_eq!(utc_date(4_107_542_399), "2100-02-28 23:59 UTC");
        assert_eq!(utc_date(4_107_542_400), "2100-03-01 00:00 UTC");
    }

    #[test]
    fn command_lines_quote_what_a_shell_would_split() {
        let args = [
            "/usr/bin/colift",
            "reproduce",
            "--out",
            "my out",
            "it's",
            "",
        ];
        assert_eq!(
            command_line(args.map(String::from)),
            r"colift reproduce --out 'my out' 'it'\''s' ''"
        );
    }

    #[test]
    fn the_build_names_its_commit_and_compiler() {
        let p = Provenance::current();
        assert!(
            p.rustc == "unknown" || p.rustc.starts_with("rustc "),
            "{}",
            p.rustc
        );
        assert!(
            p.git_commit == "unknown"
                || (p.git_commit.len() == 40
                    && p.git_commit.chars().all(|c| c.is_ascii_hexdigit())),
            "{}",
            p.git_commit
        );
        let md = p.markdown();
        assert!(md.starts_with(PROVENANCE_BEGIN) && md.trim_end().ends_with(PROVENANCE_END));
    }
}
