//! The paper's Fig. 3 layout: per feedback resolution, for each baseline, the share of test
//! worlds where APPLE is significantly better (bar up) and worse (bar down); one panel per
//! APPLE variant (discrete left, continuous right).

use crate::{RenderError, draw_err, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One panel: groups along x (resolutions) and, per baseline, (better, worse) shares in [0, 1]
/// per group (NaN: not run).
pub struct BarPanel {
    pub title: String,
    pub groups: Vec<String>,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

pub struct BarChart {
    pub title: String,
    pub panels: Vec<BarPanel>,
}

const COLOURS: [RGBColor; 4] =
    [RGBColor(127, 127, 127), RGBColor(255, 127, 14), RGBColor(31, 119, 180), RGBColor(44, 160, 44)];

/// Draws `chart` into `out` (`.png` or `.svg`).
pub fn bars_to_file(chart: &BarChart, out: &Path) -> Result<(), RenderError> {
    register_font();
    let size = (620 * chart.panels.len().max(1) as u32, 520);
    match out.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw(chart, &root)?;
            root.present().map_err(draw_err)
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw(chart, &root)?;
            root.present().map_err(draw_err)
        }
        _ => Err(RenderError::Format(out.display().to_string())),
    }
}

fn draw<DB: DrawingBackend>(chart: &BarChart, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError> {
    root.fill(&WHITE).map_err(draw_err)?;
    let root = root.titled(&chart.title, ("sans-serif", 22)).map_err(draw_err)?;
    let areas = root.split_evenly((1, chart.panels.len().max(1)));
    for (panel, area) in chart.panels.iter().zip(areas) {
        let groups = panel.groups.len().max(1);
        let mut c = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..groups as f64, -108.0..112.0)
            .map_err(draw_err)?;
        let names = panel.groups.clone();
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(groups * 2 + 1)
            .x_label_formatter(&|x: &f64| {
                let i = (x - 0.5).round();
                if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                    names[i as usize].clone()
                } else {
                    String::new()
                }
            })
            .y_labels(9)
            .y_label_formatter(&|v: &f64| format!("{:.0}%", v.abs()))
            .x_desc("feedback levels")
            .y_desc("worse ↓   % of test worlds   ↑ better")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
        c.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), (groups as f64, 0.0)], BLACK)))
            .map_err(draw_err)?;
        let k = panel.series.len().max(1) as f64;
        let width = 0.8 / k;
        for (s, (name, values)) in panel.series.iter().enumerate() {
            let colour = COLOURS[s % COLOURS.len()];
            let mut rects = Vec::new();
            let mut labels = Vec::new();
            for (g, &(better, worse)) in values.iter().enumerate() {
                if !(better.is_finite() && worse.is_finite()) {
                    continue;
                }
                let x0 = g as f64 + 0.1 + s as f64 * width;
                let x1 = x0 + width * 0.92;
                rects.push(Rectangle::new([(x0, 0.0), (x1, 100.0 * better)], colour.filled()));
                rects.push(Rectangle::new([(x0, 0.0), (x1, -100.0 * worse)], colour.mix(0.45).filled()));
                labels.push(((x0, 100.0 * better + 6.0), format!("{:.0}", 100.0 * better)));
                labels.push(((x0, -100.0 * worse - 2.0), format!("{:.0}", 100.0 * worse)));
            }
            c.draw_series(rects)
                .map_err(draw_err)?
                .label(name.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], colour.filled()));
            c.draw_series(labels.into_iter().map(|(p, t)| Text::new(t, p, ("sans-serif", 11)))).map_err(draw_err)?;
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}
