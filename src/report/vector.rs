//! A vector drawing backend for plotters that records shapes and writes them as SVG or PDF,
//! with every piece of text as the outline of its glyphs (from the figures' embedded
//! typeface): the files need no font on the reader's machine and look as the PNG does.
//!
//! Text is placed as plotters places it on a bitmap (advance widths and kerning of the
//! typeface at the style's size, the baseline half a size below the anchor box's top), so
//! the three formats agree to the pixel on where text is.

use ab_glyph::{Font, FontRef, OutlineCurve, ScaleFont};
use plotters::prelude::DrawingBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, FontTransform,
};
use std::fmt::Write as _;

/// A segment of a path, in pixels (y down).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seg {
    Move(f32, f32),
    Line(f32, f32),
    Cubic(f32, f32, f32, f32, f32, f32),
    Close,
}

/// One recorded shape.
#[derive(Clone)]
enum Shape {
    /// A stroked open path.
    Stroke {
        segs: Vec<Seg>,
        colour: BackendColor,
        width: f32,
    },
    /// A filled path (non-zero winding).
    Fill {
        segs: Vec<Seg>,
        colour: BackendColor,
    },
}

/// What the backend's drawing calls could fail with (nothing does: it only records).
#[derive(Debug, thiserror::Error)]
#[error("vector backend")]
pub struct VectorError;

/// A recorded vector drawing: [`Drawing::svg`] and [`Drawing::pdf`] write it.
pub struct Drawing {
    size: (u32, u32),
    font: FontRef<'static>,
    shapes: Vec<Shape>,
}

/// The plotters backend that records into a [`Drawing`] (as plotters' `BitMapBackend`
/// draws into a buffer).
pub struct VectorBackend<'a>(&'a mut Drawing);

impl<'a> VectorBackend<'a> {
    /// A backend drawing into `drawing`.
    pub fn new(drawing: &'a mut Drawing) -> Self {
        VectorBackend(drawing)
    }
}

impl Drawing {
    /// An empty canvas of `size` pixels whose text uses `font` (a TrueType file).
    pub fn new(size: (u32, u32), font: &'static [u8]) -> Result<Self, ab_glyph::InvalidFont> {
        Ok(Drawing {
            size,
            font: FontRef::try_from_slice(font)?,
            shapes: vec![],
        })
    }

