//! The scene against DESIGN.md's formulas written out again here, the page's
//! self-containment, and the GIF decoded back.

use super::*;
use crate::model::{Ball, Multibody, Params, Quantity, StateLayout, Variant};
use crate::scenario::{builtin, load, PlantKind, Scenario, WorkLimits};
use crate::sim::{Recorder, Run};
use crate::Real;

/// Every run of `sc`, with its samples.
fn runs_of(sc: &Scenario) -> Vec<(String, Run)> {
    let prepared = sc.prepare(&WorkLimits::default()).unwrap();
    sc.runs
        .iter()
        .zip(prepared.controllers)
        .map(|(spec, mut c)| {
            let mut rec = Recorder::default();
            let mut run = sc.run_observed(c.as_mut(), &mut [&mut rec]).unwrap();
            run.samples = rec.samples;
            (spec.label.clone(), run)
        })
        .collect()
}

fn scene_of(sc: &Scenario, runs: &[(String, Run)]) -> Scene {
    let refs: Vec<(&str, &Run)> = runs.iter().map(|(l, r)| (l.as_str(), r)).collect();
    Animation::of_scenario(sc.name.clone(), sc, &refs)
        .scene()
        .unwrap()
}

fn dist(a: Point, b: Point) -> Real {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Lines of a style in a frame.
fn lines(f: &Frame, style: Style) -> Vec<(Point, Point)> {
    f.shapes
        .iter()
        .filter_map(|s| match s {
            Shape::Line { a, b, s } if *s == style => Some((*a, *b)),
            _ => None,
        })
        .collect()
}

fn ball(f: &Frame) -> (Point, Real, Style) {
    f.shapes
        .iter()
        .find_map(|s| match s {
            Shape::Disc { c, r, s } => Some((*c, *r, *s)),
            _ => None,
        })
        .unwrap()
}

/// Coordinates are rounded to 1e-4 m in the scene.
const ROUND: Real = 2e-4;

/// DESIGN.md section 1 for two drones, written out: drones at `-L, +L`, cable ends,
/// beam from end 1 to end 2, ball at `O + x c`.
fn design_geometry(x: &[Real], p: &Params) -> ([Point; 2], [Point; 2], Point) {
    let lay = StateLayout::new(2);
    let g = |q| x[lay.position(q)];
    let (l, h) = (p.half_length, p.cable);
    let (z1, z2) = (g(Quantity::Altitude(0)), g(Quantity::Altitude(1)));
    let (p1, p2) = (g(Quantity::CableAngle(0)), g(Quantity::CableAngle(1)));
    let e1 = [-l + h * p1.sin(), z1 - h * p1.cos()];
    let e2 = [l - h * p2.sin(), z2 - h * p2.cos()];
    let c = [(e2[0] - e1[0]) / (2.0 * l), (e2[1] - e1[1]) / (2.0 * l)];
    let o = [e2[0] - l * c[0], e2[1] - l * c[1]];
    let xb = g(Quantity::BallPosition);
    (
        [[-l, z1], [l, z2]],
        [e1, e2],
        [o[0] + xb * c[0], o[1] + xb * c[1]],
    )
}

#[test]
fn exact_plant_bodies_are_where_the_geometry_puts_them() {
    let mut sc = builtin("fig3").unwrap();
    sc.plant = PlantKind::Exact;
    let runs = runs_of(&sc);
    let scene = scene_of(&sc, &runs);
    let (l, h) = (sc.params.half_length, sc.params.cable);
    for (run, rs) in runs.iter().zip(&scene.runs) {
        assert_eq!(rs.frames.len(), run.1.samples.len());
        for (s, f) in run.1.samples.iter().zip(&rs.frames) {
            let (drones, ends, ball_at) = design_geometry(&s.x, &sc.params);
            let beam = lines(f, Style::Beam);
            assert_eq!(beam.len(), 1);
            // The exact plant keeps the beam 2L long and every cable h long.
            assert!(
                (dist(beam[0].0, beam[0].1) - 2.0 * l).abs() < ROUND,
                "t = {}",
                f.t
            );
            let cables = lines(f, Style::Cable);
            assert_eq!(cables.len(), 2);
            for (i, (a, b)) in cables.iter().enumerate() {
                assert!((dist(*a, *b) - h).abs() < ROUND);
                assert!(dist(*a, drones[i]) < ROUND && dist(*b, ends[i]) < ROUND);
            }
            assert!(dist(beam[0].0, ends[0]) < ROUND && dist(beam[0].1, ends[1]) < ROUND);
            // The ball rests on the beam: its centre one radius above the point O + x c
            // (when on the beam; off it is clipped at BALL_CLIP L along the same line).
            let (c, r, style) = ball(f);
            let xb = s.x[sc.layout().position(Quantity::BallPosition)];
            assert_eq!(style == Style::BallOn, xb.abs() <= l);
            if xb.abs() <= BALL_CLIP * l {
                assert!((dist(c, ball_at) - r).abs() < 2.0 * ROUND, "t = {}", f.t);
            }
        }
    }
    // fig3's LQR loses the ball on this plant: some frame shows it red.
    assert!(scene.runs[0]
        .frames
        .iter()
        .any(|f| ball(f).2 == Style::BallOff));
}

#[test]
fn paper_model_draws_the_beam_it_does_not_close() {
    // At the study's start (z1 = 4.5, z2 = 3.5, cables vertical) the paper model's beam
    // ends are sqrt(5) = 2.236 m apart, and the drawing says so.
    let sc = builtin("fig3").unwrap();
    let runs = runs_of(&sc);
    let scene = scene_of(&sc, &runs);
    let f = &scene.runs[0].frames[0];
    let beam = lines(f, Style::Beam)[0];
    assert!((dist(beam.0, beam.1) - 5.0_f64.sqrt()).abs() < ROUND);
    for (i, (a, b)) in lines(f, Style::Cable).iter().enumerate() {
        let (drones, ends, _) = design_geometry(&runs[0].1.samples[0].x, &sc.params);
        assert!(dist(*a, drones[i]) < ROUND && dist(*b, ends[i]) < ROUND);
    }
    // References as markers at z_ref (2 m), lifts as arrows up from each drone.
    let markers: Vec<Point> = f
        .shapes
        .iter()
        .filter_map(|s| match s {
            Shape::Marker { c, .. } => Some(*c),
            _ => None,
        })
        .collect();
    assert_eq!(markers, [[-1.0, 2.0], [1.0, 2.0]]);
    let arrows = f
        .shapes
        .iter()
        .filter(|s| matches!(s, Shape::Arrow { a, b, .. } if b[1] > a[1]))
        .count();
    assert_eq!(arrows, 2);
}

#[test]
fn three_drones_hang_the_middle_cable_on_the_beam() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/three-drones.toml");
    let sc = load(&path).unwrap();
    let model = Multibody::new(&sc.params, Variant::Exact, Ball::Sliding).unwrap();
    let x = model.hanging_start(&sc.x0).unwrap();
    let b = Geometry::new(&sc.params).unwrap().bodies(&x);
    let l = sc.params.half_length;
    assert_eq!(b.drones.len(), 3);
    assert!((b.drones[1][0]).abs() < 1e-12);
    // The middle cable's end is the beam's centre; the outer ones its ends.
    let centre = [
        (b.beam[0][0] + b.beam[1][0]) / 2.0,
        (b.beam[0][1] + b.beam[1][1]) / 2.0,
    ];
    assert!(dist(b.cable_ends[1], centre) < 1e-9);
    assert!(dist(b.cable_ends[0], b.beam[0]) < 1e-9 && dist(b.cable_ends[2], b.beam[1]) < 1e-9);
    assert!((dist(b.beam[0], b.beam[1]) - 2.0 * l).abs() < 1e-9);
    for (d, e) in b.drones.iter().zip(&b.cable_ends) {
        assert!((dist(*d, *e) - sc.params.cable).abs() < 1e-9);
    }
    // The scene of a short run has three of each body.
    let mut short = sc.clone();
    short.duration = 1.0;
    let runs = runs_of(&short);
    let scene = scene_of(&short, &runs);
    let f = &scene.runs[0].frames[0];
    assert_eq!(lines(f, Style::Cable).len(), 3);
    assert_eq!(
        f.shapes
            .iter()
            .filter(|s| matches!(s, Shape::Rect { .. }))
            .count(),
        3
    );
}

