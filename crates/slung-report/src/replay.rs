//! The 3D replay: one self-contained HTML file (data, script and style inline; no
//! network), drawing the quadrotors, the load and each cable coloured by its state.

use crate::ReportError;
use crate::plots::COLORS;
use crate::run::{Run, RunWorld};
use serde_json::json;
use slung::world::Obstacle;
use std::fmt::Write;
use std::path::Path;

const TEMPLATE: &str = include_str!("../assets/replay.html");
const SCRIPT: &str = include_str!("../assets/replay.js");

/// A number with at most `digits` decimals and no trailing zeros (`-0` as `0`).
fn num(out: &mut String, v: f64, digits: usize) {
    if !v.is_finite() {
        out.push('0');
        return;
    }
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    out.push_str(if s == "-0" { "0" } else { s });
}

/// `[a,b,...]` of [`num`]s.
fn list(out: &mut String, values: &[f64], digits: usize) {
    out.push('[');
    for (k, v) in values.iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        num(out, *v, digits);
    }
    out.push(']');
}

/// The replay page of `run` as a string.
pub fn replay_html(run: &Run) -> String {
    let n = run.team.n();
    let lay = run.team.layout();
    let mut d = String::with_capacity(run.len() * (60 * n + 40));
    d.push_str("{\"title\":");
    d.push_str(&serde_json::to_string(&run.title).unwrap_or_else(|_| "\"run\"".into()));
    let _ = write!(d, ",\"n\":{n},\"arm\":[");
    for (i, q) in run.team.quads().iter().enumerate() {
        if i > 0 {
            d.push(',');
        }
        num(&mut d, q.arm_length, 4);
    }
    d.push_str("],\"colors\":[");
    for (i, c) in COLORS.iter().enumerate() {
        if i > 0 {
            d.push(',');
        }
        let _ = write!(d, "\"#{:02x}{:02x}{:02x}\"", c.0, c.1, c.2);
    }
    let tmax = run.tensions.iter().copied().fold(0.0f64, f64::max);
    let tmin = run
        .tensions
        .iter()
        .copied()
        .filter(|t| *t > 0.0)
        .fold(tmax, f64::min);
    d.push_str("],\"tmax\":");
    num(&mut d, tmax, 3);
    d.push_str(",\"tmin\":");
    num(&mut d, tmin, 3);
    if let Some(body) = run.team.rigid_body() {
        // The box to draw (a 10 cm cube when only the inertia was given) and where the
        // cables are tied, body frame.
        d.push_str(",\"body\":{\"size\":");
        list(&mut d, &body.size.unwrap_or([0.1; 3]), 4);
        d.push_str(",\"attachments\":[");
        for (i, r) in body.attachments.iter().enumerate() {
            if i > 0 {
                d.push(',');
            }
            list(&mut d, r, 4);
        }
        d.push_str("]}");
    }
    d.push_str(",\"times\":[");
    for (k, t) in run.times.iter().enumerate() {
        if k > 0 {
            d.push(',');
        }
        num(&mut d, *t, 4);
    }
    d.push_str("],\"frames\":[");
    for k in 0..run.len() {
        if k > 0 {
            d.push(',');
        }
        d.push('[');
        let x = run.state(k);
        let mut first = true;
        let mut push = |d: &mut String, v: f64, digits: usize| {
            if !first {
                d.push(',');
            }
            first = false;
            num(d, v, digits);
        };
        for i in 0..n {
            for j in lay.quad_position(i) {
                push(&mut d, x[j], 4);
            }
            for j in lay.quad_quaternion(i) {
                push(&mut d, x[j], 4);
            }
        }
        for j in lay.load_position() {
            push(&mut d, x[j], 4);
        }
        if let Some(qr) = lay.load_quaternion() {
            for j in qr {
                push(&mut d, x[j], 4);
            }
        }
        for t in run.tension(k) {
            push(&mut d, *t, 3);
        }
        d.push(']');
    }
    d.push(']');
    match &run.reference {
        Some(r) => {
            d.push_str(",\"reference\":[");
            for (k, p) in r.chunks(3).enumerate() {
                if k > 0 {
                    d.push(',');
                }
                list(&mut d, p, 4);
            }
            d.push(']');
        }
        None => d.push_str(",\"reference\":null"),
    }
    if let Some(w) = &run.world {
        d.push_str(",\"world\":");
        d.push_str(&world_json(w));
    }
    d.push('}');
    // `</` cannot appear inside the JSON script element.
    let data = d.replace("</", "<\\/");
    TEMPLATE
        .replace("__TITLE__", &html_escape(&run.title))
        .replace("__SCRIPT__", SCRIPT)
        .replace("__DATA__", &data)
}

/// The environment and the contacts as the replay reads them: `bounds` (`[min, max]` or
/// null), `obstacles` (`kind` with `center` and `size`/`yaw`, `radius`/`height` or
/// `radius`), `contacts` (`t`, `at` and a line saying what touched what).
fn world_json(w: &RunWorld) -> String {
    let round = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| (x * 1e4).round() / 1e4).collect() };
    let obstacles: Vec<serde_json::Value> = w
        .environment
        .obstacles()
        .iter()
        .map(|o| match *o {
            Obstacle::Box { center, size, yaw } => json!({
                "kind": "box", "center": round(&center), "size": round(&size), "yaw": yaw,
            }),
            Obstacle::Cylinder {
                center,
                radius,
                height,
            } => json!({
                "kind": "cylinder", "center": round(&center), "radius": radius, "height": height,
            }),
            Obstacle::Sphere { center, radius } => json!({
                "kind": "sphere", "center": round(&center), "radius": radius,
            }),
        })
        .collect();
    let bounds = w
        .environment
        .bounds()
        .map(|b| json!([round(&b.min), round(&b.max)]));
    let contacts: Vec<serde_json::Value> = w
        .contacts
        .iter()
        .map(|c| json!({"t": c.t, "at": round(&c.at), "what": c.to_string()}))
        .collect();
    json!({"bounds": bounds, "obstacles": obstacles, "contacts": contacts}).to_string()
}

/// Writes the replay page of `run` to `path`.
pub fn write_replay(run: &Run, path: &Path) -> Result<(), ReportError> {
    if run.is_empty() {
        return Err(ReportError::Input("a replay needs at least one sample".into()));
    }
    std::fs::write(path, replay_html(run)).map_err(|e| ReportError::Io(path.to_path_buf(), e))
}

/// `&`, `<`, `>` and `"` escaped for HTML text and attributes.
pub(crate) fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