    /// Text as glyph outlines: the same placement as plotters' bitmap text.
    fn text_outline<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Vec<Seg> {
        let size = style.size() as f32;
        let font = self.font.as_scaled(size);
        let (sx, sy) = (font.h_scale_factor(), font.v_scale_factor());
        // The layout box as plotters estimates it: the advances, and size / 1.24 high.
        let mut width = 0f32;
        let mut prev = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            width += font.h_advance(id);
            if let Some(p) = prev {
                width += font.kern(p, id);
            }
            prev = Some(id);
        }
        let (w, h) = (width as i32, (size / 1.24) as i32);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Right => -w,
            HPos::Center => -w / 2,
        } as f32;
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        } as f32;
        let transform = style.transform();
        let place = |x: f32, y: f32| -> (f32, f32) {
            let (x, y) = match transform {
                FontTransform::None => (x, y),
                FontTransform::Rotate90 => (-y, x),
                FontTransform::Rotate180 => (-x, -y),
                FontTransform::Rotate270 => (y, -x),
            };
            (pos.0 as f32 + x, pos.1 as f32 + y)
        };
        let baseline = dy + size / 2.0;
        let mut segs = vec![];
        let mut x_shift = 0f32;
        let mut prev = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                x_shift += font.kern(p, id);
            }
            prev = Some(id);
            if let Some(outline) = self.font.outline(id) {
                let ox = dx + x_shift.trunc();
                let pt = |p: ab_glyph::Point| place(ox + p.x * sx, baseline - p.y * sy);
                let mut last: Option<ab_glyph::Point> = None;
                for curve in &outline.curves {
                    let (start, end) = match curve {
                        OutlineCurve::Line(a, b) => (*a, *b),
                        OutlineCurve::Quad(a, _, b) => (*a, *b),
                        OutlineCurve::Cubic(a, _, _, b) => (*a, *b),
                    };
                    if last != Some(start) {
                        if last.is_some() {
                            segs.push(Seg::Close);
                        }
                        let (x, y) = pt(start);
                        segs.push(Seg::Move(x, y));
                    }
                    match curve {
                        OutlineCurve::Line(_, b) => {
                            let (x, y) = pt(*b);
                            segs.push(Seg::Line(x, y));
                        }
                        OutlineCurve::Quad(a, c, b) => {
                            // The quadratic as the cubic with control points 2/3 of the way.
                            let c1 = ab_glyph::point(
                                a.x + 2.0 / 3.0 * (c.x - a.x),
                                a.y + 2.0 / 3.0 * (c.y - a.y),
                            );
                            let c2 = ab_glyph::point(
                                b.x + 2.0 / 3.0 * (c.x - b.x),
                                b.y + 2.0 / 3.0 * (c.y - b.y),
                            );
                            let ((x1, y1), (x2, y2), (x, y)) = (pt(c1), pt(c2), pt(*b));
                            segs.push(Seg::Cubic(x1, y1, x2, y2, x, y));
                        }
                        OutlineCurve::Cubic(_, c1, c2, b) => {
                            let ((x1, y1), (x2, y2), (x, y)) = (pt(*c1), pt(*c2), pt(*b));
                            segs.push(Seg::Cubic(x1, y1, x2, y2, x, y));
                        }
                    }
                    last = Some(end);
                }
                if last.is_some() {
                    segs.push(Seg::Close);
                }
            }
            x_shift += font.h_advance(id);
        }
        segs
    }

    /// The drawing as an SVG document (text as paths, no font requested).
    pub fn svg(&self) -> String {
        let (w, h) = self.size;
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n"
        );
        for shape in &self.shapes {
            let (segs, colour) = match shape {
                Shape::Stroke { segs, colour, .. } | Shape::Fill { segs, colour } => (segs, colour),
            };
            s.push_str("<path d=\"");
            for seg in segs {
                let _ = match *seg {
                    Seg::Move(x, y) => write!(s, "M{} {}", num(x), num(y)),
                    Seg::Line(x, y) => write!(s, "L{} {}", num(x), num(y)),
                    Seg::Cubic(a, b, c, d, x, y) => write!(
                        s,
                        "C{} {} {} {} {} {}",
                        num(a),
                        num(b),
                        num(c),
                        num(d),
                        num(x),
                        num(y)
                    ),
                    Seg::Close => write!(s, "Z"),
                };
            }
            let (r, g, b) = colour.rgb;
            let alpha = if colour.alpha < 1.0 {
                format!(" opacity=\"{}\"", num(colour.alpha as f32))
            } else {
                String::new()
            };
            let _ = match shape {
                Shape::Stroke { width, .. } => writeln!(
                    s,
                    "\" fill=\"none\" stroke=\"#{r:02x}{g:02x}{b:02x}\" stroke-width=\"{}\" stroke-linejoin=\"round\"{alpha}/>",
                    num(*width)
                ),
                Shape::Fill { .. } => {
                    writeln!(s, "\" fill=\"#{r:02x}{g:02x}{b:02x}\" stroke=\"none\"{alpha}/>")
                }
            };
        }
        s.push_str("</svg>\n");
        s
    }

    /// The drawing as a one-page PDF, one pixel a point (text as paths, no font needed).
    pub fn pdf(&self) -> Vec<u8> {
        use pdf_writer::{Content, Finish, Name, Pdf, Rect, Ref};
        let (w, h) = (self.size.0 as f32, self.size.1 as f32);
        let (catalog, tree, page, content_id) =
            (Ref::new(1), Ref::new(2), Ref::new(3), Ref::new(4));
        // One graphics state per opacity used (PDF sets opacity by named states).
        let mut alphas: Vec<u32> = vec![];
        for shape in &self.shapes {
            let (Shape::Stroke { colour, .. } | Shape::Fill { colour, .. }) = shape;
            let a = (colour.alpha.clamp(0.0, 1.0) * 1000.0).round() as u32;
            if a < 1000 && !alphas.contains(&a) {
                alphas.push(a);
            }
        }
        let mut content = Content::new();
        let y = |v: f32| h - v;
        for shape in &self.shapes {
            let (segs, colour) = match shape {
                Shape::Stroke { segs, colour, .. } | Shape::Fill { segs, colour } => (segs, colour),
            };
            let a = (colour.alpha.clamp(0.0, 1.0) * 1000.0).round() as u32;
            content.save_state();
            if a < 1000 {
                content.set_parameters(Name(format!("A{a}").as_bytes()));
            }
            let (r, g, b) = colour.rgb;
            let (r, g, b) = (r as f32 / 255.0, g as f32 / 255.0, b as f32 / 255.0);
            for seg in segs {
                match *seg {
                    Seg::Move(px, py) => content.move_to(px, y(py)),
                    Seg::Line(px, py) => content.line_to(px, y(py)),
                    Seg::Cubic(a, b, c, d, px, py) => content.cubic_to(a, y(b), c, y(d), px, y(py)),
                    Seg::Close => content.close_path(),
                };
            }
            match shape {
                Shape::Stroke { width, .. } => {
                    content
                        .set_stroke_rgb(r, g, b)
                        .set_line_width(*width)
                        .set_line_join(pdf_writer::types::LineJoinStyle::RoundJoin)
                        .stroke();
                }
                Shape::Fill { .. } => {
                    content.set_fill_rgb(r, g, b).fill_nonzero();
                }
            }
            content.restore_state();
        }
        let mut pdf = Pdf::new();
        pdf.catalog(catalog).pages(tree);
        pdf.pages(tree).kids([page]).count(1);
        let mut p = pdf.page(page);
        p.media_box(Rect::new(0.0, 0.0, w, h));
        p.parent(tree);
        p.contents(content_id);
        {
            let mut resources = p.resources();
            let mut states = resources.ext_g_states();
            for (i, a) in alphas.iter().enumerate() {
                states.pair(Name(format!("A{a}").as_bytes()), Ref::new(5 + i as i32));
            }
        }
        p.finish();
        for (i, a) in alphas.iter().enumerate() {
            let alpha = *a as f32 / 1000.0;
            pdf.ext_graphics(Ref::new(5 + i as i32))
                .non_stroking_alpha(alpha)
                .stroking_alpha(alpha);
        }
        pdf.stream(content_id, &content.finish());
        pdf.finish()
    }

    fn push_stroke(&mut self, points: &[(f32, f32)], colour: BackendColor, width: u32) {
        if colour.alpha == 0.0 || points.len() < 2 {
            return;
        }
        let mut segs = vec![Seg::Move(points[0].0, points[0].1)];
        segs.extend(points[1..].iter().map(|&(x, y)| Seg::Line(x, y)));
        self.shapes.push(Shape::Stroke {
            segs,
            colour,
            width: width.max(1) as f32,
        });
    }
}

