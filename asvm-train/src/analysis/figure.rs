//! The drawing surface of every figure the CLI writes (`flow`, `planes_*`, `trajectories_3d`,
//! `gridsearch`, the robot's `path`): a plotters backend that renders either a PNG or an SVG,
//! chosen by the file's extension ([`Format`]), and writes the file whole
//! ([`crate::model_io::write_atomic`]).
//!
//! Why not plotters' own bitmap and SVG backends: its ab_glyph text places each glyph at the pen
//! position without the glyph's left side bearing (so "class" rendered as "dass" and "demos" as
//! "dem os" with any font), and its rasterizer does not anti-alias, so curves came out as pixel
//! staircases. Here text is laid out with ab_glyph (advance, kerning and bearings) from the
//! embedded DejaVu Sans (`assets/DejaVuSans.ttf`, Bitstream Vera licence in
//! `assets/DejaVuSans-LICENSE.txt`: redistribution allowed), lines, circles and polygons are drawn
//! with coverage anti-aliasing, and the SVG is written as plain elements (text as `<text>` with
//! the same font family, colour maps as an embedded PNG image).

use std::fmt::Write as _;
use std::path::Path;
use std::sync::{Once, OnceLock};

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use plotters::coord::Shift;
use plotters::prelude::{DrawingArea, DrawingAreaErrorKind, IntoDrawingArea};
use plotters::style::FontStyle;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind, FontTransform,
};

use crate::error::{Result, TrainError};

/// The embedded font (DejaVu Sans).
pub static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The font family the figures name (the SVG's `font-family` lists it before `sans-serif`).
pub const FAMILY: &str = "sans-serif";

/// The parsed embedded font.
pub fn font() -> &'static FontRef<'static> {
    static F: OnceLock<FontRef<'static>> = OnceLock::new();
    F.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded DejaVu Sans parses"))
}

/// Registers the embedded font with plotters as "sans-serif" (its own text-size estimates use
/// it); idempotent.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT_BYTES);
    });
}

/// The file format of a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Format {
    /// PNG (anti-aliased raster).
    #[default]
    #[value(name = "png")]
    Png,
    /// SVG (vector; text as text).
    #[value(name = "svg")]
    Svg,
}

impl Format {
    /// SVG for a path ending in `.svg` (any case), else PNG.
    pub fn of(path: &Path) -> Format {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("svg") => Format::Svg,
            _ => Format::Png,
        }
    }

    /// The file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }

    /// `name` with its `.png` extension (if any) replaced by this format's.
    pub fn file_name(self, name: &str) -> String {
        let stem = name.strip_suffix(".png").unwrap_or(name);
        format!("{stem}.{}", self.extension())
    }
}

/// What a drawing closure returns.
pub type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// The drawing area of a figure.
pub type Area<'a> = DrawingArea<Canvas<'a>, Shift>;

/// One line of text laid out in the embedded font: glyphs positioned from the top-left corner
/// of its box (the baseline at `ascent`).
pub struct TextLayout {
    /// Positioned glyphs.
    pub glyphs: Vec<ab_glyph::Glyph>,
    /// Advance width (px).
    pub width: f32,
    /// Ascent above the baseline (px).
    pub ascent: f32,
    /// Box height, ascent − descent (px).
    pub height: f32,
}

/// The em size of a plotters text size: plotters' convention (its SVG writes `font-size` =
/// size / 1.24), kept so that a PNG and an SVG of one figure agree.
pub fn em(size: f64) -> f32 {
    (size / 1.24) as f32
}

/// Lays out `text` at plotters text size `size`: advances, kerning and side bearings.
pub fn layout(text: &str, size: f64) -> TextLayout {
    let f = font();
    let upem = f.units_per_em().unwrap_or(2048.0);
    let scale = PxScale::from(em(size) * f.height_unscaled() / upem);
    let sf = f.as_scaled(scale);
    let ascent = sf.ascent();
    let mut caret = 0.0f32;
    let mut prev = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            caret += sf.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(scale, ab_glyph::point(caret, ascent)));
        caret += sf.h_advance(id);
        prev = Some(id);
    }
    TextLayout { glyphs, width: caret, ascent, height: ascent - sf.descent() }
}

