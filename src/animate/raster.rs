//! The scene rasterized (plotters' bitmap backend, the figures' embedded typeface) and
//! encoded as an animated GIF (the `gif` crate): one palette of the styles' colours, white
//! and a grey ramp for the text's antialiasing; every frame after the first stores only the
//! rectangle that changed, and an unchanged frame lengthens the previous one.
//!
//! Mapping of world to pixels, shared with the page (`page.js`): with the view
//! `[x0, x1] x [z0, z1]` and a panel of height `H`, `s = H / (z1 - z0)`,
//! `px = (x - x0) s`, `py = (z1 - z) s`; a style's width is `width / 1000 * H` pixels.

use super::scene::{Frame, Scene, Shape, Style, TEXT_SIZE};
use crate::Real;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::borrow::Cow;

/// How the GIF is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GifOptions {
    /// Height of each run's panel, px (its width follows the view's aspect).
    pub height: u32,
    /// Playback speed: simulated seconds per second of GIF.
    pub speed: Real,
    /// Frames per second of GIF, at most (the GIF shows the runs' frames at or before each
    /// of its ticks).
    pub fps: Real,
}

impl Default for GifOptions {
    /// 300 px panels, twice real time, 10 frames a second.
    fn default() -> Self {
        GifOptions {
            height: 300,
            speed: 2.0,
            fps: 10.0,
        }
    }
}

/// A GIF that could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("GIF: {0}")]
pub struct GifError(String);

fn failed<E: std::fmt::Debug>(e: E) -> GifError {
    GifError(format!("{e:?}"))
}

fn register_font() {
    crate::report::register_font();
}

/// Pixel size of one panel for a given height.
pub fn panel_size(scene: &Scene, height: u32) -> (u32, u32) {
    let v = scene.view;
    let w = (height as Real * (v.x[1] - v.x[0]) / (v.z[1] - v.z[0])).round();
    (w.max(16.0) as u32, height.max(16))
}

/// World to pixel transform of a panel.
#[derive(Debug, Clone, Copy)]
struct Transform {
    x0: Real,
    z1: Real,
    scale: Real,
    height: Real,
}

impl Transform {
    fn px(&self, p: [Real; 2]) -> (i32, i32) {
        // Far outside the picture is clamped, so huge states draw nothing and never overflow.
        let c = |v: Real| v.clamp(-20_000.0, 20_000.0).round() as i32;
        (
            c((p[0] - self.x0) * self.scale),
            c((self.z1 - p[1]) * self.scale),
        )
    }

    fn width(&self, s: Style) -> u32 {
        ((s.width() / 1000.0 * self.height).round() as u32).max(1)
    }
}

fn colour(s: Style) -> RGBColor {
    let [r, g, b] = s.colour();
    RGBColor(r, g, b)
}

