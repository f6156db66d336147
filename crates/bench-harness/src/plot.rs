//! Fig. 3-style SVG plots (plotters, SVG backend only).
//!
//! Text is emitted as SVG `<text>` elements by plotters' SVG backend, which needs no font files:
//! the viewer renders it with its own `sans-serif`. Nothing here measures glyphs, so no system
//! fonts are read at any point (plotters is built without its `ttf`/`ab_glyph` features).

use std::path::Path;

#[cfg(feature = "plots")]
use plotters::prelude::*;

use crate::config::Method;
use crate::error::{HarnessError, Result};
use crate::records::RunRecord;

/// The map as the plots need it (millimetres).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapView {
    /// Scenario name, used in titles.
    pub name: String,
    /// Obstacle polygons.
    pub obstacles: Vec<Vec<[f64; 2]>>,
    /// Reference path polyline.
    pub path: Vec<[f64; 2]>,
    /// Start pose `[x, y, phi]`.
    pub start: [f64; 3],
    /// Landmark positions.
    pub landmarks: Vec<[f64; 2]>,
}

/// Colour of a method's trajectories (red, green, blue).
pub fn method_colour(method: Method) -> [u8; 3] {
    match method {
        Method::Pds => [0, 140, 60],
        Method::Det => [200, 40, 40],
        Method::Ekf => [200, 120, 0],
        Method::Dm => [110, 50, 180],
    }
}

