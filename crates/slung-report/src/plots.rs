//! The report's plots, each drawn once per backend: SVG (text as text) and PNG (text
//! rasterised with the bundled DejaVu Sans, so nothing depends on system fonts).

use crate::ReportError;
use crate::run::Run;
use plotters::coord::Shift;
use plotters::prelude::*;
use slung::world::Obstacle;
use std::path::{Path, PathBuf};

/// One written plot.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotFile {
    /// Short name (file stem).
    pub name: String,
    /// What it shows.
    pub title: String,
    /// The SVG file.
    pub svg: PathBuf,
    /// The PNG file.
    pub png: PathBuf,
}

/// The plots a run gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Plot {
    Load,
    Error,
    Tensions,
    Thrusts,
    Tilt,
    LoadAttitude,
    LoadRate,
    Clearance,
    Top,
    Side,
}

impl Plot {
    fn name(self) -> &'static str {
        match self {
            Plot::Load => "load_position",
            Plot::Error => "tracking_error",
            Plot::Tensions => "tensions",
            Plot::Thrusts => "rotor_thrusts",
            Plot::Tilt => "tilt",
            Plot::LoadAttitude => "load_attitude",
            Plot::LoadRate => "load_rate",
            Plot::Clearance => "clearance",
            Plot::Top => "paths_top",
            Plot::Side => "paths_side",
        }
    }
    fn title(self) -> &'static str {
        match self {
            Plot::Load => "Load position (and reference, and the estimate flown on)",
            Plot::Error => "Load tracking error",
            Plot::Tensions => "Cable tensions (slack intervals shaded)",
            Plot::Thrusts => "Rotor thrusts against u_max",
            Plot::Tilt => "Quadrotor tilt from vertical",
            Plot::LoadAttitude => "Load attitude (roll, pitch, yaw; Z-Y-X)",
            Plot::LoadRate => "Load angular velocity (body frame)",
            Plot::Clearance => "Least clearance (obstacles, bounds, each other; contacts marked)",
            Plot::Top => "Paths, top view (x-y)",
            Plot::Side => "Paths, side view (x-z)",
        }
    }
    fn size(self) -> (u32, u32) {
        match self {
            Plot::Load => (1000, 900),
            Plot::Top | Plot::Side => (900, 800),
            _ => (1000, 560),
        }
    }
}

/// Quadrotor / cable colours (also used by the replay's legend).
pub(crate) const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// Registers the bundled font for the bitmap backend (once).
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../fonts/DejaVuSans.ttf");
        // The bundled file is a valid TTF; a failure would only lose PNG text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// Writes every plot that applies to `run` into `dir` as SVG and PNG.
pub fn write_plots(run: &Run, dir: &Path) -> Result<Vec<PlotFile>, ReportError> {
    if run.len() < 2 {
        return Err(ReportError::Input(
            "a run needs at least two samples to plot".into(),
        ));
    }
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
    let mut plots = vec![Plot::Load];
    if run.reference.is_some() {
        plots.push(Plot::Error);
    }
    plots.extend([Plot::Tensions, Plot::Thrusts, Plot::Tilt]);
    if run.team.rigid_body().is_some() {
        plots.extend([Plot::LoadAttitude, Plot::LoadRate]);
    }
    if run.world.as_ref().is_some_and(|w| !w.clearance.is_empty()) {
        plots.push(Plot::Clearance);
    }
    plots.extend([Plot::Top, Plot::Side]);
    let mut out = Vec::new();
    for plot in plots {
        let svg = dir.join(format!("{}.svg", plot.name()));
        let png = dir.join(format!("{}.png", plot.name()));
        {
            let root = SVGBackend::new(&svg, plot.size()).into_drawing_area();
            draw(plot, run, &root).map_err(|e| ReportError::Plot(plot.name().into(), e))?;
            root.present()
                .map_err(|e| ReportError::Plot(plot.name().into(), e.to_string()))?;
        }
        {
            let root = BitMapBackend::new(&png, plot.size()).into_drawing_area();
            draw(plot, run, &root).map_err(|e| ReportError::Plot(plot.name().into(), e))?;
            root.present()
                .map_err(|e| ReportError::Plot(plot.name().into(), e.to_string()))?;
        }
        out.push(PlotFile {
            name: plot.name().into(),
            title: plot.title().into(),
            svg,
            png,
        });
    }
    Ok(out)
}

