//! A rig as the deformation engine runs it: p = rest + Σ_s w_s t_s(v) is one skinning pass when
//! each target becomes three virtual markers, one per axis, whose displacement is (w_s c_s, 0, 0),
//! (0, w_s c_s, 0), (0, 0, w_s c_s) and whose weight at vertex v is that axis of t_s(v) / c_s
//! (c_s the target's largest delta component, so every weight lies in [−1, 1]). The engine's GPU
//! and CPU paths then pose the rig exactly, with the head pose, normals and the renderer as for
//! any binding: the real-time path for rigged avatars (`view --rig`).

use crate::deform::Influences;
use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// The rig's targets as virtual markers and influences.
#[derive(Clone, Debug, PartialEq)]
pub struct RigDrive {
    /// Virtual marker names: `{target}.x`, `.y`, `.z` per target.
    pub marker_names: Vec<String>,
    /// Per vertex, a slot for each non-zero axis of each target that moves it.
    pub influences: Influences,
    /// c_s per target, mesh units.
    scale: Vec<f32>,
}

impl RigDrive {
    /// The drive of `mesh`'s morph targets.
    pub fn new(mesh: &Mesh) -> Result<RigDrive> {
        if mesh.morph_targets.is_empty() {
            return Err(Error::invalid(
                "rig",
                format!("mesh '{}' has no morph targets (blendshapes)", mesh.name),
            ));
        }
        let scale: Vec<f32> = mesh
            .morph_targets
            .iter()
            .map(|t| {
                let c = t
                    .position_deltas
                    .iter()
                    .flatten()
                    .fold(0.0f32, |m, d| m.max(d.abs()));
                if c > 0.0 {
                    c
                } else {
                    1.0
                }
            })
            .collect();
        let v = mesh.vertex_count();
        let slots = |vertex: usize| {
            mesh.morph_targets
                .iter()
                .enumerate()
                .flat_map(move |(s, t)| {
                    (0..3).filter_map(move |a| {
                        let d = t.position_deltas[vertex][a];
                        (d != 0.0).then_some(((3 * s + a) as u32, d))
                    })
                })
        };
        let k = (0..v).map(|i| slots(i).count()).max().unwrap_or(0).max(1);
        let mut markers = vec![0u32; v * k];
        let mut weights = vec![0f32; v * k];
        for i in 0..v {
            for (slot, (m, d)) in slots(i).enumerate() {
                markers[i * k + slot] = m;
                weights[i * k + slot] = d / scale[m as usize / 3];
            }
        }
        Ok(RigDrive {
            marker_names: mesh
                .morph_targets
                .iter()
                .flat_map(|t| ["x", "y", "z"].map(|a| format!("{}.{a}", t.name)))
                .collect(),
            influences: Influences {
                k,
                markers,
                weights,
            },
            scale,
        })
    }

    /// Virtual markers (three per target).
    pub fn markers(&self) -> usize {
        self.marker_names.len()
    }

    /// The virtual markers' displacements for target weights `weights` (one per target) into
    /// `out` (`markers()` of them).
    pub fn deltas(&self, weights: &[f64], out: &mut [[f32; 3]]) {
        debug_assert_eq!(out.len(), 3 * weights.len());
        for (s, (&w, c)) in weights.iter().zip(&self.scale).enumerate() {
            let d = w as f32 * c;
            out[3 * s] = [d, 0.0, 0.0];
            out[3 * s + 1] = [0.0, d, 0.0];
            out[3 * s + 2] = [0.0, 0.0, d];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deform::frames::{FrameBatch, HeadPose, HeadRig};
    use crate::deform::RunOptions;
    use crate::mesh::MorphTarget;

    #[test]
    fn the_engine_poses_the_rig_exactly_through_the_drive() {
        let mesh = Mesh {
            name: "rig".into(),
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            morph_targets: vec![
                MorphTarget {
                    name: "a".into(),
                    position_deltas: vec![[0.1, 0.0, 0.0], [0.0, -0.3, 0.2], [0.0; 3]],
                },
                MorphTarget {
                    name: "b".into(),
                    position_deltas: vec![[0.0, 0.05, 0.0], [0.4, 0.0, 0.0], [0.0, 0.0, -2.0]],
                },
            ],
            ..Mesh::default()
        };
        let drive = RigDrive::new(&mesh).unwrap();
        assert_eq!(drive.markers(), 6);
        assert!(drive.influences.weights.iter().all(|w| w.abs() <= 1.0));
        let weights = [0.7, 0.25];
        let mut deltas = vec![[0.0; 3]; 6];
        drive.deltas(&weights, &mut deltas);
        let batch = FrameBatch {
            markers: 6,
            deltas,
            head: vec![HeadPose::IDENTITY],
        };
        let rig = HeadRig {
            pivot: [0.0; 3],
            weights: vec![1.0; 3],
        };
        let mut out = vec![[0.0f32; 3]; 3];
        crate::deform::cpu::positions(
            &mesh.positions,
            &drive.influences,
            &rig,
            &batch,
            RunOptions::positions(1.0, false),
            &mut out,
        );
        let want = mesh.posed(&weights.map(|w| w as f32));
        for (a, b) in out.iter().zip(&want) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6, "{out:?} != {want:?}");
            }
        }
    }
}
