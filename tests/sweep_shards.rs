//! `wmra sweep --shard K/N` and `wmra sweep merge`: 1, 3 and 7 shards, each its own process,
//! merge into the unsharded sweep's results.csv and summary.png byte for byte (but for the
//! wall-clock cells), with a 5-DOF model in one run and a shard of no run; missing, doubled,
//! foreign, unfinished and tampered shards are refused naming the runs, shards and fields;
//! the Slurm script and the Kubernetes Jobs run their shards and merge as documented, and
//! the manifests validate against the Kubernetes schema (kubernetes-validate, offline).
//!
//! Every process is waited for at most [`WITHIN`], then killed and the test fails.

mod common;

#[path = "../crates/model/tests/common/python.rs"]
mod python;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{scratch, Proc};

/// The bound on every process of these tests.
const WITHIN: Duration = Duration::from_secs(300);

/// 2 goals (one out of reach) × 3 `[[run]]` entries (no payload, a payload, a model with a
/// rail: the sweep's rows have the rail's column): 6 runs.
const SWEEP: &str = "[base]\nduration = 0.3\nnatural_frequency = 30.0\n\n\
[grid]\ngoal = [[0.20, 0.30, 0.25], [1.0, 0.2, 0.2]]\n\n\
[[run]]\npayload = 0.0\n[[run]]\npayload = 0.2\n[[run]]\nmodel = \"rail.toml\"\n";

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_wmra")
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A started process whose stdout and stderr go to files in its folder.
struct Running {
    proc: Proc,
    out: PathBuf,
    err: PathBuf,
}

/// What a process left: its exit code, stdout, stderr.
struct Done {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Done {
    fn ok(&self, what: &str) {
        assert_eq!(
            self.code,
            Some(0),
            "{what}: exit {:?}\nstdout: {}\nstderr: {}",
            self.code,
            self.stdout,
            self.stderr
        );
    }
    /// Refused with exit 2; returns stderr.
    fn refused(&self, what: &str) -> &str {
        assert_eq!(
            self.code,
            Some(2),
            "{what}: expected a refusal (exit 2), got {:?}\nstdout: {}\nstderr: {}",
            self.code,
            self.stdout,
            self.stderr
        );
        &self.stderr
    }
}

fn spawn(mut cmd: Command, logs: &Path, name: &str) -> Running {
    std::fs::create_dir_all(logs).expect("log folder");
    let file = name.replace('/', "_");
    let out = logs.join(format!("{file}.stdout"));
    let err = logs.join(format!("{file}.stderr"));
    let child = cmd
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).expect("stdout file"))
        .stderr(std::fs::File::create(&err).expect("stderr file"))
        .spawn()
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    Running {
        proc: Proc {
            name: name.to_string(),
            child,
        },
        out,
        err,
    }
}

fn finish(mut r: Running) -> Done {
    let status = r.proc.wait_timeout(WITHIN);
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let status = status.unwrap_or_else(|| {
        panic!(
            "{} did not exit within {WITHIN:?} (killed); stderr: {}",
            r.proc.name,
            read(&r.err)
        )
    });
    Done {
        code: status.code(),
        stdout: read(&r.out),
        stderr: read(&r.err),
    }
}

/// `wmra ARGS` in `dir`, waited for.
fn wmra(dir: &Path, args: &[&str], name: &str) -> Done {
    let mut c = Command::new(bin());
    c.current_dir(dir).args(args);
    finish(spawn(c, &dir.join("logs"), name))
}

