//! The plant's `run` on the 5-DOF rail model over loopback Zenoh (explicit endpoints, multicast
//! scouting off), against a stand-in dynamics service that answers every state with the safe
//! hold: five-entry JointStates, the arm held still, a checkpoint on disk; then a second plant
//! resumed from that checkpoint re-publishes the same bytes for the same steps.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use tokio::task::JoinHandle;
use wmra_bus::{free_local_ports, tcp_local, Node, ZenohArgs};
use wmra_model::chain::integrator::ChainState;
use wmra_model::chain::Chain;
use wmra_model::Vector5;
use wmra_plant::{Config, Outcome, Params};
use wmra_proto::topics::Topics;
use wmra_proto::{v1, valid};

const T: Duration = Duration::from_secs(30);
const RUN: &str = "t-plant-rail";
const INSIDE: [f64; 5] = [1.2, 0.7, 1.2, 0.62, -0.1];

fn rail() -> Chain {
    Chain::from_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/models/around-chair-rail.toml"),
    )
    .expect("the example model loads")
}

async fn sessions() -> (zenoh::Session, zenoh::Session) {
    for _ in 0..5 {
        let Ok(p) = free_local_ports(2) else { continue };
        let a = ZenohArgs::loopback(RUN, vec![tcp_local(p[0])], vec![]);
        let b = ZenohArgs::loopback(RUN, vec![tcp_local(p[1])], vec![tcp_local(p[0])]);
        if let (Ok(a), Ok(b)) = (a.open().await, b.open().await) {
            return (a, b);
        }
    }
    panic!("no loopback sessions in 5 attempts");
}

fn spawn_plant(s: &zenoh::Session, params: Params) -> JoinHandle<anyhow::Result<Outcome>> {
    let cfg = Config {
        topics: Topics::new(RUN).expect("topics"),
        instance: "main".into(),
        model: rail(),
        params,
    };
    wmra_plant::spawn(s, cfg, std::future::pending())
}

/// Answer the plant's states with the safe hold until `stop_after`, then send STOP and keep
/// answering until it ends. The published bytes of every state, by step.
async fn drive(
    node: &Node,
    states: &wmra_bus::Sub<v1::JointState>,
    plant: JoinHandle<anyhow::Result<Outcome>>,
    stop_after: u64,
) -> (Outcome, BTreeMap<u64, Vec<u8>>) {
    let chain = rail();
    let rate = Params::default().hold_deceleration;
    let torque = node.publisher(node.topics().torque()).await.expect("pub");
    let control = node.publisher(node.topics().control()).await.expect("pub");
    let mut seen = BTreeMap::new();
    let mut stopped = false;
    tokio::pin!(plant);
    loop {
        tokio::select! {
            out = &mut plant => {
                let out = out.expect("plant task").expect("plant run");
                return (out, seen);
            }
            r = tokio::time::timeout(T, states.recv_raw()) => {
                let st = r.expect("a state in time").expect("open").expect("decodes");
                // prost encodes deterministically: the bytes the plant put.
                let bytes = wmra_proto::encode(&st);
                let v = valid::joint_state(&st, 5).expect("a valid 5-DOF JointState");
                assert_eq!((st.q.len(), st.qd.len()), (5, 5));
                if !st.applied_tau.is_empty() {
                    assert_eq!(st.applied_tau.len(), 5);
                }
                seen.entry(st.step).or_insert(bytes);
                let tau = wmra_plant::clock::hold_torque(&chain, rate, &ChainState { q: v.q, qd: v.qd });
                torque
                    .put(&v1::TorqueCommand {
                        header: Some(wmra_proto::header_in("dynamics/fake", v.epoch)),
                        step: st.step,
                        tau: tau.iter().copied().collect(),
                        ..Default::default()
                    })
                    .await
                    .expect("put torque");
                if st.step >= stop_after && !stopped {
                    stopped = true;
                    control
                        .put(&v1::ClockControl {
                            header: Some(wmra_proto::header_in("client", v.epoch)),
                            command: v1::ControlCommand::Stop as i32,
                        })
                        .await
                        .expect("put stop");
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_five_dof_plant_runs_checkpoints_and_resumes_over_loopback() {
    let dir = std::env::temp_dir().join(format!("wmra-plant-loopback-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (plant_session, dyn_session) = sessions().await;
    let topics = Topics::new(RUN).expect("topics");
    let b = Node::join(&dyn_session, topics.clone(), "dynamics", "fake")
        .await
        .expect("node");
    let states = b
        .subscriber::<v1::JointState>(topics.state())
        .await
        .expect("sub");
    let node = b.announce().await.expect("announce");
    let params = Params {
        initial_q: Some(INSIDE.to_vec()),
        checkpoint_dir: Some(dir.clone()),
        checkpoint_every: 50,
        epoch: Some(7),
        ..Params::default()
    };

    let first = spawn_plant(&plant_session, params.clone());
    let (out, seen) = tokio::time::timeout(4 * T, drive(&node, &states, first, 120))
        .await
        .expect("the first run ends in time");
    assert!(out.success, "{}", out.reason);
    assert!(out.reason.contains("STOP"), "{}", out.reason);
    assert!(out.last_step >= 120);
    approx::assert_abs_diff_eq!(out.final_state.q, Vector5::from(INSIDE), epsilon = 1e-12);
    let cp = wmra_plant::Checkpoint::read(&wmra_plant::checkpoint::path_in(&dir, RUN))
        .expect("read")
        .expect("a checkpoint");
    assert_eq!(cp.q.len(), 5);
    let k0 = cp.step;
    assert!(
        k0 >= 100 && k0.is_multiple_of(50),
        "checkpoint at step {k0}"
    );

    let resumed = spawn_plant(
        &plant_session,
        Params {
            resume: true,
            ..params
        },
    );
    let (out2, seen2) = tokio::time::timeout(4 * T, drive(&node, &states, resumed, k0 + 10))
        .await
        .expect("the resumed run ends in time");
    assert!(out2.success, "{}", out2.reason);
    assert_eq!(
        seen2.keys().next(),
        Some(&k0),
        "the resumed plant starts at its checkpoint"
    );
    for k in k0..=k0 + 10 {
        if let (Some(a), Some(b)) = (seen.get(&k), seen2.get(&k)) {
            assert_eq!(a, b, "JointState {k}: the same bytes after the resume");
        }
    }
    assert!(seen.contains_key(&(k0 + 10)) && seen2.contains_key(&(k0 + 10)));
    let _ = std::fs::remove_dir_all(&dir);
}
