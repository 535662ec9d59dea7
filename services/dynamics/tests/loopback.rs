//! The dynamics service over loopback Zenoh sessions (multicast scouting off, explicit
//! endpoints): a plan result and a state give a torque command; a restarted service reloads the
//! plan history from the real planner's queryable and answers bit-identically; garbage on
//! `state` is an Event.

use std::time::Duration;

use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, Pub, Sub, ZenohArgs};
use wmra_dynamics::{Config, Params};
use wmra_model::trajectory::Trajectory;
use wmra_model::{Model, Vector4};
use wmra_proto::check::to_vec3;
use wmra_proto::topics::Topics;
use wmra_proto::v1;

const T: Duration = Duration::from_secs(20);
const RUN_T: Duration = Duration::from_secs(60);

async fn within<F: std::future::Future>(what: &str, f: F) -> F::Output {
    tokio::time::timeout(T, f)
        .await
        .unwrap_or_else(|_| panic!("timed out: {what}"))
}

fn q0() -> Vector4<f64> {
    Vector4::new(1.0, 0.6, 1.2, 0.2)
}

fn state(step: u64, q: Vector4<f64>, qd: Vector4<f64>, admitted: Vec<u64>) -> v1::JointState {
    v1::JointState {
        header: Some(wmra_proto::header("plant/main")),
        step,
        t: step as f64 * 1e-3,
        q: q.iter().copied().collect(),
        qd: qd.iter().copied().collect(),
        tool: None,
        admitted_goals: admitted,
        applied_tau: Vec::new(),
    }
}

/// The test's own node: subscribers on torque and event, publishers on state, plan, goal.
struct Client {
    node: Node,
    torque: Sub<v1::TorqueCommand>,
    events: Sub<v1::Event>,
    state: Pub,
    /// States that admit goals also go here, as the plant sends them (the planner's topic).
    admit: Pub,
    plan: Pub,
    goal: Pub,
}

impl Client {
    async fn join(session: &zenoh::Session, topics: &Topics) -> Self {
        let b = within("join", Node::join(session, topics.clone(), "cli", "test"))
            .await
            .expect("join");
        let torque = within("sub", b.subscriber(topics.torque()))
            .await
            .expect("sub");
        let events = within("sub", b.subscriber(topics.event()))
            .await
            .expect("sub");
        let node = within("announce", b.announce()).await.expect("node");
        let state = within("pub", node.publisher(topics.state()))
            .await
            .expect("pub");
        let admit = within("pub", node.publisher(topics.admit()))
            .await
            .expect("pub");
        let plan = within("pub", node.publisher(topics.plan()))
            .await
            .expect("pub");
        let goal = within("pub", node.publisher(topics.goal()))
            .await
            .expect("pub");
        Self {
            node,
            torque,
            events,
            state,
            admit,
            plan,
            goal,
        }
    }

    async fn torque(&self) -> v1::TorqueCommand {
        within("torque", self.node.recv(&self.torque))
            .await
            .expect("open")
    }

    /// The next Event from `source` with `code`.
    async fn event(&self, source: &str, code: &str) -> v1::Event {
        loop {
            let ev = within("event", self.node.recv(&self.events))
                .await
                .expect("open");
            if ev.code == code && ev.header.as_ref().is_some_and(|h| h.source == source) {
                return ev;
            }
        }
    }
}

