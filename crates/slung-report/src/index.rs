//! A report: sections (one per experiment), each with its summary, plots and replay,
//! gathered in one `index.html` that opens from disk.

use crate::ReportError;
use crate::plots::{PlotFile, write_plots};
use crate::replay::{html_escape, write_replay};
use crate::run::Run;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One section of a report.
#[derive(Clone, Debug)]
pub struct Section {
    /// Heading.
    pub title: String,
    /// Name of the section's directory (and anchor); empty: its number and the first
    /// words of its title (`02-lqr-catch-from`).
    pub dir: String,
    /// Paragraphs of text.
    pub text: Vec<String>,
    /// The run it shows (plots and replay), if any.
    pub run: Option<Run>,
}

/// A report: a title, an introduction and sections.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Title.
    pub title: String,
    /// Paragraphs before the sections.
    pub intro: Vec<String>,
    /// The sections, in order.
    pub sections: Vec<Section>,
}

/// What [`Report::write`] wrote.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    /// `index.html`.
    pub index: PathBuf,
    /// Every replay page.
    pub replays: Vec<PathBuf>,
    /// Every plot.
    pub plots: Vec<PlotFile>,
}

/// A directory name for a section: its own, or its number and whole words of its
/// title (lower case, ASCII letters and digits, joined by `-`, at most 32 characters).
fn slug(k: usize, section: &Section) -> String {
    if !section.dir.is_empty() {
        return section.dir.clone();
    }
    let mut s = format!("{:02}", k + 1);
    let words = section
        .title
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty());
    for w in words {
        if s.len() + 1 + w.len() > 32 {
            break;
        }
        s.push('-');
        s.push_str(&w.to_ascii_lowercase());
    }
    s
}

/// Moves the files under `from` into `to` (made if missing), replacing files of the same
/// name and leaving every other file of `to` as it was.
fn move_into(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            move_into(&entry.path(), &dest)?;
        } else {
            std::fs::rename(entry.path(), dest)?;
        }
    }
    Ok(())
}

