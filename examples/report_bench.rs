//! Report-generation benchmark: synthesises a long session log by repeating a real one (e.g.
//! 270 frames of the sample, `assess --arm both --images none`) with frame indices and times
//! renumbered, so message sizes and content are realistic, then times `report --csv` on it.
//!
//! ```text
//! manipulens assess fixtures/sample/dev_D1_c2_h369.bag -o /tmp/s.mcap --arm both --images none
//! cargo run --release --example report_bench -- /tmp/s.mcap /tmp/long.mcap 18000
//! /usr/bin/time -v target/release/manipulens report /tmp/long.mcap -o /tmp/long-report --csv
//! ```

use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::time::Instant;

use mcap::records::MessageHeader;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        anyhow::bail!("usage: report_bench SOURCE.mcap OUT.mcap [FRAMES] [REPORT_DIR]");
    }
    let frames: u64 = args.get(3).map_or(Ok(18_000), |s| s.parse())?;
    let source = std::fs::read(&args[1])?;
    let summary = mcap::Summary::read(&source)?;
    let mut meta: Vec<(String, BTreeMap<String, String>)> = Vec::new();
    if let Some(s) = &summary {
        for idx in &s.metadata_indexes {
            let m = mcap::read::metadata(&source, idx)?;
            meta.push((m.name, m.metadata));
        }
    }
    // Messages grouped by source frame (log time).
    let mut by_time: BTreeMap<u64, Vec<mcap::Message<'_>>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&source)? {
        let m = m?;
        by_time.entry(m.log_time).or_default().push(m);
    }
    let src_frames: Vec<&Vec<mcap::Message<'_>>> = by_time.values().collect();
    anyhow::ensure!(!src_frames.is_empty(), "the source log has no messages");
    let t0 = *by_time.keys().next().unwrap_or(&0);
    let period_ns = 33_333_333u64;

    let started = Instant::now();
    let out = std::fs::File::create(&args[2])?;
    let mut w = mcap::WriteOptions::new()
        .profile("")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4 << 20))
        .disable_seeking(true)
        .create(BufWriter::new(out))?;
    for (name, m) in meta.iter().filter(|(n, _)| n == "manipulens") {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: m.clone(),
        })?;
    }
    let mut channels: HashMap<String, u16> = HashMap::new();
    let mut seq = 0u32;
    for k in 0..frames {
        let msgs = src_frames[(k % src_frames.len() as u64) as usize];
        let t = t0 + k * period_ns;
        for m in msgs {
            let topic = &m.channel.topic;
            let id = match channels.get(topic) {
                Some(&id) => id,
                None => {
                    let sid = match &m.channel.schema {
                        Some(s) => w.add_schema(&s.name, &s.encoding, &s.data)?,
                        None => 0,
                    };
                    let id = w.add_channel(
                        sid,
                        topic,
                        &m.channel.message_encoding,
                        &m.channel.metadata,
                    )?;
                    channels.insert(topic.clone(), id);
                    id
                }
            };
            let data = if m.channel.message_encoding == "json" {
                let mut v: serde_json::Value = serde_json::from_slice(&m.data)?;
                if v.get("frame").is_some() {
                    v["frame"] = k.into();
                }
                serde_json::to_vec(&v)?
            } else {
                m.data.to_vec()
            };
            seq = seq.wrapping_add(1);
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: id,
                    sequence: seq,
                    log_time: t,
                    publish_time: t,
                },
                &data,
            )?;
        }
        if k % 30 == 29 {
            w.flush()?;
        }
    }
    let mut end = meta
        .iter()
        .find(|(n, _)| n == "manipulens.end")
        .map(|(_, m)| m.clone())
        .unwrap_or_default();
    end.insert("frames_in".into(), frames.to_string());
    end.remove("status_counts");
    w.write_metadata(&mcap::records::Metadata {
        name: "manipulens.end".into(),
        metadata: end,
    })?;
    w.finish()?;
    drop(w);
    let size = std::fs::metadata(&args[2])?.len();
    println!(
        "synthesised {frames} frames ({:.0} MB) in {:.1} s",
        size as f64 / 1e6,
        started.elapsed().as_secs_f64()
    );
    if let Some(dir) = args.get(4) {
        let t = Instant::now();
        manipulens::report::write_report(
            std::path::Path::new(&args[2]),
            std::path::Path::new(dir),
            manipulens::report::ReportOptions { csv: true },
        )?;
        println!("report --csv: {:.2} s wall", t.elapsed().as_secs_f64());
    }
    Ok(())
}
