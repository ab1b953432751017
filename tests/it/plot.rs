//! `colift plot` and the figures `simulate` writes: the files exist and decode at the size
//! drawn, vector files carry their text as outlines (no font requested), a tension column
//! adds its panels, and bad folders, files and ranges are bad input (exit 2).

use super::cli::colift;
use std::path::Path;

fn simulate(out: &Path, scenario: &str) {
    let o = colift(&["simulate", scenario, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (img.width(), img.height())
}

#[test]
fn simulate_writes_the_figure_and_plot_redraws_it_in_every_format() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig3");
    let run = dir.path().join("fig3");
    let figures = run.join("figures");
    let (w, h) = png_size(&figures.join("fig3.png"));
    assert_eq!((w, h), colift::report::FIGURE_SIZE);
    let svg = std::fs::read_to_string(figures.join("fig3.svg")).unwrap();
    assert!(svg.contains(&format!("width=\"{w}\" height=\"{h}\"")));
    // Text as glyph outlines: no text element, no font asked of the viewer.
    assert!(
        !svg.contains("<text") && !svg.contains("font-family"),
        "SVG asks for a font"
    );
    assert!(svg.trim_end().ends_with("</svg>"));

    // Re-drawn from the folder, the whole run: the same PNG, byte for byte.
    let out = dir.path().join("again.png");
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(figures.join("fig3.png")).unwrap()
    );

    // A time range, as PDF, to the default place.
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--from",
        "0.5",
        "--to",
        "5",
        "--format",
        "pdf",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pdf = std::fs::read(figures.join("fig3-0.5-5s.pdf")).unwrap();
    assert!(pdf.starts_with(b"%PDF-") && pdf.ends_with(b"%%EOF\n") || pdf.ends_with(b"%%EOF"));
    assert!(
        !String::from_utf8_lossy(&pdf).contains("/Font"),
        "PDF needs a font"
    );
    // SVG from the extension of --out.
    let out = dir.path().join("range.svg");
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--to",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("<svg"));
}

#[test]
fn reproduce_run_folders_plot_too() {
    // A folder laid out as reproduce's runs/<plant>-<design>/<figN>: the built-in scenario
    // in that setting, each run's CSV by label.
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig5");
    let run = dir
        .path()
        .join("runs")
        .join("paper-linear-paper")
        .join("fig5");
    std::fs::create_dir_all(&run).unwrap();
    for f in ["mpc.csv", "lqr-sat.csv"] {
        std::fs::copy(dir.path().join("fig5").join(f), run.join(f)).unwrap();
    }
    let out = dir.path().join("f.png");
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(png_size(&out), colift::report::FIGURE_SIZE);
}

#[test]
fn a_tension_column_adds_the_tension_panels() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig3");
    let run = dir.path().join("fig3");
    // Add T1, T2 to one run's CSV (as the multibody plant with tensions writes them).
    let csv = run.join("lqr.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let mut out = format!("{},T1,T2\n", lines.next().unwrap());
    for (k, l) in lines.enumerate() {
        out.push_str(&format!("{l},{},{}\n", 70.0 + k as f64 * 0.01, 71.0));
    }
    std::fs::write(&csv, out).unwrap();
    let png = dir.path().join("t.png");
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h) = png_size(&png);
    // One more row of panels than the usual figure.
    assert_eq!(w, colift::report::FIGURE_SIZE.0);
    assert!(h > colift::report::FIGURE_SIZE.1 + 200, "{h}");
}

