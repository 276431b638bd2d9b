//! The CPU reference of shaders/deform.wgsl, written for speed: vertices in chunks across
//! threads (rayon), and inside a chunk up to `LANES` frames at once, so each vertex's weights
//! are read once per batch and the frame loop runs in SIMD lanes (deltas and head poses are
//! transposed to frame-minor arrays for that).

use super::frames::{FrameBatch, HeadRig};
use super::Influences;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use rayon::prelude::*;

/// Frames processed together per vertex.
const LANES: usize = 16;
/// Vertices per task.
const CHUNK: usize = 2048;

/// One block of up to LANES frames, transposed: `dx[m * LANES + f]`, rotation rows `r[i][f]`,
/// and `t` the translation with the pivot folded in (R(p − c) + c + t = Rp + (c − Rc + t)).
struct Block {
    frames: usize,
    dx: Vec<f32>,
    dy: Vec<f32>,
    dz: Vec<f32>,
    r: [[f32; LANES]; 9],
    t: [[f32; LANES]; 3],
}

fn block(batch: &FrameBatch, first: usize, head_motion: bool, pivot: [f32; 3]) -> Block {
    let frames = (batch.frames() - first).min(LANES);
    let m = batch.markers;
    let mut b = Block {
        frames,
        dx: vec![0.0; m * LANES],
        dy: vec![0.0; m * LANES],
        dz: vec![0.0; m * LANES],
        r: [[0.0; LANES]; 9],
        t: [[0.0; LANES]; 3],
    };
    for f in 0..LANES {
        for i in 0..3 {
            b.r[i * 4][f] = 1.0;
        }
    }
    for f in 0..frames {
        for j in 0..m {
            let d = batch.deltas[(first + f) * m + j];
            b.dx[j * LANES + f] = d[0];
            b.dy[j * LANES + f] = d[1];
            b.dz[j * LANES + f] = d[2];
        }
        if head_motion {
            let pose = batch.head[first + f];
            let q = glam::Quat::from_array(pose.rotation);
            let rm = glam::Mat3::from_quat(q).transpose(); // rows as columns
            for (i, row) in [rm.x_axis, rm.y_axis, rm.z_axis].iter().enumerate() {
                b.r[3 * i][f] = row.x;
                b.r[3 * i + 1][f] = row.y;
                b.r[3 * i + 2][f] = row.z;
            }
            let c = glam::Vec3::from(pivot);
            let shift =
                c - glam::Mat3::from_quat(q) * c + glam::Vec3::from_slice(&pose.translation[..3]);
            for i in 0..3 {
                b.t[i][f] = shift[i];
            }
        }
    }
    b
}

/// Output rows written by disjoint vertex chunks of every frame at once.
#[derive(Clone, Copy)]
struct Out(*mut [f32; 3]);
// SAFETY: each task writes only indices f * V + v of its own vertex chunk; no two tasks share one.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// The deformed positions of every frame of `batch`: `out[f * V + v]` (shaders/deform.wgsl
/// `positions`).
pub fn positions(
    base: &[[f32; 3]],
    influences: &Influences,
    rig: &HeadRig,
    batch: &FrameBatch,
    amplify: f32,
    head_motion: bool,
    out: &mut [[f32; 3]],
) {
    let v_count = base.len();
    assert_eq!(
        out.len(),
        v_count * batch.frames(),
        "output holds frames × vertices"
    );
    let k = influences.k;
    let sink = Out(out.as_mut_ptr());
    let pivot = rig.pivot;
    let mut first = 0;
    while first < batch.frames() {
        let b = block(batch, first, head_motion, pivot);
        (0..v_count.div_ceil(CHUNK)).into_par_iter().for_each(|c| {
            let vs = c * CHUNK..((c + 1) * CHUNK).min(v_count);
            let job = Job {
                base,
                influences,
                heads: &rig.weights,
                amplify,
                head_motion,
                k,
                first,
                v_count,
            };
            #[cfg(target_arch = "x86_64")]
            {
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                    // SAFETY: the features were just detected.
                    unsafe { job.run_avx2(&b, vs, sink) };
                    return;
                }
            }
            job.run(&b, vs, sink);
        });
        first += b.frames;
    }
}

struct Job<'a> {
    base: &'a [[f32; 3]],
    influences: &'a Influences,
    heads: &'a [f32],
    amplify: f32,
    head_motion: bool,
    k: usize,
    first: usize,
    v_count: usize,
}

