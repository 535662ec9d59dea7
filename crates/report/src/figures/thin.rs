//! Deterministic thinning: clouds by a hash of the index (no aliasing), curves by a stride
//! (both ends kept).

/// Largest number of points per curve drawn.
pub(super) const MAX_CURVE: usize = 2_000;
/// Largest number of points of a thick (planned) curve: fewer, longer segments draw cleaner.
pub(super) const MAX_THICK: usize = 150;

/// Deterministic thinning to at most `max` items, without the aliasing of a fixed stride
/// (each index kept or not by a hash).
pub(super) fn thin<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max {
        return v.to_vec();
    }
    let keep = max as f64 / v.len() as f64;
    let threshold = (keep * u64::MAX as f64) as u64;
    v.iter()
        .enumerate()
        .filter(|(i, _)| splitmix(*i as u64) <= threshold)
        .map(|(_, p)| *p)
        .collect()
}

fn splitmix(i: u64) -> u64 {
    let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Thin a curve to at most [`MAX_CURVE`] points (plus the last).
pub(super) fn thin_curve<T: Copy>(v: &[T]) -> Vec<T> {
    thin_to(v, MAX_CURVE)
}

/// Thin a curve by a fixed stride to at most `max` points (plus the last: both ends kept).
pub(super) fn thin_to<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    if v.len() <= max.max(2) {
        return v.to_vec();
    }
    let stride = v.len().div_ceil(max.max(2));
    let mut out: Vec<T> = v.iter().step_by(stride).copied().collect();
    if !(v.len() - 1).is_multiple_of(stride) {
        if let Some(last) = v.last() {
            out.push(*last);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_is_deterministic_and_bounded() {
        let v: Vec<usize> = (0..100_000).collect();
        let a = thin(&v, 1000);
        assert_eq!(a, thin(&v, 1000));
        assert!(a.len() > 800 && a.len() < 1200, "{}", a.len());
        assert_eq!(thin(&v[..10], 1000).len(), 10);
        let c = thin_curve(&v);
        assert!(c.len() <= MAX_CURVE + 1);
        assert_eq!(c.first(), Some(&0));
        assert_eq!(c.last(), Some(&99_999));
    }
}