#[test]
fn the_page_is_self_contained_and_carries_the_scene() {
    let sc = builtin("fig5").unwrap();
    let runs = runs_of(&sc);
    let mut scene = scene_of(&sc, &runs);
    scene.title = "fig5 </script><script>alert(1)</script>".into();
    let html = page(&scene).unwrap();
    let lower = html.to_lowercase();
    assert!(
        !lower.contains("http://") && !lower.contains("https://"),
        "a URL in the page"
    );
    assert!(!lower.contains(" src=") && !lower.contains("<link rel=\"stylesheet\""));
    assert!(!lower.contains("@import") && !lower.contains("url("));
    // Exactly the two scripts of the page: the title cannot close one early.
    assert_eq!(lower.matches("<script").count(), 2);
    let open = "<script id=\"scene\" type=\"application/json\">";
    let start = html.find(open).unwrap() + open.len();
    let end = start + html[start..].find("</script>").unwrap();
    let json: serde_json::Value = serde_json::from_str(&html[start..end]).unwrap();
    assert_eq!(json["runs"].as_array().unwrap().len(), 2);
    assert_eq!(json["runs"][0]["frames"].as_array().unwrap().len(), 250);
    assert_eq!(json["title"], scene.title.as_str());
    let events: Vec<&str> = json["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["text"].as_str().unwrap())
        .collect();
    assert_eq!(events[0], "15 s: x set to 0.5 m");
    assert_eq!(events[1], "20 s: z1 set to 1.2 m");
    assert_eq!(events[3], "30 s: reference z1 to 3.5 m");
}

/// Decodes a GIF: its size, its frame count and the composed picture after each frame.
fn decode(bytes: &[u8]) -> (u16, u16, Vec<Vec<[u8; 3]>>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(bytes).unwrap();
    let (w, h) = (d.width(), d.height());
    let pal: Vec<[u8; 3]> = d
        .global_palette()
        .unwrap()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let mut canvas = vec![[0u8; 3]; w as usize * h as usize];
    let mut pictures = vec![];
    while let Some(f) = d.read_next_frame().unwrap() {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let i = f.buffer[y * f.width as usize + x] as usize;
                canvas[(y + f.top as usize) * w as usize + x + f.left as usize] = pal[i];
            }
        }
        pictures.push(canvas.clone());
    }
    (w, h, pictures)
}

