//! The Markdown summary (for the assessment file): metadata, data quality and the
//! per-direction tables; the figures are in the HTML page.

use std::fmt::Write as _;

use super::tables::{self, Table};
use super::SessionReport;

fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// A Markdown table.
pub fn table(t: &Table) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| {} |",
        t.header
            .iter()
            .map(|h| cell(h))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(out, "|{}", " --- |".repeat(t.header.len()));
    for r in &t.rows {
        let _ = writeln!(
            out,
            "| {} |",
            r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
        );
    }
    out
}

fn banners(r: &SessionReport, out: &mut String) {
    if !r.session.complete() {
        let _ = writeln!(
            out,
            "> **Incomplete log.** {}. The report covers the {} frames that are in the log.\n",
            r.session.problems.join("; "),
            r.quality.frames_read
        );
    }
    if r.assessed() == 0 {
        let _ = writeln!(
            out,
            "> **No frame was assessed** in this session: there are no manipulability values to report. See the data quality section for why.\n"
        );
    }
}

/// The Markdown report of one session.
pub fn session(r: &SessionReport) -> String {
    let mut out = String::new();
    let name = r
        .session
        .meta
        .get("input")
        .cloned()
        .unwrap_or_else(|| r.session.path.display().to_string());
    let _ = writeln!(out, "# Manipulability report: {name}\n");
    banners(r, &mut out);
    let _ = writeln!(out, "{}\n", tables::HOW_TO_READ);
    let _ = writeln!(out, "Figures: see `report.html` next to this file.\n");
    let _ = writeln!(out, "## Session\n");
    let meta = Table {
        header: vec!["".into(), "".into()],
        rows: tables::metadata(r)
            .into_iter()
            .map(|(a, b)| vec![a, b])
            .collect(),
    };
    out.push_str(&table(&meta));
    let _ = writeln!(out, "\n## Data quality\n");
    out.push_str(&table(&tables::frame_status(r)));
    let reasons = tables::reasons(r);
    if !reasons.rows.is_empty() {
        out.push('\n');
        out.push_str(&table(&reasons));
    }
    out.push('\n');
    out.push_str(&table(&tables::arm_quality(r)));
    for a in &r.arms {
        let _ = writeln!(out, "\n## {} arm\n", a.side);
        if a.assessed == 0 {
            let _ = writeln!(out, "No frame was assessed for this arm.");
            continue;
        }
        let _ = writeln!(
            out,
            "Per direction over the {} assessed frames (IQR = interquartile range, 25th–75th percentile):\n",
            a.assessed
        );
        out.push_str(&table(&tables::directions(a)));
        let _ = writeln!(
            out,
            "\nTemporal stability: change of r and l between consecutive assessed frames.\n"
        );
        out.push_str(&table(&tables::stability(a)));
    }
    out
}

/// The Markdown comparison of several sessions.
pub fn compare(reports: &[SessionReport], names: &[String]) -> String {
    let mut out = String::from("# Manipulability comparison\n\n");
    let _ = writeln!(out, "{}\n", tables::HOW_TO_READ);
    for (r, n) in reports.iter().zip(names) {
        if !r.session.complete() {
            let _ = writeln!(
                out,
                "> **{n}: incomplete log.** {}.\n",
                r.session.problems.join("; ")
            );
        }
        if r.assessed() == 0 {
            let _ = writeln!(out, "> **{n}: no frame was assessed.**\n");
        }
    }
    let _ = writeln!(out, "## Sessions\n");
    out.push_str(&table(&tables::compare_sessions(reports, names)));
    out.push('\n');
    out.push_str(&table(&tables::compare_quality(reports, names)));
    for side in tables::all_sides(reports) {
        let _ = writeln!(out, "\n## {side} arm: medians per direction\n");
        out.push_str(&table(&tables::compare_directions(reports, names, &side)));
    }
    out
}
