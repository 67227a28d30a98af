//! Plots exist and are not blank; the replay and index pages
//! load in headless Chromium without script errors, draw a non-blank canvas, and the
//! picture changes when the slider moves; a 10 s, 100 Hz run of n = 6 replays from a
//! file under 2 MB.
//!
//! Chromium is looked up as `chromium` (Debian's package; `.ci/run` installs it). Without
//! it the browser half is skipped with a note, unless `SLUNG_REQUIRE_BROWSER=1` (set by
//! CI), which makes a missing browser a failure.

use slung::Team;
use slung::pipeline::SlackDrop;
use slung::sim::SimSettings;
use slung_report::{Report, Run, Section};
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slung-report-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// RGB pixels of a PNG.
fn pixels(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| {
            if channels >= 3 {
                [c[0], c[1], c[2]]
            } else {
                [c[0]; 3]
            }
        })
        .collect();
    (info.width, info.height, px)
}

/// Fraction of pixels that differ from the most common colour (the background).
fn ink(px: &[[u8; 3]]) -> f64 {
    let mut counts = std::collections::HashMap::new();
    for p in px {
        *counts.entry(*p).or_insert(0usize) += 1;
    }
    let background = counts.values().copied().max().unwrap_or(0);
    1.0 - background as f64 / px.len() as f64
}

fn the_run() -> Run {
    let team = Team::open("paper6").unwrap();
    let drop = SlackDrop {
        settings: SimSettings {
            t_final: 10.0,
            ..SlackDrop::default().settings
        },
        ..SlackDrop::default()
    };
    let run = drop.run(&team, None).unwrap();
    let mut r = Run::from_trace(&team, &run.trace, "paper6 slack drop");
    r.summary = vec![("switches".into(), run.trace.switches.len().to_string())];
    r
}

fn chromium() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        if let Ok(o) = Command::new(name).arg("--version").output()
            && o.status.success()
        {
            return Some(PathBuf::from(name));
        }
    }
    None
}

/// Chromium, or `None` with a note that the browser checks are skipped (a failure when
/// `SLUNG_REQUIRE_BROWSER` is set).
fn chromium_or_skip() -> Option<PathBuf> {
    let exe = chromium();
    if exe.is_none() {
        assert!(
            std::env::var("SLUNG_REQUIRE_BROWSER").is_err(),
            "SLUNG_REQUIRE_BROWSER is set but no chromium was found"
        );
        println!("note: no chromium on this machine; the browser checks were skipped");
    }
    exe
}

fn browser(exe: &Path, profile: &Path, extra: &[String], url: &str) -> std::process::Output {
    let mut cmd = Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--hide-scrollbars",
        "--window-size=900,640",
        "--virtual-time-budget=4000",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .args(extra)
    .arg(url);
    cmd.output().expect("run chromium")
}

/// The `<body ...>` tag of the page after its scripts ran.
fn body_tag(exe: &Path, profile: &Path, url: &str) -> String {
    let o = browser(exe, profile, &["--dump-dom".into()], url);
    let dom = String::from_utf8_lossy(&o.stdout).into_owned();
    let start = dom
        .find("<body")
        .unwrap_or_else(|| panic!("no <body> in the DOM of {url}: {dom:.400}"));
    dom[start..start + dom[start..].find('>').unwrap()].to_string()
}