async fn wait_alive(session: &zenoh::Session, key: String, alive: bool) {
    let mut live = within("watch", Liveness::watch(session, key))
        .await
        .expect("watch");
    if alive {
        assert!(within("alive", live.wait_any(T)).await.expect("live"));
    } else {
        within("gone", async {
            loop {
                live.poll();
                if !live.any() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
    }
}

fn dynamics_config(topics: &Topics) -> Config {
    Config {
        topics: topics.clone(),
        instance: "main".into(),
        model: Model::default(),
        params: Params {
            plan_wait_warn: 0.3,
            history_timeout: 3.0,
            ..Params::default()
        },
    }
}

type Task = tokio::task::JoinHandle<anyhow::Result<()>>;

fn spawn_dynamics(
    session: &zenoh::Session,
    cfg: Config,
) -> (tokio::sync::oneshot::Sender<()>, Task) {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let s = session.clone();
    let task = tokio::spawn(async move {
        wmra_dynamics::run(&s, cfg, async {
            let _ = rx.await;
        })
        .await
    });
    (tx, task)
}

async fn stop(tx: tokio::sync::oneshot::Sender<()>, task: Task) {
    tx.send(()).expect("still running");
    within("stop", task)
        .await
        .expect("joined")
        .expect("run returns Ok on shutdown");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_result_and_state_give_a_torque_command() {
    tokio::time::timeout(RUN_T, async {
        let ports = free_local_ports(2).expect("ports");
        let run = "dyn-loopback-a";
        let a = ZenohArgs::loopback(run, vec![tcp_local(ports[0])], vec![]);
        let b = ZenohArgs::loopback(run, vec![tcp_local(ports[1])], vec![tcp_local(ports[0])]);
        let st = within("open", a.open()).await.expect("open");
        let sd = within("open", b.open()).await.expect("open");
        let topics = a.topics().expect("topics");
        let c = Client::join(&st, &topics).await;

        let (tx, task) = spawn_dynamics(&sd, dynamics_config(&topics));
        wait_alive(&st, topics.alive("dynamics", "main"), true).await;
        tokio::time::sleep(Duration::from_millis(200)).await;

        // Garbage on `state`: an Event, and the service goes on.
        within("put", c.state.put_bytes(b"\x08\xff\xff".to_vec()))
            .await
            .expect("put");
        let ev = c.event("dynamics/main", "decode_error").await;
        assert!(
            ev.message.contains("wmra/dyn-loopback-a/state"),
            "{}",
            ev.message
        );
        let mut bad = state(0, q0(), Vector4::zeros(), vec![]);
        bad.qd = vec![0.0, 0.0, f64::INFINITY, 0.0];
        within("put", c.state.put(&bad)).await.expect("put");
        let ev = c.event("dynamics/main", "invalid_state").await;
        assert!(ev.message.contains("JointState.qd[2]"), "{}", ev.message);

        // No plan: hold.
        within(
            "put",
            c.state.put(&state(0, q0(), Vector4::zeros(), vec![])),
        )
        .await
        .expect("put");
        let cmd = c.torque().await;
        assert_eq!((cmd.step, cmd.goal_id), (0, 0));

        // A state admitting goal 5 waits for its plan (with a warning), then is answered.
        within(
            "put",
            c.state.put(&state(10, q0(), Vector4::zeros(), vec![5])),
        )
        .await
        .expect("put");
        let ev = c.event("dynamics/main", "plan_wait").await;
        assert_eq!(ev.goal_id, 5);
        assert!(
            ev.message.contains("waiting for plan of goal 5"),
            "{}",
            ev.message
        );
        let qf = Vector4::new(1.3, 0.4, 1.0, 0.2);
        let tr = Trajectory::cubic(0.01, q0(), qf, 1.0).expect("valid");
        let result = v1::PlanResult {
            header: Some(wmra_proto::header("planner/default")),
            goal_id: 5,
            step: 10,
            outcome: Some(v1::plan_result::Outcome::Trajectory(
                wmra_planner::trajectory_to_proto(&tr, &qf),
            )),
        };
        within("put", c.plan.put(&result)).await.expect("put");
        let cmd = c.torque().await;
        assert_eq!((cmd.step, cmd.goal_id), (10, 5));
        assert_eq!(cmd.tau, cmd.feedforward);
        assert_eq!(cmd.feedback, vec![0.0; 4]);
        let s = tr.sample(0.01);
        let ff = wmra_model::dynamics::inverse_dynamics(&Model::default(), &s.q, &s.qd, &s.qdd);
        assert_eq!(cmd.feedforward, ff.iter().copied().collect::<Vec<_>>());

        stop(tx, task).await;
    })
    .await
    .expect("test within its time budget");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restarted_dynamics_reloads_history_and_answers_identically() {
    tokio::time::timeout(RUN_T, async {
        let ports = free_local_ports(4).expect("ports");
        let run = "dyn-loopback-b";
        let ep = |i: usize| tcp_local(ports[i]);
        let st = within("open", ZenohArgs::loopback(run, vec![ep(0)], vec![]).open())
            .await
            .expect("open");
        let sp = within(
            "open",
            ZenohArgs::loopback(run, vec![ep(1)], vec![ep(0)]).open(),
        )
        .await
        .expect("open");
        let sd1 = within(
            "open",
            ZenohArgs::loopback(run, vec![ep(2)], vec![ep(0), ep(1)]).open(),
        )
        .await
        .expect("open");
        let topics = Topics::new(run).expect("topics");
        let c = Client::join(&st, &topics).await;

        // The real planner provides `plan` and the history queryable.
        let (ptx, prx) = tokio::sync::oneshot::channel::<()>();
        let pcfg = wmra_planner::Config {
            topics: topics.clone(),
            instance: "default".into(),
            model: Model::default(),
            params: wmra_planner::Params::default(),
        };
        let psession = sp.clone();
        let planner = tokio::spawn(async move {
            wmra_planner::run(&psession, pcfg, async {
                let _ = prx.await;
            })
            .await
        });
        let (tx1, d1) = spawn_dynamics(&sd1, dynamics_config(&topics));
        wait_alive(&st, topics.alive("planner", "default"), true).await;
        wait_alive(&st, topics.alive("dynamics", "main"), true).await;
        tokio::time::sleep(Duration::from_millis(200)).await;

        let m = Model::default();
        let p = wmra_model::kinematics::tool_position(&m, &Vector4::new(1.4, 0.5, 0.9, 0.25));
        let goal = v1::Goal {
            header: Some(c.node.header()),
            id: 7,
            target: Some(to_vec3([p.x, p.y, p.z])),
            ..Default::default()
        };
        within("put", c.goal.put(&goal)).await.expect("put");
        let s10 = state(10, q0(), Vector4::zeros(), vec![7]);
        within("put", c.admit.put(&s10)).await.expect("put");
        let s11 = state(
            11,
            q0() + Vector4::new(1e-4, -2e-4, 3e-4, 1e-5),
            Vector4::new(0.01, -0.02, 0.03, 0.001),
            vec![],
        );
        within("put", c.state.put(&s10)).await.expect("put");
        let cmd10 = c.torque().await;
        assert_eq!((cmd10.step, cmd10.goal_id), (10, 7));
        within("put", c.state.put(&s11)).await.expect("put");
        let cmd11 = c.torque().await;
        assert_eq!((cmd11.step, cmd11.goal_id), (11, 7));
        assert_ne!(cmd11.feedback, vec![0.0; 4]);

        // A repeated state gets the same command; a stale one none.
        within("put", c.state.put(&s10)).await.expect("put");
        within("put", c.state.put(&s11)).await.expect("put");
        assert_eq!(c.torque().await, cmd11);

        // Restart: stop the first instance, close its session, start a new one elsewhere.
        stop(tx1, d1).await;
        within("close", async { sd1.close().await })
            .await
            .expect("close");
        wait_alive(&st, topics.alive("dynamics", "main"), false).await;
        let sd2 = within(
            "open",
            ZenohArgs::loopback(run, vec![ep(3)], vec![ep(0), ep(1)]).open(),
        )
        .await
        .expect("open");
        let (tx2, d2) = spawn_dynamics(&sd2, dynamics_config(&topics));
        wait_alive(&st, topics.alive("dynamics", "main"), true).await;
        tokio::time::sleep(Duration::from_millis(200)).await;

        // The new instance knows goal 7's plan from the history and answers bit-identically.
        within("put", c.state.put(&s11)).await.expect("put");
        assert_eq!(c.torque().await, cmd11);
        let s12 = state(12, q0(), Vector4::zeros(), vec![]);
        within("put", c.state.put(&s12)).await.expect("put");
        let cmd12 = c.torque().await;
        assert_eq!((cmd12.step, cmd12.goal_id), (12, 7));

        stop(tx2, d2).await;
        ptx.send(()).expect("planner running");
        within("planner", planner)
            .await
            .expect("joined")
            .expect("planner returns Ok");
    })
    .await
    .expect("test within its time budget");
}
