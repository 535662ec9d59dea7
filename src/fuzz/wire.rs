//! Structure-aware mutation of protobuf payloads at the wire level: a valid encoding is split
//! into its fields (tag, wire type, value; length-delimited values that parse as messages are
//! descended into), one field is broken — a double made NaN, ±inf or huge, a varint made 0 or
//! `u64::MAX`, a packed vector given the wrong length, a string made long or not UTF-8, a
//! field deleted, renumbered or repeated thousands of times — and the message is encoded
//! again. The schema comes from the valid seed, so one mutator serves every message type.

use rand::rngs::StdRng;
use rand::Rng;

/// One wire value.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Varint(u64),
    Fixed64(u64),
    Bytes(Vec<u8>),
    Fixed32(u32),
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq)]
struct Field {
    number: u64,
    value: Value,
}

fn read_varint(b: &[u8], i: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*i)?;
        *i += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

fn write_varint(out: &mut Vec<u8>, mut v: u64) {
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return;
        }
        out.push(byte | 0x80);
    }
}

/// Split `b` into fields; `None` unless the whole buffer parses.
fn parse(b: &[u8]) -> Option<Vec<Field>> {
    let mut i = 0;
    let mut fields = Vec::new();
    while i < b.len() {
        let key = read_varint(b, &mut i)?;
        let number = key >> 3;
        if number == 0 {
            return None;
        }
        let value = match key & 7 {
            0 => Value::Varint(read_varint(b, &mut i)?),
            1 => {
                let s = b.get(i..i + 8)?;
                i += 8;
                Value::Fixed64(u64::from_le_bytes(s.try_into().ok()?))
            }
            2 => {
                let n = usize::try_from(read_varint(b, &mut i)?).ok()?;
                let s = b.get(i..i.checked_add(n)?)?;
                i += n;
                Value::Bytes(s.to_vec())
            }
            5 => {
                let s = b.get(i..i + 4)?;
                i += 4;
                Value::Fixed32(u32::from_le_bytes(s.try_into().ok()?))
            }
            _ => return None,
        };
        fields.push(Field { number, value });
    }
    Some(fields)
}

fn encode(fields: &[Field]) -> Vec<u8> {
    let mut out = Vec::new();
    for f in fields {
        let wt = match f.value {
            Value::Varint(_) => 0,
            Value::Fixed64(_) => 1,
            Value::Bytes(_) => 2,
            Value::Fixed32(_) => 5,
        };
        write_varint(&mut out, (f.number << 3) | wt);
        match &f.value {
            Value::Varint(v) => write_varint(&mut out, *v),
            Value::Fixed64(v) => out.extend_from_slice(&v.to_le_bytes()),
            Value::Bytes(b) => {
                write_varint(&mut out, b.len() as u64);
                out.extend_from_slice(b);
            }
            Value::Fixed32(v) => out.extend_from_slice(&v.to_le_bytes()),
        }
    }
    out
}

/// Doubles that break numeric fields.
pub const SPECIAL_F64: [f64; 12] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    f64::MIN,
    1e300,
    -1e20,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    5e-324,
    -1.0,
];

fn special_f64(rng: &mut StdRng) -> f64 {
    if rng.random_bool(0.8) {
        SPECIAL_F64[rng.random_range(0..SPECIAL_F64.len())]
    } else {
        rng.random_range(-1e4..1e4)
    }
}

fn special_varint(rng: &mut StdRng, old: u64) -> u64 {
    match rng.random_range(0..8) {
        0 => 0,
        1 => u64::MAX,
        2 => old.wrapping_add(1),
        3 => old.wrapping_sub(1),
        4 => rng.random_range(0..16),
        5 => 1 << rng.random_range(0..64),
        6 => u64::from(u32::MAX) + 1,
        _ => rng.random(),
    }
}

/// Most copies of a repeated field or vector.
const MAX_REPEAT: usize = 4096;
/// Most bytes one repetition may add (keeps every input under about 1 MB however mutations
/// nest).
const MAX_GROW: usize = 64 * 1024;

fn field_size(f: &Field) -> usize {
    match &f.value {
        Value::Bytes(b) => b.len() + 4,
        _ => 10,
    }
}

