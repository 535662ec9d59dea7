//! The dynamics service over loopback Zenoh sessions (multicast scouting off, explicit
//! endpoints): a plan result and a state give a torque command; a state whose goal gets no plan
//! ends that goal as rejected after `plan_timeout`; garbage on `state` is an Event. (The restart
//! with the real planner's history is in the root `tests/contract.rs`.)

mod common;

use common::q0;
use common::state;
use std::time::Duration;
use wmra_testkit::{within, BOUND as T};

use wmra_bus::{free_local_ports, tcp_local, Liveness, Node, Pub, Sub, ZenohArgs};
use wmra_dynamics::{Config, Params};
use wmra_model::chain::Chain;
use wmra_model::trajectory::Trajectory;
use wmra_model::Vector5;
use wmra_proto::topics::Topics;
use wmra_proto::v1;

const RUN_T: Duration = Duration::from_secs(60);

/// The test's own node: subscribers on torque and event, publishers on state and plan.
struct Client {
    node: Node,
    torque: Sub<v1::TorqueCommand>,
    events: Sub<v1::Event>,
    state: Pub,
    plan: Pub,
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
        let plan = within("pub", node.publisher(topics.plan("default")))
            .await
            .expect("pub");
        Self {
            node,
            torque,
            events,
            state,
            plan,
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
        model: Chain::default(),
        params: Params {
            plan_timeout: 0.5,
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
        let mut bad = state(0, q0(), Vector5::zeros(), vec![]);
        bad.qd = vec![0.0, 0.0, f64::INFINITY, 0.0];
        within("put", c.state.put(&bad)).await.expect("put");
        let ev = c.event("dynamics/main", "invalid_state").await;
        assert!(ev.message.contains("JointState.qd[2]"), "{}", ev.message);

        // No plan: hold.
        within(
            "put",
            c.state.put(&state(0, q0(), Vector5::zeros(), vec![])),
        )
        .await
        .expect("put");
        let cmd = c.torque().await;
        assert_eq!((cmd.step, cmd.goal_id), (0, 0));

        // A state admitting goal 5 waits for its plan, then is answered.
        within(
            "put",
            c.state.put(&state(10, q0(), Vector5::zeros(), vec![5])),
        )
        .await
        .expect("put");
        tokio::time::sleep(Duration::from_millis(100)).await;
        let qf = Vector5::new(1.3, 0.4, 1.0, 0.2, 0.0);
        let tr = Trajectory::cubic(0.01, q0(), qf, 1.0).expect("valid");
        let result = v1::PlanResult {
            header: Some(wmra_proto::header("planner/default")),
            goal_id: 5,
            step: 10,
            outcome: Some(v1::plan_result::Outcome::Trajectory(
                wmra_wire::codec::trajectory_to_proto(&tr, &qf, 4),
            )),
            info: None,
        };
        within("put", c.plan.put(&result)).await.expect("put");
        let cmd = c.torque().await;
        assert_eq!((cmd.step, cmd.goal_id), (10, 5));
        assert_eq!(cmd.tau, cmd.feedforward);
        assert_eq!(cmd.feedback, vec![0.0; 4]);
        let s = tr.sample(0.01);
        let ff =
            wmra_model::chain::dynamics::inverse_dynamics(&Chain::default(), &s.q, &s.qd, &s.qdd);
        assert_eq!(
            cmd.feedforward,
            ff.iter().take(4).copied().collect::<Vec<_>>()
        );
        assert_eq!((cmd.latest_goal_id, cmd.reference_end_t), (5, Some(1.01)));

        // Goal 6 gets no plan at all: after plan_timeout it ends rejected, naming the wait.
        let asked = std::time::Instant::now();
        within(
            "put",
            c.state.put(&state(20, q0(), Vector5::zeros(), vec![6])),
        )
        .await
        .expect("put");
        let ev = c.event("dynamics/main", "plan_timeout").await;
        assert_eq!(ev.goal_id, 6);
        let cmd = c.torque().await;
        let waited = asked.elapsed().as_secs_f64();
        assert!((0.5..5.0).contains(&waited), "answered after {waited} s");
        assert_eq!((cmd.step, cmd.goal_id, cmd.latest_goal_id), (20, 5, 6));
        let rej = cmd.latest_goal_rejected.expect("rejected");
        assert_eq!(rej.code, "plan_timeout");
        assert!(
            rej.reason.contains("plan_timeout = 0.5 s")
                && rej.reason.contains("wmra/dyn-loopback-a/plan"),
            "{}",
            rej.reason
        );

        stop(tx, task).await;
    })
    .await
    .expect("test within its time budget");
}