/// Draws `shapes` on `area` with transform `t`.
fn draw_shapes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    t: &Transform,
    shapes: &[Shape],
) -> Result<(), GifError> {
    for shape in shapes {
        let s = shape.style();
        let c = colour(s);
        let line = ShapeStyle {
            color: c.to_rgba(),
            filled: false,
            stroke_width: t.width(s),
        };
        match shape {
            Shape::Line { a, b, .. } => {
                area.draw(&PathElement::new(vec![t.px(*a), t.px(*b)], line))
                    .map_err(failed)?;
            }
            Shape::Disc { c: centre, r, .. } => {
                let radius = ((*r * t.scale).round() as i32).max(2);
                area.draw(&Circle::new(t.px(*centre), radius, c.filled()))
                    .map_err(failed)?;
            }
            Shape::Rect {
                c: centre, size, ..
            } => {
                let a = t.px([centre[0] - size[0] / 2.0, centre[1] + size[1] / 2.0]);
                let b = t.px([centre[0] + size[0] / 2.0, centre[1] - size[1] / 2.0]);
                area.draw(&Rectangle::new([a, b], c.filled()))
                    .map_err(failed)?;
            }
            Shape::Arrow { a, b, .. } => {
                let (pa, pb) = (t.px(*a), t.px(*b));
                let (dx, dy) = ((pb.0 - pa.0) as Real, (pb.1 - pa.1) as Real);
                let len = dx.hypot(dy).max(1.0);
                let head = (4.0 * t.width(s) as Real).min(len);
                let (ux, uy) = (dx / len, dy / len);
                let base = (pb.0 as Real - ux * head, pb.1 as Real - uy * head);
                let half = 0.5 * head;
                let p = |x: Real, y: Real| (x.round() as i32, y.round() as i32);
                area.draw(&PathElement::new(vec![pa, p(base.0, base.1)], line))
                    .map_err(failed)?;
                area.draw(&Polygon::new(
                    vec![
                        pb,
                        p(base.0 - uy * half, base.1 + ux * half),
                        p(base.0 + uy * half, base.1 - ux * half),
                    ],
                    c.filled(),
                ))
                .map_err(failed)?;
            }
            Shape::Marker { c: centre, w, .. } => {
                let (a, b) = (
                    t.px([centre[0] - w, centre[1]]),
                    t.px([centre[0] + w, centre[1]]),
                );
                area.draw(&PathElement::new(vec![a, b], line))
                    .map_err(failed)?;
                let (x, y) = t.px(*centre);
                let d = 2 * t.width(s) as i32 + 1;
                area.draw(&Polygon::new(
                    vec![(x - d, y), (x, y - d), (x + d, y), (x, y + d)],
                    c.filled(),
                ))
                .map_err(failed)?;
            }
            Shape::Text { at, text, .. } => {
                if !text.is_empty() {
                    let size = (TEXT_SIZE / 1000.0 * t.height).round();
                    let font = ("sans-serif", size).into_font().color(&c);
                    area.draw(&Text::new(text.clone(), t.px(*at), font))
                        .map_err(failed)?;
                }
            }
        }
    }
    Ok(())
}

/// The frame of each run shown at time `t`: its last frame at or before `t` (its first
/// before it starts).
pub fn frames_at(scene: &Scene, t: Real) -> Vec<Option<&Frame>> {
    scene
        .runs
        .iter()
        .map(|r| {
            let k = r.frames.partition_point(|f| f.t <= t + 1e-9);
            r.frames.get(k.saturating_sub(1))
        })
        .collect()
}

/// The runs side by side at time `t`, as RGB pixels (`width * height * 3` bytes).
pub fn render_rgb(scene: &Scene, t: Real, height: u32) -> Result<(u32, u32, Vec<u8>), GifError> {
    register_font();
    let (pw, ph) = panel_size(scene, height);
    let n = scene.runs.len() as u32;
    let (w, h) = (pw * n, ph);
    let mut pixels = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        let v = scene.view;
        for (i, frame) in frames_at(scene, t).into_iter().enumerate() {
            let local = Transform {
                x0: v.x[0],
                z1: v.z[1],
                scale: ph as Real / (v.z[1] - v.z[0]),
                height: ph as Real,
            };
            // Each panel clipped to its own rectangle, in its own pixel coordinates.
            let panel = root.clone().shrink((i as u32 * pw, 0), (pw, ph));
            draw_shapes(&panel, &local, &scene.background)?;
            if let Some(f) = frame {
                draw_shapes(&panel, &local, &f.shapes)?;
            }
            if i > 0 {
                panel
                    .draw(&PathElement::new(
                        vec![(0, 0), (0, ph as i32)],
                        colour(Style::Cable),
                    ))
                    .map_err(failed)?;
            }
        }
        root.present().map_err(failed)?;
    }
    Ok((w, h, pixels))
}

/// The GIF's palette: white, a grey ramp, every style's colour and its blends with white.
fn palette() -> Vec<[u8; 3]> {
    let mut p = vec![[255, 255, 255]];
    for k in 1..8u8 {
        let v = 255 - k * 32;
        p.push([v, v, v]);
    }
    for s in Style::ALL {
        let c = s.colour();
        if !p.contains(&c) {
            p.push(c);
        }
        for a in [0.33, 0.66] {
            let blend = c.map(|v| (v as Real * (1.0 - a) + 255.0 * a).round() as u8);
            if !p.contains(&blend) {
                p.push(blend);
            }
        }
    }
    p.truncate(256);
    p
}

/// Index of the palette colour nearest to `rgb`.
fn nearest(palette: &[[u8; 3]], rgb: [u8; 3]) -> u8 {
    let d = |c: &[u8; 3]| -> i32 { (0..3).map(|i| (c[i] as i32 - rgb[i] as i32).pow(2)).sum() };
    (0..palette.len())
        .min_by_key(|&i| d(&palette[i]))
        .unwrap_or(0) as u8
}

