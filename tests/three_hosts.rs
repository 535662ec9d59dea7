//! Three hosts as network namespaces joined by veth pairs, as in the README's "Across machines":
//! host A runs `wmra router` and the plant (and sends the goal), host B the planner and the
//! dynamics service, host C the bridge. Plain tcp and mutual TLS with access control; the clients
//! on C start before the router is up; two runs share one router, which outlives them. Each
//! record is bit-identical to `wmra run --fused` with the same options.
//!
//! Needs root and iproute2 (`ip netns`), as CI has. Elsewhere it fails with that hint, unless
//! `WMRA_SKIP_NETNS=1`, which prints what it skipped.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{scratch, Proc};

const GOAL: &str = "0.20,0.30,0.25";
const DURATION: &str = "1";

fn sh(args: &[&str]) -> Result<(), String> {
    let out = Command::new(args[0])
        .args(&args[1..])
        .output()
        .map_err(|e| format!("{}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// Three namespaces `a`, `b`, `c`; a–b on 10.N.1.0/24, a–c on 10.N.2.0/24. Deleted on drop.
struct Hosts {
    names: [String; 3],
    net: u32,
    pid: u32,
}

impl Hosts {
    /// `tag` tells apart the tests of one process (they run in parallel).
    fn new(tag: u32) -> Result<Self, String> {
        let pid = std::process::id() * 2 + tag;
        let net = 100 + pid % 100;
        let names = ["a", "b", "c"].map(|h| format!("wmra-{h}-{pid}"));
        let hosts = Self { names, net, pid };
        for n in &hosts.names {
            sh(&["ip", "netns", "add", n])?;
            sh(&["ip", "-n", n, "link", "set", "lo", "up"])?;
        }
        for (i, other) in [(1, 1usize), (2, 2usize)] {
            let (va, vo) = (format!("wa{i}-{pid}"), format!("wo{i}-{pid}"));
            // veth names are at most 15 characters.
            let (va, vo) = (trim(&va), trim(&vo));
            sh(&[
                "ip",
                "link",
                "add",
                &va,
                "netns",
                &hosts.names[0],
                "type",
                "veth",
                "peer",
                "name",
                &vo,
                "netns",
                &hosts.names[other],
            ])?;
            sh(&[
                "ip",
                "-n",
                &hosts.names[0],
                "addr",
                "add",
                &format!("10.{net}.{i}.1/24"),
                "dev",
                &va,
            ])?;
            sh(&[
                "ip",
                "-n",
                &hosts.names[other],
                "addr",
                "add",
                &format!("10.{net}.{i}.2/24"),
                "dev",
                &vo,
            ])?;
            sh(&["ip", "-n", &hosts.names[0], "link", "set", &va, "up"])?;
            sh(&["ip", "-n", &hosts.names[other], "link", "set", &vo, "up"])?;
        }
        Ok(hosts)
    }
    /// Host A's address as seen from B (1) or C (2).
    fn a_from(&self, link: u32) -> String {
        format!("10.{}.{link}.1", self.net)
    }
    /// `wmra ARGS` on host `h` (0 = A, 1 = B, 2 = C), logging into `dir/name.log`.
    fn spawn(&self, h: usize, name: &str, args: &[String], dir: &Path) -> Proc {
        let log = std::fs::File::create(dir.join(format!("{name}.log"))).expect("log");
        let child = Command::new("ip")
            .args(["netns", "exec", &self.names[h]])
            .arg(env!("CARGO_BIN_EXE_wmra"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("spawn ip netns exec");
        Proc {
            name: name.to_string(),
            child,
        }
    }
}

fn trim(s: &str) -> String {
    s.chars().take(15).collect()
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = sh(&["ip", "netns", "del", n]);
        }
    }
}

/// The test that measures the lockstep's wall time runs alone: the other tests of this file
/// (three hosts each, on the same two cores) share this lock for reading.
static TIMING: std::sync::RwLock<()> = std::sync::RwLock::new(());

fn shared_machine() -> std::sync::RwLockReadGuard<'static, ()> {
    TIMING.read().unwrap_or_else(|e| e.into_inner())
}

fn root_or_skip() -> bool {
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let root = uid.ok().as_deref() == Some("0")
        && Command::new("ip")
            .arg("-V")
            .output()
            .is_ok_and(|o| o.status.success());
    if root {
        return true;
    }
    if std::env::var("WMRA_SKIP_NETNS").as_deref() == Ok("1") {
        eprintln!("SKIPPED tests/three_hosts.rs: needs root and iproute2 (WMRA_SKIP_NETNS=1)");
        return false;
    }
    panic!(
        "tests/three_hosts.rs needs root and iproute2 (`ip netns`) to build three hosts; run \
         as root (CI does) or opt out with WMRA_SKIP_NETNS=1"
    );
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// The reference: the same goal fused, in this process's namespace.
fn reference(dir: &Path) -> PathBuf {
    reference_of(dir, DURATION)
}

fn reference_of(dir: &Path, duration: &str) -> PathBuf {
    let path = dir.join(format!("fused-{duration}.jsonl"));
    common::fused_reference(&path, GOAL, duration);
    path
}

fn assert_same(reference: &Path, record: &Path) {
    common::assert_same_record(reference, record);
}

/// How each host reaches the router: (flags on A, flags on B, flags on C, flags of the
/// operator), given the identity's config name.
struct Wiring<'a> {
    tls: Option<&'a Path>,
    port: u16,
}

impl Wiring<'_> {
    fn scheme(&self) -> &'static str {
        if self.tls.is_some() {
            "tls"
        } else {
            "tcp"
        }
    }
    fn client(&self, identity: &str, router_host: &str) -> Vec<String> {
        let ep = format!("{}/{router_host}:{}", self.scheme(), self.port);
        match self.tls {
            Some(pki) => s(&[
                "--config",
                pki.join(format!("{identity}.json5"))
                    .to_str()
                    .expect("utf8"),
                "-e",
                &ep,
            ]),
            None => s(&["--mode", "client", "--no-multicast-scouting", "-e", &ep]),
        }
    }
    fn router(&self) -> Vec<String> {
        let ep = format!("{}/0.0.0.0:{}", self.scheme(), self.port);
        match self.tls {
            Some(pki) => s(&[
                "--config",
                pki.join("router.json5").to_str().expect("utf8"),
                "-l",
                &ep,
            ]),
            None => s(&["--no-multicast-scouting", "-l", &ep]),
        }
    }
}

