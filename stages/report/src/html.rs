//! A small, dependency-free HTML page builder: sections, paragraphs, tables and figures,
//! everything escaped, inline CSS only (the page works offline, from any folder).

use std::fmt::Write;

/// Escape text for HTML element content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// Caption.
    pub caption: String,
    /// Column headers.
    pub headers: Vec<String>,
    /// Rows of cells (text, escaped on output).
    pub rows: Vec<Vec<String>>,
    /// A note under the table (e.g. "first 200 of 950 rows").
    pub note: Option<String>,
}

impl Table {
    /// A table with caption and headers.
    pub fn new(caption: &str, headers: &[&str]) -> Self {
        Table {
            caption: caption.to_string(),
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
            note: None,
        }
    }

    /// Add a row.
    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }
}

/// A figure: an image file relative to the page, with optional SVG alternative.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Relative path of the PNG.
    pub src: String,
    /// Relative path of an SVG version, if any.
    pub svg: Option<String>,
    /// Alt text.
    pub alt: String,
    /// Caption.
    pub caption: String,
}

const CSS: &str = "body{font-family:'DejaVu Sans',Verdana,Arial,sans-serif;max-width:70em;margin:1em auto;padding:0 1em;color:#111;line-height:1.4}\
h1{font-size:1.7em;border-bottom:2px solid #333}h2{font-size:1.35em;border-bottom:1px solid #999;margin-top:2em}h3{font-size:1.1em;margin-top:1.5em}\
table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}caption{text-align:left;font-weight:bold;padding:0.3em 0}\
th,td{border:1px solid #bbb;padding:0.2em 0.5em;text-align:left;vertical-align:top}th{background:#eee}td.n{text-align:right;font-variant-numeric:tabular-nums}\
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #ddd}figcaption{font-size:0.9em;color:#333}\
.warn{background:#fff4e0;border-left:4px solid #e69f00;padding:0.4em 0.8em}.na{color:#666;font-style:italic}\
.row{display:grid;grid-template-columns:repeat(auto-fit,minmax(30em,1fr));gap:0 1em}.row figure{margin:0.5em 0}\
nav ul{columns:2}.tw{overflow-x:auto}.note{font-size:0.85em;color:#444}\
@media print{body{max-width:none}figure{break-inside:avoid}}";

/// An HTML page under construction.
#[derive(Debug, Clone, Default)]
pub struct Page {
    title: String,
    toc: Vec<(String, String)>,
    body: String,
}

impl Page {
    /// A new page.
    pub fn new(title: &str) -> Self {
        Page {
            title: title.to_string(),
            ..Default::default()
        }
    }

    /// A top-level section (listed in the contents).
    pub fn section(&mut self, id: &str, title: &str) -> &mut Self {
        self.toc.push((id.to_string(), title.to_string()));
        let _ = writeln!(
            self.body,
            "<h2 id=\"{}\">{}</h2>",
            escape(id),
            escape(title)
        );
        self
    }

    /// A sub-section heading.
    pub fn subsection(&mut self, title: &str) -> &mut Self {
        let _ = writeln!(self.body, "<h3>{}</h3>", escape(title));
        self
    }

