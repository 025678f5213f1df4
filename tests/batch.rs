//! `assess` over many captures (`src/batch/`): a mixed batch with damaged captures, side by
//! side; killed with SIGKILL and restarted; `--force`; `--shard K/N` (a property test of the
//! partition, and the merged index against the unsharded one); the Slurm script run with the
//! array index set by hand and the Kubernetes manifest's command run with
//! `JOB_COMPLETION_INDEX` set by hand. Expectations are independent of the implementation:
//! input digests from `sha256sum`, logs read with the `mcap` crate, shares from the documented
//! rule (sorted keys, position i → share i mod N + 1).

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use manipulens::batch::Shard;
use proptest::prelude::*;
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_manipulens");
/// Options of every batch here: short, no images, two cores.
const OPTS: &[&str] = &["--frames", "0:6", "--images", "none", "--threads", "2"];

fn fixture(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(p)
}

fn root() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("manipulens-batch-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    })
}

fn run(cmd: &mut Command) -> Output {
    let o = cmd.output().unwrap();
    eprintln!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn synth(out: &Path, extra: &[&str]) {
    let o = run(Command::new(BIN)
        .args(["synth", "-o", out.to_str().unwrap()])
        .args(["--frames", "8", "--width", "320", "--height", "240"])
        .args(extra));
    assert!(o.status.success());
}

/// The batch: two synthetic bags, a synthetic image folder, an SDK `.db3`, a RealSense bag
/// in a subfolder, a truncated bag and a bag whose bytes are garbled. Keys in sorted order.
fn captures() -> &'static Path {
    static CAPS: OnceLock<PathBuf> = OnceLock::new();
    CAPS.get_or_init(|| {
        let caps = root().join("caps");
        std::fs::create_dir_all(caps.join("sub")).unwrap();
        let gt = root().join("gt");
        std::fs::create_dir_all(&gt).unwrap();
        synth(&gt.join("a.bag"), &["--config", "1", "--seed", "1"]);
        synth(&gt.join("b.bag"), &["--config", "2", "--seed", "2"]);
        synth(&gt.join("f1"), &["--format", "folder", "--seed", "3"]);
        for (from, to) in [("a.bag", "a.bag"), ("b.bag", "b.bag")] {
            std::fs::copy(gt.join(from), caps.join(to)).unwrap();
        }
        std::fs::rename(gt.join("f1"), caps.join("f1")).unwrap();
        std::fs::copy(
            fixture("realsense/dev_D1_c2_h369_first15.db3"),
            caps.join("rs.db3"),
        )
        .unwrap();
        std::fs::copy(
            fixture("realsense/d435i_imu_424x240_5f_lz4.bag"),
            caps.join("sub/imu.bag"),
        )
        .unwrap();
        let bytes = std::fs::read(caps.join("a.bag")).unwrap();
        std::fs::write(caps.join("broken.bag"), &bytes[..bytes.len() * 6 / 10]).unwrap();
        let garbled: Vec<u8> = bytes
            .iter()
            .enumerate()
            .map(|(i, b)| b ^ (i as u8).wrapping_mul(151).wrapping_add(7))
            .collect();
        std::fs::write(caps.join("garbled.bag"), garbled).unwrap();
        caps
    })
}

const KEYS: [&str; 7] = [
    "a.bag",
    "b.bag",
    "broken.bag",
    "f1",
    "garbled.bag",
    "rs.db3",
    "sub/imu.bag",
];

fn assess_cmd(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.arg("assess")
        .arg(captures())
        .args(["--recursive", "-o", out.to_str().unwrap()])
        .args(OPTS)
        .args(extra);
    c
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// An index without its `run` part (what must not depend on how the batch ran).
fn canonical(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("run");
    v
}

/// The uninterrupted batch with `--jobs 2`, run once: (output folder, exit code).
fn baseline() -> &'static (PathBuf, Option<i32>) {
    static BASE: OnceLock<(PathBuf, Option<i32>)> = OnceLock::new();
    BASE.get_or_init(|| {
        let out = root().join("out-base");
        let t = Instant::now();
        let o = run(&mut assess_cmd(&out, &["--jobs", "2"]));
        eprintln!("baseline batch: {:.1} s", t.elapsed().as_secs_f64());
        (out, o.status.code())
    })
}