/// Planner and dynamics on host B: long-lived, they serve run after run.
fn start_b(hosts: &Hosts, w: &Wiring, run: &str, dir: &Path) -> Vec<Proc> {
    let r = s(&["--run", run]);
    vec![
        hosts.spawn(
            1,
            "planner",
            &[
                s(&["planner"]),
                w.client("planner-default", &hosts.a_from(1)),
                r.clone(),
            ]
            .concat(),
            dir,
        ),
        hosts.spawn(
            1,
            "dynamics",
            &[s(&["dynamics"]), w.client("dynamics", &hosts.a_from(1)), r].concat(),
            dir,
        ),
    ]
}

fn start_router(hosts: &Hosts, w: &Wiring, dir: &Path, name: &str) -> Proc {
    hosts.spawn(0, name, &[s(&["router"]), w.router()].concat(), dir)
}

/// One run: a bridge on C, a plant on A and the operator's goal from A, against the planner
/// and dynamics already on B; the record in `record`.
fn one_run(hosts: &Hosts, w: &Wiring, run: &str, tag: &str, dir: &Path, record: &Path) {
    one_run_with(hosts, w, run, tag, dir, record, DURATION, &[], |_| {});
}

/// [`one_run`] with a motion of `duration` s, extra plant flags, and `during` called (on this
/// thread) once the goal is sent.
#[allow(clippy::too_many_arguments)]
fn one_run_with(
    hosts: &Hosts,
    w: &Wiring,
    run: &str,
    tag: &str,
    dir: &Path,
    record: &Path,
    duration: &str,
    plant_extra: &[&str],
    during: impl FnOnce(&Hosts),
) {
    let r = s(&["--run", run]);
    // The goal client's wait: 120 s, and 20 wall seconds per sim second of a long motion on
    // top (a dev build's lockstep across the hosts on a loaded machine: about 200 steps/s at
    // dt = 1 ms).
    let wait = 120 + 20 * duration.parse::<f64>().expect("duration in s").ceil() as u64;
    let mut bridge = hosts.spawn(
        2,
        &format!("{tag}-bridge"),
        &[
            s(&["bridge"]),
            w.client("bridge", &hosts.a_from(2)),
            r.clone(),
            s(&["--record", record.to_str().expect("utf8")]),
        ]
        .concat(),
        dir,
    );
    let mut plant = hosts.spawn(
        0,
        &format!("{tag}-plant"),
        &[
            s(&["plant"]),
            w.client("plant", "127.0.0.1"),
            r.clone(),
            s(&common::PLANT_ONE_GOAL),
            s(plant_extra),
        ]
        .concat(),
        dir,
    );
    let mut goal = hosts.spawn(
        0,
        &format!("{tag}-goal"),
        &[
            s(&["goal", GOAL]),
            w.client("operator", "127.0.0.1"),
            r,
            s(&[
                "--duration",
                duration,
                "--start-time",
                "0",
                "--id",
                "1",
                "--wait",
                &wait.to_string(),
            ]),
        ]
        .concat(),
        dir,
    );
    during(hosts);
    let st = goal
        .wait_timeout(Duration::from_secs(wait + 30))
        .expect("the goal client finishes");
    assert!(
        st.success(),
        "{tag}: goal client failed: logs in {}",
        dir.display()
    );
    for p in [&mut bridge, &mut plant] {
        common::assert_exits_ok(p, Duration::from_secs(30), dir);
    }
}

