//! `manipulens report` on logs written by `assess` from the bundled sample: the CSV equals the
//! log value for value (read here independently with the `mcap` crate and serde_json), the
//! report's per-direction medians equal ones recomputed from the CSV, and truncated logs, logs
//! without an assessed frame and `--compare` produce reports rather than errors.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

const SAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/sample/dev_D1_c2_h369.bag"
);
const SAMPLE_FRAMES: usize = 270;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("manipulens-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(args)
        .output()
        .unwrap()
}

fn assess(out: &Path, frames: &str) {
    let o = run(&[
        "assess",
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--frames",
        frames,
        "--arm",
        "both",
        "--images",
        "none",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The shared log of frames 0..30, both arms (written once per test binary).
fn sample_log() -> &'static Path {
    static LOG: OnceLock<PathBuf> = OnceLock::new();
    LOG.get_or_init(|| {
        let p = tmp("sample.mcap");
        assess(&p, "0:30");
        p
    })
}

fn report(args: &[&str]) -> String {
    let o = run(&[&["report"], args].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Independent reading: (topic, JSON) of every JSON message, in file order.
fn json_messages(path: &Path) -> Vec<(String, serde_json::Map<String, Value>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.message_encoding == "json")
        .map(|m| {
            (
                m.channel.topic.clone(),
                serde_json::from_slice(&m.data).unwrap(),
            )
        })
        .collect()
}

/// A minimal RFC 4180 reader (quoted fields, doubled quotes).
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut row = Vec::new();
    let mut cell = String::new();
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cell.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => cell.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut cell)),
            (false, '\n') => {
                row.push(std::mem::take(&mut cell));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => cell.push(c),
        }
    }
    assert!(cell.is_empty() && row.is_empty(), "CSV ends with a newline");
    rows
}

struct Csv {
    header: Vec<String>,
    rows: Vec<HashMap<String, String>>,
}