#[test]
fn the_gif_decodes_with_one_frame_per_tick_and_the_ball_where_the_scene_puts_it() {
    let sc = builtin("fig3").unwrap();
    let runs = runs_of(&sc);
    let scene = scene_of(&sc, &runs);
    let options = GifOptions::default();
    let (bytes, frames) = gif_bytes(&scene, &options).unwrap();
    let (w, h, pictures) = decode(&bytes);
    // 150 samples 0.2 s apart at twice real time and 10 frames a second: one GIF frame
    // each (the time caption changes every tick, so none is merged).
    assert_eq!(frames, 150);
    assert_eq!(pictures.len(), 150);
    let (pw, ph) = panel_size(&scene, options.height);
    assert_eq!((w as u32, h as u32), (2 * pw, ph));
    // The ball's pixel has the ball's colour in each panel, blue on the beam, red off it.
    let v = scene.view;
    let s = ph as Real / (v.z[1] - v.z[0]);
    let mut seen_off = false;
    for (k, picture) in pictures.iter().enumerate() {
        for (i, run) in scene.runs.iter().enumerate() {
            let (c, _, style) = ball(&run.frames[k]);
            let px = (i as u32 * pw) as Real + (c[0] - v.x[0]) * s;
            let py = (v.z[1] - c[1]) * s;
            if px < 0.0 || py < 0.0 || py >= ph as Real {
                continue;
            }
            let got = picture[py as usize * w as usize + px as usize];
            assert_eq!(got, style.colour(), "frame {k}, run {i}");
            seen_off |= style == Style::BallOff;
        }
    }
    assert!(seen_off);
}