fn deployment(name: &str, tls: bool) {
    if !root_or_skip() {
        return;
    }
    let _machine = shared_machine();
    let dir = scratch(name);
    let hosts = Hosts::new(u32::from(tls)).unwrap_or_else(|e| panic!("building three hosts: {e}"));
    let pki = dir.join("pki");
    if tls {
        let plan = wmra::pki::PkiPlan {
            hosts: vec![hosts.a_from(1), hosts.a_from(2), "127.0.0.1".into()],
            planners: vec!["default".into()],
            days: 2,
            dir: pki.clone(),
        };
        let files = wmra::pki::generate(&plan).expect("pki");
        wmra::pki::write(&pki, &files, false).expect("write pki");
    }
    let w = Wiring {
        tls: tls.then_some(pki.as_path()),
        port: 7447,
    };
    let reference = reference(&dir);

    // The services on B start before the router: they keep trying until it is up.
    let mut b = start_b(&hosts, &w, "r", &dir);
    std::thread::sleep(Duration::from_millis(1500));
    let mut router = start_router(&hosts, &w, &dir, "router");
    let record = |i: u32| dir.join(format!("run{i}.jsonl"));
    one_run(&hosts, &w, "r", "run1", &dir, &record(1));
    assert_same(&reference, &record(1));
    // A second run on the same router and the same long-lived planner and dynamics.
    one_run(&hosts, &w, "r", "run2", &dir, &record(2));
    assert_same(&reference, &record(2));
    assert!(
        router.child.try_wait().expect("router status").is_none(),
        "the router exited: {}",
        dir.display()
    );
    // The router restarts between runs: the services on B reconnect by themselves.
    router.kill();
    std::thread::sleep(Duration::from_millis(500));
    let _router = start_router(&hosts, &w, &dir, "router2");
    one_run(&hosts, &w, "r", "run3", &dir, &record(3));
    assert_same(&reference, &record(3));
    for p in &mut b {
        assert!(
            p.child.try_wait().expect("status").is_none(),
            "{} exited: logs in {}",
            p.name,
            dir.display()
        );
    }
}

#[test]
fn three_hosts_over_plain_tcp_give_the_fused_record() {
    deployment("three-hosts-tcp", false);
}

#[test]
fn three_hosts_over_mutual_tls_with_access_control_give_the_fused_record() {
    deployment("three-hosts-tls", true);
}