/// Whether the embedded font has a glyph for every character of `text` (spaces and controls
/// aside).
pub fn renders(text: &str) -> bool {
    let f = font();
    text.chars().all(|c| c.is_whitespace() || c.is_control() || f.glyph_id(c).0 != 0)
}

/// Where a backend draws to.
enum Target<'a> {
    /// RGB, row-major.
    Raster(&'a mut [u8]),
    /// SVG elements (the header and the closing tag are written by [`render`]).
    Svg(&'a mut String),
}

/// The plotters backend of the figures (see the module docs).
pub struct Canvas<'a> {
    size: (u32, u32),
    target: Target<'a>,
}

/// The error of a [`Canvas`] (drawing itself cannot fail; the file is written afterwards).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CanvasError(String);

type DResult = std::result::Result<(), DrawingErrorKind<CanvasError>>;

fn rgb_hex(c: BackendColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.rgb.0, c.rgb.1, c.rgb.2)
}

fn opacity_attr(name: &str, alpha: f64) -> String {
    if alpha >= 1.0 {
        String::new()
    } else {
        format!(" {name}=\"{:.3}\"", alpha.max(0.0))
    }
}

/// XML text escaping.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

fn seg_dist(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let (qx, qy) = (a.0 + t * dx - p.0, a.1 + t * dy - p.1);
    (qx * qx + qy * qy).sqrt()
}

impl<'a> Canvas<'a> {
    fn blend(buf: &mut [u8], size: (u32, u32), x: i32, y: i32, c: (u8, u8, u8), a: f64) {
        if x < 0 || y < 0 || x as u32 >= size.0 || y as u32 >= size.1 || a <= 0.0 {
            return;
        }
        let i = (y as usize * size.0 as usize + x as usize) * 3;
        let a = a.min(1.0);
        for (k, v) in [c.0, c.1, c.2].into_iter().enumerate() {
            let old = buf[i + k] as f64;
            buf[i + k] = (old + (v as f64 - old) * a).round() as u8;
        }
    }

    /// Blends a coverage map (pixel → coverage in 0..=1, max over the primitives) in one pass.
    fn blend_coverage(&mut self, cov: &std::collections::HashMap<(i32, i32), f32>, c: BackendColor) {
        let size = self.size;
        if let Target::Raster(buf) = &mut self.target {
            for (&(x, y), &a) in cov {
                Self::blend(buf, size, x, y, c.rgb, c.alpha * a as f64);
            }
        }
    }

    fn clip_box(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<(i32, i32, i32, i32)> {
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        let (x0, y0) = (x0.floor().max(0.0), y0.floor().max(0.0));
        let (x1, y1) = (x1.ceil().min(w - 1.0), y1.ceil().min(h - 1.0));
        (x0 <= x1 && y0 <= y1).then_some((x0 as i32, y0 as i32, x1 as i32, y1 as i32))
    }

    fn stroke_path(&mut self, pts: &[BackendCoord], width: f64, c: BackendColor) {
        let mut cov: std::collections::HashMap<(i32, i32), f32> = std::collections::HashMap::new();
        let r = width.max(1.0) / 2.0;
        let f = |p: BackendCoord| (p.0 as f64, p.1 as f64);
        let segs: Vec<((f64, f64), (f64, f64))> = if pts.len() == 1 {
            vec![(f(pts[0]), f(pts[0]))]
        } else {
            pts.windows(2).map(|w| (f(w[0]), f(w[1]))).collect()
        };
        for (a, b) in segs {
            let Some((x0, y0, x1, y1)) = self.clip_box(
                a.0.min(b.0) - r - 1.0,
                a.1.min(b.1) - r - 1.0,
                a.0.max(b.0) + r + 1.0,
                a.1.max(b.1) + r + 1.0,
            ) else {
                continue;
            };
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let d = seg_dist((x as f64, y as f64), a, b);
                    let v = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                    if v > 0.0 {
                        let e = cov.entry((x, y)).or_insert(0.0);
                        *e = e.max(v);
                    }
                }
            }
        }
        self.blend_coverage(&cov, c);
    }

    fn svg(&mut self) -> Option<&mut String> {
        match &mut self.target {
            Target::Svg(s) => Some(s),
            Target::Raster(_) => None,
        }
    }
}