fn sha256sum(args: &str) -> String {
    let o = Command::new("sh")
        .args(["-c", args])
        .env("LC_ALL", "C")
        .output()
        .unwrap();
    assert!(o.status.success());
    String::from_utf8(o.stdout).unwrap()[..64].to_string()
}

/// Whether an MCAP log is complete: every message readable and a summary section.
fn log_complete(p: &Path) -> bool {
    let bytes = std::fs::read(p).unwrap();
    mcap::MessageStream::new(&bytes)
        .map(|s| s.into_iter().all(|m| m.is_ok()))
        .unwrap_or(false)
        && mcap::Summary::read(&bytes).ok().flatten().is_some()
}

fn entry<'a>(index: &'a Value, key: &str) -> &'a Value {
    index["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["capture"] == key)
        .unwrap_or_else(|| panic!("{key} not in the index"))
}

fn hidden_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(hidden_files(&p));
        } else if e.file_name().to_string_lossy().starts_with('.') {
            out.push(p);
        }
    }
    out
}

#[test]
fn a_mixed_batch_with_damaged_captures_logs_every_good_one() {
    let (out, code) = baseline();
    assert_eq!(*code, Some(3), "exit code 3: some capture failed");
    let index = read_json(&out.join("index.json"));
    let keys: Vec<&str> = index["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["capture"].as_str().unwrap())
        .collect();
    assert_eq!(keys, KEYS, "every capture, sorted by key");
    assert_eq!(index["captures_total"], 7);
    assert_eq!(index["shard"], Value::Null);
    let keys_sha = sha256sum(&format!("printf '{}\\n' | sha256sum", KEYS.join("\\n")));
    assert_eq!(index["captures_sha256"], keys_sha.as_str());
    let caps = captures();
    for (key, log, kind) in [
        ("a.bag", "a.mcap", "bag"),
        ("b.bag", "b.mcap", "bag"),
        ("f1", "f1.mcap", "folder"),
        ("rs.db3", "rs.mcap", "sqlite"),
        ("sub/imu.bag", "sub/imu.mcap", "bag"),
    ] {
        let e = entry(&index, key);
        assert_eq!(e["status"], "ok", "{key}: {e}");
        assert_eq!(e["kind"], kind);
        assert_eq!(e["log"], log);
        assert!(log_complete(&out.join(log)), "{log} is complete");
        let expected_sha = if key == "f1" {
            sha256sum(&format!(
                "cd '{}' && sha256sum * | sort -k2 | sha256sum",
                caps.join("f1").display()
            ))
        } else {
            sha256sum(&format!("sha256sum '{}'", caps.join(key).display()))
        };
        assert_eq!(e["input_sha256"], expected_sha.as_str(), "{key}");
        let counts: u64 = e["frame_status"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(Some(counts), e["frames_in"].as_u64(), "{key}: every frame");
        assert_eq!(e["arms"][0]["side"], "right");
        assert_eq!(e["arms"][0]["directions"].as_array().unwrap().len(), 7);
    }
    // The synthetic person is assessed: key numbers are there.
    let a = entry(&index, "a.bag");
    assert!(a["arms"][0]["assessed"].as_u64().unwrap() >= 4, "{a}");
    assert!(a["arms"][0]["directions"][0]["l_median"].as_f64().unwrap() > 0.0);
    // The truncated bag: logged up to the damage, reported.
    let broken = entry(&index, "broken.bag");
    assert_eq!(broken["status"], "input_error", "{broken}");
    assert_eq!(broken["log"], "broken.mcap");
    assert!(log_complete(&out.join("broken.mcap")));
    let msg = broken["error"].as_str().unwrap();
    assert!(
        msg.contains("broken.bag") && !msg.contains(root().to_str().unwrap()),
        "named by key: {msg}"
    );
    // The garbled one: no log, the reason.
    let garbled = entry(&index, "garbled.bag");
    assert_eq!(garbled["status"], "failed");
    assert_eq!(garbled["log"], Value::Null);
    assert!(garbled["error"]
        .as_str()
        .unwrap()
        .contains("unknown capture format"));
    assert!(!out.join("garbled.mcap").exists());
    assert_eq!(
        index["counts"],
        serde_json::json!({"ok": 5, "input_error": 1, "failed": 1})
    );
    assert_eq!(
        hidden_files(out),
        Vec::<PathBuf>::new(),
        "no temporary file left"
    );
    // The page lists every capture with its status.
    let page = std::fs::read_to_string(out.join("compare.html")).unwrap();
    for key in KEYS {
        assert!(page.contains(key), "{key} in compare.html");
    }
    assert!(page.contains("input_error") && page.contains("failed"));
    // Timings are kept apart; with --jobs 2 both jobs ran.
    let run = &index["run"][0];
    assert_eq!(run["jobs"], 2);
    assert_eq!(run["captures"].as_array().unwrap().len(), 7);
}

fn log_ids(out: &Path) -> BTreeMap<String, (u64, i64, i64)> {
    let mut m = BTreeMap::new();
    for (key, log) in [
        ("a.bag", "a.mcap"),
        ("b.bag", "b.mcap"),
        ("broken.bag", "broken.mcap"),
        ("f1", "f1.mcap"),
        ("rs.db3", "rs.mcap"),
        ("sub/imu.bag", "sub/imu.mcap"),
    ] {
        if let Ok(md) = std::fs::metadata(out.join(log)) {
            m.insert(key.to_string(), (md.ino(), md.mtime(), md.mtime_nsec()));
        }
    }
    m
}

fn actions(index: &Value) -> BTreeMap<String, String> {
    index["run"][0]["captures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["capture"].as_str().unwrap().to_string(),
                c["action"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn sigkill_mid_batch_then_restart_loses_and_redoes_nothing() {
    let out = root().join("out-killed");
    let mut child = assess_cmd(&out, &["--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill as soon as the first log is finished.
    let t0 = Instant::now();
    while log_ids(&out).is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no log appeared");
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = Command::new("kill")
        .args(["-KILL", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    assert!(!child.wait().unwrap().success());
    let before = log_ids(&out);
    assert!(
        !before.is_empty() && before.len() < 6,
        "killed mid-batch: {before:?}"
    );
    for key in before.keys() {
        let log = out.join(format!(
            "{}.mcap",
            key.trim_end_matches(".bag").trim_end_matches(".db3")
        ));
        assert!(
            log_complete(&log),
            "{key}: a log under its final name is finished"
        );
    }

    let o = run(&mut assess_cmd(&out, &["--jobs", "1"]));
    assert_eq!(o.status.code(), Some(3));
    let after = log_ids(&out);
    for (key, id) in &before {
        assert_eq!(
            after.get(key),
            Some(id),
            "{key}: finished log kept as it was"
        );
    }
    assert_eq!(after.len(), 6, "every log is there");
    let index = read_json(&out.join("index.json"));
    let acts = actions(&index);
    for key in KEYS {
        let expected = if before.contains_key(key) {
            "reused"
        } else if key == "garbled.bag" {
            "failed"
        } else {
            "assessed"
        };
        assert_eq!(acts[key], expected, "{key}");
    }
    assert_eq!(
        hidden_files(&out),
        Vec::<PathBuf>::new(),
        "no temporary file left"
    );
    let base = read_json(&baseline().0.join("index.json"));
    assert_eq!(
        canonical(index),
        canonical(base.clone()),
        "same index as the uninterrupted run"
    );

    // Run again: nothing to do but the failed capture. With --force: everything redone.
    let o = run(&mut assess_cmd(&out, &["--jobs", "2"]));
    assert_eq!(o.status.code(), Some(3));
    let index = read_json(&out.join("index.json"));
    assert!(actions(&index).iter().all(|(k, a)| a
        == if k == "garbled.bag" {
            "failed"
        } else {
            "reused"
        }));
    assert_eq!(log_ids(&out), after, "no log rewritten");
    let o = run(&mut assess_cmd(&out, &["--jobs", "2", "--force"]));
    assert_eq!(o.status.code(), Some(3));
    let index = read_json(&out.join("index.json"));
    assert!(actions(&index).iter().all(|(k, a)| a
        == if k == "garbled.bag" {
            "failed"
        } else {
            "assessed"
        }));
    let forced = log_ids(&out);
    for (key, id) in &after {
        assert_ne!(forced.get(key), Some(id), "{key}: --force rewrote it");
    }
    assert_eq!(canonical(index), canonical(base));

    // Other options: every log is redone.
    let o = run(&mut assess_cmd(
        &out,
        &["--jobs", "2", "--displacement", "0.05"],
    ));
    assert_eq!(o.status.code(), Some(3));
    let index = read_json(&out.join("index.json"));
    assert!(actions(&index).iter().all(|(k, a)| a
        == if k == "garbled.bag" {
            "failed"
        } else {
            "assessed"
        }));
}

/// The documented rule, independently: sorted position i → share i mod N + 1.
fn expected_share(k: usize, n: usize) -> Vec<&'static str> {
    KEYS.iter()
        .enumerate()
        .filter(|(i, _)| i % n + 1 == k)
        .map(|(_, key)| *key)
        .collect()
}

fn index_keys(index: &Value) -> Vec<String> {
    index["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["capture"].as_str().unwrap().to_string())
        .collect()
}

fn merge(out: &Path, indexes: &[PathBuf]) -> Output {
    run(Command::new(BIN)
        .args(["report", "--compare"])
        .args(indexes)
        .args(["-o", out.to_str().unwrap()]))
}

#[test]
fn shards_partition_the_batch_and_merge_into_the_unsharded_index() {
    let out = root().join("out-shards");
    let n = 3;
    let mut files = Vec::new();
    for k in 1..=n {
        let shard = format!("{k}/{n}");
        let o = run(&mut assess_cmd(&out, &["--shard", &shard]));
        let share = expected_share(k, n);
        let failing = share.contains(&"broken.bag") || share.contains(&"garbled.bag");
        assert_eq!(
            o.status.code(),
            Some(if failing { 3 } else { 0 }),
            "{shard}"
        );
        let file = out.join(format!("index-{k}-of-{n}.json"));
        let index = read_json(&file);
        assert_eq!(index_keys(&index), share, "{shard}");
        assert_eq!(index["shard"], shard.as_str());
        assert_eq!(index["captures_total"], 7);
        files.push(file);
    }
    assert!(
        !out.join("index.json").exists(),
        "a shard writes only its own index"
    );
    // A missing shard is refused.
    let o = merge(&out, &files[..2]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("3/3 missing"));
    // A shard of another batch is refused.
    let mut foreign = read_json(&files[0]);
    foreign["captures_sha256"] = Value::String("0".repeat(64));
    let foreign_file = root().join("foreign-index-1-of-3.json");
    std::fs::write(&foreign_file, foreign.to_string()).unwrap();
    let o = merge(
        &root().join("merged-foreign"),
        &[foreign_file, files[1].clone(), files[2].clone()],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("another batch"));
    // All of them merge into the unsharded index, in any order.
    let mut reversed = files.clone();
    reversed.reverse();
    let o = merge(&out, &reversed);
    assert!(o.status.success());
    let merged = read_json(&out.join("index.json"));
    assert_eq!(
        merged["run"].as_array().unwrap().len(),
        3,
        "one run per shard"
    );
    let base = read_json(&baseline().0.join("index.json"));
    assert_eq!(canonical(merged), canonical(base));
    let page = std::fs::read_to_string(out.join("compare.html")).unwrap();
    assert!(KEYS.iter().all(|k| page.contains(k)));
    // Merged elsewhere, the log paths follow.
    let elsewhere = root().join("merged-elsewhere");
    assert!(merge(&elsewhere, &files).status.success());
    let moved = read_json(&elsewhere.join("index.json"));
    assert_eq!(entry(&moved, "a.bag")["log"], "../out-shards/a.mcap");
}

#[test]
fn the_slurm_script_runs_its_share_with_the_array_index_set_by_hand() {
    let out = root().join("out-slurm");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm-batch.sh");
    let n = 2;
    let mut files = Vec::new();
    for task in 1..=n {
        let o = run(Command::new("bash")
            .arg(&script)
            .arg(captures())
            .args(["--recursive", "-o", out.to_str().unwrap()])
            .args(OPTS)
            .env("MANIPULENS", BIN)
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", n.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "1"));
        assert!(matches!(o.status.code(), Some(0 | 3)), "task {task}");
        let file = out.join(format!("index-{task}-of-{n}.json"));
        assert_eq!(index_keys(&read_json(&file)), expected_share(task, n));
        files.push(file);
    }
    // Outside an array the script says so.
    let o = run(Command::new("bash")
        .arg(&script)
        .env("MANIPULENS", BIN)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_COUNT"));
    assert!(!o.status.success());
    assert!(merge(&out, &files).status.success());
    let base = read_json(&baseline().0.join("index.json"));
    assert_eq!(
        canonical(read_json(&out.join("index.json"))),
        canonical(base)
    );
}

/// The manifest parsed as YAML (with Python's PyYAML; `None` where it is not installed).
fn manifest() -> Option<Value> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/k8s-indexed-job.yaml");
    let o = Command::new("python3")
        .args([
            "-c",
            "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))",
        ])
        .arg(&path)
        .output()
        .ok()?;
    if !o.status.success() {
        eprintln!(
            "PyYAML not available, the manifest is not parsed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        return None;
    }
    Some(serde_json::from_slice(&o.stdout).unwrap())
}

#[test]
fn the_kubernetes_manifest_runs_each_index_as_a_shard() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/k8s-indexed-job.yaml"),
    )
    .unwrap();
    assert!(text.contains("JOB_COMPLETION_INDEX") && text.contains("--shard"));
    let Some(m) = manifest() else {
        return;
    };
    assert_eq!(m["kind"], "Job");
    assert_eq!(m["spec"]["completionMode"], "Indexed");
    let container = &m["spec"]["template"]["spec"]["containers"][0];
    let env: BTreeMap<String, String> = container["env"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["name"].as_str().unwrap().to_string(),
                e["value"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(
        m["spec"]["completions"].as_u64().unwrap().to_string(),
        env["SHARDS"],
        "one pod per shard"
    );
    assert_eq!(container["command"], serde_json::json!(["/bin/sh", "-c"]));
    let script = container["args"][0].as_str().unwrap();
    assert!(script.contains("JOB_COMPLETION_INDEX") && script.contains("--shard"));
    // Each completion index by hand, with the test's paths and options.
    let out = root().join("out-k8s");
    let n = 3;
    let mut files = Vec::new();
    for index in 0..n {
        let o = run(Command::new("sh")
            .args(["-c", script])
            .envs(&env)
            .env("MANIPULENS", BIN)
            .env("SHARDS", n.to_string())
            .env("CAPTURES", captures())
            .env("OUT", &out)
            .env("ASSESS_OPTIONS", "--frames 0:6 --images none")
            .env("THREADS", "2")
            .env("JOB_COMPLETION_INDEX", index.to_string()));
        assert!(matches!(o.status.code(), Some(0 | 3)), "index {index}");
        let file = out.join(format!("index-{}-of-{n}.json", index + 1));
        assert_eq!(index_keys(&read_json(&file)), expected_share(index + 1, n));
        files.push(file);
    }
    assert!(merge(&out, &files).status.success());
    let base = read_json(&baseline().0.join("index.json"));
    assert_eq!(
        canonical(read_json(&out.join("index.json"))),
        canonical(base)
    );
}

#[test]
fn single_capture_runs_are_unchanged_and_batches_need_a_folder() {
    let out = root().join("single.mcap");
    let o = run(Command::new(BIN)
        .arg("assess")
        .arg(captures().join("a.bag"))
        .args(["-o", out.to_str().unwrap()])
        .args(OPTS));
    assert!(o.status.success());
    assert!(log_complete(&out));
    let o = run(Command::new(BIN)
        .arg("assess")
        .arg(captures().join("a.bag"))
        .arg(captures().join("b.bag"))
        .args(["-o", root().join("x.mcap").to_str().unwrap()]));
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("-o DIR"));
}

proptest! {
    /// For N = 1…5 the shares are disjoint, cover the list, keep its order, and are the
    /// documented round robin.
    #[test]
    fn shards_partition_the_inputs_exactly(
        items in proptest::collection::btree_set("[a-z]{1,6}(/[a-z]{1,6})?", 0..40),
    ) {
        let items: Vec<String> = items.into_iter().collect();
        for n in 1..=5usize {
            let mut seen: BTreeMap<String, usize> = BTreeMap::new();
            let mut total = 0;
            for k in 1..=n {
                let shard: Shard = format!("{k}/{n}").parse().unwrap();
                let share = shard.select(&items);
                prop_assert_eq!(share.len(), shard.len_of(items.len()));
                // Order kept: a subsequence of the sorted list.
                prop_assert!(share.windows(2).all(|w| w[0] < w[1]));
                for it in &share {
                    let pos = items.iter().position(|x| x == it).unwrap();
                    prop_assert_eq!(pos % n + 1, k);
                    prop_assert!(seen.insert(it.clone(), k).is_none(), "{} twice", it);
                }
                total += share.len();
                // Shares differ in size by at most one.
                prop_assert!(share.len() + 1 >= items.len() / n && share.len() <= items.len() / n + 1);
            }
            prop_assert_eq!(total, items.len());
            let all: BTreeSet<&String> = seen.keys().collect();
            prop_assert_eq!(all, items.iter().collect::<BTreeSet<_>>());
        }
    }
}

#[test]
fn ctrl_c_stops_the_batch_keeps_finished_logs_and_exits_130() {
    let out = root().join("out-int");
    let mut child = assess_cmd(&out, &["--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while log_ids(&out).is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no log appeared");
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let index = read_json(&out.join("index.json"));
    assert!(
        index["counts"]["pending"].as_u64().unwrap() >= 1,
        "{}",
        index["counts"]
    );
    for e in index["sessions"].as_array().unwrap() {
        if e["status"] == "pending" {
            assert_eq!(e["log"], Value::Null);
        } else if let Some(log) = e["log"].as_str() {
            assert!(log_complete(&out.join(log)), "{log}");
        }
    }
    assert_eq!(
        hidden_files(&out),
        Vec::<PathBuf>::new(),
        "an interrupted log is not kept"
    );
    let o = run(&mut assess_cmd(&out, &["--jobs", "2"]));
    assert_eq!(o.status.code(), Some(3));
    let base = read_json(&baseline().0.join("index.json"));
    assert_eq!(
        canonical(read_json(&out.join("index.json"))),
        canonical(base)
    );
}

#[test]
fn folders_hold_captures_but_not_logs_hidden_files_or_other_files() {
    let dir = root().join("scan");
    std::fs::create_dir_all(dir.join("deeper")).unwrap();
    std::fs::copy(captures().join("a.bag"), dir.join("a.bag")).unwrap();
    std::fs::copy(captures().join("a.bag"), dir.join("deeper/b.bag")).unwrap();
    std::fs::copy(captures().join("a.bag"), dir.join(".hidden.bag")).unwrap();
    std::fs::copy(captures().join("a.bag"), dir.join("no_extension")).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a capture").unwrap();
    // A session log manipulens wrote is MCAP too, but not a capture.
    let log = root().join("scan-log.mcap");
    let o = run(Command::new(BIN)
        .arg("assess")
        .arg(dir.join("a.bag"))
        .args(["-o", log.to_str().unwrap()])
        .args(OPTS));
    assert!(o.status.success());
    std::fs::copy(&log, dir.join("session.mcap")).unwrap();
    let out = root().join("scan-out");
    let keys = |recursive: bool| -> Vec<String> {
        manipulens::batch::Plan::new(std::slice::from_ref(&dir), recursive, &out, None)
            .unwrap()
            .captures
            .into_iter()
            .map(|c| c.key)
            .collect()
    };
    assert_eq!(keys(false), ["a.bag", "no_extension"]);
    assert_eq!(keys(true), ["a.bag", "deeper/b.bag", "no_extension"]);
    // Named on the command line, a file is a capture whatever it is.
    let plan = manipulens::batch::Plan::new(
        &[dir.join("notes.txt"), dir.join("a.bag")],
        false,
        &out,
        None,
    )
    .unwrap();
    let named: Vec<(String, String)> = plan.captures.into_iter().map(|c| (c.key, c.log)).collect();
    assert_eq!(
        named,
        [
            ("a.bag".to_string(), "a.mcap".to_string()),
            ("notes.txt".to_string(), "notes.mcap".to_string())
        ]
    );
}
