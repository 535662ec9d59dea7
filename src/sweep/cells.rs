//! The CSV cells of each kind of swept value: a number or name in one column, a point
//! `[x, y, z]` in three (`key_x`, `key_y`, `key_z`), a per-coordinate gain in four (`key_theta1`
//! ... `key_y_b`), a list of via points in one (`"x y z; x y z"`).

use std::path::PathBuf;

use wmra_planner::Timing;

use super::spec::{PathName, PolicyName};

/// One CSV cell (or several) of a swept value.
pub trait Cells {
    /// The column names of key `key`.
    fn names(key: &str) -> Vec<String> {
        vec![key.to_string()]
    }
    /// The cells of a value (`None`: not set, empty cells).
    fn cells(v: Option<&Self>) -> Vec<String>;
}

fn one<T>(v: Option<&T>, f: impl Fn(&T) -> String) -> Vec<String> {
    vec![v.map(f).unwrap_or_default()]
}

impl Cells for f64 {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |x| x.to_string())
    }
}
impl Cells for u32 {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |x| x.to_string())
    }
}
impl Cells for u64 {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |x| x.to_string())
    }
}
impl Cells for bool {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |x| x.to_string())
    }
}
impl Cells for [f64; 3] {
    fn names(key: &str) -> Vec<String> {
        ["x", "y", "z"]
            .iter()
            .map(|c| format!("{key}_{c}"))
            .collect()
    }
    fn cells(v: Option<&Self>) -> Vec<String> {
        (0..3)
            .map(|i| v.map(|a| a[i].to_string()).unwrap_or_default())
            .collect()
    }
}
impl Cells for [f64; 4] {
    fn names(key: &str) -> Vec<String> {
        wmra_model::JOINT_NAMES
            .iter()
            .map(|c| format!("{key}_{c}"))
            .collect()
    }
    fn cells(v: Option<&Self>) -> Vec<String> {
        (0..4)
            .map(|i| v.map(|a| a[i].to_string()).unwrap_or_default())
            .collect()
    }
}
impl Cells for Vec<[f64; 3]> {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |pts| {
            pts.iter()
                .map(|p| format!("{} {} {}", p[0], p[1], p[2]))
                .collect::<Vec<_>>()
                .join("; ")
        })
    }
}
impl Cells for PathBuf {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |p| p.display().to_string())
    }
}
impl Cells for PathName {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |p| format!("{p:?}").to_lowercase())
    }
}
impl Cells for PolicyName {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |p| format!("{p:?}").to_lowercase())
    }
}
impl Cells for Timing {
    fn cells(v: Option<&Self>) -> Vec<String> {
        one(v, |p| format!("{p:?}").to_lowercase())
    }
}