impl DrawingBackend for Canvas<'_> {
    type ErrorType = CanvasError;

    fn get_size(&self) -> (u32, u32) {
        self.size
    }

    fn ensure_prepared(&mut self) -> DResult {
        Ok(())
    }

    fn present(&mut self) -> DResult {
        Ok(())
    }

    fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> DResult {
        let size = self.size;
        match &mut self.target {
            Target::Raster(buf) => Self::blend(buf, size, p.0, p.1, c.rgb, c.alpha),
            Target::Svg(s) => {
                let _ = writeln!(
                    s,
                    "<rect x=\"{}\" y=\"{}\" width=\"1\" height=\"1\" fill=\"{}\"{}/>",
                    p.0,
                    p.1,
                    rgb_hex(c),
                    opacity_attr("fill-opacity", c.alpha)
                );
            }
        }
        Ok(())
    }

    fn draw_line<S: BackendStyle>(&mut self, from: BackendCoord, to: BackendCoord, style: &S) -> DResult {
        self.draw_path([from, to], style)
    }

    fn draw_rect<S: BackendStyle>(&mut self, ul: BackendCoord, br: BackendCoord, style: &S, fill: bool) -> DResult {
        let c = style.color();
        if c.alpha <= 0.0 {
            return Ok(());
        }
        let (x0, x1) = (ul.0.min(br.0), ul.0.max(br.0));
        let (y0, y1) = (ul.1.min(br.1), ul.1.max(br.1));
        if let Some(s) = self.svg() {
            if fill {
                let _ = writeln!(
                    s,
                    "<rect x=\"{x0}\" y=\"{y0}\" width=\"{}\" height=\"{}\" fill=\"{}\"{}/>",
                    x1 - x0 + 1,
                    y1 - y0 + 1,
                    rgb_hex(c),
                    opacity_attr("fill-opacity", c.alpha)
                );
            } else {
                let _ = writeln!(
                    s,
                    "<rect x=\"{x0}\" y=\"{y0}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{}\"{}/>",
                    x1 - x0,
                    y1 - y0,
                    rgb_hex(c),
                    style.stroke_width().max(1),
                    opacity_attr("stroke-opacity", c.alpha)
                );
            }
            return Ok(());
        }
        if fill {
            let size = self.size;
            if let (Some((cx0, cy0, cx1, cy1)), Target::Raster(buf)) =
                (self.clip_box(x0 as f64, y0 as f64, x1 as f64, y1 as f64), &mut self.target)
            {
                for y in cy0.max(y0)..=cy1.min(y1) {
                    for x in cx0.max(x0)..=cx1.min(x1) {
                        Self::blend(buf, size, x, y, c.rgb, c.alpha);
                    }
                }
            }
        } else {
            self.stroke_path(&[(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)], style.stroke_width() as f64, c);
        }
        Ok(())
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(&mut self, path: I, style: &S) -> DResult {
        let c = style.color();
        if c.alpha <= 0.0 {
            return Ok(());
        }
        let pts: Vec<BackendCoord> = path.into_iter().collect();
        if pts.is_empty() {
            return Ok(());
        }
        let w = style.stroke_width().max(1);
        if let Some(s) = self.svg() {
            let mut p = String::new();
            for (x, y) in &pts {
                let _ = write!(p, "{x},{y} ");
            }
            let _ = writeln!(
                s,
                "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"{w}\" stroke-linejoin=\"round\" \
                 stroke-linecap=\"round\"{} points=\"{}\"/>",
                rgb_hex(c),
                opacity_attr("stroke-opacity", c.alpha),
                p.trim_end()
            );
            return Ok(());
        }
        self.stroke_path(&pts, w as f64, c);
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(&mut self, center: BackendCoord, radius: u32, style: &S, fill: bool) -> DResult {
        let c = style.color();
        if c.alpha <= 0.0 {
            return Ok(());
        }
        let r = radius as f64;
        let sw = style.stroke_width().max(1) as f64;
        if let Some(s) = self.svg() {
            let paint = if fill {
                format!("fill=\"{}\"{}", rgb_hex(c), opacity_attr("fill-opacity", c.alpha))
            } else {
                format!(
                    "fill=\"none\" stroke=\"{}\" stroke-width=\"{sw}\"{}",
                    rgb_hex(c),
                    opacity_attr("stroke-opacity", c.alpha)
                )
            };
            let _ = writeln!(s, "<circle cx=\"{}\" cy=\"{}\" r=\"{radius}\" {paint}/>", center.0, center.1);
            return Ok(());
        }
        let (cx, cy) = (center.0 as f64, center.1 as f64);
        let ext = r + sw + 1.0;
        let Some((x0, y0, x1, y1)) = self.clip_box(cx - ext, cy - ext, cx + ext, cy + ext) else { return Ok(()) };
        let mut cov = std::collections::HashMap::new();
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                let v = if fill { r + 0.5 - d } else { sw / 2.0 + 0.5 - (d - r).abs() };
                let v = v.clamp(0.0, 1.0) as f32;
                if v > 0.0 {
                    cov.insert((x, y), v);
                }
            }
        }
        self.blend_coverage(&cov, c);
        Ok(())
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(&mut self, vert: I, style: &S) -> DResult {
        let c = style.color();
        let v: Vec<(f64, f64)> = vert.into_iter().map(|p| (p.0 as f64, p.1 as f64)).collect();
        if c.alpha <= 0.0 || v.len() < 3 {
            return Ok(());
        }
        if let Some(s) = self.svg() {
            let pts: Vec<String> = v.iter().map(|p| format!("{},{}", p.0, p.1)).collect();
            let _ = writeln!(
                s,
                "<polygon fill=\"{}\"{} points=\"{}\"/>",
                rgb_hex(c),
                opacity_attr("fill-opacity", c.alpha),
                pts.join(" ")
            );
            return Ok(());
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in &v {
            x0 = x0.min(p.0);
            y0 = y0.min(p.1);
            x1 = x1.max(p.0);
            y1 = y1.max(p.1);
        }
        let Some((bx0, by0, bx1, by1)) = self.clip_box(x0 - 1.0, y0 - 1.0, x1 + 1.0, y1 + 1.0) else { return Ok(()) };
        let mut cov = std::collections::HashMap::new();
        for y in by0..=by1 {
            for x in bx0..=bx1 {
                let p = (x as f64, y as f64);
                let mut inside = false;
                let mut d = f64::INFINITY;
                for k in 0..v.len() {
                    let (a, b) = (v[k], v[(k + 1) % v.len()]);
                    if (a.1 > p.1) != (b.1 > p.1) && p.0 < a.0 + (p.1 - a.1) / (b.1 - a.1) * (b.0 - a.0) {
                        inside = !inside;
                    }
                    d = d.min(seg_dist(p, a, b));
                }
                let val = if inside { (0.5 + d).min(1.0) } else { (0.5 - d).max(0.0) } as f32;
                if val > 0.0 {
                    cov.insert((x, y), val);
                }
            }
        }
        self.blend_coverage(&cov, c);
        Ok(())
    }

    fn draw_text<T: BackendTextStyle>(&mut self, text: &str, style: &T, pos: BackendCoord) -> DResult {
        let c = style.color();
        if c.alpha <= 0.0 || text.is_empty() {
            return Ok(());
        }
        let lay = layout(text, style.size());
        let dx = match style.anchor().h_pos {
            HPos::Left => 0.0,
            HPos::Center => -lay.width / 2.0,
            HPos::Right => -lay.width,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0.0,
            VPos::Center => -lay.height / 2.0,
            VPos::Bottom => -lay.height,
        };
        let trans = style.transform();
        if let Some(s) = self.svg() {
            let anchor = match style.anchor().h_pos {
                HPos::Left => "start",
                HPos::Center => "middle",
                HPos::Right => "end",
            };
            let rot = match trans {
                FontTransform::None => String::new(),
                FontTransform::Rotate90 => format!(" transform=\"rotate(90 {} {})\"", pos.0, pos.1),
                FontTransform::Rotate180 => format!(" transform=\"rotate(180 {} {})\"", pos.0, pos.1),
                FontTransform::Rotate270 => format!(" transform=\"rotate(270 {} {})\"", pos.0, pos.1),
            };
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{:.1}\" font-family=\"DejaVu Sans, {FAMILY}\" font-size=\"{:.1}\" \
                 text-anchor=\"{anchor}\" fill=\"{}\"{}{rot}>{}</text>",
                pos.0,
                pos.1 as f32 + dy + lay.ascent,
                em(style.size()),
                rgb_hex(c),
                opacity_attr("fill-opacity", c.alpha),
                escape(text)
            );
            return Ok(());
        }
        let f = font();
        let mut cov: std::collections::HashMap<(i32, i32), f32> = std::collections::HashMap::new();
        for g in lay.glyphs {
            let Some(o) = f.outline_glyph(g) else { continue };
            let b = o.px_bounds();
            o.draw(|x, y, v| {
                let lx = (b.min.x + x as f32 + dx).round() as i32;
                let ly = (b.min.y + y as f32 + dy).round() as i32;
                let (tx, ty) = trans.transform(lx, ly);
                let e = cov.entry((pos.0 + tx, pos.1 + ty)).or_insert(0.0);
                *e = (*e + v).min(1.0);
            });
        }
        self.blend_coverage(&cov, c);
        Ok(())
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> std::result::Result<(u32, u32), DrawingErrorKind<CanvasError>> {
        let l = layout(text, style.size());
        Ok((l.width.ceil().max(0.0) as u32, l.height.ceil().max(0.0) as u32))
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, (iw, ih): (u32, u32), src: &[u8]) -> DResult {
        let size = self.size;
        match &mut self.target {
            Target::Raster(buf) => {
                for y in 0..ih as i32 {
                    for x in 0..iw as i32 {
                        let (px, py) = (pos.0 + x, pos.1 + y);
                        if px < 0 || py < 0 || px as u32 >= size.0 || py as u32 >= size.1 {
                            continue;
                        }
                        let i = (y as usize * iw as usize + x as usize) * 3;
                        let o = (py as usize * size.0 as usize + px as usize) * 3;
                        if let (Some(s), Some(d)) = (src.get(i..i + 3), buf.get_mut(o..o + 3)) {
                            d.copy_from_slice(s);
                        }
                    }
                }
            }
            Target::Svg(s) => {
                let png =
                    encode_png(src, iw, ih).map_err(|e| DrawingErrorKind::DrawingError(CanvasError(e.to_string())))?;
                let _ = writeln!(
                    s,
                    "<image x=\"{}\" y=\"{}\" width=\"{iw}\" height=\"{ih}\" preserveAspectRatio=\"none\" \
                     style=\"image-rendering:optimizeQuality\" href=\"data:image/png;base64,{}\"/>",
                    pos.0,
                    pos.1,
                    base64(&png)
                );
            }
        }
        Ok(())
    }
}

/// PNG bytes of an RGB image.
pub fn encode_png(rgb: &[u8], w: u32, h: u32) -> std::result::Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header()?;
        wr.write_image_data(rgb)?;
    }
    Ok(out)
}

