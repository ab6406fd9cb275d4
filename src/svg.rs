//! A small, dependency-free SVG writer for the pictures vtinv draws (shapes, tracks,
//! spectrograms, scatter plots). A [`Svg`] document holds [`Panel`]s; a panel maps data
//! coordinates to a rectangle of the page, draws axes and clips nothing (callers keep data in
//! range).

use std::fmt::Write as _;

/// An SVG document being built.
#[derive(Debug, Clone)]
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
}

/// A rectangle of the page with a linear data → page mapping (y up in data, down on page).
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// Page rectangle: left, top, width, height (px).
    pub left: f64,
    /// Top edge (px from the top of the page).
    pub top: f64,
    /// Width (px).
    pub width: f64,
    /// Height (px).
    pub height: f64,
    /// Data range shown.
    pub x_min: f64,
    /// Data x at the right edge (`x_min` is at the left edge).
    pub x_max: f64,
    /// Data y at the bottom edge.
    pub y_min: f64,
    /// Data y at the top edge.
    pub y_max: f64,
}

impl Panel {
    /// Map a data point to page coordinates.
    pub fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let sx = (x - self.x_min) / (self.x_max - self.x_min);
        let sy = (y - self.y_min) / (self.y_max - self.y_min);
        (
            self.left + sx * self.width,
            self.top + (1.0 - sy) * self.height,
        )
    }

    /// A panel whose data range has equal scale in x and y (for anatomy pictures), centred in
    /// the page rectangle.
    pub fn equal_aspect(
        left: f64,
        top: f64,
        width: f64,
        height: f64,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Panel {
        let (dx, dy) = (x.1 - x.0, y.1 - y.0);
        let scale = (width / dx).min(height / dy);
        let (w, h) = (dx * scale, dy * scale);
        Panel {
            left: left + (width - w) / 2.0,
            top: top + (height - h) / 2.0,
            width: w,
            height: h,
            x_min: x.0,
            x_max: x.1,
            y_min: y.0,
            y_max: y.1,
        }
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Svg {
    /// An empty white page of `width` x `height` (px).
    pub fn new(width: f64, height: f64) -> Svg {
        Svg {
            width,
            height,
            body: String::new(),
        }
    }

    /// A polyline through data points of a panel. Non-finite points break the line.
    pub fn polyline(
        &mut self,
        panel: &Panel,
        points: &[(f64, f64)],
        stroke: &str,
        stroke_width: f64,
    ) {
        let mut segment = String::new();
        let flush = |segment: &mut String, body: &mut String| {
            if !segment.is_empty() {
                let _ = writeln!(
                    body,
                    r#"<polyline fill="none" stroke="{stroke}" stroke-width="{stroke_width}" points="{}"/>"#,
                    segment.trim_end()
                );
                segment.clear();
            }
        };
        for &(x, y) in points {
            if x.is_finite() && y.is_finite() {
                let (px, py) = panel.map(x, y);
                let _ = write!(segment, "{px:.2},{py:.2} ");
            } else {
                flush(&mut segment, &mut self.body);
            }
        }
        flush(&mut segment, &mut self.body);
    }

    /// A closed, optionally filled polygon.
    pub fn polygon(&mut self, panel: &Panel, points: &[(f64, f64)], stroke: &str, fill: &str) {
        let mut pts = String::new();
        for &(x, y) in points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
            let (px, py) = panel.map(x, y);
            let _ = write!(pts, "{px:.2},{py:.2} ");
        }
        let _ = writeln!(
            self.body,
            r#"<polygon fill="{fill}" stroke="{stroke}" stroke-width="1" points="{}"/>"#,
            pts.trim_end()
        );
    }

    /// A dot at a data point.
    pub fn circle(&mut self, panel: &Panel, x: f64, y: f64, radius_px: f64, fill: &str) {
        if x.is_finite() && y.is_finite() {
            let (px, py) = panel.map(x, y);
            let _ = writeln!(
                self.body,
                r#"<circle cx="{px:.2}" cy="{py:.2}" r="{radius_px}" fill="{fill}"/>"#
            );
        }
    }

    /// An unfilled circle of `radius` in data units of x (for an equal-aspect panel, a circle
    /// of that radius in the data).
    pub fn ring(&mut self, panel: &Panel, x: f64, y: f64, radius: f64, stroke: &str) {
        if x.is_finite() && y.is_finite() && radius.is_finite() && radius > 0.0 {
            let (px, py) = panel.map(x, y);
            let r = (panel.map(x + radius, y).0 - px).abs();
            let _ = writeln!(
                self.body,
                r#"<circle cx="{px:.2}" cy="{py:.2}" r="{r:.2}" fill="none" stroke="{stroke}" stroke-width="0.8" stroke-dasharray="2,2"/>"#
            );
        }
    }

    /// A filled rectangle in data coordinates (used for spectrogram cells).
    pub fn data_rect(&mut self, panel: &Panel, x0: f64, y0: f64, x1: f64, y1: f64, fill: &str) {
        let (ax, ay) = panel.map(x0, y1);
        let (bx, by) = panel.map(x1, y0);
        let _ = writeln!(
            self.body,
            r#"<rect x="{ax:.2}" y="{ay:.2}" width="{:.2}" height="{:.2}" fill="{fill}"/>"#,
            (bx - ax).max(0.0),
            (by - ay).max(0.0)
        );
    }

    /// Text at page coordinates.
    pub fn text(&mut self, x: f64, y: f64, size: f64, content: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{x:.1}" y="{y:.1}" font-family="sans-serif" font-size="{size}">{}</text>"#,
            escape(content)
        );
    }

    /// Frame, ticks and labels of a panel.
    pub fn axes(&mut self, panel: &Panel, x_label: &str, y_label: &str, title: &str) {
        let _ = writeln!(
            self.body,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#444" stroke-width="1"/>"##,
            panel.left, panel.top, panel.width, panel.height
        );
        for (value, is_x) in ticks(panel.x_min, panel.x_max)
            .into_iter()
            .map(|v| (v, true))
            .chain(
                ticks(panel.y_min, panel.y_max)
                    .into_iter()
                    .map(|v| (v, false)),
            )
        {
            let label = format_tick(value);
            if is_x {
                let (px, _) = panel.map(value, panel.y_min);
                let py = panel.top + panel.height;
                let _ = writeln!(
                    self.body,
                    r##"<line x1="{px:.1}" y1="{py:.1}" x2="{px:.1}" y2="{:.1}" stroke="#444"/>"##,
                    py + 4.0
                );
                self.text(px - 8.0, py + 16.0, 10.0, &label);
            } else {
                let (_, py) = panel.map(panel.x_min, value);
                let px = panel.left;
                let _ = writeln!(
                    self.body,
                    r##"<line x1="{:.1}" y1="{py:.1}" x2="{px:.1}" y2="{py:.1}" stroke="#444"/>"##,
                    px - 4.0
                );
                self.text(px - 34.0, py + 4.0, 10.0, &label);
            }
        }
        self.text(
            panel.left + panel.width / 2.0 - 30.0,
            panel.top + panel.height + 32.0,
            11.0,
            x_label,
        );
        self.text(panel.left - 40.0, panel.top - 6.0, 11.0, y_label);
        self.text(panel.left, panel.top - 20.0, 13.0, title);
    }

    /// A legend entry (coloured line + label) at page coordinates.
    pub fn legend(&mut self, x: f64, y: f64, stroke: &str, label: &str) {
        let _ = writeln!(
            self.body,
            r#"<line x1="{x:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{stroke}" stroke-width="2"/>"#,
            x + 18.0
        );
        self.text(x + 22.0, y + 4.0, 10.0, label);
    }

    /// The finished document.
    pub fn finish(&self) -> String {
        format!(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">
<rect width="100%" height="100%" fill="white"/>
{body}</svg>
"#,
            w = self.width,
            h = self.height,
            body = self.body
        )
    }
}

