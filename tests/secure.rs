//! The secured bus: `wmra pki init` certificates, `wmra router` with mutual TLS and default-deny
//! access control, and services refusing wildcard puts. Everything in one process (one Zenoh
//! session per identity) over loopback TLS; the three-host deployment is tests/three_hosts.rs.

mod common;

use std::path::Path;
use std::time::Duration;

use wmra_bus::{Mode, ZenohArgs};
use wmra_proto::v1;
use zenoh::Session;

const WAIT: Duration = Duration::from_secs(10);
/// How long a denied message is given to (wrongly) arrive.
const GRACE: Duration = Duration::from_millis(1500);

fn args(config: Option<&Path>, endpoint: &str) -> ZenohArgs {
    ZenohArgs {
        config: config.map(Path::to_path_buf),
        connect: vec![endpoint.to_string()],
        listen: vec![],
        mode: Some(Mode::Client),
        no_multicast_scouting: true,
        run: "sec".into(),
        connect_timeout: 5.0,
    }
}

struct Router {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Router {
    async fn start(pki: &Path, endpoint: &str) -> Self {
        let mut zenoh = ZenohArgs {
            config: Some(pki.join("router.json5")),
            listen: vec![endpoint.to_string()],
            ..args(None, endpoint)
        };
        zenoh.connect.clear();
        zenoh.mode = None;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(wmra::router_cmd::run(
            wmra::router_cmd::RouterArgs {
                zenoh,
                for_seconds: Some(120.0),
            },
            async move {
                let _ = rx.await;
            },
        ));
        Self {
            stop: Some(tx),
            task,
        }
    }
    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        let r = tokio::time::timeout(WAIT, self.task)
            .await
            .expect("router stops")
            .expect("router task");
        r.expect("router ran");
    }
}

async fn open(pki: &Path, identity: &str, endpoint: &str) -> Session {
    tokio::time::timeout(
        WAIT,
        args(Some(&pki.join(format!("{identity}.json5"))), endpoint).open(),
    )
    .await
    .unwrap_or_else(|_| panic!("{identity}: open timed out"))
    .unwrap_or_else(|e| panic!("{identity}: {e}"))
}

fn pki(name: &str) -> std::path::PathBuf {
    let dir = common::scratch(name);
    let plan = wmra::pki::PkiPlan {
        hosts: vec!["127.0.0.1".into(), "localhost".into()],
        planners: vec!["default".into(), "torque".into()],
        days: 2,
        dir: dir.clone(),
    };
    let files = wmra::pki::generate(&plan).expect("pki");
    wmra::pki::write(&dir, &files, false).expect("write pki");
    dir
}

fn tls_endpoint() -> String {
    let port = wmra_bus::free_local_ports(1).expect("port")[0];
    format!("tls/127.0.0.1:{port}")
}

/// Whether a put by `from` on `key` reaches a subscriber held by `to`.
async fn delivered(from: &Session, to: &Session, key: &str) -> bool {
    delivered_bytes(from, to, key, b"x".to_vec()).await
}

