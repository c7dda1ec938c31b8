//! # appl-render
//!
//! Top-down drawings of a world (cylinders, BARN path, start, goal) and, optionally, a driven
//! trace, as PNG or SVG. Pure Rust: plotters with a bundled DejaVu Sans font (licence in
//! `assets/DejaVuSans-LICENSE.txt`), no system libraries.
//!
//! The view is a proper top view rotated so the robot drives left → right: world +y points right
//! and world +x points down.

use appl_sim::{JackalConfig, Trace};
use appl_world::{Pose2, World};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

pub mod bars;
pub mod chart;
pub use bars::{BarChart, BarPanel, bars_to_file};
pub use chart::{Chart, Panel, chart_to_file};

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Why a drawing could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}: unsupported output format (use .png or .svg)")]
    Format(String),
    #[error("drawing failed: {0}")]
    Draw(String),
}

pub(crate) fn draw_err(e: impl std::fmt::Display) -> RenderError {
    RenderError::Draw(e.to_string())
}

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; registration cannot fail for it.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// What to draw.
pub struct Scene<'a> {
    pub world: &'a World,
    pub trace: Option<&'a Trace>,
    /// Extra caption line (e.g. metrics).
    pub subtitle: Option<String>,
}

/// Image size in pixels.
pub const SIZE: (u32, u32) = (1600, 640);

/// Draws `scene` into `out`; the format follows the extension (`.png` or `.svg`).
pub fn render_to_file(scene: &Scene, out: &Path) -> Result<(), RenderError> {
    register_font();
    match out.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let root = BitMapBackend::new(out, SIZE).into_drawing_area();
            draw(scene, &root)?;
            root.present().map_err(draw_err)
        }
        Some("svg") => {
            let root = SVGBackend::new(out, SIZE).into_drawing_area();
            draw(scene, &root)?;
            root.present().map_err(draw_err)
        }
        _ => Err(RenderError::Format(out.display().to_string())),
    }
}

/// Renders `scene` to an SVG string (no file I/O).
pub fn render_svg(scene: &Scene) -> Result<String, RenderError> {
    register_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(scene, &root)?;
        root.present().map_err(draw_err)?;
    }
    Ok(svg)
}

/// A point in chart coordinates.
type Point = (f64, f64);

/// World (x, y) → chart (u, w) = (y, −x): +y to the right, +x down.
fn view(x: f64, y: f64) -> (f64, f64) {
    (y, -x)
}

fn polygon_of_pose(pose: &Pose2, corners: &[[f64; 2]]) -> Vec<(f64, f64)> {
    corners
        .iter()
        .map(|&c| {
            let [x, y] = pose.transform(c);
            view(x, y)
        })
        .collect()
}

fn circle_polygon(x: f64, y: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            view(x + r * a.cos(), y + r * a.sin())
        })
        .collect()
}

/// Colour for parameter-set name `name` (stable across drawings).
pub fn params_colour(name: &str) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    let h = name.bytes().fold(0u32, |h, b| h.wrapping_mul(31).wrapping_add(b as u32));
    PALETTE[h as usize % PALETTE.len()]
}

