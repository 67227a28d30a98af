//! Plain x-y curves (success rate against perturbation size, cost against team size),
//! on linear or log-log axes, as SVG and PNG.

use crate::ReportError;
use crate::plots::{COLORS, PlotFile, draw_legend, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One curve: a label and its points (drawn as a line with markers).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// Legend text.
    pub label: String,
    /// Points `(x, y)`.
    pub points: Vec<(f64, f64)>,
}

/// The axes of a curve plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Axes {
    /// Title.
    pub title: String,
    /// X label, with units.
    pub x: String,
    /// Y label, with units.
    pub y: String,
    /// The axes' scales.
    pub scale: Scale,
    /// The x axis's range, when the caller knows it (default: the points' with a margin).
    pub x_range: Option<(f64, f64)>,
}

/// How a curve plot's axes are scaled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Both linear.
    Linear,
    /// Both logarithmic (for growth with team size).
    LogLog,
    /// x linear, y logarithmic (for times spread over decades).
    LogY,
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Whether a point can be drawn on the scale (finite, positive where logarithmic).
fn drawable(p: &(f64, f64), scale: Scale) -> bool {
    p.0.is_finite()
        && p.1.is_finite()
        && match scale {
            Scale::Linear => true,
            Scale::LogLog => p.0 > 0.0 && p.1 > 0.0,
            Scale::LogY => p.1 > 0.0,
        }
}

fn bounds(curves: &[Curve], scale: Scale) -> ((f64, f64), (f64, f64)) {
    let pts = curves
        .iter()
        .flat_map(|c| c.points.iter())
        .filter(|p| drawable(p, scale));
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if !x0.is_finite() {
        return ((1.0, 2.0), (1.0, 2.0));
    }
    // A single x (or y) gets a span of its own, so that the axis keeps distinct labels.
    let span = |lo: f64, hi: f64, share: f64| {
        if hi - lo > 1e-9 * (1.0 + lo.abs().max(hi.abs())) {
            (hi - lo) * share
        } else {
            0.5_f64.max(0.1 * lo.abs())
        }
    };
    let (px, py) = (span(x0, x1, 0.05), span(y0, y1, 0.08));
    match scale {
        Scale::LogLog => ((x0 / 1.2, x1 * 1.2), (y0 / 2.0, y1 * 2.0)),
        Scale::LogY => ((x0 - px, x1 + px), (y0 / 2.0, y1 * 2.0)),
        Scale::Linear => ((x0 - px, x1 + px), (y0 - py, y1 + py)),
    }
}

macro_rules! draw_curves {
    ($root:expr, $axes:expr, $curves:expr, $xr:expr, $yr:expr) => {{
        let mut chart = ChartBuilder::on($root)
            .caption(&$axes.title, ("sans-serif", 24))
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(84)
            .build_cartesian_2d($xr, $yr)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(&$axes.x)
            .y_desc(&$axes.y)
            .x_labels(16)
            .y_labels(12)
            .label_style(("sans-serif", 18))
            .axis_desc_style(("sans-serif", 20))
            .light_line_style(RGBColor(246, 246, 246))
            .draw()
            .map_err(err)?;
        for (i, c) in $curves.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            let pts: Vec<(f64, f64)> = c
                .points
                .iter()
                .copied()
                .filter(|p| drawable(p, $axes.scale))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(err)?
                .label(c.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                .map_err(err)?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }};
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &Axes,
    curves: &[Curve],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let ((mut x0, mut x1), (y0, y1)) = bounds(curves, axes.scale);
    if let Some((a, b)) = axes
        .x_range
        .filter(|(a, b)| a.is_finite() && b.is_finite() && b > a)
    {
        (x0, x1) = (a, b);
    }
    match axes.scale {
        Scale::LogLog => draw_curves!(root, axes, curves, (x0..x1).log_scale(), (y0..y1).log_scale()),
        Scale::LogY => draw_curves!(root, axes, curves, x0..x1, (y0..y1).log_scale()),
        Scale::Linear => draw_curves!(root, axes, curves, x0..x1, y0..y1),
    }
}

/// Writes `dir/name.svg` and `dir/name.png` (1000 x 640).
pub fn write_curves(dir: &Path, name: &str, axes: &Axes, curves: &[Curve]) -> Result<PlotFile, ReportError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
    let (svg, png) = (dir.join(format!("{name}.svg")), dir.join(format!("{name}.png")));
    {
        let root = SVGBackend::new(&svg, (1000, 640)).into_drawing_area();
        draw(&root, axes, curves).map_err(|e| ReportError::Plot(name.into(), e))?;
        root.present()
            .map_err(|e| ReportError::Plot(name.into(), e.to_string()))?;
    }
    {
        let root = BitMapBackend::new(&png, (1000, 640)).into_drawing_area();
        draw(&root, axes, curves).map_err(|e| ReportError::Plot(name.into(), e))?;
        root.present()
            .map_err(|e| ReportError::Plot(name.into(), e.to_string()))?;
    }
    Ok(PlotFile {
        name: name.into(),
        title: axes.title.clone(),
        svg,
        png,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One case of a comparison (every point at one x, and equal rates) still gets axes
    /// with a span, around the points; several points keep a 5 % margin.
    #[test]
    fn a_single_point_gets_a_span() {
        let one = [Curve {
            label: "a".into(),
            points: vec![(10.0, 100.0)],
        }];
        let ((x0, x1), (y0, y1)) = bounds(&one, Scale::Linear);
        assert!(x0 < 10.0 && x1 > 10.0 && x1 - x0 >= 1.0, "{x0} .. {x1}");
        assert!(y0 < 100.0 && y1 > 100.0 && y1 - y0 >= 1.0, "{y0} .. {y1}");
        let two = [Curve {
            label: "b".into(),
            points: vec![(0.0, 0.0), (10.0, 50.0)],
        }];
        let ((x0, x1), _) = bounds(&two, Scale::Linear);
        assert!(
            (x0 + 0.5).abs() < 1e-12 && (x1 - 10.5).abs() < 1e-12,
            "{x0} .. {x1}"
        );
    }
}
