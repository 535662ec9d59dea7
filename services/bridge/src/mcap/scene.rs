//! The `/scene` message: the wheelchair and the track of [`crate::scene`] as a
//! `foxglove.SceneUpdate`.

use wmra_model::chain::Chain;
use wmra_proto::foxglove as fx;

use super::{timestamp, ROOT_FRAME};

fn color([r, g, b]: [u8; 3]) -> fx::Color {
    fx::Color {
        r: f64::from(r) / 255.0,
        g: f64::from(g) / 255.0,
        b: f64::from(b) / 255.0,
        a: 1.0,
    }
}

fn pose(center: [f32; 3], rotation: [f32; 4]) -> fx::Pose {
    let [x, y, z] = center.map(f64::from);
    let [qx, qy, qz, qw] = rotation.map(f64::from);
    fx::Pose {
        position: Some(fx::Vector3 { x, y, z }),
        orientation: Some(fx::Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        }),
    }
}

/// The scene of `/scene`: one entity per part of the wheelchair (`wheelchair/<part>`) and
/// the track (`track`), in [`ROOT_FRAME`], shown until replaced.
pub fn scene_update(chain: &Chain) -> fx::SceneUpdate {
    use crate::scene::{Shape, CYLINDER_ALONG_X};
    let identity = [0.0, 0.0, 0.0, 1.0];
    let entity = |id: String| fx::SceneEntity {
        timestamp: Some(timestamp(0)),
        frame_id: ROOT_FRAME.to_string(),
        id,
        ..Default::default()
    };
    let mut entities: Vec<fx::SceneEntity> = crate::scene::wheelchair()
        .into_iter()
        .map(|part| {
            let mut e = entity(format!("wheelchair/{}", part.name));
            match part.shape {
                Shape::Boxes { centers, sizes } => {
                    e.cubes = centers
                        .iter()
                        .zip(&sizes)
                        .map(|(c, s)| fx::CubePrimitive {
                            pose: Some(pose(*c, identity)),
                            size: Some(fx::Vector3 {
                                x: f64::from(s[0]),
                                y: f64::from(s[1]),
                                z: f64::from(s[2]),
                            }),
                            color: Some(color(part.color)),
                        })
                        .collect();
                }
                Shape::Cylinders {
                    centers,
                    length,
                    radius,
                } => {
                    let d = f64::from(2.0 * radius);
                    e.cylinders = centers
                        .iter()
                        .map(|c| fx::CylinderPrimitive {
                            pose: Some(pose(*c, CYLINDER_ALONG_X)),
                            size: Some(fx::Vector3 {
                                x: d,
                                y: d,
                                z: f64::from(length),
                            }),
                            bottom_scale: 1.0,
                            top_scale: 1.0,
                            color: Some(color(part.color)),
                        })
                        .collect();
                }
            }
            e
        })
        .collect();
    let mut track = entity("track".to_string());
    track.lines = vec![fx::LinePrimitive {
        r#type: fx::line_primitive::Type::LineStrip as i32,
        pose: Some(pose([0.0; 3], identity)),
        thickness: 0.012,
        scale_invariant: false,
        points: crate::scene::track_strip(chain)
            .iter()
            .map(|p| fx::Point3 {
                x: f64::from(p[0]),
                y: f64::from(p[1]),
                z: f64::from(p[2]),
            })
            .collect(),
        color: Some(color([120, 120, 130])),
        ..Default::default()
    }];
    entities.push(track);
    fx::SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}