#[test]
fn bad_folders_files_and_ranges_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig3");
    let run = dir.path().join("fig3");
    let r = run.to_str().unwrap();
    let missing = dir.path().join("nothing");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let file = run.join("lqr.csv");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["plot", missing.to_str().unwrap()], "no such folder"),
        (vec!["plot", empty.to_str().unwrap()], "not a run folder"),
        (vec!["plot", file.to_str().unwrap()], "is not a folder"),
        (
            vec!["plot", r, "--from", "20", "--to", "10"],
            "the end must come after the start",
        ),
        (vec!["plot", r, "--from", "40"], "the runs end at 30 s"),
        (vec!["plot", r, "--from", "-1"], "`--from` = -1"),
        (vec!["plot", r, "--to", "nan"], "`--to` = NaN"),
        (vec!["plot", r, "--out", "x.gif"], ".gif"),
        (
            vec!["plot", r, "--format", "svg", "--out", "x.png"],
            "make them agree",
        ),
    ];
    for (args, needle) in cases {
        let o = colift(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // A damaged CSV is named with its line.
    std::fs::write(&file, "t,x\n0,1\n0.2\n").unwrap();
    let o = colift(&["plot", r]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("lqr.csv") && err.contains("line 3"), "{err}");
}

#[test]
fn plot_animate_writes_the_page_and_the_gif_from_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig3");
    let run = dir.path().join("fig3");
    assert!(
        !run.join("animation.html").exists(),
        "simulate alone animates nothing"
    );
    let o = colift(&["plot", run.to_str().unwrap(), "--animate"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("animation: ") && stdout.contains("frames)"),
        "{stdout}"
    );
    let html = std::fs::read_to_string(run.join("animation.html")).unwrap();
    assert!(html.starts_with("<!doctype html>"));
    assert!(html.contains("fig3") && html.trim_end().ends_with("</html>"));
    // Both runs of the scenario are on the page.
    assert!(
        html.contains("\"lqr\"") && html.contains("\"mpc\""),
        "run labels"
    );
    let gif = std::fs::read(run.join("animation.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    // The frames the command reports are the frames the file holds.
    let mut d = gif::DecodeOptions::new().read_info(&gif[..]).unwrap();
    let mut frames = 0;
    while d.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert!(frames > 10, "{frames}");
    assert!(stdout.contains(&format!(", {frames} frames)")), "{stdout}");
    // The figure is still written.
    assert!(run.join("figures/fig3.png").is_file());
}

/// A short scenario file on the exact plant with three drones.
const THREE_EXACT: &str = r#"name = "three"
description = "three drones on the exact plant"
duration = 3.0
plant = "exact"
design = "exact"

[params]
m_ball = 0.1
m_beam = 4.0
half_length = 1.0
m_drones = [10.0, 10.0, 10.0]
cable = 1.0
damping = 0.5
gravity = 9.81

[initial]
x = 0.3
z1 = 1.5
z2 = 1.5
z3 = 1.5

[reference]
z1 = 2.0
z2 = 2.0
z3 = 2.0

[[runs]]
label = "lqr"
controller = { type = "lqr", q = 1.0, r = 0.004, saturate = false }
"#;

#[test]
fn exact_plant_runs_write_their_tensions_and_the_figure_shows_them() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("three.toml");
    std::fs::write(&file, THREE_EXACT).unwrap();
    simulate(dir.path(), file.to_str().unwrap());
    let run = dir.path().join("three");
    let text = std::fs::read_to_string(run.join("lqr.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[header.len() - 4..], ["k", "T1", "T2", "T3"]);
    // Every row has its three tensions, positive: the cables are taut.
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len());
        for c in &cells[cells.len() - 3..] {
            let t: f64 = c.parse().unwrap_or_else(|_| panic!("`{c}` in {line}"));
            assert!(t > 0.0 && t.is_finite(), "{line}");
        }
    }
    // The figure has the tension row (one row more than the usual five).
    let png = run.join("figures").join("three.png");
    let (w, h) = png_size(&png);
    assert_eq!(w, colift::report::FIGURE_SIZE.0);
    assert!(h > colift::report::FIGURE_SIZE.1 + 200, "{h}");
    // `colift plot` draws the same figure from the folder.
    let again = dir.path().join("again.png");
    let o = colift(&[
        "plot",
        run.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&png).unwrap());
}

#[test]
fn linear_plant_runs_have_no_tension_columns() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "fig3");
    let text = std::fs::read_to_string(dir.path().join("fig3").join("lqr.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.ends_with(",k"), "{header}");
}

#[test]
fn campaign_figures_are_drawn_by_the_figure_layer_with_their_text_embedded() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("mc.toml");
    let text = r#"name = "mc"
duration = 3.0
plant = "paper-linear"

[initial]
x = { dist = "uniform", low = -0.3, high = 0.3 }
z1 = 3.0
z2 = 2.5

[reference]
z1 = 2.0
z2 = 2.0

[[events]]
t = 1.0
set = "x"
value = 0.5

[[runs]]
label = "mpc"
controller = { type = "mpc" }

[[runs]]
label = "lqr"
controller = { type = "lqr", saturate = true }
"#;
    std::fs::write(&file, text).unwrap();
    let out = dir.path().join("out");
    let o = colift(&[
        "montecarlo",
        file.to_str().unwrap(),
        "--samples",
        "6",
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let figures = out.join("figures");
    for stem in ["envelope", "ecdf"] {
        let (w, h) = png_size(&figures.join(format!("{stem}.png")));
        assert_eq!(w, colift::report::FIGURE_SIZE.0, "{stem}");
        let svg = std::fs::read_to_string(figures.join(format!("{stem}.svg"))).unwrap();
        assert!(
            svg.contains(&format!("width=\"{w}\" height=\"{h}\"")),
            "{stem}"
        );
        assert!(
            !svg.contains("<text") && !svg.contains("font-family"),
            "{stem}.svg asks for a font"
        );
    }
    // One envelope figure, every run overlaid: no per-run files.
    let names: Vec<String> = std::fs::read_dir(&figures)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !names.iter().any(|n| n.starts_with("envelope-")),
        "{names:?}"
    );
}