#[test]
fn long_runs_are_thinned_and_bad_samples_refused() {
    let sc = builtin("fig3").unwrap();
    let mut runs = runs_of(&sc);
    runs.truncate(1);
    let sample = runs[0].1.samples[0].clone();
    runs[0].1.samples = (0..2 * MAX_FRAMES + 1)
        .map(|k| {
            let mut s = sample.clone();
            s.t = k as Real * 0.2;
            s
        })
        .collect();
    let scene = scene_of(&sc, &runs);
    assert!(scene.runs[0].frames.len() <= MAX_FRAMES);
    assert_eq!(scene.runs[0].t.len(), 2 * MAX_FRAMES + 1);
    runs[0].1.samples[3].x.pop();
    let refs: Vec<(&str, &Run)> = runs.iter().map(|(l, r)| (l.as_str(), r)).collect();
    let err = Animation::of_scenario("t".into(), &sc, &refs)
        .scene()
        .unwrap_err();
    assert!(matches!(err, SceneError::Size { k: 3, .. }), "{err}");
    let none = Animation::of_scenario("t".into(), &sc, &[])
        .scene()
        .unwrap_err();
    assert!(matches!(none, SceneError::Empty(_)));
}

#[test]
fn a_run_read_back_from_its_csv_draws_the_same_scene() {
    let sc = builtin("fig5").unwrap();
    let runs = runs_of(&sc);
    let layout = sc.layout();
    let mut back = vec![];
    for (label, run) in &runs {
        let text = crate::report::run_csv(layout, run);
        let samples = read_samples(&text, layout).unwrap();
        assert_eq!(samples.len(), run.samples.len());
        for (a, b) in samples.iter().zip(&run.samples) {
            assert!((a.t - b.t).abs() < 1e-9);
            assert_eq!((&a.x, &a.u), (&b.x, &b.u));
            for i in 0..layout.n_drones {
                let j = layout.position(Quantity::Altitude(i));
                assert_eq!(a.x_ref[j], b.x_ref[j]);
            }
        }
        // Crossings between samples: each within a sample of one of the simulator's own
        // (which also sees excursions that start and end inside a hold: samples may not).
        let found = crossings(&samples, layout, sc.params.half_length);
        assert!(
            !found.is_empty() && found.len() <= run.crossings.len(),
            "{label}"
        );
        for a in &found {
            assert!(
                run.crossings
                    .iter()
                    .any(|b| (a.t - b.t).abs() <= sc.ts && a.side == b.side),
                "{label}: {a:?}"
            );
        }
        let mut r = run.clone();
        r.samples = samples;
        r.crossings = run.crossings.clone();
        back.push((label.clone(), r));
    }
    let (a, b) = (scene_of(&sc, &runs), scene_of(&sc, &back));
    for (ra, rb) in a.runs.iter().zip(&b.runs) {
        assert_eq!(ra.frames, rb.frames);
    }
    let bad = "t,x\n0,1\n";
    assert_eq!(
        read_samples(bad, layout).unwrap_err(),
        CsvError::Column("z1".into())
    );
}

#[test]
fn a_simulate_folder_is_animated_from_its_csv_files() {
    let sc = builtin("fig3").unwrap();
    let runs = runs_of(&sc);
    let dir = tempfile::tempdir().unwrap();
    for (label, run) in &runs {
        let text = crate::report::run_csv(sc.layout(), run);
        std::fs::write(dir.path().join(format!("{label}.csv")), text).unwrap();
    }
    let w = write_folder(dir.path(), &sc, &GifOptions::default()).unwrap();
    assert_eq!(w.gif_frames, 150);
    let html = std::fs::read_to_string(&w.html).unwrap();
    assert!(html.contains("\"label\":\"lqr\"") && html.contains("\"label\":\"mpc\""));
    std::fs::write(dir.path().join("mpc.csv"), "t,x\n").unwrap();
    let err = write_folder(dir.path(), &sc, &GifOptions::default()).unwrap_err();
    assert!(
        err.to_string().contains("mpc.csv") && err.to_string().contains("`z1` missing"),
        "{err}"
    );
}
