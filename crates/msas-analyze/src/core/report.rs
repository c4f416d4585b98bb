//! `report.html`: one self-contained page per analysis run (CONTRACT §10): the settings, the
//! summary table, every figure inline with the thesis figure or table it corresponds to, and
//! links to the result files beside it. No script, no network: it opens offline.

use std::fmt::Write as _;

/// One figure of a report.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The SVG file beside the report.
    pub file: String,
    /// The SVG document.
    pub svg: String,
    /// What it shows, and the thesis figure or table it corresponds to.
    pub caption: String,
}

/// A report page.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Report {
    /// Page title.
    pub title: String,
    /// Settings of the run, as name and value.
    pub settings: Vec<(String, String)>,
    /// The summary table, as printed on the terminal.
    pub table: String,
    /// Warnings of the run.
    pub warnings: Vec<String>,
    /// The figures, in order.
    pub figures: Vec<Figure>,
    /// The result files beside the report (JSON, CSV).
    pub files: Vec<String>,
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The SVG without its XML declaration, sized to the page's width.
fn inline_svg(svg: &str) -> String {
    let body = svg
        .trim_start()
        .strip_prefix("<?xml")
        .and_then(|rest| rest.split_once("?>").map(|(_, b)| b))
        .unwrap_or(svg)
        .trim();
    body.replacen("<svg ", r#"<svg style="max-width:100%;height:auto" "#, 1)
}

impl Report {
    /// The page.
    pub fn to_html(&self) -> String {
        let mut html = String::new();
        let _ = write!(
            html,
            r#"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
h1 {{ font-size: 1.6em; }} h2 {{ font-size: 1.25em; margin-top: 2em; }}
table.settings td {{ padding: 0.1em 1em 0.1em 0; vertical-align: top; }}
pre {{ background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.85em; }}
figure {{ margin: 1.5em 0; }} figcaption {{ color: #555; margin-top: 0.3em; }}
.warning {{ color: #a40; }}
</style>
</head>
<body>
<h1>{title}</h1>
"#,
            title = escape(&self.title)
        );
        if !self.settings.is_empty() {
            html.push_str("<h2>Settings</h2>\n<table class=\"settings\">\n");
            for (k, v) in &self.settings {
                let _ = writeln!(
                    html,
                    "<tr><td>{}</td><td>{}</td></tr>",
                    escape(k),
                    escape(v)
                );
            }
            html.push_str("</table>\n");
        }
        if !self.warnings.is_empty() {
            html.push_str("<h2>Warnings</h2>\n<ul>\n");
            for w in &self.warnings {
                let _ = writeln!(html, "<li class=\"warning\">{}</li>", escape(w));
            }
            html.push_str("</ul>\n");
        }
        if !self.table.is_empty() {
            let _ = writeln!(html, "<h2>Summary</h2>\n<pre>{}</pre>", escape(&self.table));
        }
        if !self.figures.is_empty() {
            html.push_str("<h2>Figures</h2>\n");
            for f in &self.figures {
                let _ = writeln!(
                    html,
                    "<figure id=\"{id}\">\n{svg}\n<figcaption>{caption} (<a href=\"{file}\">{file}</a>)</figcaption>\n</figure>",
                    id = escape(&f.file),
                    svg = inline_svg(&f.svg),
                    caption = escape(&f.caption),
                    file = escape(&f.file)
                );
            }
        }
        if !self.files.is_empty() {
            html.push_str("<h2>Result files</h2>\n<ul>\n");
            for f in &self.files {
                let _ = writeln!(html, "<li><a href=\"{0}\">{0}</a></li>", escape(f));
            }
            html.push_str("</ul>\n");
        }
        html.push_str("</body>\n</html>\n");
        html
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_holds_settings_table_figures_and_links_escaped() {
        let report = Report {
            title: "localize <drive>".to_owned(),
            settings: vec![("band".to_owned(), "5–25 m".to_owned())],
            table: "a < b".to_owned(),
            warnings: vec!["e03/pni: 0 %".to_owned()],
            figures: vec![Figure {
                file: "error.svg".to_owned(),
                svg: r#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"></svg>"#
                    .to_owned(),
                caption: "Figure 4.4".to_owned(),
            }],
            files: vec!["localization.json".to_owned()],
        };
        let html = report.to_html();
        assert!(html.starts_with("<!DOCTYPE html>"));
        assert!(html.contains("<title>localize &lt;drive&gt;</title>"));
        assert!(html.contains("<pre>a &lt; b</pre>"));
        assert!(html.contains(r#"<svg style="max-width:100%;height:auto" xmlns"#));
        assert!(html.contains("Figure 4.4 (<a href=\"error.svg\">error.svg</a>)"));
        assert!(html.contains("<a href=\"localization.json\">localization.json</a>"));
        assert!(!html.contains("<script"), "no script: it opens offline");
    }
}