/// Standard base64 with padding.
pub fn base64(b: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(b.len().div_ceil(3) * 4);
    for ch in b.chunks(3) {
        let n = (ch[0] as u32) << 16 | (*ch.get(1).unwrap_or(&0) as u32) << 8 | *ch.get(2).unwrap_or(&0) as u32;
        s.push(A[(n >> 18) as usize & 63] as char);
        s.push(A[(n >> 12) as usize & 63] as char);
        s.push(if ch.len() > 1 { A[(n >> 6) as usize & 63] as char } else { '=' });
        s.push(if ch.len() > 2 { A[n as usize & 63] as char } else { '=' });
    }
    s
}

/// A drawing closure's error as a source a [`TrainError`] can carry across threads: plotters'
/// error as it is, any other by its message.
fn sendable(e: Box<dyn std::error::Error>) -> Box<dyn std::error::Error + Send + Sync> {
    match e.downcast::<DrawingAreaErrorKind<CanvasError>>() {
        Ok(e) => e,
        Err(e) => e.to_string().into(),
    }
}

/// Draws a figure of `size` pixels with `draw` and writes it to `path` whole, as PNG or SVG by
/// the path's extension ([`Format::of`]). `title` becomes the SVG's `<title>`.
pub fn render(path: &Path, size: (u32, u32), title: &str, draw: impl FnOnce(&Area<'_>) -> DrawResult) -> Result<()> {
    register_font();
    let fail = |source: Box<dyn std::error::Error + Send + Sync>| TrainError::Plot { path: path.into(), source };
    let drawn = |e: Box<dyn std::error::Error>| fail(sendable(e));
    let bytes = match Format::of(path) {
        Format::Png => {
            let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
            {
                let root = Canvas { size, target: Target::Raster(&mut buf) }.into_drawing_area();
                draw(&root).map_err(drawn)?;
                root.present().map_err(|e| fail(e.into()))?;
            }
            encode_png(&buf, size.0, size.1).map_err(|e| fail(e.into()))?
        }
        Format::Svg => {
            let mut s = String::new();
            let _ = writeln!(
                s,
                "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" \
                 version=\"1.1\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n<title>{}</title>",
                escape(title),
                w = size.0,
                h = size.1
            );
            let mut body = String::new();
            {
                let root = Canvas { size, target: Target::Svg(&mut body) }.into_drawing_area();
                draw(&root).map_err(drawn)?;
                root.present().map_err(|e| fail(e.into()))?;
            }
            s.push_str(&body);
            s.push_str("</svg>\n");
            s.into_bytes()
        }
    };
    crate::model_io::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_do_not_overlap_and_keep_their_bearings() {
        // The plotters bug: "cl" drawn with the l's bearing dropped, touching the c ("dass").
        let l = layout("class", 20.0);
        let f = font();
        let boxes: Vec<_> = l.glyphs.iter().filter_map(|g| f.outline_glyph(g.clone())).map(|o| o.px_bounds()).collect();
        assert_eq!(boxes.len(), 5);
        for w in boxes.windows(2) {
            assert!(w[1].min.x >= w[0].max.x - 0.5, "glyph boxes overlap: {:?} then {:?}", w[0], w[1]);
        }
        // The gap between "m" and "o" of "demos" is a normal inter-letter gap, not a space.
        let l = layout("demos", 20.0);
        let b: Vec<_> = l.glyphs.iter().filter_map(|g| f.outline_glyph(g.clone())).map(|o| o.px_bounds()).collect();
        let gap = b[3].min.x - b[2].max.x;
        let space = f.as_scaled(l.glyphs[0].scale).h_advance(f.glyph_id(' '));
        assert!(gap < 0.6 * space, "gap m–o {gap} px, a space is {space} px");
    }

    /// A drawing that fails is a [`TrainError::Plot`] naming the file, with plotters' error as
    /// its source (any other error by its message), and nothing is written.
    #[test]
    fn a_failed_drawing_is_a_plot_error_and_writes_nothing() {
        use std::error::Error as _;
        let d = tempfile::tempdir().unwrap();
        for name in ["f.png", "f.svg"] {
            let path = d.path().join(name);
            let e = render(&path, (20, 10), "t", |_| Err(DrawingAreaErrorKind::<CanvasError>::LayoutError.into()))
                .unwrap_err();
            let TrainError::Plot { path: p, source } = &e else { panic!("{e:?}") };
            assert_eq!(p, &path);
            assert!(source.downcast_ref::<DrawingAreaErrorKind<CanvasError>>().is_some(), "{source:?}");
            assert!(e.to_string().starts_with(&format!("plotting {}: ", path.display())), "{e}");
            assert!(e.source().is_some() && !path.exists());
            let e = render(&path, (20, 10), "t", |_| Err("no axis".into())).unwrap_err();
            assert_eq!(e.to_string(), format!("plotting {}: no axis", path.display()));
        }
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn base64_matches_the_rfc_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn format_follows_the_extension() {
        assert_eq!(Format::of(Path::new("a/flow.svg")), Format::Svg);
        assert_eq!(Format::of(Path::new("a/flow.SVG")), Format::Svg);
        assert_eq!(Format::of(Path::new("a/flow.png")), Format::Png);
        assert_eq!(Format::of(Path::new(".asvm-tmp-1-2.svg")), Format::Svg);
        assert_eq!(Format::Svg.file_name("planes_A.png"), "planes_A.svg");
        assert_eq!(Format::Png.file_name("path.png"), "path.png");
    }

    #[test]
    fn the_font_has_the_figures_symbols() {
        assert!(renders("σ β α ≥ ≤ × ± → ‖ ▲ μ ẋ h_m − max_{k≠m} x* e_m (%) Å"));
        assert!(!renders("\u{10FFFF}"));
    }
}