/// The recorder's host is cut off from the router for longer than Zenoh's lease (10 s) and its
/// congestion wait (5 s), in the middle of a run: the router drops it, the run goes on, and
/// once the link is back the bridge reconnects, fetches what it missed from the plant's
/// `state/history`, and its record is the undisturbed run's.
#[test]
fn a_recorder_cut_off_mid_run_catches_up_and_its_record_is_complete() {
    if !root_or_skip() {
        return;
    }
    let _machine = shared_machine();
    let dir = scratch("three-hosts-cut");
    let hosts = Hosts::new(7).unwrap_or_else(|e| panic!("building three hosts: {e}"));
    let w = Wiring {
        tls: None,
        port: 7447,
    };
    let duration = "8";
    let reference = reference_of(&dir, duration);
    let params = dir.join("plant.toml");
    // Long enough for the bridge to come back after the run is over.
    std::fs::write(&params, "history_linger = 60.0\n").expect("params");
    let mut router = start_router(&hosts, &w, &dir, "router");
    let _b = start_b(&hosts, &w, "cut", &dir);
    let record = dir.join("cut.jsonl");
    let rec = record.clone();
    let veth = trim(&format!("wo2-{}", hosts.pid));
    one_run_with(
        &hosts,
        &w,
        "cut",
        "cut",
        &dir,
        &record,
        duration,
        &["--params", params.to_str().expect("utf8")],
        |hosts| {
            // Cut C off once the record has begun.
            let deadline = std::time::Instant::now() + Duration::from_secs(60);
            while std::fs::read_to_string(&rec).map_or(0, |t| t.lines().count()) < 200 {
                assert!(
                    std::time::Instant::now() < deadline,
                    "the record never began"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            sh(&["ip", "-n", &hosts.names[2], "link", "set", &veth, "down"]).expect("cut");
            std::thread::sleep(Duration::from_secs(14));
            sh(&["ip", "-n", &hosts.names[2], "link", "set", &veth, "up"]).expect("restore");
        },
    );
    assert_same(&reference, &record);
    let _ = router.child.kill();
    let _ = router.child.wait();
}

/// What held-up steps cost a plant's run, from its last line (`longest step K: S s wall;
/// N steps over 20 ms: T s wall`): the longest step `(K, S)` and `(N, T)`.
fn held_up_steps(log: &Path) -> ((u64, f64), (u64, f64)) {
    let text = std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let line = text
        .lines()
        .rev()
        .find(|l| l.contains("longest step "))
        .unwrap_or_else(|| panic!("no `longest step` in {}", log.display()));
    let after = |marker: &str| {
        line.split(marker)
            .nth(1)
            .unwrap_or_else(|| panic!("no `{marker}` in `{line}`"))
    };
    let seconds = |text: &str| -> f64 {
        let s = text.split(' ').next().expect("seconds");
        s.parse()
            .unwrap_or_else(|e| panic!("`{s}` as seconds in `{line}`: {e}"))
    };
    let (k, rest) = after("longest step ")
        .split_once(": ")
        .expect("`K: S s wall`");
    let longest = (k.parse().expect("step"), seconds(rest));
    let slow = line
        .split("; ")
        .find(|part| part.contains(" steps over "))
        .unwrap_or_else(|| panic!("no `N steps over 20 ms` in `{line}`"));
    let (n, rest) = slow.split_once(" steps over ").expect("`N steps over`");
    let (_, total) = rest.split_once(": ").expect("`20 ms: T s wall`");
    (
        longest,
        (n.parse().expect("a count of steps"), seconds(total)),
    )
}

/// The recorder's host is cut off three times for 8 s (under Zenoh's 10 s lease: the session
/// survives, the router's queue towards it fills) during a long lockstep run. The bridge
/// reads the droppable copies of the control path (`record/state`, `record/torque`), so the
/// router drops what it cannot deliver instead of holding up the plant; no step of the run
/// loses more than 0.1 s of wall time per cut to held-up steps (steps over 20 ms, in all; a
/// blocking subscriber cut off would hold a step up for Zenoh's 5 s congestion wait each
/// time), and the bridge fills each gap from `state/history`: its record is the fused run's.
#[test]
fn a_recorder_cut_off_three_times_costs_the_lockstep_no_step_and_its_record_is_complete() {
    if !root_or_skip() {
        return;
    }
    let _alone = TIMING.write().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("three-hosts-cuts");
    let hosts = Hosts::new(9).unwrap_or_else(|e| panic!("building three hosts: {e}"));
    let w = Wiring {
        tls: None,
        port: 7447,
    };
    let mut router = start_router(&hosts, &w, &dir, "router");
    let _b = start_b(&hosts, &w, "cuts", &dir);
    // This machine's lockstep rate across the hosts: the record's growth from line 200 to
    // line 1800 of a 2 s motion.
    let lines = |p: &Path| std::fs::read_to_string(p).map_or(0, |t| t.lines().count());
    let calibration = dir.join("calibration.jsonl");
    let mut rate = 0.0;
    one_run_with(
        &hosts,
        &w,
        "cuts",
        "calibration",
        &dir,
        &calibration,
        "2",
        &[],
        |_| {
            let deadline = std::time::Instant::now() + Duration::from_secs(120);
            let mut mark = None;
            while std::time::Instant::now() < deadline {
                let n = lines(&calibration);
                match mark {
                    None if n >= 200 => mark = Some((std::time::Instant::now(), n)),
                    Some((t0, n0)) if n >= 1800 => {
                        rate = (n - n0) as f64 / t0.elapsed().as_secs_f64();
                        break;
                    }
                    _ => {}
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        },
    );
    assert!(
        rate > 0.0,
        "the calibration record never reached 1800 lines"
    );
    // Three cuts of 8 s, each with up to 10 s to catch up and 2 s after: 60 s of wall time
    // at that rate, at dt = 1 ms.
    let duration = format!("{:.0}", (rate * 60.0 / 1000.0).clamp(10.0, 600.0));
    eprintln!("lockstep across the hosts: {rate:.0} steps/s; a {duration} s motion");
    let reference = reference_of(&dir, &duration);
    let params = dir.join("plant.toml");
    // Every step of the run fits in the history. A state or torque lost while the router
    // re-routes round a link's return is re-sent after `peer_timeout` (default 1 s): 0.05 s
    // here, so that a re-send is a held-up step of 50 ms, not a second (a blocking recorder
    // still holds a step for Zenoh's 5 s congestion wait).
    std::fs::write(
        &params,
        format!(
            "history_steps = {}\nhistory_linger = 60.0\npeer_timeout = 0.05\n",
            (duration.parse::<f64>().expect("s") * 1000.0) as u64 + 1000
        ),
    )
    .expect("params");
    let record = dir.join("cuts.jsonl");
    let rec = record.clone();
    let veth = trim(&format!("wo2-{}", hosts.pid));
    let plant_log = dir.join("cuts-plant.log");
    one_run_with(
        &hosts,
        &w,
        "cuts",
        "cuts",
        &dir,
        &record,
        &duration,
        &["--params", params.to_str().expect("utf8")],
        |hosts| {
            let deadline = std::time::Instant::now() + Duration::from_secs(60);
            while lines(&rec) < 200 {
                assert!(
                    std::time::Instant::now() < deadline,
                    "the record never began"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            for cut in 1..=3 {
                let before = lines(&rec);
                sh(&["ip", "-n", &hosts.names[2], "link", "set", &veth, "down"]).expect("cut");
                std::thread::sleep(Duration::from_secs(8));
                sh(&["ip", "-n", &hosts.names[2], "link", "set", &veth, "up"]).expect("restore");
                // The bridge catches up on the cut before the next one.
                let deadline = std::time::Instant::now() + Duration::from_secs(10);
                while lines(&rec) <= before + 1000 {
                    assert!(
                        std::time::Instant::now() < deadline,
                        "cut {cut}: the record did not go on within 10 s of the link's return"
                    );
                    std::thread::sleep(Duration::from_millis(50));
                }
                let log = std::fs::read_to_string(&plant_log).unwrap_or_default();
                assert!(
                    !log.contains("longest step"),
                    "the run ended before cut {cut} was over: make the motion longer ({})",
                    dir.display()
                );
                std::thread::sleep(Duration::from_secs(2));
            }
        },
    );
    assert_same(&reference, &record);
    let ((k, wall), (n, held)) = held_up_steps(&plant_log);
    eprintln!(
        "three cuts of 8 s: the longest step (step {k}) took {wall:.6} s of wall time; \
         {n} steps over 20 ms took {held:.6} s in all"
    );
    assert!(
        held < 3.0 * 0.1,
        "{n} held-up steps took {held} s of wall time over three cuts (the longest, step {k}: \
         {wall} s): a cut recorder held up the lockstep (logs in {})",
        dir.display()
    );
    let _ = router.child.kill();
    let _ = router.child.wait();
}