#[test]
fn report_plots_replay_and_browser() {
    let dir = tmp_dir("report");
    let run = the_run();
    assert_eq!(run.len(), 1001);
    let report = Report {
        title: "browser test".into(),
        intro: vec!["A 10 s slack drop of paper6.".into()],
        sections: vec![Section {
            title: "Slack drop".into(),
            dir: String::new(),
            text: vec!["every cable starts slack".into()],
            run: Some(run),
        }],
    };
    let files = report.write(&dir).unwrap();

    // Plots: every one written in both formats, of the right size, not blank.
    assert!(files.plots.len() >= 6, "{:?}", files.plots);
    for p in &files.plots {
        let svg = std::fs::read_to_string(&p.svg).unwrap();
        assert!(svg.contains("<svg") && svg.len() > 5_000, "{}", p.svg.display());
        assert!(
            svg.contains("time (s)") || svg.contains("(m)"),
            "{}: axis labels",
            p.name
        );
        let (w, h, px) = pixels(&p.png);
        assert!(w >= 900 && h >= 500, "{}: {w}x{h}", p.name);
        let ink = ink(&px);
        println!("{}: {w}x{h}, {:.1} % ink", p.name, 100.0 * ink);
        assert!(ink > 0.01, "{} is blank", p.name);
    }

    // Point 5: the replay of 10 s at 100 Hz for n = 6 is under 2 MB.
    let replay = &files.replays[0];
    let size = std::fs::metadata(replay).unwrap().len();
    println!("replay.html: {size} bytes");
    assert!(size < 2_000_000, "{size}");
    let html = std::fs::read_to_string(replay).unwrap();
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "the replay must not fetch anything"
    );

    let Some(exe) = chromium_or_skip() else {
        return;
    };
    let profile = dir.join("profile");
    let url = |t: f64| format!("file://{}#t={t}&bench=1", replay.display());
    // The page loads without script errors and draws.
    let body = body_tag(&exe, &profile, &url(2.5));
    println!("replay body: {body}");
    assert!(body.contains("data-status=\"drawn\""), "{body}");
    assert!(body.contains("data-errors=\"0\""), "{body}");
    assert!(
        body.contains("data-frame=\"250\""),
        "the slider did not move to t = 2.5: {body}"
    );
    // Screenshots at two slider positions: not blank, and different.
    let shots: Vec<Vec<[u8; 3]>> = [0.0, 0.6]
        .iter()
        .map(|t| {
            let png = dir.join(format!("shot-{t}.png"));
            let o = browser(
                &exe,
                &profile,
                &[format!("--screenshot={}", png.display())],
                &url(*t),
            );
            assert!(
                png.exists(),
                "no screenshot: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let (_, _, px) = pixels(&png);
            px
        })
        .collect();
    let (a, b) = (&shots[0], &shots[1]);
    println!("canvas ink {:.2} % and {:.2} %", 100.0 * ink(a), 100.0 * ink(b));
    assert!(ink(a) > 0.02 && ink(b) > 0.02, "blank replay");
    let changed = a.iter().zip(b).filter(|(p, q)| p != q).count() as f64 / a.len() as f64;
    println!(
        "pixels changed by moving the slider from 0 s to 0.6 s: {:.2} %",
        100.0 * changed
    );
    assert!(changed > 0.002, "the picture did not change with the slider");
    // The index page: no script errors, every image loaded.
    let body = body_tag(&exe, &profile, &format!("file://{}", files.index.display()));
    println!("index body: {body}");
    assert!(
        body.contains("data-errors=\"0\"") && body.contains("data-status=\"loaded\""),
        "{body}"
    );
    let n = files.plots.len();
    assert!(body.contains(&format!("data-images=\"{n}/{n}\"")), "{body}");
}

/// A rigid load's replay: the box and the cables at its attachment points are in the
/// data, the page draws without script errors, and the box turns as the load does.
#[test]
fn rigid_load_replay_draws_the_box() {
    let team = Team::open("box4").unwrap();
    let lay = team.layout();
    let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
    let mut x0 = eq.state.clone();
    x0[lay.load_rate().unwrap().start + 2] = 1.5; // the box spins about z
    let trace = slung::sim::simulate(
        &team,
        &eq.hover(),
        &x0,
        &SimSettings {
            t_final: 2.0,
            ..SimSettings::default()
        },
        None,
    )
    .unwrap();
    let run = Run::from_trace(&team, &trace, "box4 spin");
    let dir = tmp_dir("rigid");
    let replay = dir.join("replay.html");
    slung_report::write_replay(&run, &replay).unwrap();
    let html = std::fs::read_to_string(&replay).unwrap();
    assert!(
        html.contains("\"body\":{\"size\":[0.8,0.5,0.2],\"attachments\":[[0.4,0,0.1],"),
        "the box is in the data"
    );
    let plots = slung_report::write_plots(&run, &dir).unwrap();
    assert!(plots.iter().any(|p| p.name == "load_attitude") && plots.iter().any(|p| p.name == "load_rate"));

    let Some(exe) = chromium_or_skip() else {
        return;
    };
    let profile = dir.join("profile");
    let url = |t: f64| format!("file://{}#t={t}", replay.display());
    let body = body_tag(&exe, &profile, &url(1.0));
    println!("rigid replay body: {body}");
    assert!(
        body.contains("data-status=\"drawn\"") && body.contains("data-errors=\"0\""),
        "{body}"
    );
    let shots: Vec<Vec<[u8; 3]>> = [0.0, 1.0]
        .iter()
        .map(|t| {
            let png = dir.join(format!("rigid-{t}.png"));
            browser(
                &exe,
                &profile,
                &[format!("--screenshot={}", png.display())],
                &url(*t),
            );
            pixels(&png).2
        })
        .collect();
    let changed =
        shots[0].iter().zip(&shots[1]).filter(|(p, q)| p != q).count() as f64 / shots[0].len() as f64;
    println!(
        "rigid replay: ink {:.2} %, {:.2} % of pixels changed as the box turned",
        100.0 * ink(&shots[0]),
        100.0 * changed
    );
    assert!(ink(&shots[0]) > 0.02 && changed > 0.002);
}