/// Whether `bytes` put by `from` on `key` reach a subscriber held by `to`.
async fn delivered_bytes(from: &Session, to: &Session, key: &str, bytes: Vec<u8>) -> bool {
    let sub = to.declare_subscriber(key).await.expect("subscriber");
    // Let the declaration reach the router before the put.
    tokio::time::sleep(Duration::from_millis(300)).await;
    from.put(key, bytes).await.expect("put");
    let got = tokio::time::timeout(GRACE, sub.recv_async()).await.is_ok();
    let _ = sub.undeclare().await;
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_lets_each_identity_put_only_its_own_topics() {
    let dir = pki("secure-acl");
    let ep = tls_endpoint();
    let router = Router::start(&dir, &ep).await;
    let plant = open(&dir, "plant", &ep).await;
    let dynamics = open(&dir, "dynamics", &ep).await;
    let operator = open(&dir, "operator", &ep).await;
    let bridge = open(&dir, "bridge", &ep).await;
    let planner = open(&dir, "planner-default", &ep).await;

    // Allowed: each producer on its own topic.
    assert!(
        delivered(&dynamics, &plant, "wmra/sec/torque").await,
        "dynamics → torque"
    );
    assert!(
        delivered(&operator, &plant, "wmra/sec/goal").await,
        "operator → goal"
    );
    assert!(
        delivered(&plant, &dynamics, "wmra/sec/state").await,
        "plant → state"
    );
    assert!(
        delivered(&planner, &dynamics, "wmra/sec/plan/default").await,
        "planner default → plan/default"
    );
    // Events: each identity on its own role's key, and on no other (heard by another
    // session: a session hears its own puts locally).
    for (who, s, role) in [
        ("plant", &plant, "plant"),
        ("dynamics", &dynamics, "dynamics"),
        ("planner", &planner, "planner"),
        ("bridge", &bridge, "bridge"),
        ("operator", &operator, "cli"),
    ] {
        let key = format!("wmra/sec/event/{role}");
        let to = if who == "plant" { &operator } else { &plant };
        assert!(delivered(s, to, &key).await, "{who} → {key}");
    }
    for (who, s) in [
        ("bridge", &bridge),
        ("planner", &planner),
        ("operator", &operator),
    ] {
        assert!(
            !delivered(s, &dynamics, "wmra/sec/event/plant").await,
            "{who} must not speak as the plant"
        );
    }

    // Denied: torques, states, goals and plans from anyone else.
    for (who, s) in [
        ("operator", &operator),
        ("bridge", &bridge),
        ("planner", &planner),
    ] {
        assert!(
            !delivered(s, &plant, "wmra/sec/torque").await,
            "{who} must not put torque"
        );
    }
    assert!(
        !delivered(&dynamics, &bridge, "wmra/sec/state").await,
        "dynamics must not put state"
    );
    assert!(
        !delivered(&bridge, &plant, "wmra/sec/goal").await,
        "bridge must not put goals"
    );
    assert!(
        !delivered(&bridge, &plant, "wmra/sec/control").await,
        "bridge must not put control"
    );
    assert!(
        !delivered(&operator, &dynamics, "wmra/sec/plan/default").await,
        "operator must not plan"
    );
    // One planner never speaks for another: planner "torque" cannot put a valid-looking
    // PlanResult in planner "default"'s name on its key (the router drops it: it reaches no
    // one), nor on its own key (there it arrives, and the contract refuses it: its source is
    // not the key's planner).
    let torque = open(&dir, "planner-torque", &ep).await;
    let forged = wmra_proto::encode(&v1::PlanResult {
        header: Some(wmra_proto::header_in("planner/default", 7)),
        goal_id: 1,
        step: 0,
        outcome: Some(v1::plan_result::Outcome::Trajectory(v1::Trajectory {
            segments: vec![v1::Segment {
                t0: 0.0,
                duration: 1.0,
                joints: vec![v1::Polynomial { coeffs: vec![0.5] }; 4],
            }],
            target_q: vec![0.5; 4],
        })),
        info: None,
    });
    for (to, name) in [
        (&dynamics, "dynamics"),
        (&bridge, "bridge"),
        (&plant, "plant"),
    ] {
        assert!(
            !delivered_bytes(&torque, to, "wmra/sec/plan/default", forged.clone()).await,
            "planner torque's PlanResult on plan/default reached the {name}"
        );
    }
    assert!(
        !delivered(&planner, &dynamics, "wmra/sec/plan/torque").await,
        "planner default must not put on planner torque's key"
    );
    let plans = wmra_bus::subscribe::<v1::PlanResult>(&dynamics, "wmra/sec/plan/*".to_string())
        .await
        .expect("subscribe plan/*");
    tokio::time::sleep(Duration::from_millis(300)).await;
    torque
        .put("wmra/sec/plan/torque", forged)
        .await
        .expect("put");
    let got = tokio::time::timeout(WAIT, plans.recv_raw())
        .await
        .expect("planner torque's own key is delivered")
        .expect("open");
    match got {
        Err(e) => {
            assert_eq!(e.code(), "foreign_source", "{e}");
            assert!(
                e.to_string()
                    .contains("only \"planner/torque\" puts on this key"),
                "{e}"
            );
        }
        Ok(m) => panic!("a PlanResult in another planner's name was accepted: {m:?}"),
    }
    // A wildcard put is not included in any allow rule: refused at the router.
    assert!(
        !delivered(&dynamics, &plant, "wmra/**").await,
        "wildcard put"
    );

    // Liveliness: only under one's own service name.
    let watch = plant
        .liveliness()
        .declare_subscriber("wmra/sec/alive/**")
        .history(true)
        .await
        .expect("liveliness subscriber");
    let _fake = bridge
        .liveliness()
        .declare_token("wmra/sec/alive/plant/fake")
        .await
        .expect("token (refused at the router, not locally)");
    let _real = bridge
        .liveliness()
        .declare_token("wmra/sec/alive/bridge/main")
        .await
        .expect("token");
    let mut seen = Vec::new();
    let deadline = tokio::time::Instant::now() + GRACE * 2;
    while let Ok(Ok(s)) = tokio::time::timeout_at(deadline, watch.recv_async()).await {
        seen.push(s.key_expr().as_str().to_string());
    }
    assert!(
        seen.contains(&"wmra/sec/alive/bridge/main".to_string()),
        "{seen:?}"
    );
    assert!(!seen.iter().any(|k| k.contains("alive/plant")), "{seen:?}");

    for s in [plant, dynamics, operator, bridge, planner] {
        let _ = s.close().await;
    }
    router.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_without_a_certificate_or_over_plain_tcp_cannot_join() {
    let dir = pki("secure-refuse");
    let ep = tls_endpoint();
    let router = Router::start(&dir, &ep).await;
    // A client that trusts the CA but shows no certificate of its own.
    let anon = dir.join("anon.json5");
    std::fs::write(
        &anon,
        format!(
            "{{ mode: \"client\", transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
            dir.join("ca.pem").display().to_string()
        ),
    )
    .expect("write");
    let mut a = args(Some(&anon), &ep);
    a.connect_timeout = 2.0;
    let e = a.open().await.expect_err("no certificate: refused");
    assert!(
        e.to_string().contains(&ep),
        "the error names the endpoint: {e}"
    );
    // Plain tcp to the TLS port.
    let mut a = args(None, &ep.replace("tls/", "tcp/"));
    a.connect_timeout = 2.0;
    let e = a.open().await.expect_err("plain tcp: refused");
    assert!(e.to_string().contains("within 2 s"), "{e}");
    router.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_keeps_trying_until_its_router_is_up() {
    let dir = pki("secure-late");
    let ep = tls_endpoint();
    let client = {
        let cfg = dir.join("plant.json5");
        let ep = ep.clone();
        tokio::spawn(async move { args(Some(&cfg), &ep).open().await })
    };
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert!(
        !client.is_finished(),
        "the client gave up before its router was up"
    );
    let router = Router::start(&dir, &ep).await;
    let session = tokio::time::timeout(WAIT, client)
        .await
        .expect("client connects once the router is up")
        .expect("task")
        .expect("session");
    let _ = session.close().await;
    router.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn services_refuse_a_put_on_a_wildcard_key() {
    let ports = wmra_bus::free_local_ports(2).expect("ports");
    let a = ZenohArgs::loopback("wild", vec![wmra_bus::tcp_local(ports[0])], vec![]);
    let b = ZenohArgs::loopback(
        "wild",
        vec![wmra_bus::tcp_local(ports[1])],
        vec![wmra_bus::tcp_local(ports[0])],
    );
    let sa = a.open().await.expect("a");
    let sb = b.open().await.expect("b");
    let topics = a.topics().expect("topics");
    let sub = wmra_bus::subscribe::<v1::TorqueCommand>(&sa, topics.torque())
        .await
        .expect("sub");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let cmd = v1::TorqueCommand {
        header: Some(wmra_proto::header_in("dynamics/x", 1)),
        ..Default::default()
    };
    sb.put("wmra/wild/**", wmra_proto::encode(&cmd))
        .await
        .expect("put");
    let got = tokio::time::timeout(WAIT, sub.recv_raw())
        .await
        .expect("delivered by Zenoh")
        .expect("open");
    match got {
        Err(e) => {
            assert_eq!(e.code(), "wildcard_key");
            assert!(e.to_string().contains("wmra/wild/**"), "{e}");
        }
        Ok(m) => panic!("a wildcard put was accepted: {m:?}"),
    }
    let _ = sa.close().await;
    let _ = sb.close().await;
}

#[test]
fn deploy_secure_is_what_wmra_pki_init_writes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/secure");
    let planners = vec!["default".to_string(), "torque".to_string()];
    let pki = Path::new("pki");
    let mut expected = vec![(
        "router.json5".to_string(),
        wmra::pki::router_config(pki, "tls/0.0.0.0:7447", &planners),
    )];
    for id in wmra::pki::Identity::clients(&planners) {
        expected.push((
            format!("{}.json5", id.stem()),
            wmra::pki::client_config(pki, &id, "tls/127.0.0.1:7447"),
        ));
    }
    for (name, text) in expected {
        let path = root.join(&name);
        let got =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            got, text,
            "{name} differs from `wmra pki init`: regenerate with `cd deploy/secure && wmra pki \
             init pki --host 127.0.0.1 --planner default --planner torque && mv pki/*.json5 . && \
             rm -r pki`"
        );
    }
}

#[test]
fn pki_init_refuses_to_overwrite_and_bad_flags_name_the_bound() {
    let dir = common::scratch("pki-cli");
    let pki = dir.join("pki");
    let run = |args: &[&str]| {
        common::wmra()
            .args(["pki", "init"])
            .arg(&pki)
            .args(args)
            .output()
            .expect("wmra pki init")
    };
    let ok = run(&[
        "--host",
        "10.0.0.1",
        "--planner",
        "default",
        "--planner",
        "torque",
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    for f in [
        "ca.pem",
        "planner-torque.pem",
        "operator.json5",
        "router.json5",
    ] {
        assert!(pki.join(f).exists(), "{f}");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(pki.join("plant-key.pem"))
            .expect("key")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600, "private keys are 0600");
    }
    let again = run(&["--host", "10.0.0.1"]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let bad = run(&["--host", "10.0.0.1", "--days", "0", "--force"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--days 0: must be 1..=3650"));
    let bad = run(&["--host", "bad host", "--force"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--host \"bad host\""));
    let router = common::wmra()
        .args(["router", "--mode", "peer"])
        .output()
        .expect("wmra router");
    assert!(!router.status.success());
    assert!(String::from_utf8_lossy(&router.stderr).contains("--mode"));
}

#[test]
fn a_client_started_without_a_router_exits_naming_the_endpoint() {
    let port = wmra_bus::free_local_ports(1).expect("port")[0];
    let ep = wmra_bus::tcp_local(port);
    let t0 = std::time::Instant::now();
    let out = common::wmra()
        .args([
            "goal",
            "0.2,0.3,0.25",
            "--mode",
            "client",
            "--no-multicast-scouting",
        ])
        .args(["-e", &ep, "--connect-timeout", "1.5"])
        .output()
        .expect("wmra goal");
    let waited = t0.elapsed();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&ep) && err.contains("within 1.5 s"), "{err}");
    // It kept trying rather than giving up at once (Zenoh's client default).
    assert!(
        waited >= Duration::from_millis(1400),
        "gave up after {waited:?}"
    );
    let bad = common::wmra()
        .args(["goal", "0.2,0.3,0.25", "--mode", "client", "-e", &ep])
        .args(["--connect-timeout", "0"])
        .output()
        .expect("wmra goal");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--connect-timeout"));
}

/// `wmra ARGS` as a process logging into `dir/name.log`, with `RUST_LOG` = `log`.
fn spawn(dir: &Path, name: &str, args: &[String], log: &str) -> common::Proc {
    let f = std::fs::File::create(dir.join(format!("{name}.log"))).expect("log");
    let child = common::wmra()
        .args(args)
        .env("RUST_LOG", log)
        .stdin(std::process::Stdio::null())
        .stdout(f.try_clone().expect("log"))
        .stderr(f)
        .spawn()
        .expect("spawn wmra");
    common::Proc {
        name: name.to_string(),
        child,
    }
}

/// A compromised certificate floods Events: a storm client holding a real identity (the
/// `torque` planner's) publishes Events (random bytes, wrong schemas, Events of every severity
/// in every service's name, the plant's refusal of the run's goal among them) as fast as it
/// can on a secured deployment — router, the four services and the operator's goal as
/// processes over mutual TLS — for the whole run, on the one Event key its certificate may put
/// on (`event/planner`: what it says there in another role's name every reader refuses). The
/// router's downsampling (written by `wmra pki init`) lets at most
/// [`wmra_bus::ROUTER_EVENT_HZ`] of them a second through, and says so in its log; the run's own
/// Events (each process spaces its own 10 ms apart) all pass: the goal is admitted and done,
/// and the record is the fused run's bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_event_flood_from_a_real_identity_is_cut_at_the_router_and_the_run_is_undisturbed() {
    const GOAL: &str = "0.20,0.30,0.25";
    let dir = pki("secure-flood");
    let ep = tls_endpoint();
    let run = "flood";
    let reference = dir.join("fused.jsonl");
    common::fused_reference(&reference, GOAL, "1");

    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let cfg = |id: &str| dir.join(format!("{id}.json5")).display().to_string();
    let client = |id: &str| s(&["--config", &cfg(id), "-e", &ep, "--run", run]);
    let quiet = "info,zenoh=warn";
    let mut router = spawn(
        &dir,
        "router",
        &[s(&["router", "--config", &cfg("router"), "-l", &ep])].concat(),
        // Every message the interceptor drops, one trace line each: the router's counter.
        "info,zenoh=warn,zenoh::net::routing::interceptor::downsampling=trace",
    );
    let record = dir.join("flood.jsonl");
    let mut services = [
        spawn(
            &dir,
            "planner",
            &[s(&["planner"]), client("planner-default")].concat(),
            quiet,
        ),
        spawn(
            &dir,
            "dynamics",
            &[s(&["dynamics"]), client("dynamics")].concat(),
            quiet,
        ),
        spawn(
            &dir,
            "bridge",
            &[
                s(&["bridge", "--record", &record.display().to_string()]),
                client("bridge"),
            ]
            .concat(),
            quiet,
        ),
        spawn(
            &dir,
            "plant",
            &[s(&["plant"]), client("plant"), s(&common::PLANT_ONE_GOAL)].concat(),
            quiet,
        ),
    ];

    // The flooder and a listener on the Events, each with its own identity.
    let flooder = open(&dir, "planner-torque", &ep).await;
    let listener = open(&dir, "operator", &ep).await;
    let topics = wmra_proto::topics::Topics::new(run).expect("run id");
    let events = listener
        .declare_subscriber(topics.event())
        .await
        .expect("subscriber");
    let stop = wmra_harness::storm::StormStop::default();
    let storm = {
        let (stop, topics) = (stop.clone(), topics.clone());
        tokio::spawn(async move {
            wmra_harness::storm::storm(
                &flooder,
                &topics,
                None,
                wmra_harness::storm::Kinds::PlannerEvents,
                50_000.0,
                22,
                stop,
            )
            .await
        })
    };
    let counting = tokio::spawn(async move {
        // From the first Event to the last (2 s without one: the flood is over).
        let mut n = 0u64;
        let mut span = None;
        while let Ok(Ok(_)) =
            tokio::time::timeout(Duration::from_secs(2), events.recv_async()).await
        {
            n += 1;
            let now = std::time::Instant::now();
            span = Some((span.map_or(now, |(first, _)| first), now));
        }
        (n, span.map_or(Duration::ZERO, |(a, b)| b - a))
    });
    tokio::time::sleep(Duration::from_secs(1)).await;
    let mut goal = spawn(
        &dir,
        "goal",
        &[
            s(&["goal", GOAL]),
            client("operator"),
            s(&[
                "--duration",
                "1",
                "--start-time",
                "0",
                "--id",
                "1",
                "--wait",
                "60",
            ]),
        ]
        .concat(),
        quiet,
    );
    let st = tokio::task::spawn_blocking(move || {
        let st = goal.wait_timeout(Duration::from_secs(90));
        (goal, st)
    })
    .await
    .expect("goal client");
    assert!(
        st.1.is_some_and(|s| s.success()),
        "the goal client failed under the flood: logs in {}",
        dir.display()
    );
    stop.stop();
    let sent = tokio::time::timeout(Duration::from_secs(10), storm)
        .await
        .expect("the storm stops")
        .expect("no panic")
        .expect("storm");
    let (received, window) = tokio::time::timeout(Duration::from_secs(30), counting)
        .await
        .expect("the flood ends")
        .expect("listener");
    // The plant and the bridge end with the run; the planner and the dynamics service serve
    // until stopped.
    for p in &mut services[2..] {
        let st = p.wait_timeout(Duration::from_secs(30));
        assert!(
            st.is_some_and(|s| s.success()),
            "{} did not exit 0: logs in {}",
            p.name,
            dir.display()
        );
    }
    for p in &mut services[..2] {
        assert!(
            p.child.try_wait().expect("status").is_none(),
            "{} exited under the flood: logs in {}",
            p.name,
            dir.display()
        );
        p.kill();
    }
    router.kill();
    common::assert_same_record(&reference, &record);
    let log = std::fs::read_to_string(dir.join("router.log")).expect("router log");
    let dropped = log
        .lines()
        .filter(|l| l.contains("Message dropped by the downsampling interceptor"))
        .count() as u64;
    // Every Event of the flood went on the planner's own key.
    let own = sent
        .keys
        .get(&topics.event_from("planner"))
        .copied()
        .unwrap_or(0);
    let rate = own as f64 / sent.seconds;
    let through = received as f64 / window.as_secs_f64().max(1.0);
    eprintln!(
        "flood: {} Events in {:.1} s from planner-torque, {own} on its own key ({rate:.0}/s); the listener got {received} in {:.1} s ({through:.0}/s, the run's own included); the router dropped {dropped}",
        sent.sent,
        sent.seconds,
        window.as_secs_f64(),
    );
    assert!(
        log.contains("Some message(s) have been dropped by the downsampling interceptor"),
        "the router does not say it dropped the flood: {}",
        dir.display()
    );
    // The flood must be one: at least 4 times what the router lets through.
    assert!(
        rate > 4.0 * wmra_bus::ROUTER_EVENT_HZ,
        "the storm reached only {rate:.0} Events/s on {}",
        topics.event_from("planner")
    );
    // What got through: at most the limit, with 10 % for the run's own Events and the
    // window's edges.
    assert!(
        through <= 1.1 * wmra_bus::ROUTER_EVENT_HZ,
        "{through:.0} Events/s passed the router's limit of {} / s",
        wmra_bus::ROUTER_EVENT_HZ
    );
    assert!(dropped > 0, "the router's trace counts no dropped message");
}