impl Report {
    /// Writes the report into `dir` (made if missing; other files in it are left as they
    /// are): in full beside it first (`DIR.partial-PID`), then moved in file by file, so a
    /// report that fails changes nothing. Returns the index page's path. A `dir` that is a
    /// file is refused.
    pub fn write_into(&self, dir: &Path) -> Result<PathBuf, ReportError> {
        if dir.exists() && !dir.is_dir() {
            return Err(ReportError::Input(format!(
                "{} is a file, not a directory; give a directory for the report",
                dir.display()
            )));
        }
        let stage = dir.with_extension(format!("partial-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&stage);
        let written = self
            .write(&stage)
            .and_then(|_| move_into(&stage, dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e)));
        let _ = std::fs::remove_dir_all(&stage);
        written.map(|_| dir.join("index.html"))
    }

    /// Writes `index.html` into `dir`, with a directory per section holding its plots
    /// (SVG and PNG) and `replay.html`.
    pub fn write(&self, dir: &Path) -> Result<ReportFiles, ReportError> {
        std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
        let mut html = String::new();
        let title = html_escape(&self.title);
        let _ = write!(
            html,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>\n{STYLE}</style>\n</head>\n<body data-errors=\"0\" data-status=\"loading\">\n<script>window.addEventListener('error', function () {{ document.body.dataset.errors = String(Number(document.body.dataset.errors) + 1); }}, true);</script>\n<h1>{title}</h1>\n"
        );
        for p in &self.intro {
            let _ = writeln!(html, "<p>{}</p>", html_escape(p));
        }
        if self.sections.len() > 1 {
            html.push_str("<nav><ol>\n");
            for (k, s) in self.sections.iter().enumerate() {
                let _ = writeln!(
                    html,
                    "<li><a href=\"#{}\">{}</a></li>",
                    slug(k, s),
                    html_escape(&s.title)
                );
            }
            html.push_str("</ol></nav>\n");
        }
        let mut files = ReportFiles {
            index: dir.join("index.html"),
            replays: Vec::new(),
            plots: Vec::new(),
        };
        for (k, section) in self.sections.iter().enumerate() {
            let name = slug(k, section);
            let _ = writeln!(
                html,
                "<section id=\"{name}\">\n<h2>{}</h2>",
                html_escape(&section.title)
            );
            for p in &section.text {
                let _ = writeln!(html, "<p>{}</p>", html_escape(p));
            }
            let Some(run) = &section.run else {
                html.push_str("</section>\n");
                continue;
            };
            if !run.summary.is_empty() || !run.faults.is_empty() {
                html.push_str("<table>\n");
                let faults = run.faults.iter().map(|(t, what)| {
                    (
                        "fault".to_string(),
                        format!("t = {} s: {what}", slung::numfmt::Num(*t)),
                    )
                });
                for (key, value) in run.summary.iter().cloned().chain(faults) {
                    let (key, value) = (&key, &value);
                    let _ = writeln!(
                        html,
                        "<tr><th>{}</th><td>{}</td></tr>",
                        html_escape(key),
                        html_escape(value)
                    );
                }
                html.push_str("</table>\n");
            }
            let sub = dir.join(&name);
            std::fs::create_dir_all(&sub).map_err(|e| ReportError::Io(sub.clone(), e))?;
            let replay = sub.join("replay.html");
            write_replay(run, &replay)?;
            let _ = writeln!(
                html,
                "<iframe src=\"{name}/replay.html\" title=\"3D replay: {}\" loading=\"lazy\"></iframe>\n<p class=\"small\"><a href=\"{name}/replay.html\">open the replay on its own</a> (drag to orbit, wheel to zoom, space to play)</p>",
                html_escape(&section.title)
            );
            let plots = if run.len() >= 2 {
                write_plots(run, &sub)?
            } else {
                Vec::new()
            };
            html.push_str("<div class=\"plots\">\n");
            for p in &plots {
                let stem = format!("{name}/{}", p.name);
                let _ = writeln!(
                    html,
                    "<figure><a href=\"{stem}.svg\"><img src=\"{stem}.png\" alt=\"{}\"></a><figcaption>{} (<a href=\"{stem}.svg\">SVG</a>)</figcaption></figure>",
                    html_escape(&p.title),
                    html_escape(&p.title)
                );
            }
            html.push_str("</div>\n</section>\n");
            files.replays.push(replay);
            files.plots.extend(plots);
        }
        html.push_str(
            "<footer>Written by slung-report; every file here opens from disk, nothing is fetched.</footer>\n<script>\nwindow.addEventListener('load', function () {\n  var imgs = document.images, ok = 0;\n  for (var i = 0; i < imgs.length; i++) if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++;\n  document.body.dataset.images = ok + '/' + imgs.length;\n  document.body.dataset.status = 'loaded';\n});\n</script>\n</body>\n</html>\n",
        );
        std::fs::write(&files.index, html).map_err(|e| ReportError::Io(files.index.clone(), e))?;
        Ok(files)
    }
}

const STYLE: &str = "body { font: 15px/1.45 sans-serif; color: #222; max-width: 1100px; margin: 0 auto; padding: 0 16px 40px; }
h1 { font-size: 1.6em; } h2 { border-top: 1px solid #ccc; padding-top: 18px; }
table { border-collapse: collapse; margin: 8px 0 14px; } th, td { text-align: left; padding: 2px 12px 2px 0; vertical-align: top; }
th { font-weight: 600; color: #444; }
iframe { width: 100%; height: 560px; border: 1px solid #ccc; }
.plots { display: grid; grid-template-columns: repeat(auto-fill, minmax(340px, 1fr)); gap: 12px; }
figure { margin: 0; } figure img { width: 100%; border: 1px solid #ddd; } figcaption, .small { font-size: 0.85em; color: #555; }
footer { margin-top: 30px; font-size: 0.85em; color: #777; }
";
