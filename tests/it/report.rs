//! `colift reproduce`: every linked file exists, figures decode at their size, and the
//! report is golden (timing masked) and identical between runs.

use super::cli::colift;
use std::collections::BTreeMap;
use std::path::Path;

/// `s` with the part between `begin` and `end` replaced by `mask`.
fn mask(s: &str, begin: &str, end: &str, mask: &str) -> String {
    let (a, rest) = s.split_once(begin).unwrap_or_else(|| panic!("no {begin}"));
    let (_, b) = rest.split_once(end).unwrap_or_else(|| panic!("no {end}"));
    format!("{a}{mask}{b}")
}

/// REPORT.md without its machine-dependent section and its provenance lines (commit,
/// compiler, command line, date).
fn mask_report(s: &str) -> String {
    let s = mask(
        s,
        colift::study::TIMING_BEGIN,
        colift::study::TIMING_END,
        "<!-- timing masked -->",
    );
    mask(
        &s,
        colift::study::PROVENANCE_BEGIN,
        colift::study::PROVENANCE_END,
        "<!-- provenance masked -->",
    )
}

/// summary.json without its `timing` and `provenance` fields.
fn mask_summary(s: &str) -> String {
    let mut v: serde_json::Value = serde_json::from_str(s).expect("summary.json is JSON");
    let o = v.as_object_mut().expect("an object");
    o.remove("timing").expect("a timing field");
    o.remove("provenance").expect("a provenance field");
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
    // Every link of the report points to a file (or, ending in `/`, a folder) that was
    // written, relative to the output folder; every figure is embedded, and its SVG linked.
    let (mut links, mut images) = (0, 0);
    for part in report.split("](").skip(1) {
        let target = &part[..part.find(')').unwrap()];
        let path = a.path().join(target);
        assert!(
            if target.ends_with('/') {
                path.is_dir()
            } else {
                path.is_file()
            },
            "REPORT.md links a missing {target}"
        );
        links += 1;
    }
    for stem in [
        "fig3",
        "fig4",
        "fig5",
        "fig3-exact",
        "fig4-exact",
        "fig5-exact",
        "fig3-exact-design",
        "fig4-exact-design",
        "fig5-exact-design",
    ] {
        let png = format!("](figures/{stem}.png)");
        let at = report
            .find(&png)
            .unwrap_or_else(|| panic!("{stem}.png not embedded"));
        assert!(
            report[..at].rsplit('\n').next().unwrap().starts_with("!["),
            "{stem}: an image"
        );
        assert!(
            report.contains(&format!("](figures/{stem}.svg)")),
            "{stem}.svg"
        );
        images += 1;
    }
    assert_eq!(images, 9);
    // Nine figures with their SVGs, the runs and figures folders; no list of 30 CSV files.
    assert_eq!(links, 18 + 2, "{links} links");
    assert!(report.contains("](runs/)") && !report.contains(".csv)"));
    // The provenance block: version, commit, compiler, command line, date.
    let header = mask(&report, "## Summary", "## Consistent starts", "");
    for needle in [
        colift::study::PROVENANCE_BEGIN,
        "- colift 0.1.0 (git commit `",
        "), built by ",
        "- command: `colift reproduce --repeat 1 --out ",
        "- date: 20",
    ] {
        assert!(header.contains(needle), "missing {needle:?} in the header");
    }
    // The summary comes first and its counts are the claims' (summary.json's typed data).
    let summary_at = report.find("## Summary").expect("a summary");
    assert!(summary_at < report.find("## Set-up").unwrap());
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("summary.json")).unwrap()).unwrap();
    let settings = json["settings"].as_array().unwrap();
    assert_eq!(json["summary"].as_array().unwrap().len(), settings.len());
    for (set, tally) in settings.iter().zip(json["summary"].as_array().unwrap()) {
        let claims = set["claims"].as_array().unwrap();
        let count = |v: &str| claims.iter().filter(|c| c["verdict"] == v).count();
        let (yes, partly, no) = (
            count("reproduced"),
            count("partly"),
            count("not-reproduced"),
        );
        assert_eq!(yes + partly + no, claims.len());
        assert_eq!(tally["reproduced"], yes);
        assert_eq!(tally["partly"], partly);
        assert_eq!(tally["not_reproduced"], no);
        assert_eq!(tally["plant"], set["plant"]);
        // The old boolean key: true exactly for `reproduced`.
        for c in claims {
            assert_eq!(c["reproduced"] == true, c["verdict"] == "reproduced", "{c}");
        }
        let name = format!(
            "`{}/{}`",
            set["plant"].as_str().unwrap(),
            set["design"].as_str().unwrap().to_lowercase()
        );
        let row = report[summary_at..]
            .lines()
            .find(|l| l.starts_with(&format!("| {name}")))
            .unwrap_or_else(|| panic!("no summary row for {name}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(cells[3], format!("{yes} of {}", claims.len()), "{row}");
        assert_eq!(cells[4], partly.to_string(), "{row}");
        assert_eq!(cells[5], no.to_string(), "{row}");
    }
    // Figures decode, at the size they are drawn.
    let all = files(a.path());
    let (mut pngs, mut svgs) = (0, 0);
    for (name, bytes) in &all {
        if name.ends_with(".png") {
            let img = image::load_from_memory(bytes).expect("PNG decodes");
            // The exact plant's figures have one row more: the cable tensions (250 px).
            let (w, h) = colift::report::FIGURE_SIZE;
            let h = if name.contains("-exact") { h + 250 } else { h };
            assert_eq!((img.width(), img.height()), (w, h), "{name}");
            pngs += 1;
        } else if name.ends_with(".svg") {
            let s = std::str::from_utf8(bytes).unwrap();
            let (w, h) = colift::report::FIGURE_SIZE;
            let h = if name.contains("-exact") { h + 250 } else { h };
            assert!(
                s.contains("<svg") && s.contains(&format!("width=\"{w}\" height=\"{h}\"")),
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