#[cfg(feature = "plots")]
fn rgb([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

/// Trajectories of one method to draw.
#[derive(Debug, Clone)]
pub struct MethodRuns<'a> {
    /// The method.
    pub method: Method,
    /// The runs (already limited to the ones to draw).
    pub runs: Vec<&'a RunRecord>,
    /// Mean distance covered over *all* runs of the method (for the caption), mm.
    pub mean_distance_mm: Option<f64>,
}

#[cfg(feature = "plots")]
struct Frame {
    x0: f64,
    y1: f64,
    scale: f64,
    margin: f64,
}

#[cfg(feature = "plots")]
impl Frame {
    fn fit(points: impl Iterator<Item = [f64; 2]>, width: u32, height: u32, margin: f64, top: f64) -> Frame {
        let (mut x0, mut y0, mut x1, mut y1) =
            (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for [x, y] in points {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if !x0.is_finite() {
            (x0, y0, x1, y1) = (0.0, 0.0, 1.0, 1.0);
        }
        let pad = 0.03 * (x1 - x0).max(y1 - y0).max(1.0);
        let (x0, y0, x1, y1) = (x0 - pad, y0 - pad, x1 + pad, y1 + pad);
        let sx = (f64::from(width) - 2.0 * margin) / (x1 - x0);
        let sy = (f64::from(height) - 2.0 * margin - top) / (y1 - y0);
        Frame { x0, y1: y1 + top / sx.min(sy), scale: sx.min(sy), margin }
    }

    fn px(&self, [x, y]: [f64; 2]) -> (i32, i32) {
        (
            (self.margin + (x - self.x0) * self.scale).round() as i32,
            (self.margin + (self.y1 - y) * self.scale).round() as i32,
        )
    }
}

#[cfg(feature = "plots")]
fn plot_err(path: &Path, e: impl std::fmt::Display) -> HarnessError {
    HarnessError::Plot { path: path.to_path_buf(), reason: e.to_string() }
}

/// Draws the map and the given methods' trajectories into `out` (SVG). With no methods it is
/// the map alone (`scenario show`).
///
/// # Errors
/// [`HarnessError::Plot`] if the file cannot be written.
#[cfg(feature = "plots")]
pub fn draw_map(out: &Path, map: &MapView, methods: &[MethodRuns<'_>], title: &str) -> Result<()> {
    let (width, height) = (1000u32, 760u32);
    let all_points = map
        .obstacles
        .iter()
        .flatten()
        .copied()
        .chain(map.path.iter().copied())
        .chain(map.landmarks.iter().copied())
        .chain(std::iter::once([map.start[0], map.start[1]]))
        .chain(methods.iter().flat_map(|m| m.runs.iter().flat_map(|r| r.truth.iter().map(|p| [p[0], p[1]]))))
        .collect::<Vec<_>>();
    let legend_rows = 3 + methods.len();
    let frame = Frame::fit(all_points.into_iter(), width, height, 20.0, 24.0 * legend_rows as f64);
    let root = SVGBackend::new(out, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(out, e))?;
    let font = |size: f64| ("sans-serif", size).into_font();

    // Light-grey obstacles with black outline, as in the paper's figure.
    for poly in &map.obstacles {
        let pts: Vec<(i32, i32)> = poly.iter().map(|&p| frame.px(p)).collect();
        root.draw(&Polygon::new(pts.clone(), RGBColor(90, 90, 90).filled())).map_err(|e| plot_err(out, e))?;
        let mut closed = pts;
        if let Some(&first) = closed.first() {
            closed.push(first);
        }
        root.draw(&PathElement::new(closed, BLACK.stroke_width(1))).map_err(|e| plot_err(out, e))?;
    }
    // Reference path: a dotted blue line (dots every ~12 px).
    let blue = RGBColor(30, 80, 220);
    for w in map.path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len_px = ((b[0] - a[0]).hypot(b[1] - a[1]) * frame.scale).max(1.0);
        let n = (len_px / 12.0).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            root.draw(&Circle::new(frame.px(p), 2, blue.filled())).map_err(|e| plot_err(out, e))?;
        }
    }
    // Landmarks: small hollow triangles.
    for &l in &map.landmarks {
        let (x, y) = frame.px(l);
        let tri = vec![(x, y - 7), (x - 6, y + 5), (x + 6, y + 5), (x, y - 7)];
        root.draw(&PathElement::new(tri, RGBColor(0, 120, 120).stroke_width(2)))
            .map_err(|e| plot_err(out, e))?;
    }
    // Trajectories.
    for m in methods {
        let colour = rgb(method_colour(m.method));
        for r in &m.runs {
            let pts: Vec<(i32, i32)> = r.truth.iter().map(|p| frame.px([p[0], p[1]])).collect();
            root.draw(&PathElement::new(pts, colour.mix(0.55).stroke_width(1)))
                .map_err(|e| plot_err(out, e))?;
            if let Some(c) = r.collision_at {
                let (x, y) = frame.px(c);
                let red = RGBColor(220, 0, 0).stroke_width(2);
                root.draw(&PathElement::new(vec![(x - 5, y - 5), (x + 5, y + 5)], red))
                    .map_err(|e| plot_err(out, e))?;
                root.draw(&PathElement::new(vec![(x - 5, y + 5), (x + 5, y - 5)], red))
                    .map_err(|e| plot_err(out, e))?;
            }
        }
    }
    // Start: a red arrow along the start heading.
    let (sx, sy) = frame.px([map.start[0], map.start[1]]);
    let (c, s) = (map.start[2].cos(), map.start[2].sin());
    let tip = (sx + (18.0 * c).round() as i32, sy - (18.0 * s).round() as i32);
    root.draw(&Circle::new((sx, sy), 6, RGBColor(220, 0, 0).filled())).map_err(|e| plot_err(out, e))?;
    root.draw(&PathElement::new(vec![(sx, sy), tip], RGBColor(220, 0, 0).stroke_width(3)))
        .map_err(|e| plot_err(out, e))?;

    // Legend (top left) and scale bar (bottom right).
    let mut y = 22;
    root.draw(&Text::new(title.to_string(), (20, y), font(18.0))).map_err(|e| plot_err(out, e))?;
    y += 24;
    root.draw(&Rectangle::new([(20, y - 9), (34, y + 3)], RGBColor(90, 90, 90).filled()))
        .map_err(|e| plot_err(out, e))?;
    root.draw(&Text::new("obstacles", (42, y - 10), font(14.0))).map_err(|e| plot_err(out, e))?;
    for i in 0..3 {
        root.draw(&Circle::new((150 + 6 * i, y - 3), 2, blue.filled())).map_err(|e| plot_err(out, e))?;
    }
    root.draw(&Text::new("reference path", (172, y - 10), font(14.0))).map_err(|e| plot_err(out, e))?;
    root.draw(&Circle::new((300, y - 3), 5, RGBColor(220, 0, 0).filled())).map_err(|e| plot_err(out, e))?;
    root.draw(&Text::new("start", (312, y - 10), font(14.0))).map_err(|e| plot_err(out, e))?;
    root.draw(&PathElement::new(
        vec![(372, y + 2), (378, y - 9), (384, y + 2), (372, y + 2)],
        RGBColor(0, 120, 120),
    ))
    .map_err(|e| plot_err(out, e))?;
    root.draw(&Text::new("landmarks", (392, y - 10), font(14.0))).map_err(|e| plot_err(out, e))?;
    root.draw(&Text::new("x collision", (490, y - 10), font(14.0).color(&RGBColor(220, 0, 0))))
        .map_err(|e| plot_err(out, e))?;
    for m in methods {
        y += 24;
        let colour = rgb(method_colour(m.method));
        root.draw(&PathElement::new(vec![(20, y - 3), (44, y - 3)], colour.stroke_width(3)))
            .map_err(|e| plot_err(out, e))?;
        let caption = match m.mean_distance_mm {
            Some(d) => {
                format!("{}: {} runs shown, mean distance covered {d:.0} mm", m.method.title(), m.runs.len())
            }
            None => format!("{}: {} runs shown", m.method.title(), m.runs.len()),
        };
        root.draw(&Text::new(caption, (52, y - 11), font(14.0))).map_err(|e| plot_err(out, e))?;
    }
    let bar_px = (100.0 * frame.scale).round() as i32;
    let (bx, by) = (width as i32 - 40 - bar_px, height as i32 - 30);
    root.draw(&PathElement::new(vec![(bx, by), (bx + bar_px, by)], BLACK.stroke_width(2)))
        .map_err(|e| plot_err(out, e))?;
    root.draw(&Text::new("100 mm", (bx, by - 20), font(14.0))).map_err(|e| plot_err(out, e))?;
    root.present().map_err(|e| plot_err(out, e))?;
    Ok(())
}

/// Without the `plots` feature there is nothing to draw with: every plot is refused.
///
/// # Errors
/// [`HarnessError::Plot`] always.
#[cfg(not(feature = "plots"))]
pub fn draw_map(out: &Path, _: &MapView, _: &[MethodRuns<'_>], _: &str) -> Result<()> {
    Err(HarnessError::Plot {
        path: out.to_path_buf(),
        reason: "bench-harness was built without its `plots` feature (turn plots off, or enable it)".into(),
    })
}

#[cfg(all(test, feature = "plots"))]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn map_svg_has_shapes_and_text() {
        let map = MapView {
            name: "t".into(),
            obstacles: vec![vec![[100.0, 50.0], [200.0, 50.0], [200.0, 150.0], [100.0, 150.0]]],
            path: vec![[0.0, 0.0], [500.0, 0.0], [500.0, 300.0]],
            start: [0.0, 0.0, 0.0],
            landmarks: vec![[250.0, -100.0]],
        };
        let dir = std::env::temp_dir().join(format!("bench-harness-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("map.svg");
        draw_map(&out, &map, &[], "map t").unwrap();
        let svg = std::fs::read_to_string(&out).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..50]);
        assert!(svg.contains("<polygon"));
        assert!(svg.contains("<text"));
        assert!(svg.contains("reference path"));
        assert!(svg.contains("100 mm"));
    }
}
