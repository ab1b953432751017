//! Build-time provenance for reports: the git commit of the source (`git rev-parse HEAD`)
//! and the compiler's version (`rustc --version`), as `COLIFT_GIT_COMMIT` and
//! `COLIFT_RUSTC_VERSION`. Either is `unknown` where it cannot be found (no git, a source
//! archive): the build never fails for want of them.

use std::path::Path;
use std::process::Command;

/// The trimmed standard output of a successful command, if any.
fn output(program: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(program).args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!text.is_empty()).then_some(text)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=RUSTC");
    let commit = output("git", &["rev-parse", "HEAD"]);
    if commit.is_some() {
        // Rebuild when HEAD moves: HEAD itself, the branch it names, and packed refs.
        let mut watched = vec![output("git", &["rev-parse", "--git-path", "HEAD"])];
        if let Some(branch) = output("git", &["symbolic-ref", "-q", "HEAD"]) {
            watched.push(output("git", &["rev-parse", "--git-path", &branch]));
        }
        watched.push(output("git", &["rev-parse", "--git-path", "packed-refs"]));
        for path in watched.into_iter().flatten() {
            if Path::new(&path).exists() {
                println!("cargo:rerun-if-changed={path}");
            }
        }
    }
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = output(&rustc, &["--version"]);
    println!(
        "cargo:rustc-env=COLIFT_GIT_COMMIT={}",
        commit.as_deref().unwrap_or("unknown")
    );
    println!(
        "cargo:rustc-env=COLIFT_RUSTC_VERSION={}",
        version.as_deref().unwrap_or("unknown")
    );
}