impl Job<'_> {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(&self, b: &Block, vs: std::ops::Range<usize>, sink: Out) {
        self.run(b, vs, sink)
    }

    #[inline(always)]
    fn run(&self, b: &Block, vs: std::ops::Range<usize>, sink: Out) {
        let k = self.k;
        for v in vs {
            let (mut ax, mut ay, mut az) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
            for s in v * k..(v + 1) * k {
                let w = self.influences.weights[s];
                let m = self.influences.markers[s] as usize * LANES;
                let (x, y, z) = (
                    &b.dx[m..m + LANES],
                    &b.dy[m..m + LANES],
                    &b.dz[m..m + LANES],
                );
                for f in 0..LANES {
                    ax[f] += w * x[f];
                    ay[f] += w * y[f];
                    az[f] += w * z[f];
                }
            }
            let p = self.base[v];
            for f in 0..LANES {
                ax[f] = p[0] + self.amplify * ax[f];
                ay[f] = p[1] + self.amplify * ay[f];
                az[f] = p[2] + self.amplify * az[f];
            }
            if self.head_motion {
                let h = self.heads[v];
                for f in 0..LANES {
                    let (x, y, z) = (ax[f], ay[f], az[f]);
                    let r = |i: usize| b.r[i][f];
                    let mx = r(0) * x + r(1) * y + r(2) * z + b.t[0][f];
                    let my = r(3) * x + r(4) * y + r(5) * z + b.t[1][f];
                    let mz = r(6) * x + r(7) * y + r(8) * z + b.t[2][f];
                    ax[f] += h * (mx - ax[f]);
                    ay[f] += h * (my - ay[f]);
                    az[f] += h * (mz - az[f]);
                }
            }
            for f in 0..b.frames {
                // SAFETY: v lies in this task's chunk (see `Out`), f < frames of the batch.
                unsafe {
                    *sink.0.add((self.first + f) * self.v_count + v) = [ax[f], ay[f], az[f]];
                }
            }
        }
    }
}

/// Normals and tangents of one deformed frame (shaders/deform.wgsl `face_normals` and
/// `vertex_normals`): area-weighted face normals and UV tangents, gathered over each vertex's
/// triangles (welded across seams), the tangent made orthogonal to the normal, w = 1.
pub fn normals(
    mesh: &Mesh,
    topo: &Topology,
    positions: &[[f32; 3]],
    normals: &mut [[f32; 3]],
    tangents: &mut [[f32; 4]],
) {
    use glam::{Vec2, Vec3};
    let uv = |i: u32| {
        mesh.uvs
            .as_ref()
            .map_or(Vec2::ZERO, |u| Vec2::from(u[i as usize]))
    };
    let faces: Vec<(Vec3, Vec3)> = mesh
        .triangles
        .par_iter()
        .map(|t| {
            let p = |i: usize| Vec3::from(positions[t[i] as usize]);
            let (e1, e2) = (p(1) - p(0), p(2) - p(0));
            let n = e1.cross(e2);
            let (d1, d2) = (uv(t[1]) - uv(t[0]), uv(t[2]) - uv(t[0]));
            let det = d1.x * d2.y - d2.x * d1.y;
            let tangent = if det.abs() > 1e-20 {
                (e1 * d2.y - e2 * d1.y) * det.signum()
            } else {
                Vec3::ZERO
            };
            (n, tangent)
        })
        .collect();
    normals
        .par_iter_mut()
        .zip(tangents.par_iter_mut())
        .enumerate()
        .for_each(|(v, (n_out, t_out))| {
            let (mut n, mut t) = (Vec3::ZERO, Vec3::ZERO);
            for &tri in topo.triangles_of(v as u32) {
                n += faces[tri as usize].0;
                t += faces[tri as usize].1;
            }
            let len = n.length();
            if len > 0.0 {
                n /= len;
            }
            t -= n * n.dot(t);
            let tl = t.length();
            if tl > 0.0 {
                t /= tl;
            }
            *n_out = n.to_array();
            *t_out = [t.x, t.y, t.z, 1.0];
        });
}

/// Compression rates of eq. 8.33 per frame and pair: clamp(s |d0 − df| / d0, 0, 1), from the
/// markers' rest positions on the mesh and their displacements (`pairs`: marker a, marker b).
pub fn compression(
    rest: &[[f32; 3]],
    batch: &FrameBatch,
    pairs: &[[u32; 2]],
    amplify: f32,
    scale: f32,
) -> Vec<f32> {
    use glam::Vec3;
    let m = batch.markers;
    let mut out = Vec::with_capacity(batch.frames() * pairs.len());
    for f in 0..batch.frames() {
        for &[a, b] in pairs {
            let at = |i: u32| {
                Vec3::from(rest[i as usize])
                    + amplify * Vec3::from(batch.deltas[f * m + i as usize])
            };
            let d0 = Vec3::from(rest[a as usize]).distance(Vec3::from(rest[b as usize]));
            let df = at(a).distance(at(b));
            out.push(if d0 > 0.0 {
                (scale * (d0 - df).abs() / d0).clamp(0.0, 1.0)
            } else {
                0.0
            });
        }
    }
    out
}
