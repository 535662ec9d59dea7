//! The plant's side of the bus: its subscriptions and publishers ([`Io`]), and the carrying
//! out of what the core ([`crate::core::Plant`]) decided: publishing, writing the checkpoint,
//! injected delays, answering history queries.

use std::collections::HashMap;
use std::path::PathBuf;

use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use wmra_bus::{EventSpec, Liveness, Node, Pub, Sub};
use wmra_proto::v1;

use crate::core::{Output, Plant};
use crate::Outcome;

/// The plant's subscriptions and publishers.
pub(crate) struct Io {
    pub(crate) node: Node,
    pub(crate) torque: Sub<v1::TorqueCommand>,
    pub(crate) goal: Sub<v1::Goal>,
    pub(crate) control: Sub<v1::ClockControl>,
    pub(crate) state_pub: Pub,
    /// The recorder's droppable copy of each state (`record/state`).
    pub(crate) record_pub: Pub,
    /// One publisher per planner addressed so far (`admission/<planner>`).
    pub(crate) admission_pubs: HashMap<String, Pub>,
    pub(crate) clock_pub: Pub,
    pub(crate) dynamics: Liveness,
    pub(crate) planners: Liveness,
    pub(crate) queryable: Queryable<FifoChannelHandler<Query>>,
    /// The checkpoint file, when checkpointing.
    pub(crate) checkpoint: Option<PathBuf>,
    /// The `wait_for` services, watched (the end of the run waits for a missing one).
    pub(crate) waited_for: Vec<(String, Liveness)>,
    /// Set once a bridge says `record_complete` of this run's epoch (on `event/bridge`).
    pub(crate) recorded: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// The subscriber that sets [`Io::recorded`].
    pub(crate) _recorded_sub: Option<zenoh::pubsub::Subscriber<()>>,
}

impl Io {
    /// Carry out `outputs` in order; `Some` when the run is over.
    pub(crate) async fn apply(
        &mut self,
        plant: &Plant,
        outputs: Vec<Output>,
    ) -> anyhow::Result<Option<Outcome>> {
        for o in outputs {
            match o {
                Output::Admission { planner, msg } => {
                    if !self.admission_pubs.contains_key(&planner) {
                        let key = self.node.topics().admission(&planner);
                        let p = self.node.publisher(key).await?;
                        self.admission_pubs.insert(planner.clone(), p);
                    }
                    if let Some(p) = self.admission_pubs.get(&planner) {
                        p.put(&msg).await?;
                    }
                }
                Output::State(view) => {
                    let msg = view.to_message(plant.header().clone(), plant.clock().dof());
                    let bytes = wmra_proto::encode(&msg);
                    self.state_pub.put_bytes(bytes.clone()).await?;
                    self.record_pub.put_bytes(bytes).await?
                }
                Output::Clock(msg) => self.clock_pub.put(&msg).await?,
                Output::Event(e) => self.node.event(e).await,
                Output::Checkpoint { checkpoint, t } => self.save_checkpoint(&checkpoint, t).await,
                Output::Sleep(d) => tokio::time::sleep(d).await,
                Output::End(outcome) => return Ok(Some(*outcome)),
            }
        }
        Ok(None)
    }

    /// Write a checkpoint (when checkpointing). A failure is an error Event: the run goes on,
    /// but could not be resumed from here.
    async fn save_checkpoint(&self, cp: &crate::Checkpoint, t: f64) {
        let Some(path) = &self.checkpoint else {
            return;
        };
        if let Err(e) = cp.write(path) {
            self.node
                .event(
                    EventSpec::error(
                        "checkpoint_failed",
                        format!(
                            "{e}: the run goes on, but cannot be resumed from step {}",
                            cp.step
                        ),
                    )
                    .at(cp.step, t),
                )
                .await;
        }
    }

    /// Answer a `state/history` query: the steps from `from=<step>` on, in chunks. The steps
    /// are taken here; encoding and sending them is a task of its own, so a recorder catching
    /// up on many steps does not hold up the step loop.
    pub(crate) async fn answer_history(&self, plant: &Plant, q: Query) {
        let key = self.node.topics().state_history();
        let slice = match crate::history::from_parameter(q.parameters().as_str()) {
            Ok(from) => plant
                .history()
                .map(|h| h.slice(plant.header(), from))
                .ok_or_else(|| "this plant keeps no step history".to_string()),
            Err(why) => Err(why),
        };
        // Copying, encoding and sending thousands of steps takes milliseconds: on a thread of
        // its own, never in the step loop nor on a worker it may need.
        tokio::task::spawn_blocking(move || {
            use zenoh::Wait as _;
            match slice {
                Ok(slice) => {
                    for r in slice.into_replies() {
                        if let Err(e) = q.reply(key.clone(), wmra_proto::encode(&r)).wait() {
                            tracing::warn!("{key}: reply failed: {e}");
                        }
                    }
                }
                Err(why) => {
                    if let Err(e) = q.reply_err(why).wait() {
                        tracing::warn!("{key}: error reply failed: {e}");
                    }
                }
            }
        });
    }
}