fn read_csv(path: &Path) -> Csv {
    let mut rows = parse_csv(&std::fs::read_to_string(path).unwrap());
    let header = rows.remove(0);
    let rows = rows
        .into_iter()
        .map(|r| {
            assert_eq!(r.len(), header.len());
            header.iter().cloned().zip(r).collect()
        })
        .collect();
    Csv { header, rows }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn csv_equals_the_log_and_medians_equal_ones_from_the_csv() {
    let log = sample_log();
    let dir = tmp("full");
    let out = report(&[log.to_str().unwrap(), "-o", dir.to_str().unwrap(), "--csv"]);
    assert!(out.contains("frames assessed"), "{out}");

    // The log, read independently.
    let msgs = json_messages(log);
    let status: BTreeMap<u64, &serde_json::Map<String, Value>> = msgs
        .iter()
        .filter(|(t, _)| t == "/frame/status")
        .map(|(_, v)| (v["frame"].as_u64().unwrap(), v))
        .collect();
    assert_eq!(status.len(), SAMPLE_FRAMES);
    let mut arms: BTreeMap<(u64, String), &serde_json::Map<String, Value>> = BTreeMap::new();
    for (t, v) in &msgs {
        if let Some(side) = t
            .strip_prefix("/arm/")
            .and_then(|t| t.strip_suffix("/assessment"))
        {
            arms.insert((v["frame"].as_u64().unwrap(), side.to_string()), v);
        }
    }
    let assessed = arms.values().filter(|v| v["status"] == "assessed").count();
    assert!(
        assessed >= 40,
        "both arms assessed in most of 30 frames: {assessed}"
    );

    let csv = read_csv(&dir.join("frames.csv"));
    assert_eq!(
        csv.rows.len(),
        SAMPLE_FRAMES * 2,
        "one row per frame and arm"
    );
    // Every scalar of every arm record has a column.
    for v in arms.values() {
        for (k, x) in v.iter() {
            let scalar = x.is_number() || x.is_boolean() || x.is_string();
            if scalar && !["frame", "side", "status", "reason"].contains(&k.as_str()) {
                assert!(csv.header.contains(k), "no column for {k}");
            }
        }
    }
    let mut numbers = 0usize;
    for row in &csv.rows {
        let frame: u64 = row["frame"].parse().unwrap();
        let st = status[&frame];
        assert_eq!(row["frame_status"], st["status"].as_str().unwrap());
        assert_eq!(row["frame_reason"], st["reason"].as_str().unwrap());
        let rec = arms.get(&(frame, row["arm"].clone()));
        match rec {
            None => {
                assert_eq!(row["arm_status"], row["frame_status"]);
                for c in &csv.header[8..] {
                    assert_eq!(row[c], "", "frame {frame} {c}: no record, no value");
                }
            }
            Some(rec) => {
                assert_eq!(row["arm_status"], rec["status"].as_str().unwrap());
                assert_eq!(row["arm_reason"], rec["reason"].as_str().unwrap());
                for c in &csv.header[8..] {
                    let cell = &row[c];
                    // 3-D points are split into _x, _y, _z columns.
                    let axis = ["_x", "_y", "_z"].iter().position(|a| c.ends_with(a));
                    let value = match (rec.get(c), axis) {
                        (Some(v), _) => Some(v.clone()),
                        (None, Some(i)) => rec
                            .get(&c[..c.len() - 2])
                            .and_then(|a| a.as_array())
                            .map(|a| a[i].clone()),
                        (None, None) => None,
                    };
                    match value {
                        None => assert_eq!(cell, "", "frame {frame} {c}"),
                        Some(Value::Number(n)) => {
                            let x: f64 = cell.parse().unwrap();
                            assert_eq!(x, n.as_f64().unwrap(), "frame {frame} {c}");
                            numbers += 1;
                        }
                        Some(Value::Bool(b)) => assert_eq!(cell, &b.to_string()),
                        Some(Value::String(s)) => assert_eq!(cell, &s),
                        Some(v) => panic!("{c}: unexpected {v}"),
                    }
                }
            }
        }
    }
    assert!(numbers > assessed * 60, "{numbers} numbers compared");

    // Per-direction medians: summary.json and the Markdown against the CSV.
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let session = &summary["sessions"][0];
    assert_eq!(session["complete"], true);
    let labels: Vec<String> = csv
        .header
        .iter()
        .filter_map(|c| c.strip_prefix("r_").map(str::to_string))
        .collect();
    assert_eq!(labels, ["h3", "h4", "h5", "h6", "h7", "h8", "h9"]);
    let mut checked = 0;
    for arm in session["arms"].as_array().unwrap() {
        let side = arm["side"].as_str().unwrap();
        let rows: Vec<&HashMap<String, String>> = csv
            .rows
            .iter()
            .filter(|r| r["arm"] == side && r["arm_status"] == "assessed")
            .collect();
        assert_eq!(arm["assessed"].as_u64().unwrap() as usize, rows.len());
        let md_section = &md[md.find(&format!("## {side} arm")).unwrap()..];
        for (d, label) in arm["directions"].as_array().unwrap().iter().zip(&labels) {
            assert_eq!(d["label"], label.as_str());
            for (field, col) in [
                ("r", format!("r_{label}")),
                ("l", format!("l_{label}")),
                ("delta_r_deg", format!("delta_r_{label}_deg")),
                ("delta_l_deg", format!("delta_l_{label}_deg")),
            ] {
                let v: Vec<f64> = rows
                    .iter()
                    .filter(|r| !r[&col].is_empty())
                    .map(|r| r[&col].parse().unwrap())
                    .collect();
                let m = median(v);
                let reported = d[field]["median"].as_f64().unwrap();
                assert!(close(m, reported), "{side} {col}: {m} vs {reported}");
                checked += 1;
            }
            // The Markdown table row of this direction shows the same medians (rounded).
            let hour = label.trim_start_matches('h');
            let line = md_section
                .lines()
                .find(|l| l.starts_with(&format!("| {hour} o'clock")))
                .unwrap();
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let r_med = d["r"]["median"].as_f64().unwrap();
            let l_med = d["l"]["median"].as_f64().unwrap();
            assert_eq!(cells[3], format!("{r_med:.3}"), "{line}");
            assert_eq!(cells[6], format!("{l_med:.3}"), "{line}");
        }
    }
    assert_eq!(checked, 2 * 7 * 4);

    // A self-contained page: nothing to fetch.
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    for needle in ["<script", "src=", "href=", "@import", "url("] {
        assert!(!html.contains(needle), "HTML contains {needle}");
    }
    assert!(html.contains("<svg") && html.contains("How to read this report"));
    assert!(std::fs::read_to_string(dir.join("frames_columns.md"))
        .unwrap()
        .contains("| `delta_l_h6_deg` |"));
}

#[test]
fn a_truncated_log_gives_a_report_that_says_it_is_incomplete() {
    let log = sample_log();
    let bytes = std::fs::read(log).unwrap();
    let full_dir = tmp("trunc-full");
    report(&[
        log.to_str().unwrap(),
        "-o",
        full_dir.to_str().unwrap(),
        "--csv",
    ]);
    let full = std::fs::read_to_string(full_dir.join("frames.csv")).unwrap();
    let mut previous = 0;
    for cut in [
        40,
        bytes.len() / 4,
        bytes.len() / 2,
        bytes.len() * 9 / 10,
        bytes.len() - 9,
    ] {
        let cut_log = tmp(&format!("cut-{cut}.mcap"));
        std::fs::write(&cut_log, &bytes[..cut]).unwrap();
        let dir = tmp(&format!("cut-{cut}"));
        let out = report(&[
            cut_log.to_str().unwrap(),
            "-o",
            dir.to_str().unwrap(),
            "--csv",
        ]);
        assert!(out.contains("INCOMPLETE"), "{cut}: {out}");
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains("**Incomplete log.**"), "{cut}");
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let s = &summary["sessions"][0];
        assert_eq!(s["complete"], false);
        let frames = s["quality"]["frames_read"].as_u64().unwrap() as usize;
        assert!(
            frames >= previous && frames <= SAMPLE_FRAMES,
            "{cut}: {frames}"
        );
        previous = frames;
        // What was read equals the complete log's rows, as far as the log goes.
        let csv = std::fs::read_to_string(dir.join("frames.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        if frames > 0 {
            assert_eq!(lines.len(), 1 + 2 * frames, "{cut}");
            assert!(
                full.starts_with(&csv),
                "{cut}: a prefix of the complete CSV"
            );
        }
        assert!(std::fs::read_to_string(dir.join("report.html"))
            .unwrap()
            .contains("Incomplete log"));
    }
    assert!(
        previous > SAMPLE_FRAMES / 2,
        "the last cut keeps most frames: {previous}"
    );
}

#[test]
fn a_log_without_assessed_frames_gives_a_report_that_says_so() {
    let log = tmp("none.mcap");
    assess(&log, "1000:1001");
    let dir = tmp("none");
    report(&[log.to_str().unwrap(), "-o", dir.to_str().unwrap(), "--csv"]);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("**No frame was assessed**"), "{md}");
    assert!(!md.contains("Incomplete"), "a complete log");
    assert!(
        md.contains(&format!("| skipped | {SAMPLE_FRAMES} | 100.0 % |")),
        "{md}"
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("No frame was assessed"));
    let csv = read_csv(&dir.join("frames.csv"));
    assert_eq!(csv.rows.len(), 2 * SAMPLE_FRAMES);
    assert!(csv.rows.iter().all(|r| r["arm_status"] == "skipped"));
}