/// A run checked against an environment: the clearance plot, the obstacles and the
/// contact in the top and side views, and a replay that draws the obstacles and the
/// bounds, lists no contact before the first and the contact after it.
#[test]
fn world_report_draws_obstacles_bounds_and_contacts() {
    use slung::world::{Body, Bounds, Environment, Obstacle, Other};
    let team = Team::open("paper3").unwrap();
    let drop = SlackDrop {
        settings: SimSettings {
            t_final: 2.0,
            ..SlackDrop::default().settings
        },
        ..SlackDrop::default()
    };
    let trace = drop.run(&team, None).unwrap().trace;
    let lay = team.layout();
    let d = lay.state_len();
    // A ball around where the load is at t = 0.2 s (0.2 m below its start): the falling
    // load enters it.
    let k = 20;
    assert!((trace.times[k] - 0.2).abs() < 1e-9);
    let at: [f64; 3] = trace.states[k * d..(k + 1) * d][lay.load_position()]
        .try_into()
        .unwrap();
    let env = Environment::new(
        vec![
            Obstacle::Sphere {
                center: at,
                radius: 0.05,
            },
            Obstacle::Box {
                center: [at[0] + 2.0, at[1], at[2]],
                size: [0.4, 0.6, 1.5],
                yaw: 0.4,
            },
            Obstacle::Cylinder {
                center: [at[0] - 2.0, at[1] + 0.5, at[2]],
                radius: 0.2,
                height: 2.0,
            },
        ],
        Some(Bounds {
            min: [at[0] - 3.0, at[1] - 3.0, at[2] - 2.0],
            max: [at[0] + 3.0, at[1] + 3.0, at[2] + 3.0],
        }),
    )
    .unwrap();
    let mut run = Run::from_trace(&team, &trace, "paper3 drop through a ball");
    let plain = run.clone();
    run.set_world(&env);
    let world = run.world.as_ref().unwrap();
    assert_eq!(world.clearance.len(), run.len());
    let first = world.contacts.first().expect("the load enters the ball");
    assert_eq!((first.body, first.other), (Body::Load, Other::Obstacle(0)));
    assert!(first.t > 0.0 && first.t < 0.2, "{first}");
    let off = ((first.at[0] - at[0]).powi(2) + (first.at[1] - at[1]).powi(2) + (first.at[2] - at[2]).powi(2))
        .sqrt();
    assert!(
        off <= 0.05,
        "the contact is marked inside the ball: {off} m from its centre"
    );
    run.summary = run.standard_summary();
    assert!(
        run.summary.iter().any(|(k, v)| k == "contacts"
            && v.starts_with(&format!(
                "{} (first: load touched obstacle 0",
                world.contacts.len()
            ))),
        "{:?}",
        run.summary
    );

    let dir = tmp_dir("world");
    let plots = slung_report::write_plots(&run, &dir).unwrap();
    let clearance = plots
        .iter()
        .find(|p| p.name == "clearance")
        .expect("a clearance plot");
    assert!(
        std::fs::read_to_string(&clearance.svg)
            .unwrap()
            .contains("contact")
    );
    for name in ["paths_top", "paths_side"] {
        let p = plots.iter().find(|p| p.name == name).unwrap();
        let svg = std::fs::read_to_string(&p.svg).unwrap();
        for label in ["obstacle", "bounds", "contact"] {
            assert!(svg.contains(label), "{name} has no {label}");
        }
    }
    assert!(
        slung_report::write_plots(&plain, &dir.join("plain"))
            .unwrap()
            .iter()
            .all(|p| p.name != "clearance")
    );

    let replay = dir.join("replay.html");
    let plain_replay = dir.join("plain.html");
    slung_report::write_replay(&run, &replay).unwrap();
    slung_report::write_replay(&plain, &plain_replay).unwrap();
    let html = std::fs::read_to_string(&replay).unwrap();
    assert!(
        html.contains("\"world\":{\"bounds\":[["),
        "the world is in the data"
    );
    assert!(html.contains("\"kind\":\"cylinder\"") && html.contains("load touched obstacle 0"));

    let Some(exe) = chromium_or_skip() else {
        return;
    };
    let profile = dir.join("profile");
    let url = |page: &Path, t: f64| format!("file://{}#t={t}", page.display());
    let before = body_tag(&exe, &profile, &url(&replay, 0.0));
    let after = body_tag(&exe, &profile, &url(&replay, 1.5));
    println!("world replay: {before} / {after}");
    for body in [&before, &after] {
        assert!(
            body.contains("data-status=\"drawn\"")
                && body.contains("data-errors=\"0\"")
                && body.contains("data-obstacles=\"3\""),
            "{body}"
        );
    }
    assert!(before.contains("data-contacts=\"0\""), "{before}");
    assert!(
        after.contains(&format!("data-contacts=\"{}\"", world.contacts.len())),
        "{after}"
    );
    // The obstacles and bounds are drawn: the picture differs from the plain run's.
    let shots: Vec<Vec<[u8; 3]>> = [&replay, &plain_replay]
        .iter()
        .enumerate()
        .map(|(i, page)| {
            let png = dir.join(format!("world-{i}.png"));
            browser(
                &exe,
                &profile,
                &[format!("--screenshot={}", png.display())],
                &url(page, 0.0),
            );
            pixels(&png).2
        })
        .collect();
    let changed =
        shots[0].iter().zip(&shots[1]).filter(|(p, q)| p != q).count() as f64 / shots[0].len() as f64;
    println!(
        "world replay: {:.2} % of pixels differ from the plain run's",
        100.0 * changed
    );
    assert!(changed > 0.01, "the world is not drawn");
}
