//! [`Joints`]: one joint vector of the recording, the model's DOF count of numbers
//! (`[theta1, theta2, theta3, y_b or s]`, plus `z_b` with the rail), kept inline so that a
//! record stays `Copy`. It serialises as a JSON array of exactly its entries, so a 4-DOF line
//! is byte for byte what a `[f64; 4]` array serialises to.

use std::fmt;
use std::ops::{Deref, DerefMut};

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use wmra_model::Vector5;

/// A joint vector of `len()` entries (at most [`Joints::MAX`]); reads as a `[f64]` slice.
/// The unused slots are always 0, so `==` compares the entries and the length.
#[derive(Clone, Copy, PartialEq, Default)]
pub struct Joints {
    v: [f64; Joints::MAX],
    len: u8,
}

impl Joints {
    /// Most entries: `[theta1, theta2, theta3, s, z_b]`.
    pub const MAX: usize = 5;

    /// The first `dof` entries of `v` (`dof` is capped at [`Joints::MAX`]).
    pub fn new(v: &Vector5<f64>, dof: usize) -> Self {
        let n = dof.min(Self::MAX);
        let mut out = Self {
            v: [0.0; Self::MAX],
            len: n as u8,
        };
        out.v[..n].copy_from_slice(&v.as_slice()[..n]);
        out
    }

    /// `dof` zeros (`dof` is capped at [`Joints::MAX`]).
    pub fn zeros(dof: usize) -> Self {
        Self {
            v: [0.0; Self::MAX],
            len: dof.min(Self::MAX) as u8,
        }
    }

    /// The entries of `v`; `None` when it has more than [`Joints::MAX`].
    pub fn from_slice(v: &[f64]) -> Option<Self> {
        if v.len() > Self::MAX {
            return None;
        }
        let mut out = Self::zeros(v.len());
        out.v[..v.len()].copy_from_slice(v);
        Some(out)
    }

    /// The entries as a slice.
    pub fn as_slice(&self) -> &[f64] {
        &self.v[..usize::from(self.len)]
    }

    /// The entries in the first slots of a 5-vector, the rest 0 (the model's joint vector).
    pub fn to_vector5(&self) -> Vector5<f64> {
        Vector5::from(self.v)
    }

    /// True when both have the same length and the same bits entry by entry (`-0.0` differs
    /// from `0.0`, a NaN equals itself).
    pub fn same_bits(&self, other: &Joints) -> bool {
        self.len == other.len
            && self
                .iter()
                .zip(other.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

impl Deref for Joints {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        self.as_slice()
    }
}

impl DerefMut for Joints {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.v[..usize::from(self.len)]
    }
}

impl From<[f64; 4]> for Joints {
    fn from(v: [f64; 4]) -> Self {
        let mut out = Self::zeros(4);
        out.v[..4].copy_from_slice(&v);
        out
    }
}

impl From<[f64; 5]> for Joints {
    fn from(v: [f64; 5]) -> Self {
        Self { v, len: 5 }
    }
}

impl<'a> IntoIterator for &'a Joints {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

impl<const N: usize> PartialEq<[f64; N]> for Joints {
    /// The same entries (`==` on each), as many.
    fn eq(&self, other: &[f64; N]) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl fmt::Debug for Joints {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Serialize for Joints {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.len()))?;
        for x in self.iter() {
            seq.serialize_element(x)?;
        }
        seq.end()
    }
}

struct JointsVisitor;

impl<'de> Visitor<'de> for JointsVisitor {
    type Value = Joints;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "an array of at most {} numbers", Joints::MAX)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Joints, A::Error> {
        let mut out = Joints::zeros(0);
        while let Some(x) = seq.next_element::<f64>()? {
            if out.len() == Joints::MAX {
                return Err(de::Error::invalid_length(Joints::MAX + 1, &self));
            }
            out.v[out.len()] = x;
            out.len += 1;
        }
        Ok(out)
    }
}

impl<'de> Deserialize<'de> for Joints {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_seq(JointsVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_like_an_array_and_back() {
        let a = [0.5, -0.0, 1e-300, std::f64::consts::PI];
        let j = Joints::from(a);
        let text = serde_json::to_string(&j).expect("ser");
        assert_eq!(text, serde_json::to_string(&a).expect("ser array"));
        let back: Joints = serde_json::from_str(&text).expect("de");
        assert!(back.same_bits(&j));
        let five = Joints::new(&Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0), 5);
        assert_eq!(
            serde_json::to_string(&five).expect("ser"),
            "[1.0,2.0,3.0,4.0,5.0]"
        );
        assert!(serde_json::from_str::<Joints>("[1,2,3,4,5,6]").is_err());
        let four = Joints::new(&Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0), 4);
        assert_eq!(four.as_slice(), &[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(four.to_vector5(), Vector5::new(1.0, 2.0, 3.0, 4.0, 0.0));
        assert!(!four.same_bits(&five));
        assert_ne!(four, five);
    }
}
