//! `colift reproduce`: every linked file exists, figures decode at their size, and the
//! report is golden (timing masked) and identical between runs.

use super::cli::colift;
use std::collections::BTreeMap;
use std::path::Path;

/// REPORT.md without its machine-dependent section.
fn mask_report(s: &str) -> String {
    let (a, rest) = s
        .split_once("<!-- timing: machine-dependent -->")
        .expect("timing start");
    let (_, b) = rest.split_once("<!-- /timing -->").expect("timing end");
    format!("{a}<!-- timing masked -->{b}")
}

/// summary.json without its `timing` field.
fn mask_summary(s: &str) -> String {
    let mut v: serde_json::Value = serde_json::from_str(s).expect("summary.json is JSON");
    v.as_object_mut()
        .expect("an object")
        .remove("timing")
        .expect("a timing field");
    serde_json::to_string_pretty(&v).unwrap()
}

/// Every file under `dir`, by relative path.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn golden(name: &str, actual: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    if std::env::var_os("COLIFT_BLESS").is_some() {
        std::fs::write(&path, actual).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("missing {}: run with COLIFT_BLESS=1", path.display()));
    if want != actual {
        let line = want
            .lines()
            .zip(actual.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(want.lines().count().min(actual.lines().count()));
        panic!(
            "{name} differs from the golden file at line {}:\n  golden: {:?}\n  actual: {:?}\n(COLIFT_BLESS=1 rewrites it)",
            line + 1,
            want.lines().nth(line),
            actual.lines().nth(line)
        );
    }
}

#[test]
fn reproduce_is_complete_golden_and_deterministic() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for dir in [&a, &b] {
        let o = colift(&[
            "reproduce",
            "--repeat",
            "1",
            "--out",
            dir.path().to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let report = std::fs::read_to_string(a.path().join("REPORT.md")).unwrap();
    // Every link of the report points to a file that was written.
    let mut links = 0;
    for part in report.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        assert!(
            a.path().join(target).is_file(),
            "REPORT.md links a missing {target}"
        );
        links += 1;
    }
    assert!(links >= 18 + 30, "{links} links");
    // Figures decode, at the size they are drawn.
    let all = files(a.path());
    let (mut pngs, mut svgs) = (0, 0);
    for (name, bytes) in &all {
        if name.ends_with(".png") {
            let img = image::load_from_memory(bytes).expect("PNG decodes");
            assert_eq!(
                (img.width(), img.height()),
                colift::report::FIGURE_SIZE,
                "{name}"
            );
            pngs += 1;
        } else if name.ends_with(".svg") {
            let s = std::str::from_utf8(bytes).unwrap();
            assert!(
                s.contains("<svg")
                    && s.contains(&format!(
                        "width=\"{}\" height=\"{}\"",
                        colift::report::FIGURE_SIZE.0,
                        colift::report::FIGURE_SIZE.1
                    )),
                "{name}"
            );
            assert!(s.trim_end().ends_with("</svg>"), "{name} is complete");
            svgs += 1;
        }
    }
    assert_eq!((pngs, svgs), (9, 9));
    // No temporary file left behind; two runs agree byte for byte outside the timing.
    assert!(
        all.keys().all(|k| !k.contains(".tmp-")),
        "temporary files left"
    );
    let other = files(b.path());
    assert_eq!(
        all.keys().collect::<Vec<_>>(),
        other.keys().collect::<Vec<_>>()
    );
    for (name, bytes) in &all {
        let (x, y) = (
            String::from_utf8_lossy(bytes),
            String::from_utf8_lossy(&other[name]),
        );
        match name.as_str() {
            "REPORT.md" => assert_eq!(mask_report(&x), mask_report(&y)),
            "summary.json" => assert_eq!(mask_summary(&x), mask_summary(&y)),
            _ => assert!(bytes == &other[name], "{name} differs between runs"),
        }
    }
    golden("REPORT.md", &mask_report(&report));
    golden(
        "summary.json",
        &mask_summary(&String::from_utf8_lossy(&all["summary.json"])),
    );
}