    /// A paragraph of text.
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<p>{}</p>", escape(text));
        self
    }

    /// A "not available" note.
    pub fn not_available(&mut self, what: &str, why: &str) -> &mut Self {
        let _ = writeln!(
            self.body,
            "<p class=\"na\">{}: not available ({}).</p>",
            escape(what),
            escape(why)
        );
        self
    }

    /// Start a row of figures laid out side by side (as many columns as the width allows).
    pub fn begin_row(&mut self) -> &mut Self {
        let _ = writeln!(self.body, "<div class=\"row\">");
        self
    }

    /// End a row started with [`begin_row`](Self::begin_row).
    pub fn end_row(&mut self) -> &mut Self {
        let _ = writeln!(self.body, "</div>");
        self
    }

    /// A highlighted warning paragraph.
    pub fn warning(&mut self, text: &str) -> &mut Self {
        let _ = writeln!(self.body, "<p class=\"warn\">{}</p>", escape(text));
        self
    }

    /// A table. Cells that parse as numbers are right-aligned.
    pub fn table(&mut self, t: &Table) -> &mut Self {
        let b = &mut self.body;
        let _ = writeln!(b, "<div class=\"tw\"><table>");
        if !t.caption.is_empty() {
            let _ = writeln!(b, "<caption>{}</caption>", escape(&t.caption));
        }
        let _ = write!(b, "<thead><tr>");
        for h in &t.headers {
            let _ = write!(b, "<th>{}</th>", escape(h));
        }
        let _ = writeln!(b, "</tr></thead><tbody>");
        for r in &t.rows {
            let _ = write!(b, "<tr>");
            for c in r {
                let numeric = !c.is_empty() && c.trim().parse::<f64>().is_ok();
                if numeric {
                    let _ = write!(b, "<td class=\"n\">{}</td>", escape(c));
                } else {
                    let _ = write!(b, "<td>{}</td>", escape(c));
                }
            }
            let _ = writeln!(b, "</tr>");
        }
        let _ = writeln!(b, "</tbody></table></div>");
        if let Some(n) = &t.note {
            let _ = writeln!(b, "<p class=\"note\">{}</p>", escape(n));
        }
        self
    }

    /// The table, or a "not available" note (`what`, `why`) when it has no rows.
    pub fn table_or_not_available(&mut self, t: &Table, what: &str, why: &str) -> &mut Self {
        if t.rows.is_empty() {
            self.not_available(what, why)
        } else {
            self.table(t)
        }
    }

    /// A figure.
    pub fn figure(&mut self, f: &Figure) -> &mut Self {
        let b = &mut self.body;
        let _ = writeln!(
            b,
            "<figure><img src=\"{}\" alt=\"{}\" loading=\"eager\"><figcaption>{}",
            escape(&f.src),
            escape(&f.alt),
            escape(&f.caption)
        );
        if let Some(svg) = &f.svg {
            let _ = write!(b, " <a href=\"{}\">[SVG]</a>", escape(svg));
        }
        let _ = writeln!(b, "</figcaption></figure>");
        self
    }

    /// The complete document.
    pub fn finish(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">"
        );
        let _ = writeln!(
            out,
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        );
        let _ = writeln!(out, "<title>{}</title>", escape(&self.title));
        let _ = writeln!(out, "<style>{CSS}</style>\n</head>\n<body>");
        let _ = writeln!(out, "<h1>{}</h1>", escape(&self.title));
        if !self.toc.is_empty() {
            let _ = writeln!(out, "<nav><strong>Contents</strong><ul>");
            for (id, t) in &self.toc {
                let _ = writeln!(
                    out,
                    "<li><a href=\"#{}\">{}</a></li>",
                    escape(id),
                    escape(t)
                );
            }
            let _ = writeln!(out, "</ul></nav>");
        }
        out.push_str(&self.body);
        let _ = writeln!(out, "</body>\n</html>");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_covers_markup_and_quotes() {
        assert_eq!(
            escape(r#"<script>alert("x & 'y'")</script>"#),
            "&lt;script&gt;alert(&quot;x &amp; &#39;y&#39;&quot;)&lt;/script&gt;"
        );
        assert_eq!(escape("σ ≤ 2 cm"), "σ ≤ 2 cm");
    }

    #[test]
    fn page_escapes_everything_user_supplied() {
        let mut p = Page::new("Site <b>");
        p.section("s1", "Session \"a\"").paragraph("x < y");
        let mut t = Table::new("cap & more", &["name", "value"]);
        t.row(vec!["<i>".into(), "1.5".into()]);
        p.table(&t);
        p.figure(&Figure {
            src: "figures/a b.png".into(),
            svg: Some("figures/a.svg".into()),
            alt: "alt\"".into(),
            caption: "c>".into(),
        });
        let h = p.finish();
        assert!(h.starts_with("<!DOCTYPE html>"));
        assert!(h.contains("<title>Site &lt;b&gt;</title>"));
        assert!(h.contains("Session &quot;a&quot;"));
        assert!(h.contains("<td>&lt;i&gt;</td><td class=\"n\">1.5</td>"));
        assert!(h.contains("alt=\"alt&quot;\""));
        assert!(!h.contains("<i>") && !h.contains("<b>"));
        assert!(h.contains("href=\"#s1\""));
    }
}