#[test]
fn compare_puts_sessions_side_by_side() {
    let a = sample_log();
    let b = tmp("later.mcap");
    assess(&b, "20:40");
    let dir = tmp("compare");
    report(&[
        "--compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--csv",
    ]);
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let sessions = summary["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 2);
    let md = std::fs::read_to_string(dir.join("compare.md")).unwrap();
    for side in ["right", "left"] {
        let section = &md[md.find(&format!("## {side} arm: medians")).unwrap()..];
        let row = section
            .lines()
            .find(|l| l.starts_with("| 6 o'clock"))
            .unwrap();
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        for (k, s) in sessions.iter().enumerate() {
            let arm = s["arms"]
                .as_array()
                .unwrap()
                .iter()
                .find(|a| a["side"] == side)
                .unwrap();
            let d = arm["directions"]
                .as_array()
                .unwrap()
                .iter()
                .find(|d| d["label"] == "h6")
                .unwrap();
            // Columns: direction, r per session, l per session, ...
            assert_eq!(
                cells[2 + k],
                format!("{:.3}", d["r"]["median"].as_f64().unwrap())
            );
            assert_eq!(
                cells[4 + k],
                format!("{:.3}", d["l"]["median"].as_f64().unwrap())
            );
        }
    }
    assert!(dir.join("sample.csv").exists() && dir.join("later.csv").exists());
    assert!(std::fs::read_to_string(dir.join("compare.html"))
        .unwrap()
        .contains("<svg"));
    let o = run(&[
        "report",
        "--compare",
        a.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "one log is no comparison");
}