/// About five round tick values in [lo, hi].
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(hi > lo) || !lo.is_finite() || !hi.is_finite() {
        return Vec::new();
    }
    let raw = (hi - lo) / 5.0;
    let magnitude = 10f64.powf(raw.log10().floor());
    // The round step (1, 2 or 5 times a power of ten) closest to a fifth of the range.
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .min_by(|a, b| (a / raw).ln().abs().total_cmp(&(b / raw).ln().abs()))
        .unwrap_or(magnitude);
    let mut v = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while v <= hi + 1e-9 * step {
        out.push(if v.abs() < 1e-12 * step { 0.0 } else { v });
        v += step;
    }
    out
}

fn format_tick(v: f64) -> String {
    if v.abs() >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-9.3, 2.1);
        assert!(t.len() >= 4 && t.len() <= 8, "{t:?}");
        assert!(t.iter().all(|v| *v >= -9.3 && *v <= 2.1));
        assert_eq!(t[1] - t[0], 2.0);
    }

    #[test]
    fn document_is_well_formed_and_escapes_text() {
        let mut svg = Svg::new(200.0, 100.0);
        let p = Panel::equal_aspect(10.0, 10.0, 180.0, 80.0, (0.0, 2.0), (0.0, 1.0));
        svg.polyline(
            &p,
            &[(0.0, 0.0), (f64::NAN, 1.0), (1.0, 1.0), (2.0, 0.5)],
            "black",
            1.0,
        );
        svg.text(0.0, 0.0, 10.0, "a < b & c");
        let doc = svg.finish();
        assert!(doc.starts_with("<svg") && doc.trim_end().ends_with("</svg>"));
        assert!(doc.contains("a &lt; b &amp; c"));
        // The NaN splits the line into a one-point and a two-point polyline.
        assert_eq!(doc.matches("<polyline").count(), 2);
    }
}
