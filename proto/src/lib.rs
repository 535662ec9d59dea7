//! `wmra-proto`: the contract between wmra services — the messages they exchange over Zenoh,
//! the one table of key expressions, and the one definition of a valid message.
//!
//! - [`v1`]: the prost types generated from `proto/wmra/v1/wmra.proto` (Goal, Admission,
//!   PlanResult, JointState, TorqueCommand, Event, ClockStatus, ClockControl).
//! - [`topics`]: every key expression, namespaced by a run id. No service writes a key string
//!   of its own.
//! - [`valid`]: the validator of each message (what every receiver checks, returning plain
//!   vectors; a PlanResult's trajectory is checked by `wmra-wire`), the default planner name and [`valid::effective_planner`].
//! - [`check`]: the field checks the validators are made of (vector lengths, finiteness,
//!   goal bounds), with errors naming the field and the bound.
//!
//! [`decode`] checks the schema version; the validators check the fields.

/// Generated message types (package `wmra.v1`).
#[allow(
    missing_docs,
    clippy::all,
    clippy::pedantic,
    missing_debug_implementations
)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/wmra.v1.rs"));
}

pub mod check;
pub mod topics;
pub mod valid;

/// The schema version this build speaks; every message's `Header.schema` must equal it.
/// 2: one-way goal flow (Admission), run epochs, goal status on TorqueCommand.
pub const SCHEMA_VERSION: u32 = 2;

/// A header for a message published by `source` outside any run (epoch 0).
pub fn header(source: &str) -> v1::Header {
    header_in(source, 0)
}

/// A header for a message published by `source` in run generation `epoch`.
pub fn header_in(source: &str, epoch: u64) -> v1::Header {
    v1::Header {
        schema: SCHEMA_VERSION,
        source: source.to_string(),
        epoch,
    }
}

/// The epoch of a message's header (0 when absent).
pub fn epoch_of<T: Headed>(msg: &T) -> u64 {
    msg.header().map_or(0, |h| h.epoch)
}

/// Messages that carry a [`v1::Header`].
pub trait Headed: prost::Message + Default {
    /// Name used in errors and logs, e.g. `JointState`.
    const NAME: &'static str;
    /// The header, if present.
    fn header(&self) -> Option<&v1::Header>;
}

macro_rules! headed {
    ($($t:ident),*) => {$(
        impl Headed for v1::$t {
            const NAME: &'static str = stringify!($t);
            fn header(&self) -> Option<&v1::Header> {
                self.header.as_ref()
            }
        }
    )*};
}
headed!(
    Goal,
    Admission,
    PlanResult,
    JointState,
    TorqueCommand,
    Event,
    ClockStatus,
    ClockControl,
    PlannerInfo,
    StateHistory
);

/// Why a received payload was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not a valid protobuf encoding of the expected message.
    #[error("{message}: not a valid protobuf encoding: {detail}")]
    Malformed {
        /// Expected message type.
        message: &'static str,
        /// prost's error text.
        detail: String,
    },
    /// The message has no header.
    #[error("{message}.header is missing (schema {expected} expected)")]
    MissingHeader {
        /// Message type.
        message: &'static str,
        /// The schema this build speaks.
        expected: u32,
    },
    /// The header's schema version is not ours.
    #[error("{message}.header.schema = {got}, this build speaks schema {expected}")]
    Schema {
        /// Message type.
        message: &'static str,
        /// Version received.
        got: u32,
        /// The schema this build speaks.
        expected: u32,
    },
    /// The message was put on a wildcard key expression (e.g. `wmra/**`), which Zenoh delivers
    /// to every subscriber it matches; wmra producers put on concrete keys only.
    #[error("{message} put on the wildcard key {key:?}: only concrete keys are accepted")]
    WildcardKey {
        /// Message type.
        message: &'static str,
        /// The key it was put on.
        key: String,
    },
}

impl DecodeError {
    /// A short machine-readable code for Events.
    pub fn code(&self) -> &'static str {
        match self {
            DecodeError::Malformed { .. } => "decode_error",
            DecodeError::MissingHeader { .. } | DecodeError::Schema { .. } => "schema_mismatch",
            DecodeError::WildcardKey { .. } => "wildcard_key",
        }
    }
}

/// Decode `bytes` as `T` and check its schema version.
pub fn decode<T: Headed>(bytes: &[u8]) -> Result<T, DecodeError> {
    let msg = T::decode(bytes).map_err(|e| DecodeError::Malformed {
        message: T::NAME,
        detail: e.to_string(),
    })?;
    match msg.header() {
        None => Err(DecodeError::MissingHeader {
            message: T::NAME,
            expected: SCHEMA_VERSION,
        }),
        Some(h) if h.schema != SCHEMA_VERSION => Err(DecodeError::Schema {
            message: T::NAME,
            got: h.schema,
            expected: SCHEMA_VERSION,
        }),
        Some(_) => Ok(msg),
    }
}

/// Encode a message to bytes.
pub fn encode<T: prost::Message>(msg: &T) -> Vec<u8> {
    msg.encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_schema_check() {
        let s = v1::JointState {
            header: Some(header("plant")),
            step: 7,
            t: 0.007,
            q: vec![0.1, 0.2, 0.3, 0.4],
            qd: vec![0.0; 4],
            tool: None,
            admitted_goals: vec![],
            applied_tau: Vec::new(),
            latest_goal: None,
        };
        let back: v1::JointState = decode(&encode(&s)).expect("decodes");
        assert_eq!(back, s);

        let mut wrong = s.clone();
        wrong.header = Some(v1::Header {
            schema: 99,
            source: "x".into(),
            epoch: 0,
        });
        let err = decode::<v1::JointState>(&encode(&wrong)).expect_err("schema refused");
        assert_eq!(err.code(), "schema_mismatch");
        assert!(err.to_string().contains("schema = 99"), "{err}");

        let mut none = s;
        none.header = None;
        assert!(matches!(
            decode::<v1::JointState>(&encode(&none)),
            Err(DecodeError::MissingHeader { .. })
        ));
    }

    #[test]
    fn garbage_is_refused_not_panicking() {
        for bytes in [&b"\xff\xff\xff\xff"[..], b"hello world", &[0x0a, 0x80]] {
            let r = decode::<v1::Goal>(bytes);
            assert!(r.is_err(), "{bytes:?}");
        }
    }
}