/// `wmra sweep FILE --shard k/n --jobs 1 --out PREFIX-k` for every k at once, each its own
/// process, waited for; the shard folders.
fn shards(dir: &Path, file: &str, n: usize, prefix: &str, extra: &[&str]) -> Vec<String> {
    let outs: Vec<String> = (0..n).map(|k| format!("{prefix}-{k}")).collect();
    let running: Vec<Running> = (0..n)
        .map(|k| {
            let mut c = Command::new(bin());
            let shard = format!("{k}/{n}");
            c.current_dir(dir)
                .args(["sweep", file, "--shard", &shard, "--jobs", "1", "--out"])
                .arg(&outs[k])
                .args(extra);
            spawn(c, &dir.join("logs"), &format!("{prefix}-{k}"))
        })
        .collect();
    for (k, r) in running.into_iter().enumerate() {
        finish(r).ok(&format!("shard {k}/{n}"));
    }
    outs
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn text(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&text(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// results.csv with each row's last cell (`wall_ms`, the run's wall time) replaced by `*`.
fn without_wall(csv: &str) -> String {
    let mut lines = csv.lines();
    let mut out = format!("{}\n", lines.next().expect("a header"));
    for l in lines {
        let (rest, wall) = l.rsplit_once(',').expect("cells");
        assert!(wall.parse::<f64>().is_ok(), "wall_ms {wall:?} in {l}");
        out.push_str(rest);
        out.push_str(",*\n");
    }
    out
}

/// The `index` (first cell) of a results.csv row.
fn index_of(line: &str) -> usize {
    line.split(',')
        .next()
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no index in {line}"))
}

/// A scratch folder with the sweep file `s.toml` and its rail model.
fn setup(name: &str) -> PathBuf {
    let dir = scratch(name);
    std::fs::write(dir.join("s.toml"), SWEEP).expect("write");
    std::fs::copy(
        repo().join("examples/models/around-chair-rail.toml"),
        dir.join("rail.toml"),
    )
    .expect("the rail model");
    dir
}

fn sha256sum(p: &Path) -> String {
    let o = Command::new("sha256sum")
        .arg(p)
        .output()
        .expect("sha256sum (coreutils) runs");
    assert!(o.status.success(), "{o:?}");
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .next()
        .expect("a digest")
        .to_string()
}

#[test]
fn one_three_and_seven_shards_merge_into_the_unsharded_sweep() {
    let dir = setup("shards-merge");
    let full = wmra(
        &dir,
        &[
            "sweep",
            "s.toml",
            "--out",
            "full",
            "--jobs",
            "2",
            "--records",
        ],
        "full",
    );
    full.ok("the unsharded sweep");
    assert!(
        full.stdout.contains("6 runs: 3 succeeded, 3 failed"),
        "{}",
        full.stdout
    );
    let full_csv = text(&dir.join("full/results.csv"));
    let header = full_csv.lines().next().expect("header").to_string();
    assert!(header.contains("peak_f_z_b_n"), "{header}");
    let full_png = bytes(&dir.join("full/summary.png"));
    let full_json = json(&dir.join("full/summary.json"));
    let digest = sha256sum(&dir.join("s.toml"));

    for n in [1usize, 3, 7] {
        let records: &[&str] = if n == 3 { &["--records"] } else { &[] };
        let outs = shards(&dir, "s.toml", n, &format!("n{n}/shard"), records);

        // Each shard: its manifest, its rows (global indices, the sweep's header).
        let mut shard_rows: BTreeMap<usize, String> = BTreeMap::new();
        let mut longest: f64 = 0.0;
        for (k, out) in outs.iter().enumerate() {
            let d = dir.join(out);
            let m = json(&d.join("shard.json"));
            let held: Vec<usize> = (0..6).filter(|i| i % n == k).collect();
            assert_eq!(m["format"], "wmra-sweep-shard/1");
            assert_eq!(m["shard"], k);
            assert_eq!(m["shards"], n);
            assert_eq!(m["rule"], "index % shards == shard");
            assert_eq!(m["indices"]["from"], k);
            assert_eq!(m["indices"]["step"], n);
            assert_eq!(m["indices"]["count"], held.len(), "shard {k}/{n}");
            assert_eq!(m["sweep"]["sha256"], digest.as_str());
            assert_eq!(m["sweep"]["runs"], 6);
            assert_eq!(m["sweep"]["header"], header.as_str());
            assert_eq!(m["sweep"]["dof"], 5);
            assert_eq!(m["sweep"]["file"], "s.toml");
            let rail = sha256sum(&dir.join("rail.toml"));
            assert_eq!(m["sweep"]["models"]["rail.toml"], rail.as_str());
            assert_eq!(m["records"], n == 3);
            longest = longest.max(m["summary"]["seconds"].as_f64().expect("seconds"));
            let csv = text(&d.join("results.csv"));
            let mut lines = csv.lines();
            assert_eq!(lines.next(), Some(header.as_str()), "shard {k}/{n}");
            let idx: Vec<usize> = lines
                .map(|l| {
                    let i = index_of(l);
                    shard_rows.insert(i, l.to_string());
                    i
                })
                .collect();
            assert_eq!(idx, held, "shard {k}/{n}: its runs");
            let rows = text(&d.join("rows.jsonl"));
            assert_eq!(rows.lines().count(), held.len(), "shard {k}/{n}");
            if held.is_empty() {
                // Shard 6 of 7 over 6 runs holds none and is still a shard.
                assert_eq!(csv, format!("{header}\n"));
                assert!(rows.is_empty());
            }
        }
        if n == 7 {
            assert!(shard_rows.len() == 6 && outs.len() == 7);
        }

        // Merge, the folders in reverse order.
        let mut args = vec!["sweep", "merge"];
        args.extend(outs.iter().rev().map(String::as_str));
        let merged_dir = format!("n{n}/merged");
        args.extend(["--out", &merged_dir]);
        wmra(&dir, &args, &format!("merge-{n}")).ok(&format!("merge of {n} shards"));
        let m = dir.join(&merged_dir);
        let csv = text(&m.join("results.csv"));
        assert_eq!(
            without_wall(&csv),
            without_wall(&full_csv),
            "{n} shards: results.csv differs from the unsharded sweep's beyond wall_ms"
        );
        // The merged rows are the shards' rows, wall times included, in run order.
        let body: Vec<&str> = csv.lines().skip(1).collect();
        let expect: Vec<&str> = shard_rows.values().map(String::as_str).collect();
        assert_eq!(body, expect, "{n} shards: rows differ from the shards' own");
        assert!(
            bytes(&m.join("summary.png")) == full_png,
            "{n} shards: summary.png differs from the unsharded sweep's"
        );
        let s = json(&m.join("summary.json"));
        for key in ["runs", "succeeded", "failed", "steps"] {
            assert_eq!(s[key], full_json[key], "{n} shards: summary.json {key}");
        }
        assert_eq!(s["jobs"], n, "{n} shards of 1 thread");
        assert_eq!(s["seconds"].as_f64(), Some(longest), "{n} shards");

        // Records: named by global index, the unsharded sweep's byte for byte.
        if n == 3 {
            let mut names = Vec::new();
            for out in &outs {
                for e in std::fs::read_dir(dir.join(out).join("runs")).expect("runs/") {
                    let p = e.expect("entry").path();
                    let name = p.file_name().expect("name").to_string_lossy().to_string();
                    assert!(
                        bytes(&p) == bytes(&dir.join("full/runs").join(&name)),
                        "record {name} of {out} differs from the unsharded sweep's"
                    );
                    names.push(name);
                }
            }
            names.sort();
            let mut all: Vec<String> = std::fs::read_dir(dir.join("full/runs"))
                .expect("runs/")
                .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
                .collect();
            all.sort();
            assert_eq!(names, all, "the shards' records are the sweep's");
            assert!(!all.is_empty());
        }
    }
}

#[test]
fn missing_doubled_foreign_and_broken_shards_are_refused() {
    let dir = scratch("shards-refused");
    // 7 runs (the last two out of reach).
    let sweep =
        "[base]\nduration = 0.2\n\n[grid]\ngoal = [[0.20, 0.30, 0.25], [0.15, 0.25, 0.20], \
                 [0.18, 0.20, 0.22], [0.12, 0.28, 0.24], [0.16, 0.22, 0.26], [1.0, 0.2, 0.2], \
                 [0.9, 0.1, 0.3]]\n";
    std::fs::write(dir.join("s.toml"), sweep).expect("write");
    std::fs::write(dir.join("other.toml"), format!("# another sweep\n{sweep}")).expect("write");
    let s = shards(&dir, "s.toml", 4, "s", &[]);
    let other = shards(&dir, "other.toml", 4, "other", &[]);
    let three = shards(&dir, "s.toml", 3, "three", &[]);
    let merge = |dirs: &[&str], name: &str| {
        let mut args = vec!["sweep", "merge"];
        args.extend(dirs);
        args.extend(["--out", "merged"]);
        let d = wmra(&dir, &args, name);
        if d.code != Some(0) {
            assert!(
                !dir.join("merged").exists(),
                "{name}: a refusal wrote --out"
            );
        }
        d
    };

    // A missing shard: its runs and the shard named.
    let e = merge(&[&s[0], &s[1], &s[3]], "missing")
        .refused("shard 2 missing")
        .to_string();
    assert!(
        e.contains("runs missing: 2, 6 (2 of 7)") && e.contains("shard 2/4 (2 runs) not given"),
        "{e}"
    );
    // A doubled shard: its runs, the shard and both folders.
    let copy = dir.join("s-1-copy");
    std::fs::create_dir_all(&copy).expect("mkdir");
    for f in ["shard.json", "rows.jsonl", "results.csv", "summary.json"] {
        std::fs::copy(dir.join(&s[1]).join(f), copy.join(f)).expect("copy");
    }
    let e = merge(&[&s[0], &s[1], "s-1-copy", &s[2], &s[3]], "doubled")
        .refused("shard 1 twice")
        .to_string();
    assert!(
        e.contains("runs doubled: 1, 5 (2 of 7)")
            && e.contains("shard 1/4 given 2 times (s-1, s-1-copy)"),
        "{e}"
    );
    // Both at once.
    let e = merge(&[&s[0], &s[1], "s-1-copy", &s[3]], "both")
        .refused("shard 2 missing, 1 twice")
        .to_string();
    assert!(
        e.contains("runs missing: 2, 6") && e.contains("runs doubled: 1, 5"),
        "{e}"
    );
    // Another sweep's shard: the field and both manifests.
    let e = merge(&[&s[0], &other[1], &s[2], &s[3]], "foreign")
        .refused("another sweep's shard")
        .to_string();
    assert!(
        e.contains("other-1/shard.json: sweep.sha256 = ")
            && e.contains("but s-0/shard.json has")
            && e.contains("not shards of one sweep"),
        "{e}"
    );
    // Another N.
    let e = merge(&[&s[0], &three[1], &s[2], &s[3]], "another-n")
        .refused("a shard of 3")
        .to_string();
    assert!(
        e.contains("three-1/shard.json: shards = 3, but s-0/shard.json has 4"),
        "{e}"
    );
    // An unfinished shard (no manifest).
    let unfinished = dir.join("unfinished");
    std::fs::create_dir_all(&unfinished).expect("mkdir");
    std::fs::copy(
        dir.join(&s[2]).join("rows.jsonl"),
        unfinished.join("rows.jsonl"),
    )
    .expect("copy");
    let e = merge(&[&s[0], &s[1], "unfinished", &s[3]], "unfinished")
        .refused("no manifest")
        .to_string();
    assert!(e.contains("unfinished: no shard.json"), "{e}");
    // Rows that do not match the manifest: one missing, one of another index.
    for (name, edit) in [("cut", "cut" as &str), ("wrong-index", "index")] {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).expect("mkdir");
        std::fs::copy(dir.join(&s[0]).join("shard.json"), d.join("shard.json")).expect("copy");
        let rows = text(&dir.join(&s[0]).join("rows.jsonl"));
        let rows = if edit == "cut" {
            format!("{}\n", rows.lines().next().expect("a row"))
        } else {
            assert!(rows.contains("{\"index\":4,"));
            rows.replace("{\"index\":4,", "{\"index\":8,")
        };
        std::fs::write(d.join("rows.jsonl"), rows).expect("write");
        let e = merge(&[name, &s[1], &s[2], &s[3]], name)
            .refused(name)
            .to_string();
        let want = if edit == "cut" {
            "1 rows, but shard.json says the shard holds 2"
        } else {
            "line 2: run index 8: line 2 of shard 0/4 must hold run 4"
        };
        assert!(
            e.contains(&format!("{name}/rows.jsonl")) && e.contains(want),
            "{e}"
        );
    }
    // --out a shard folder.
    let d = wmra(
        &dir,
        &["sweep", "merge", &s[0], &s[1], &s[2], &s[3], "--out", &s[1]],
        "out-is-shard",
    );
    assert!(
        d.refused("--out a shard")
            .contains("--out s-1 is the shard folder s-1"),
        "{}",
        d.stderr
    );

    // All four: merged, 7 rows in order.
    merge(&[&s[3], &s[2], &s[1], &s[0]], "all").ok("the four shards");
    let csv = text(&dir.join("merged/results.csv"));
    let idx: Vec<usize> = csv.lines().skip(1).map(index_of).collect();
    assert_eq!(idx, (0..7).collect::<Vec<_>>());
    std::fs::remove_dir_all(dir.join("merged")).expect("rm");

    // 8 shards of 7 runs: shard 7 holds none; without it the merge names it, with it the
    // merge is the sweep.
    let eight = shards(&dir, "s.toml", 8, "eight", &[]);
    let seven: Vec<&str> = eight[..7].iter().map(String::as_str).collect();
    let e = merge(&seven, "zero-row-missing")
        .refused("shard 7 of 8 missing")
        .to_string();
    assert!(
        e.contains("runs missing: none (0 of 7): shard 7/8 (0 runs) not given"),
        "{e}"
    );
    let all: Vec<&str> = eight.iter().map(String::as_str).collect();
    merge(&all, "eight").ok("8 shards of 7 runs");
    assert_eq!(
        without_wall(&text(&dir.join("merged/results.csv"))),
        without_wall(&csv),
        "8 shards against 4"
    );

    // --shard itself: K/N, whole numbers, N >= 1, K < N; nothing written.
    for (v, want) in [
        ("4/4", "K = 4 must be < N = 4"),
        ("x/2", "K = \"x\" is not a whole number"),
        ("1/y", "N = \"y\" is not a whole number"),
        ("0/0", "N = 0 must be in 1..=1000000"),
        ("2", "expected K/N"),
    ] {
        let d = wmra(
            &dir,
            &["sweep", "s.toml", "--shard", v, "--out", "bad-shard"],
            "bad-shard",
        );
        let e = d.refused(v);
        assert!(
            e.contains("--shard") && e.contains(want),
            "--shard {v}: {e}"
        );
        assert!(!dir.join("bad-shard").exists());
    }
}

#[test]
fn the_slurm_script_runs_its_array_task_and_the_merge() {
    let dir = setup("shards-slurm");
    let script = repo().join("deploy/slurm/sweep.sbatch");
    let sbatch = text(&script);
    assert!(sbatch.contains("#SBATCH --array=0-"), "the array directive");
    assert!(
        sbatch.contains("--dependency=afterok:"),
        "the merge's dependency"
    );

    // Three array tasks numbered 10..12 (SLURM_ARRAY_TASK_MIN = 10), all at once.
    let tasks: Vec<Running> = (0..3)
        .map(|k| {
            let mut c = Command::new("bash");
            c.current_dir(&dir)
                .arg(&script)
                .args(["s.toml", "out"])
                .env("WMRA", bin())
                .env("SLURM_ARRAY_TASK_ID", (10 + k).to_string())
                .env("SLURM_ARRAY_TASK_MIN", "10")
                .env("SLURM_ARRAY_TASK_MAX", "12")
                .env("SLURM_ARRAY_TASK_COUNT", "3")
                .env("SLURM_ARRAY_TASK_STEP", "1")
                .env("SLURM_CPUS_PER_TASK", "1");
            spawn(c, &dir.join("logs"), &format!("task-{k}"))
        })
        .collect();
    for (k, t) in tasks.into_iter().enumerate() {
        finish(t).ok(&format!("array task {k}"));
        let m = json(&dir.join(format!("out/shard-{k}/shard.json")));
        assert_eq!(
            (m["shard"].clone(), m["shards"].clone()),
            (k.into(), 3.into())
        );
        assert_eq!(m["summary"]["jobs"], 1, "SLURM_CPUS_PER_TASK threads");
    }
    // The merge job of the script's header (`sbatch --wrap` runs it with sh).
    let merge = format!("'{}' sweep merge out/shard-* --out out/merged", bin());
    let mut c = Command::new("sh");
    c.current_dir(&dir).args(["-c", &merge]);
    finish(spawn(c, &dir.join("logs"), "merge")).ok("the merge job");
    wmra(
        &dir,
        &["sweep", "s.toml", "--out", "full", "--jobs", "2"],
        "full",
    )
    .ok("unsharded");
    assert_eq!(
        without_wall(&text(&dir.join("out/merged/results.csv"))),
        without_wall(&text(&dir.join("full/results.csv")))
    );
    assert!(bytes(&dir.join("out/merged/summary.png")) == bytes(&dir.join("full/summary.png")));

    // Outside an array job, and on a strided array: refused, saying why.
    for (env, want) in [
        (vec![], "not a task of an array job"),
        (
            vec![
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "2"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
            ],
            "use a contiguous array",
        ),
    ] {
        let mut c = Command::new("bash");
        c.current_dir(&dir)
            .arg(&script)
            .args(["s.toml", "refused"])
            .env("WMRA", bin())
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("SLURM_ARRAY_TASK_COUNT")
            .envs(env);
        let d = finish(spawn(c, &dir.join("logs"), "refused"));
        assert_eq!(d.code, Some(2), "{}", d.stderr);
        assert!(d.stderr.contains(want), "{}", d.stderr);
        assert!(!dir.join("refused").exists());
    }
}

/// What the test reads of deploy/k8s/sweep-job.yaml (by PyYAML, which kubernetes-validate
/// brings).
const K8S_READ: &str = r#"
import json, sys, yaml
docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d]
by = {(d["kind"], d["metadata"]["name"]): d for d in docs}
cm = by[("ConfigMap", "wmra-sweep-file")]
pvc = by[("PersistentVolumeClaim", "wmra-sweep-data")]
job = by[("Job", "wmra-sweep")]
merge = by[("Job", "wmra-sweep-merge")]
def env(c):
    return {e["name"]: e.get("value") for e in c.get("env", [])}
def claims(j):
    return [v["persistentVolumeClaim"]["claimName"] for v in j["spec"]["template"]["spec"]["volumes"] if "persistentVolumeClaim" in v]
shard = job["spec"]["template"]["spec"]["containers"][0]
mc = merge["spec"]["template"]["spec"]["containers"][0]
print(json.dumps({
    "sweep": cm["data"]["sweep.toml"],
    "pvc": pvc["metadata"]["name"],
    "access": pvc["spec"]["accessModes"],
    "mode": job["spec"].get("completionMode"),
    "completions": job["spec"]["completions"],
    "parallelism": job["spec"]["parallelism"],
    "shard_env": env(shard),
    "shard_cmd": shard["command"],
    "shard_script": shard["args"][0],
    "shard_claims": claims(job),
    "merge_env": env(mc),
    "merge_cmd": mc["command"],
    "merge_script": mc["args"][0],
    "merge_claims": claims(merge),
}))
"#;

#[test]
fn the_kubernetes_jobs_validate_and_run_their_shards_and_merge() {
    if !python::require_imports(
        Command::new("python3"),
        "kubernetes_validate, yaml",
        "Kubernetes manifest validation",
        python::INSTALL_HINT,
    ) {
        return;
    }
    let manifest = repo().join("deploy/k8s/sweep-job.yaml");
    let o = Command::new("python3")
        .args(["-m", "kubernetes_validate", "--strict"])
        .arg(&manifest)
        .output()
        .expect("python3 -m kubernetes_validate");
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{said}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for r in [
        "configmap/wmra-sweep-file",
        "persistentvolumeclaim/wmra-sweep-data",
        "job/wmra-sweep ",
        "job/wmra-sweep-merge",
    ] {
        assert!(
            said.contains(&format!("passed for resource {r}")),
            "{r}: {said}"
        );
    }
    let o = Command::new("python3")
        .args(["-c", K8S_READ])
        .arg(&manifest)
        .output()
        .expect("python3 reads the manifest");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let k: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(k["mode"], "Indexed");
    let n = k["completions"].as_u64().expect("completions") as usize;
    assert!(k["parallelism"].as_u64().is_some_and(|p| p >= 1));
    for who in ["shard_env", "merge_env"] {
        assert_eq!(
            k[who]["SHARDS"],
            n.to_string(),
            "{who}: SHARDS must equal the Indexed Job's completions"
        );
        assert_eq!(k[who]["OUT"], k["shard_env"]["OUT"], "{who}: one OUT");
    }
    assert!(k["access"]
        .as_array()
        .is_some_and(|a| a.contains(&"ReadWriteMany".into())));
    assert_eq!(k["shard_claims"][0], k["pvc"]);
    assert_eq!(k["merge_claims"][0], k["pvc"]);
    assert!(k["shard_script"]
        .as_str()
        .is_some_and(|s| s.contains("JOB_COMPLETION_INDEX")));

    // The containers' scripts, run here with the paths of the volumes moved into a scratch
    // folder: the merge started first (it waits for the shards), then the N shards at once.
    let dir = scratch("shards-k8s");
    std::fs::create_dir_all(dir.join("config")).expect("mkdir");
    let sweep = dir.join("config/sweep.toml");
    std::fs::write(&sweep, k["sweep"].as_str().expect("the sweep file")).expect("write");
    let out = dir.join("data/sweep-1");
    let sh = |who: &str| {
        let cmd: Vec<String> =
            serde_json::from_value(k[format!("{who}_cmd")].clone()).expect("command");
        assert_eq!(cmd, ["/bin/sh", "-c"]);
        let mut c = Command::new("/bin/sh");
        c.current_dir(&dir)
            .arg("-c")
            .arg(k[format!("{who}_script")].as_str().expect("script"))
            .env("WMRA", bin())
            .env("SHARDS", n.to_string())
            .env("OUT", &out)
            .env("SWEEP_FILE", &sweep)
            .env("JOBS", "1")
            .env("POLL_SECONDS", "1");
        c
    };
    let merge = spawn(sh("merge"), &dir.join("logs"), "merge");
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        !out.join("merged").exists(),
        "the merge waits for the shards"
    );
    let pods: Vec<Running> = (0..n)
        .map(|i| {
            let mut c = sh("shard");
            c.env("JOB_COMPLETION_INDEX", i.to_string());
            spawn(c, &dir.join("logs"), &format!("pod-{i}"))
        })
        .collect();
    for (i, p) in pods.into_iter().enumerate() {
        finish(p).ok(&format!("pod {i}"));
    }
    let m = finish(merge);
    m.ok("the merge job");
    assert!(m.stdout.contains("waiting for shards"), "{}", m.stdout);
    let full = wmra(
        &dir,
        &[
            "sweep",
            sweep.to_str().expect("utf8"),
            "--out",
            "full",
            "--jobs",
            "2",
        ],
        "full",
    );
    full.ok("unsharded");
    assert_eq!(
        without_wall(&text(&out.join("merged/results.csv"))),
        without_wall(&text(&dir.join("full/results.csv")))
    );
    assert!(bytes(&out.join("merged/summary.png")) == bytes(&dir.join("full/summary.png")));
}
