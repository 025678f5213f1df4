//! The self-contained HTML page: inline CSS and SVG, no scripts, nothing fetched.

use crate::record::field;
use std::fmt::Write as _;

use super::plots::{self, DirectionSeries};
use super::stats::{self, Series};
use super::tables::{self, Table};
use super::{ReportError, SessionReport};

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A table as HTML, with `class` on the `<table>`.
pub fn table(t: &Table, class: &str) -> String {
    let mut out = format!("<table class=\"{class}\"><thead><tr>");
    for h in &t.header {
        let _ = write!(out, "<th>{}</th>", esc(h));
    }
    out.push_str("</tr></thead><tbody>");
    for r in &t.rows {
        out.push_str("<tr>");
        for c in r {
            let _ = write!(out, "<td>{}</td>", esc(c));
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table>");
    out
}

/// The figures of one arm (SVG text).
#[derive(Debug, Clone)]
pub struct ArmFigures {
    /// Polar clock of medians and IQR.
    pub clock: String,
    /// q1…q4 over time.
    pub angles: String,
    /// r, l, δr, δl over time per direction.
    pub radii: String,
    /// |Δr|, |Δl| per frame per direction.
    pub stability: String,
}

/// The figures of a session, per arm in report order.
#[derive(Debug, Clone)]
pub struct Figures {
    /// Per arm.
    pub arms: Vec<ArmFigures>,
}

impl Figures {
    /// Draws every figure of a session.
    pub fn draw(r: &SessionReport) -> Result<Figures, ReportError> {
        let s = &r.session;
        let mut arms = Vec::new();
        for (log, st) in s.arms.iter().zip(&r.arms) {
            let all = stats::ArmSeries::gather(s, log);
            let q: Vec<(String, Series)> = (1..=4)
                .map(|i| {
                    (
                        Q_NAMES[i - 1].to_string(),
                        all.get(&field::q_deg(i)).clone(),
                    )
                })
                .filter(|(_, v)| !v.is_empty())
                .collect();
            let per_dir: Vec<[Series; 6]> = s
                .directions
                .iter()
                .map(|d| {
                    let l = &d.label;
                    [
                        all.get(&field::r(l)).clone(),
                        all.get(&field::l(l)).clone(),
                        all.get(&field::delta_r_deg(l)).clone(),
                        all.get(&field::delta_l_deg(l)).clone(),
                        all.get(&field::sigma_r(l)).clone(),
                        all.get(&field::sigma_l(l)).clone(),
                    ]
                })
                .collect();
            let dirs: Vec<DirectionSeries<'_>> = per_dir
                .iter()
                .zip(&st.directions)
                .map(|(v, d)| DirectionSeries {
                    title: tables::direction_name(&d.label, d.hour),
                    r: &v[0],
                    l: &v[1],
                    dr: &v[2],
                    dl: &v[3],
                    sigma_r: (!v[4].is_empty()).then_some(&v[4]),
                    sigma_l: (!v[5].is_empty()).then_some(&v[5]),
                    stats: d,
                })
                .collect();
            let stab: Vec<(String, Series, Series)> = per_dir
                .iter()
                .zip(&st.directions)
                .map(|(v, d)| {
                    (
                        tables::direction_name(&d.label, d.hour),
                        stats::changes(&v[0]),
                        stats::changes(&v[1]),
                    )
                })
                .collect();
            arms.push(ArmFigures {
                clock: plots::clock(&st.side, &st.directions)?,
                angles: plots::angles(&st.side, &q)?,
                radii: plots::radii(&dirs)?,
                stability: plots::stability(&stab)?,
            });
        }
        Ok(Figures { arms })
    }
}

const Q_NAMES: [&str; 4] = [
    "q1 abduction",
    "q2 flexion",
    "q3 humeral rotation",
    "q4 elbow",
];

const CSS: &str = "body{font-family:sans-serif;max-width:1250px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:2px solid #ccc;padding-bottom:.2em;margin-top:1.8em}
h3{margin-top:1.4em}
table{border-collapse:collapse;margin:.6em 0;font-size:.88em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right;vertical-align:top}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
table.d{font-size:.8em}table.d td{white-space:nowrap}table.meta td{text-align:left}table.meta td:first-child{font-weight:bold;background:#f8f8f8;white-space:nowrap}
.banner{padding:.7em 1em;border-radius:4px;margin:.8em 0;font-weight:bold}
.bad{background:#fde2e1;border:1px solid #e08080}.warn{background:#fff3cd;border:1px solid #e0c060}
.how{background:#eef4fb;border:1px solid #b8cde8;padding:.7em 1em;border-radius:4px}
.r{color:rgb(230,97,0);font-weight:bold}.l{color:rgb(60,90,200);font-weight:bold}
.row{display:flex;flex-wrap:wrap;gap:1em;align-items:flex-start}
.note{color:#555;font-size:.9em}
svg{max-width:100%;height:auto}
.wide{overflow-x:auto}";

fn head(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{CSS}</style></head><body>\n",
        esc(title)
    )
}

fn how_to_read() -> String {
    // The same words as the Markdown, with r and l in their figure colours.
    let text = esc(tables::HOW_TO_READ)
        .replacen(" r is ", " <span class=\"r\">r</span> is ", 1)
        .replacen(" l the ", " <span class=\"l\">l</span> the ", 1);
    format!("<div class=\"how\"><b>How to read this report.</b> {text}</div>\n")
}

fn banners(r: &SessionReport, who: &str) -> String {
    let mut out = String::new();
    if !r.session.complete() {
        let _ = writeln!(
            out,
            "<div class=\"banner bad\">{who}Incomplete log: {}. The report covers the {} frames that are in the log.</div>",
            esc(&r.session.problems.join("; ")),
            r.quality.frames_read
        );
    }
    if r.assessed() == 0 {
        let _ = writeln!(
            out,
            "<div class=\"banner warn\">{who}No frame was assessed in this session, so there are no manipulability values to report. The data quality section says why.</div>"
        );
    }
    out
}

/// The report page of one session.
pub fn session_page(r: &SessionReport, f: &Figures) -> String {
    let name = r
        .session
        .meta
        .get("input")
        .cloned()
        .unwrap_or_else(|| r.session.path.display().to_string());
    let mut out = head(&format!("Manipulability report: {name}"));
    let _ = writeln!(
        out,
        "<h1>Manipulability report</h1><p class=\"note\">{}</p>",
        esc(&name)
    );
    out.push_str(&banners(r, ""));
    out.push_str(&how_to_read());
    out.push_str("<h2>Session</h2>");
    let meta = Table {
        header: vec!["".into(), "".into()],
        rows: tables::metadata(r)
            .into_iter()
            .map(|(a, b)| vec![a, b])
            .collect(),
    };
    out.push_str(&table(&meta, "meta").replacen(
        "<thead><tr><th></th><th></th></tr></thead>",
        "",
        1,
    ));
    out.push_str("<h2>Data quality</h2><div class=\"row\">");
    out.push_str(&table(&tables::frame_status(r), "q"));
    let reasons = tables::reasons(r);
    if !reasons.rows.is_empty() {
        out.push_str(&table(&reasons, "q"));
    }
    out.push_str("</div><p class=\"note\">Depth of the arm keypoints in the assessed frames: <i>measured</i> = from the depth image, <i>constrained</i> = placed on its camera ray by the arm-model fit, more than 4 cm from its own depth (the joint hidden behind the hand, forearm or raised upper arm), <i>given</i> = 3-D pose backend.</p>");
    out.push_str(&table(&tables::arm_quality(r), "q"));
    for (a, fig) in r.arms.iter().zip(&f.arms) {
        let _ = write!(out, "<h2>{} arm</h2>", esc(&a.side));
        if a.assessed == 0 {
            out.push_str("<p>No frame was assessed for this arm: no figures or statistics.</p>");
            continue;
        }
        let _ = write!(
            out,
            "<h3>Per direction (over {} assessed frames)</h3>",
            a.assessed
        );
        let _ = write!(out, "<div class=\"row\"><div>{}</div><div class=\"note\" style=\"max-width:520px\"><p>The clock shows, for each horizontal direction of hand motion, the median <span class=\"r\">r</span> and <span class=\"l\">l</span> of the session (line and dots) with the band from the 25th to the 75th percentile. A point close to the centre means the hand moves with difficulty in that direction; δ = d / radius in the table is the joint motion in degrees it takes to move the hand by d.</p><p>Where the <span class=\"r\">r</span> band is much wider than the <span class=\"l\">l</span> band, r was unstable over the session, typically because the arm was near a singular (stretched) configuration in which small errors of the measured angles change r a lot.</p></div></div>", fig.clock);
        out.push_str("<div class=\"wide\">");
        out.push_str(&table(&tables::directions(a), "d"));
        out.push_str("</div>");
        out.push_str("<h3>Joint angles</h3><p class=\"note\">q1: shoulder abduction, q2: shoulder flexion, q3: humeral rotation (held at 0 in the reduced model), q4: elbow flexion; degrees. Gaps are frames that were not assessed.</p>");
        out.push_str(&fig.angles);
        out.push_str("<h3>Radii and joint motion over time</h3><p class=\"note\">Left: <span class=\"r\">r</span> and <span class=\"l\">l</span> in m/rad (larger = easier). Right: <span class=\"r\">δr</span> and <span class=\"l\">δl</span> in degrees of joint motion for the hand displacement d (larger = harder); very large δr values are drawn at the top edge. Where r jumps and l does not, the jump comes from the configuration estimate.</p>");
        out.push_str(&fig.radii);
        out.push_str("<h3>Temporal stability</h3><p class=\"note\">Change of <span class=\"r\">r</span> and <span class=\"l\">l</span> from one frame to the next (consecutive assessed frames only), m/rad. A robust metric stays low; spikes of |Δr| alone are estimation noise amplified near singular configurations.</p>");
        out.push_str(&table(&tables::stability(a), "d"));
        out.push_str(&fig.stability);
    }
    let _ = writeln!(
        out,
        "<p class=\"note\">Generated by manipulens report {} from {}. The figures are inline SVG; this page needs no network.</p></body></html>",
        env!("CARGO_PKG_VERSION"),
        esc(&r.session.path.display().to_string())
    );
    out
}

/// The comparison page of several sessions.
pub fn compare_page(reports: &[SessionReport], names: &[String]) -> Result<String, ReportError> {
    compare_page_with(reports, names, "")
}

/// [`compare_page`] with `intro` (HTML, e.g. a batch's status table) below the title.
pub fn compare_page_with(
    reports: &[SessionReport],
    names: &[String],
    intro: &str,
) -> Result<String, ReportError> {
    let mut out = head("Manipulability comparison");
    out.push_str("<h1>Manipulability comparison</h1>");
    out.push_str(intro);
    for (r, n) in reports.iter().zip(names) {
        out.push_str(&banners(r, &format!("{}: ", esc(n))));
    }
    out.push_str(&how_to_read());
    out.push_str("<h2>Sessions</h2>");
    out.push_str(&table(&tables::compare_sessions(reports, names), "q"));
    out.push_str(&table(&tables::compare_quality(reports, names), "q"));
    for side in tables::all_sides(reports) {
        let _ = write!(out, "<h2>{} arm</h2><div class=\"wide\">", esc(&side));
        out.push_str(&table(
            &tables::compare_directions(reports, names, &side),
            "d",
        ));
        out.push_str("</div><div class=\"row\">");
        // One radial scale for all sessions, so the clocks compare at a glance.
        let extent = reports
            .iter()
            .flat_map(|r| r.arms.iter().filter(|a| a.side == side))
            .map(|a| plots::clock_extent(&a.directions))
            .fold(0.0f64, f64::max);
        for (r, n) in reports.iter().zip(names) {
            if let Some(a) = r.arms.iter().find(|a| a.side == side) {
                let _ = write!(
                    out,
                    "<div><p><b>{}</b></p>{}</div>",
                    esc(n),
                    plots::clock_scaled(&format!("{n}: {side}"), &a.directions, Some(extent))?
                );
            }
        }
        out.push_str("</div>");
    }
    let _ = writeln!(
        out,
        "<p class=\"note\">Generated by manipulens report {}.</p></body></html>",
        env!("CARGO_PKG_VERSION")
    );
    Ok(out)
}