/// A coordinate with at most two decimals, without trailing zeros.
fn num(v: f32) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Pixel centre of a backend coordinate (plotters' bitmap draws a 1-pixel line through
/// the centre of its pixels).
fn c(p: BackendCoord) -> (f32, f32) {
    (p.0 as f32 + 0.5, p.1 as f32 + 0.5)
}

impl DrawingBackend for VectorBackend<'_> {
    type ErrorType = VectorError;

    fn get_size(&self) -> (u32, u32) {
        self.0.size
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<VectorError>> {
        Ok(())
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<VectorError>> {
        Ok(())
    }

    fn draw_pixel(
        &mut self,
        p: BackendCoord,
        colour: BackendColor,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        if colour.alpha > 0.0 {
            let (x, y) = (p.0 as f32, p.1 as f32);
            self.0.shapes.push(Shape::Fill {
                segs: vec![
                    Seg::Move(x, y),
                    Seg::Line(x + 1.0, y),
                    Seg::Line(x + 1.0, y + 1.0),
                    Seg::Line(x, y + 1.0),
                    Seg::Close,
                ],
                colour,
            });
        }
        Ok(())
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        self.0
            .push_stroke(&[c(from), c(to)], style.color(), style.stroke_width());
        Ok(())
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        ul: BackendCoord,
        br: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        let colour = style.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        if fill {
            let (x0, y0, x1, y1) = (
                ul.0 as f32,
                ul.1 as f32,
                br.0 as f32 + 1.0,
                br.1 as f32 + 1.0,
            );
            self.0.shapes.push(Shape::Fill {
                segs: vec![
                    Seg::Move(x0, y0),
                    Seg::Line(x1, y0),
                    Seg::Line(x1, y1),
                    Seg::Line(x0, y1),
                    Seg::Close,
                ],
                colour,
            });
        } else {
            let (a, b) = (c(ul), c(br));
            self.0.push_stroke(
                &[a, (b.0, a.1), b, (a.0, b.1), a],
                colour,
                style.stroke_width(),
            );
        }
        Ok(())
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        let points: Vec<(f32, f32)> = path.into_iter().map(c).collect();
        self.0
            .push_stroke(&points, style.color(), style.stroke_width());
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        centre: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        let colour = style.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        // Four cubic arcs (kappa = 4 (sqrt 2 - 1) / 3).
        let (x, y, r) = (centre.0 as f32 + 0.5, centre.1 as f32 + 0.5, radius as f32);
        let k = 0.552_284_8 * r;
        let segs = vec![
            Seg::Move(x + r, y),
            Seg::Cubic(x + r, y + k, x + k, y + r, x, y + r),
            Seg::Cubic(x - k, y + r, x - r, y + k, x - r, y),
            Seg::Cubic(x - r, y - k, x - k, y - r, x, y - r),
            Seg::Cubic(x + k, y - r, x + r, y - k, x + r, y),
            Seg::Close,
        ];
        self.0.shapes.push(if fill {
            Shape::Fill { segs, colour }
        } else {
            Shape::Stroke {
                segs,
                colour,
                width: style.stroke_width().max(1) as f32,
            }
        });
        Ok(())
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        let colour = style.color();
        let points: Vec<BackendCoord> = vert.into_iter().collect();
        if colour.alpha == 0.0 || points.len() < 3 {
            return Ok(());
        }
        let mut segs = vec![Seg::Move(points[0].0 as f32, points[0].1 as f32)];
        segs.extend(
            points[1..]
                .iter()
                .map(|p| Seg::Line(p.0 as f32, p.1 as f32)),
        );
        segs.push(Seg::Close);
        self.0.shapes.push(Shape::Fill { segs, colour });
        Ok(())
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<VectorError>> {
        let colour = style.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        let segs = self.0.text_outline(text, style, pos);
        if !segs.is_empty() {
            self.0.shapes.push(Shape::Fill { segs, colour });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::prelude::*;

    #[test]
    fn text_becomes_outlines_and_no_font_is_requested() {
        let mut d = Drawing::new((200, 100), dejavu::sans::regular()).unwrap();
        {
            let root = VectorBackend::new(&mut d).into_drawing_area();
            root.fill(&WHITE).unwrap();
            root.draw(&Text::new("x = 0.5 m", (10, 10), ("sans-serif", 20)))
                .unwrap();
        }
        let svg = d.svg();
        assert!(!svg.contains("<text"), "{svg}");
        assert!(!svg.contains("font"), "{svg}");
        // The glyph outlines: curves for the round letters.
        assert!(svg.matches('C').count() > 10);
        let pdf = d.pdf();
        assert!(pdf.starts_with(b"%PDF-"));
        assert!(!String::from_utf8_lossy(&pdf).contains("/Font"));
    }
}
