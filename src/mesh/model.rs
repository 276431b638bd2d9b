//! The mesh model: one mesh's vertices in the file's own order, in world space.

/// A morph target (blendshape): per-vertex position deltas in world space.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphTarget {
    /// Target name from `mesh.extras.targetNames`, else "target{i}".
    pub name: String,
    /// Position change of each vertex at full weight, in mesh vertex order.
    pub position_deltas: Vec<[f32; 3]>,
}

/// A triangle mesh. Vertex order is the file's own (glTF accessor order, primitives
/// concatenated in file order; OBJ `v` order): loaders never weld or reorder, so correspondence
/// files and `.npy` outputs stay valid across tools. Positions and normals are in world space
/// (node transforms applied).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Mesh {
    /// Node or mesh name (glTF), `o` name or file stem (OBJ).
    pub name: String,
    /// Vertex positions in world space, in file order.
    pub positions: Vec<[f32; 3]>,
    /// Per-vertex normals in world space; `None` unless every vertex has one.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Per-vertex texture coordinates; `None` unless every vertex has one.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Morph targets (blendshapes) of the mesh; empty if it has none.
    pub morph_targets: Vec<MorphTarget>,
}

impl Mesh {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    /// The positions with the morph targets added at `weights` (one per target, in order;
    /// missing ones count as 0).
    pub fn posed(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let mut out = self.positions.clone();
        for (target, &w) in self.morph_targets.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for (p, d) in out.iter_mut().zip(&target.position_deltas) {
                for k in 0..3 {
                    p[k] += w * d[k];
                }
            }
        }
        out
    }

    /// Axis-aligned bounds (min, max); zeros for an empty mesh.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        if self.positions.is_empty() {
            return ([0.0; 3], [0.0; 3]);
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        (lo, hi)
    }

    /// Whether the triangles face inward: their area-weighted normals point, on the whole,
    /// towards the middle of the mesh rather than away from it (a head exported with its
    /// winding flipped; an open face scan's middle lies behind the face, so it counts too).
    pub fn faces_inward(&self) -> bool {
        let (lo, hi) = self.bounds();
        let mid = (glam::Vec3::from(lo) + glam::Vec3::from(hi)).as_dvec3() * 0.5;
        let at = |v: u32| glam::Vec3::from(self.positions[v as usize]).as_dvec3();
        let outward: f64 = self
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(at);
                (b - a).cross(c - a).dot((a + b + c) / 3.0 - mid)
            })
            .sum();
        outward < 0.0
    }
}
