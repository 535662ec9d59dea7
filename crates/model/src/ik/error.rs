//! [`IkError`]: why a target has no (in-limit) solution.

/// Why a target has no (in-limit) solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// An input is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// The input: `target.x`, `target.y`, `target.z`, `y_b`.
        field: &'static str,
    },
    /// The target is outside the annulus the two links can reach from the shoulder.
    #[error(
        "target is {distance:.6} m from the shoulder, outside the reachable annulus \
         [{min:.6}, {max:.6}] m by {by:.6} m ({:.3} mm)",
        .by * 1e3
    )]
    OutOfReach {
        /// Distance from the shoulder (frame 1 origin) to the target, m. For a track search,
        /// at the track position that misses least.
        distance: f64,
        /// Inner radius `|a2 - a3|`, m.
        min: f64,
        /// Outer radius `a2 + a3`, m.
        max: f64,
        /// How far outside the annulus the target is, m (> 0).
        by: f64,
    },
    /// Reachable, but no branch has every joint within its limits; this is the branch whose
    /// worst joint misses least, and that joint.
    #[error(
        "{joint} = {value:.6} rad ({:.3} deg) is outside its limits [{min:.6}, {max:.6}] rad \
         ([{:.3}, {:.3}] deg) by {:.6} rad ({:.3} deg)",
        .value.to_degrees(), .min.to_degrees(), .max.to_degrees(),
        (.min - .value).max(.value - .max), (.min - .value).max(.value - .max).to_degrees()
    )]
    JointLimit {
        /// `theta1`, `theta2` or `theta3`.
        joint: &'static str,
        /// The joint value (the representative closest to the range), rad.
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
    },
    /// A requested track position is outside the track.
    #[error(
        "y_b = {value:.6} m ({:.1} mm) is outside the track [{min:.6}, {max:.6}] m",
        .value * 1e3
    )]
    Track {
        /// Requested `y_b`, m.
        value: f64,
        /// Track start, m.
        min: f64,
        /// Track end, m.
        max: f64,
    },
    /// The target is reachable from some track position, but at none of them within the joint
    /// limits.
    #[error("no track position gives a solution within the joint limits: {reason}")]
    NoTrackPosition {
        /// The track range searched and the nearest miss.
        reason: String,
    },
}