/// The scene as an animated GIF that loops, with its frame count.
pub fn gif_bytes(scene: &Scene, options: &GifOptions) -> Result<(Vec<u8>, usize), GifError> {
    if !(options.speed.is_finite()
        && options.speed > 0.0
        && options.fps.is_finite()
        && options.fps > 0.0)
    {
        return Err(GifError(format!(
            "speed {} and fps {} must be finite and above 0",
            options.speed, options.fps
        )));
    }
    let pal = palette();
    let flat: Vec<u8> = pal.iter().flatten().copied().collect();
    let (w, h) = {
        let (pw, ph) = panel_size(scene, options.height);
        (pw * scene.runs.len() as u32, ph)
    };
    if w > u16::MAX as u32 || h > u16::MAX as u32 {
        return Err(GifError(format!("{w} x {h} px is larger than a GIF holds")));
    }
    // The GIF's ticks: every frame time of the runs, thinned to at most `fps` a second.
    let mut times: Vec<Real> = scene
        .runs
        .iter()
        .flat_map(|r| r.frames.iter().map(|f| f.t))
        .collect();
    times.sort_by(|a, b| a.total_cmp(b));
    times.dedup();
    let min_gap = options.speed / options.fps;
    let mut ticks: Vec<Real> = vec![];
    for t in times {
        if ticks.last().is_none_or(|&last| t - last >= min_gap - 1e-9) {
            ticks.push(t);
        }
    }
    let mut out = Vec::new();
    let mut frames = 0;
    {
        let mut enc = gif::Encoder::new(&mut out, w as u16, h as u16, &flat).map_err(failed)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(failed)?;
        let mut cache = std::collections::HashMap::new();
        let mut previous: Option<Vec<u8>> = None;
        let mut pending: Option<gif::Frame<'static>> = None;
        for (k, &t) in ticks.iter().enumerate() {
            let (_, _, rgb) = render_rgb(scene, t, options.height)?;
            let index: Vec<u8> = rgb
                .chunks_exact(3)
                .map(|p| {
                    let c = [p[0], p[1], p[2]];
                    *cache.entry(c).or_insert_with(|| nearest(&pal, c))
                })
                .collect();
            let next = ticks.get(k + 1).copied().unwrap_or(t + min_gap);
            let delay = (((next - t) / options.speed) * 100.0)
                .round()
                .clamp(2.0, 6000.0) as u16;
            let rect = match &previous {
                None => Some((0, 0, w, h)),
                Some(prev) => changed(prev, &index, w, h),
            };
            match rect {
                None => {
                    if let Some(f) = &mut pending {
                        f.delay = f.delay.saturating_add(delay);
                    }
                }
                Some((x0, y0, x1, y1)) => {
                    if let Some(f) = pending.take() {
                        enc.write_frame(&f).map_err(failed)?;
                        frames += 1;
                    }
                    let mut buf = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
                    for y in y0..y1 {
                        let row = (y * w) as usize;
                        buf.extend_from_slice(&index[row + x0 as usize..row + x1 as usize]);
                    }
                    pending = Some(gif::Frame {
                        left: x0 as u16,
                        top: y0 as u16,
                        width: (x1 - x0) as u16,
                        height: (y1 - y0) as u16,
                        buffer: Cow::Owned(buf),
                        delay,
                        dispose: gif::DisposalMethod::Keep,
                        ..gif::Frame::default()
                    });
                }
            }
            previous = Some(index);
        }
        if let Some(f) = pending.take() {
            enc.write_frame(&f).map_err(failed)?;
            frames += 1;
        }
    }
    Ok((out, frames))
}

/// The bounding rectangle `[x0, x1) x [y0, y1)` of the pixels that differ, if any.
fn changed(a: &[u8], b: &[u8], w: u32, h: u32) -> Option<(u32, u32, u32, u32)> {
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for y in 0..h {
        let row = (y * w) as usize;
        for x in 0..w {
            let i = row + x as usize;
            if a[i] != b[i] {
                x0 = x0.min(x);
                x1 = x1.max(x + 1);
                y0 = y0.min(y);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0).then_some((x0, y0, x1, y1))
}