fn mutate_bytes(rng: &mut StdRng, b: &mut Vec<u8>, depth: u32) {
    // A sub-message: descend.
    if depth < 6 && !b.is_empty() && rng.random_bool(0.6) {
        if let Some(mut inner) = parse(b) {
            if !inner.is_empty() {
                mutate_fields(rng, &mut inner, depth + 1);
                *b = encode(&inner);
                return;
            }
        }
    }
    // A packed vector of doubles (q, qd, tau, coefficients...).
    if !b.is_empty() && b.len().is_multiple_of(8) && rng.random_bool(0.7) {
        let n = b.len() / 8;
        match rng.random_range(0..4) {
            0 => {
                let i = rng.random_range(0..n) * 8;
                b[i..i + 8].copy_from_slice(&special_f64(rng).to_le_bytes());
            }
            1 => b.truncate((n - 1) * 8),
            2 => b.extend_from_slice(&special_f64(rng).to_le_bytes()),
            _ => {
                let times = rng.random_range(2..(MAX_GROW / b.len()).clamp(2, MAX_REPEAT) + 1);
                let one = b.clone();
                for _ in 1..times {
                    b.extend_from_slice(&one);
                }
            }
        }
        return;
    }
    // A string or opaque bytes.
    match rng.random_range(0..6) {
        0 => b.clear(),
        1 => *b = "x".repeat(rng.random_range(60..6000)).into_bytes(),
        2 => *b = vec![0xff, 0xfe, 0x80, b'a'],
        3 => *b = b"a/b*$".to_vec(),
        4 => {
            let n = rng.random_range(0..64);
            *b = (0..n).map(|_| rng.random()).collect();
        }
        _ => {
            if !b.is_empty() {
                let i = rng.random_range(0..b.len());
                b[i] = rng.random();
            }
        }
    }
}

fn mutate_fields(rng: &mut StdRng, fields: &mut Vec<Field>, depth: u32) {
    if fields.is_empty() || rng.random_bool(0.05) {
        fields.push(Field {
            number: rng.random_range(1..20),
            value: Value::Varint(rng.random()),
        });
        return;
    }
    let i = rng.random_range(0..fields.len());
    match rng.random_range(0..10) {
        // Field-level: delete, repeat (huge repeated fields), renumber, change the wire type.
        0 => {
            fields.remove(i);
        }
        1 => {
            let f = fields[i].clone();
            let most = (MAX_GROW / field_size(&f)).clamp(1, MAX_REPEAT);
            let times = if rng.random_bool(0.2) {
                rng.random_range(1..=most)
            } else {
                rng.random_range(1..4).min(most)
            };
            for _ in 0..times {
                fields.insert(i, f.clone());
            }
        }
        2 => fields[i].number = rng.random_range(1..20),
        3 => {
            fields[i].value = match rng.random_range(0..4) {
                0 => Value::Varint(rng.random()),
                1 => Value::Fixed64(special_f64(rng).to_bits()),
                2 => Value::Bytes(vec![1, 2, 3]),
                _ => Value::Fixed32(rng.random()),
            }
        }
        // Value-level.
        _ => match &mut fields[i].value {
            Value::Varint(v) => *v = special_varint(rng, *v),
            Value::Fixed64(v) => *v = special_f64(rng).to_bits(),
            Value::Fixed32(v) => *v = (special_f64(rng) as f32).to_bits(),
            Value::Bytes(b) => mutate_bytes(rng, b, depth),
        },
    }
}

/// `seed` (a valid encoding) with 1 to 3 fields broken. A seed that does not parse as fields
/// is returned with random bytes appended.
pub fn mutate(rng: &mut StdRng, seed: &[u8]) -> Vec<u8> {
    match parse(seed) {
        Some(mut fields) => {
            for _ in 0..rng.random_range(1..=3) {
                mutate_fields(rng, &mut fields, 0);
            }
            encode(&fields)
        }
        None => {
            let mut v = seed.to_vec();
            v.extend((0..rng.random_range(1..16)).map(|_| rng.random::<u8>()));
            v
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use wmra_proto::v1;

    #[test]
    fn fields_roundtrip_and_mutations_stay_decodable_often() {
        let s = v1::JointState {
            header: Some(wmra_proto::header_in("plant/main", 3)),
            step: 9,
            t: 0.009,
            q: vec![0.1, 0.2, 0.3, 0.4],
            qd: vec![0.0; 4],
            ..Default::default()
        };
        let bytes = wmra_proto::encode(&s);
        let fields = parse(&bytes).expect("parses");
        assert_eq!(encode(&fields), bytes, "bit-exact re-encoding");
        let mut rng = StdRng::seed_from_u64(1);
        let mut decodable = 0;
        let mut changed = 0;
        for _ in 0..1000 {
            let m = mutate(&mut rng, &bytes);
            changed += usize::from(m != bytes);
            decodable += usize::from(wmra_proto::decode::<v1::JointState>(&m).is_ok());
        }
        // Structure-aware: most mutants still decode (they reach the validator), all differ
        // from the seed in most cases.
        assert!(decodable > 500, "{decodable} of 1000 decode");
        assert!(changed > 900, "{changed} of 1000 changed");
    }
}