/// A line of a chart.
struct Line {
    label: String,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    dashed: bool,
    /// Shown in the legend (several rotors of one quadrotor share one entry).
    legend: bool,
}

/// `[lo, hi]` of the values with 5 % padding (and a minimum span).
fn span<'a>(values: impl Iterator<Item = &'a f64>, min_span: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(min_span / 2.0);
    (lo - pad, hi + pad)
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The legend box every chart uses.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(("sans-serif", 17))
        .position(position)
        .draw()
        .map_err(err)
}

/// A chart of lines against time, with shaded intervals (`(from, to, colour)`).
fn time_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    lines: &[Line],
    shade: &[(f64, f64, RGBColor)],
    log10_y: bool,
    marks: &[Mark],
) -> Result<(), String> {
    let t = span(lines.iter().flat_map(|l| l.points.iter().map(|p| &p.0)), 0.0);
    let t = (
        t.0.max(lines[0].points[0].0),
        t.1.min(lines[0].points[lines[0].points.len() - 1].0),
    );
    let y = span(lines.iter().flat_map(|l| l.points.iter().map(|p| &p.1)), 1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(t.0..t.1, y.0..y.1)
        .map_err(err)?;
    let fmt = |v: &f64| {
        if log10_y {
            format!("1e{v:.0}")
        } else {
            format!("{v:.3}")
        }
    };
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .y_label_formatter(&fmt)
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .light_line_style(RGBColor(246, 246, 246))
        .draw()
        .map_err(err)?;
    for &(a, b, c) in shade {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, y.0), (b, y.1)],
                c.mix(0.15).filled(),
            )))
            .map_err(err)?;
    }
    // Faults and contacts: a vertical line each, each kind labelled once in the legend.
    let mut labelled: Vec<&str> = Vec::new();
    for m in marks.iter().filter(|m| m.t >= t.0 && m.t <= t.1) {
        let c = m.color;
        let s = chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(m.t, y.0), (m.t, y.1)],
                c.stroke_width(2),
            )))
            .map_err(err)?;
        if !labelled.contains(&m.label) {
            labelled.push(m.label);
            s.label(m.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        }
    }
    let mut any_legend = !labelled.is_empty();
    for line in lines {
        let style = ShapeStyle::from(line.color).stroke_width(2);
        let series = if line.dashed {
            chart.draw_series(DashedLineSeries::new(line.points.iter().copied(), 8, 5, style))
        } else {
            chart.draw_series(LineSeries::new(line.points.iter().copied(), style))
        }
        .map_err(err)?;
        if line.legend {
            let c = line.color;
            series
                .label(line.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
            any_legend = true;
        }
    }
    if any_legend {
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// A path chart with equal scales on both axes.
fn path_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    axes: (usize, usize),
    run: &Run,
) -> Result<(), String> {
    let names = ["x (m)", "y (m)", "z (m)"];
    let n = run.team.n();
    let mut lines: Vec<Line> = (0..n)
        .map(|i| Line {
            label: format!("quadrotor {i}"),
            points: (0..run.len())
                .map(|k| run.quad(k, i))
                .map(|p| (p[axes.0], p[axes.1]))
                .collect(),
            color: color(i),
            dashed: false,
            legend: true,
        })
        .collect();
    lines.push(Line {
        label: "load".into(),
        points: (0..run.len())
            .map(|k| run.load(k))
            .map(|p| (p[axes.0], p[axes.1]))
            .collect(),
        color: BLACK,
        dashed: false,
        legend: true,
    });
    if let Some(r) = &run.reference {
        lines.push(Line {
            label: "load reference".into(),
            points: r.chunks(3).map(|p| (p[axes.0], p[axes.1])).collect(),
            color: RGBColor(120, 120, 120),
            dashed: true,
            legend: true,
        });
    }
    // The world in this view: each obstacle's outline, the bounds' rectangle, and where
    // each contact happened.
    let world = run.world.as_ref();
    let shapes: Vec<Vec<(f64, f64)>> = world
        .map(|w| {
            w.environment
                .obstacles()
                .iter()
                .map(|o| outline(o, axes))
                .collect()
        })
        .unwrap_or_default();
    let bounds = world.and_then(|w| w.environment.bounds()).map(|b| {
        let (lo, hi) = ((b.min[axes.0], b.min[axes.1]), (b.max[axes.0], b.max[axes.1]));
        vec![lo, (hi.0, lo.1), hi, (lo.0, hi.1), lo]
    });
    let contacts: Vec<(f64, f64)> = world
        .iter()
        .flat_map(|w| &w.contacts)
        .map(|c| (c.at[axes.0], c.at[axes.1]))
        .collect();
    let drawn = || {
        lines
            .iter()
            .flat_map(|l| l.points.iter())
            .chain(shapes.iter().flatten())
            .chain(bounds.iter().flatten())
    };
    let xs = span(drawn().map(|p| &p.0), 0.5);
    let ys = span(drawn().map(|p| &p.1), 0.5);
    // Equal scales: widen the narrower span (the plot area is about 780 x 680 px).
    let (w, h) = (780.0, 680.0);
    let scale = ((xs.1 - xs.0) / w).max((ys.1 - ys.0) / h);
    let (cx, cy) = ((xs.0 + xs.1) / 2.0, (ys.0 + ys.1) / 2.0);
    let (hx, hy) = (scale * w / 2.0, scale * h / 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(cx - hx..cx + hx, cy - hy..cy + hy)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(names[axes.0])
        .y_desc(names[axes.1])
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .light_line_style(RGBColor(246, 246, 246))
        .draw()
        .map_err(err)?;
    let gray = RGBColor(120, 120, 120);
    for (k, shape) in shapes.iter().enumerate() {
        chart
            .draw_series(std::iter::once(Polygon::new(
                shape.clone(),
                gray.mix(0.35).filled(),
            )))
            .map_err(err)?;
        let s = chart
            .draw_series(std::iter::once(PathElement::new(
                shape.clone(),
                gray.stroke_width(1),
            )))
            .map_err(err)?;
        if k == 0 {
            s.label("obstacle")
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], gray.mix(0.35).filled()));
        }
    }
    if let Some(b) = &bounds {
        let style = ShapeStyle::from(gray).stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(b.iter().copied(), 10, 6, style))
            .map_err(err)?
            .label("bounds")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], gray.stroke_width(2)));
    }
    for line in &lines {
        let style = ShapeStyle::from(line.color).stroke_width(2);
        let c = line.color;
        if line.dashed {
            chart.draw_series(DashedLineSeries::new(line.points.iter().copied(), 8, 5, style))
        } else {
            chart.draw_series(LineSeries::new(line.points.iter().copied(), style))
        }
        .map_err(err)?
        .label(line.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        // Start marker.
        chart
            .draw_series(std::iter::once(Circle::new(line.points[0], 5, c.filled())))
            .map_err(err)?;
    }
    if !contacts.is_empty() {
        chart
            .draw_series(
                contacts
                    .iter()
                    .map(|p| Cross::new(*p, 9, CONTACT.stroke_width(3))),
            )
            .map_err(err)?
            .label("contact")
            .legend(|(x, y)| Cross::new((x + 12, y), 7, CONTACT.stroke_width(3)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// An obstacle's outline in the view of `axes` ((0, 1) from above, (0, 2) from the side),
/// as a closed polygon.
fn outline(o: &Obstacle, axes: (usize, usize)) -> Vec<(f64, f64)> {
    let circle = |c: (f64, f64), r: f64| -> Vec<(f64, f64)> {
        (0..=48)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 48.0;
                (c.0 + r * a.cos(), c.1 + r * a.sin())
            })
            .collect()
    };
    let rect = |c: (f64, f64), h: (f64, f64)| {
        vec![
            (c.0 - h.0, c.1 - h.1),
            (c.0 + h.0, c.1 - h.1),
            (c.0 + h.0, c.1 + h.1),
            (c.0 - h.0, c.1 + h.1),
            (c.0 - h.0, c.1 - h.1),
        ]
    };
    let top = axes.1 != 2;
    match *o {
        Obstacle::Box { center, size, yaw } => {
            let (c, s) = (yaw.cos(), yaw.sin());
            let h = [0.5 * size[0], 0.5 * size[1], 0.5 * size[2]];
            if top {
                [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0)]
                    .iter()
                    .map(|(a, b)| {
                        let (u, v) = (a * h[0], b * h[1]);
                        (center[0] + c * u - s * v, center[1] + s * u + c * v)
                    })
                    .collect()
            } else {
                let across = [
                    c.abs() * h[0] + s.abs() * h[1],
                    s.abs() * h[0] + c.abs() * h[1],
                    h[2],
                ];
                rect((center[axes.0], center[axes.1]), (across[axes.0], across[axes.1]))
            }
        }
        Obstacle::Cylinder {
            center,
            radius,
            height,
        } => {
            if top {
                circle((center[0], center[1]), radius)
            } else {
                let h = [radius, radius, 0.5 * height];
                rect((center[axes.0], center[axes.1]), (h[axes.0], h[axes.1]))
            }
        }
        Obstacle::Sphere { center, radius } => circle((center[axes.0], center[axes.1]), radius),
    }
}

/// A vertical line on every time plot: a fault or a contact.
struct Mark {
    t: f64,
    color: RGBColor,
    label: &'static str,
}

/// Red, for contacts and the zero clearance.
const CONTACT: RGBColor = RGBColor(220, 0, 0);

fn marks(run: &Run) -> Vec<Mark> {
    let faults = run.faults.iter().map(|(t, _)| Mark {
        t: *t,
        color: BLACK,
        label: "fault",
    });
    let contacts = run.world.iter().flat_map(|w| &w.contacts).map(|c| Mark {
        t: c.t,
        color: CONTACT,
        label: "contact",
    });
    faults.chain(contacts).collect()
}

fn draw<DB: DrawingBackend>(plot: Plot, run: &Run, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
    root.fill(&WHITE).map_err(err)?;
    let marks = marks(run);
    let n = run.team.n();
    let t = &run.times;
    let series = |f: &dyn Fn(usize) -> f64| t.iter().enumerate().map(|(k, t)| (*t, f(k))).collect::<Vec<_>>();
    match plot {
        Plot::Load => {
            let panels = root.split_evenly((3, 1));
            for (axis, area) in panels.iter().enumerate() {
                let name = ["x", "y", "z"][axis];
                let mut lines = vec![Line {
                    label: format!("load {name}"),
                    points: series(&|k| run.load(k)[axis]),
                    color: color(axis),
                    dashed: false,
                    legend: true,
                }];
                if let Some(r) = &run.reference {
                    lines.push(Line {
                        label: "reference".into(),
                        points: series(&|k| r[3 * k + axis]),
                        color: RGBColor(90, 90, 90),
                        dashed: true,
                        legend: true,
                    });
                }
                // The estimate the controller flew on, with its 3-sigma band's edges.
                if let Some((e, s)) = &run.estimate {
                    lines.push(Line {
                        label: "estimate".into(),
                        points: series(&|k| e[3 * k + axis]),
                        color: RGBColor(200, 30, 30),
                        dashed: true,
                        legend: true,
                    });
                    for (sign, legend) in [(1.0, true), (-1.0, false)] {
                        lines.push(Line {
                            label: "estimate ± 3 sigma".into(),
                            points: series(&|k| e[3 * k + axis] + sign * s[3 * k + axis]),
                            color: RGBColor(240, 150, 150),
                            dashed: true,
                            legend,
                        });
                    }
                }
                let caption = if axis == 0 { plot.title() } else { "" };
                time_chart(
                    area,
                    caption,
                    &format!("load {name} (m)"),
                    &lines,
                    &[],
                    false,
                    &marks,
                )?;
            }
            Ok(())
        }
        Plot::Error => {
            let e = run.load_errors().unwrap_or_default();
            let line = Line {
                label: "|x_L - x_L,ref|".into(),
                points: series(&|k| e[k].max(1e-15).log10()),
                color: color(3),
                dashed: false,
                legend: true,
            };
            time_chart(
                root,
                plot.title(),
                "load error (m, log scale)",
                &[line],
                &[],
                true,
                &marks,
            )
        }
        Plot::Tensions => {
            let lines: Vec<Line> = (0..n)
                .map(|i| Line {
                    label: format!("cable {i}"),
                    points: series(&|k| run.tension(k)[i]),
                    color: color(i),
                    dashed: false,
                    legend: true,
                })
                .collect();
            let shade: Vec<(f64, f64, RGBColor)> = (0..n)
                .flat_map(|i| {
                    run.slack_intervals(i)
                        .into_iter()
                        .map(move |(a, b)| (a, b, color(i)))
                })
                .collect();
            time_chart(root, plot.title(), "tension (N)", &lines, &shade, false, &marks)
        }
        Plot::Thrusts => {
            let mut lines = Vec::new();
            for i in 0..n {
                for j in 0..4 {
                    lines.push(Line {
                        label: format!("quadrotor {i} rotors"),
                        points: series(&|k| run.input(k)[4 * i + j]),
                        color: color(i),
                        dashed: false,
                        legend: j == 0,
                    });
                }
            }
            let u_max = run
                .team
                .quads()
                .iter()
                .map(|q| q.max_rotor_thrust)
                .fold(0.0, f64::max);
            lines.push(Line {
                label: format!("u_max = {u_max} N"),
                points: vec![(t[0], u_max), (t[t.len() - 1], u_max)],
                color: RGBColor(200, 0, 0),
                dashed: true,
                legend: true,
            });
            lines.push(Line {
                label: "0".into(),
                points: vec![(t[0], 0.0), (t[t.len() - 1], 0.0)],
                color: RGBColor(200, 0, 0),
                dashed: true,
                legend: false,
            });
            time_chart(root, plot.title(), "rotor thrust (N)", &lines, &[], false, &marks)
        }
        Plot::Tilt => {
            let lines: Vec<Line> = (0..n)
                .map(|i| Line {
                    label: format!("quadrotor {i}"),
                    points: series(&|k| run.tilt(k, i).to_degrees()),
                    color: color(i),
                    dashed: false,
                    legend: true,
                })
                .collect();
            time_chart(root, plot.title(), "tilt (degrees)", &lines, &[], false, &marks)
        }
        Plot::LoadAttitude | Plot::LoadRate => {
            let (names, unit, get): ([&str; 3], &str, &dyn Fn(usize) -> [f64; 3]) =
                if plot == Plot::LoadAttitude {
                    (["roll", "pitch", "yaw"], "angle (degrees)", &|k| {
                        run.load_attitude(k).unwrap_or_default().map(f64::to_degrees)
                    })
                } else {
                    (["wx", "wy", "wz"], "body rate (rad/s)", &|k| {
                        run.load_rate(k).unwrap_or_default()
                    })
                };
            let lines: Vec<Line> = (0..3)
                .map(|a| Line {
                    label: names[a].into(),
                    points: series(&|k| get(k)[a]),
                    color: color(a),
                    dashed: false,
                    legend: true,
                })
                .collect();
            time_chart(root, plot.title(), unit, &lines, &[], false, &marks)
        }
        Plot::Clearance => {
            let c = run
                .world
                .as_ref()
                .map(|w| w.clearance.as_slice())
                .unwrap_or_default();
            let lines = [
                Line {
                    label: "least clearance".into(),
                    points: series(&|k| c[k]),
                    color: color(0),
                    dashed: false,
                    legend: true,
                },
                Line {
                    label: "0 (contact)".into(),
                    points: vec![(t[0], 0.0), (t[t.len() - 1], 0.0)],
                    color: CONTACT,
                    dashed: true,
                    legend: true,
                },
            ];
            time_chart(root, plot.title(), "clearance (m)", &lines, &[], false, &marks)
        }
        Plot::Top => path_chart(root, plot.title(), (0, 1), run),
        Plot::Side => path_chart(root, plot.title(), (0, 2), run),
    }
}
