//! Line charts in panels (learning curves): each panel one y quantity against a shared x.

use crate::{RenderError, draw_err, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One panel: a y label and its series (name, points). Non-finite points are skipped.
pub struct Panel {
    pub y_label: String,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// Panels side by side in rows of `columns`.
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub panels: Vec<Panel>,
    pub columns: usize,
}

const PALETTE: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// Draws `chart` into `out` (`.png` or `.svg`).
pub fn chart_to_file(chart: &Chart, out: &Path) -> Result<(), RenderError> {
    register_font();
    let rows = chart.panels.len().div_ceil(chart.columns.max(1)).max(1) as u32;
    let size = (560 * chart.columns.max(1) as u32, 80 + 360 * rows);
    match out.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw_chart(chart, &root)?;
            root.present().map_err(draw_err)
        }
        Some("svg") => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw_chart(chart, &root)?;
            root.present().map_err(draw_err)
        }
        _ => Err(RenderError::Format(out.display().to_string())),
    }
}

fn bounds(points: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        points.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

fn draw_chart<DB: DrawingBackend>(chart: &Chart, root: &DrawingArea<DB, Shift>) -> Result<(), RenderError> {
    root.fill(&WHITE).map_err(draw_err)?;
    let root = root.titled(&chart.title, ("sans-serif", 26)).map_err(draw_err)?;
    let columns = chart.columns.max(1);
    let rows = chart.panels.len().div_ceil(columns).max(1);
    let areas = root.split_evenly((rows, columns));
    for (panel, area) in chart.panels.iter().zip(areas) {
        let all = || panel.series.iter().flat_map(|(_, p)| p.iter());
        let (x0, x1) = bounds(all().map(|p| p.0));
        let (y0, y1) = bounds(all().map(|p| p.1));
        let mut c = ChartBuilder::on(&area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        let label = |v: &f64| {
            let a = v.abs();
            if a >= 1e4 {
                format!("{:.0}k", v / 1e3)
            } else if a >= 10.0 || a == 0.0 {
                format!("{v:.0}")
            } else {
                format!("{v:.2}")
            }
        };
        c.configure_mesh()
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&label)
            .y_label_formatter(&|v| format!("{v:.3}"))
            .x_desc(&chart.x_label)
            .y_desc(&panel.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(draw_err)?;
        for (i, (name, points)) in panel.series.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, f64)> = points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
            c.draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(draw_err)?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
        }
        if panel.series.len() > 1 {
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(draw_err)?;
        }
    }
    Ok(())
}