fn draw<DB: DrawingBackend>(scene: &Scene, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError>
where
    DB::ErrorType: 'static,
{
    let world = scene.world;
    root.fill(&WHITE).map_err(draw_err)?;
    let mut title = format!("{}  ·  {} cylinders", world.name, world.obstacles.len());
    if let Some(rec) = scene.trace.and_then(|t| t.record.as_ref()) {
        let outcome = rec.outcome();
        title += &format!(
            "  ·  {outcome} in {:.1} s, {:.2} m driven, score {:.3}",
            rec.time_s, rec.path_length_m, rec.nav_metric
        );
    }
    let area = root.titled(&title, ("sans-serif", 24)).map_err(draw_err)?;
    let (plot_area, footer) = area.split_vertically(area.dim_in_pixel().1 as i32 - 28);
    // Equal scale on both axes: fix the travel axis, size the other from the pixels available.
    let (u0, u1) = (-0.5, 14.5);
    let build = |w0: f64, w1: f64| {
        ChartBuilder::on(&plot_area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(u0..u1, w0..w1)
            .map_err(draw_err)
    };
    let (pw, ph) = build(-0.6, 4.9)?.plotting_area().dim_in_pixel();
    let w_span = (u1 - u0) * ph as f64 / pw.max(1) as f64;
    let w_mid = 2.2; // the middle of the field, x = −2.25
    let mut chart = build(w_mid - w_span / 2.0, w_mid + w_span / 2.0)?;
    chart
        .configure_mesh()
        .x_desc("world y (m)")
        .y_desc("world x (m)")
        .x_labels(16)
        .y_labels(8)
        .x_label_formatter(&|u| format!("{u:.0}"))
        .y_label_formatter(&|w| {
            let x = -w;
            if x.abs() < 1e-9 { "0".to_string() } else { format!("{x:.0}") }
        })
        .light_line_style(RGBColor(240, 240, 240))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;

    // Field outline.
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [view(0.0, 5.1), view(-4.5, 9.6)],
            RGBColor(250, 246, 235).filled(),
        )))
        .map_err(draw_err)?;
    // Goal region.
    let g = world.protocol.goal;
    chart
        .draw_series(std::iter::once(Polygon::new(
            circle_polygon(g[0], g[1], world.protocol.success_radius, 48),
            RGBColor(200, 240, 200).filled(),
        )))
        .map_err(draw_err)?;
    // Cylinders.
    chart
        .draw_series(
            world
                .obstacles
                .iter()
                .map(|c| Polygon::new(circle_polygon(c.x, c.y, c.r, 16), RGBColor(60, 60, 60).filled())),
        )
        .map_err(draw_err)?;
    // BARN path.
    let path: Vec<(f64, f64)> = world.path_points().iter().map(|p| view(p[0], p[1])).collect();
    chart
        .draw_series(LineSeries::new(path, RGBColor(31, 119, 180).stroke_width(2)))
        .map_err(draw_err)?
        .label("BARN A* path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(31, 119, 180).stroke_width(2)));

    let robot = JackalConfig::default();
    let (hx, hy) = (robot.chassis_size[0] / 2.0, robot.chassis_size[1] / 2.0);
    let chassis = [[hx, hy], [hx, -hy], [-hx, -hy], [-hx, hy]];
    let start = world.protocol.start;
    chart
        .draw_series(std::iter::once(Polygon::new(
            polygon_of_pose(&start, &chassis),
            RGBColor(44, 160, 44).mix(0.6).filled(),
        )))
        .map_err(draw_err)?
        .label("start")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], RGBColor(44, 160, 44).filled()));

    if let Some(trace) = scene.trace {
        // Consecutive samples with the same parameter set form one coloured run.
        let mut runs: Vec<(Option<String>, Vec<Point>)> = Vec::new();
        for s in &trace.samples {
            let p = view(s.x, s.y);
            match runs.last_mut() {
                Some((name, pts)) if *name == s.params => pts.push(p),
                _ => {
                    if let Some((_, pts)) = runs.last_mut() {
                        pts.push(p);
                    }
                    runs.push((s.params.clone(), vec![p]));
                }
            }
        }
        let mut labelled = std::collections::BTreeSet::new();
        for (name, pts) in runs {
            let colour = name.as_deref().map_or(RGBColor(214, 39, 40), params_colour);
            let series = chart.draw_series(LineSeries::new(pts, colour.stroke_width(3))).map_err(draw_err)?;
            let label = name.clone().unwrap_or_else(|| format!("driven ({})", trace.method));
            if labelled.insert(label.clone()) {
                series
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3)));
            }
        }
        if let Some(last) = trace.samples.last() {
            let pose = Pose2::new(last.x, last.y, last.yaw);
            let outline = polygon_of_pose(&pose, &chassis);
            let mut closed = outline.clone();
            closed.push(outline[0]);
            chart.draw_series(std::iter::once(PathElement::new(closed, BLACK.stroke_width(2)))).map_err(draw_err)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;
    if let Some(sub) = &scene.subtitle {
        footer.draw(&Text::new(sub.clone(), (70, 4), ("sans-serif", 15).into_font())).map_err(draw_err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_contains_every_cylinder_and_the_path() {
        let world = World::barn(0).unwrap();
        let svg = render_svg(&Scene { world: &world, trace: None, subtitle: None }).unwrap();
        assert!(svg.starts_with("<svg"));
        // One polygon per cylinder, plus goal and start.
        let polygons = svg.matches("<polygon").count();
        assert_eq!(polygons, world.obstacles.len() + 2);
        assert!(svg.contains("barn:0"));
        // The path is one line in its colour (#1F77B4) through every distinct path cell; the
        // legend's sample line has two points.
        let lines: Vec<usize> = svg
            .split("<polyline")
            .skip(1)
            .filter(|e| e.contains("stroke=\"#1F77B4\""))
            .map(|e| e.split("points=\"").nth(1).unwrap().split('"').next().unwrap().split_whitespace().count())
            .collect();
        assert!(lines.contains(&world.path_points().len()), "{lines:?} vs {} path points", world.path_points().len());
    }

    #[test]
    fn unknown_extension_is_an_error() {
        let world = World::barn(0).unwrap();
        let e = render_to_file(&Scene { world: &world, trace: None, subtitle: None }, Path::new("x.gif"));
        assert!(matches!(e, Err(RenderError::Format(_))));
    }
}
