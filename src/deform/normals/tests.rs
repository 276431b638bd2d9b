//! Tests of `Normals`: every kernel against the one-frame pass and the definition.

use super::*;
use glam::Vec3;

/// A w × w grid in the xy plane, its UVs u = ±x, v = y.
fn grid(w: u32, u_sign: f32) -> Mesh {
    let id = |x: u32, y: u32| y * (w + 1) + x;
    let mut m = Mesh::default();
    let mut uvs = Vec::new();
    for y in 0..=w {
        for x in 0..=w {
            m.positions.push([x as f32, y as f32, 0.0]);
            uvs.push([u_sign * x as f32, y as f32]);
        }
    }
    for y in 0..w {
        for x in 0..w {
            m.triangles.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
            m.triangles.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
        }
    }
    m.uvs = Some(uvs);
    m
}

/// Every batch path this processor runs: block by block one frame at a time, then each
/// lane kernel, with its name.
fn batch_kernels() -> Vec<(Option<LaneKernel>, &'static str)> {
    let kernels = vec![(None, "one frame at a time")];
    #[cfg(target_arch = "x86_64")]
    let kernels = kernels
        .into_iter()
        .chain(
            lanes::Kernel::available()
                .into_iter()
                .map(|k| (Some(k), k.name())),
        )
        .collect();
    kernels
}

/// Runs `all` (whole frames of `v` vertices) as one batch through each of `batch_kernels`
/// and frame by frame, asserts both give the same bits (naming the kernel and the first
/// vertex that differs) and returns the last kernel's normals.
fn batch_equals_one_frame_at_a_time(
    normals: &mut Normals,
    all: &[[f32; 3]],
    v: usize,
) -> Vec<[f32; 3]> {
    let mut last = Vec::new();
    for (kernel, name) in batch_kernels() {
        eprintln!("batch kernel: {name}");
        last = batch_by_equals_one_frame_at_a_time(normals, kernel, name, all, v);
    }
    last
}

/// `batch_equals_one_frame_at_a_time` for one kernel.
fn batch_by_equals_one_frame_at_a_time(
    normals: &mut Normals,
    kernel: Option<LaneKernel>,
    name: &str,
    all: &[[f32; 3]],
    v: usize,
) -> Vec<[f32; 3]> {
    // NaN-filled, so a kernel that skips a frame, a tile or a block shows.
    let (mut n, mut t) = (
        vec![[f32::NAN; 3]; all.len()],
        vec![[f32::NAN; 4]; all.len()],
    );
    let lanes_ran = normals.frames_by(kernel, all, &mut n, &mut t);
    assert_eq!(lanes_ran, kernel.is_some(), "{name}: the lanes ran");
    let (mut n1, mut t1) = (vec![[0.0; 3]; v], vec![[0.0; 4]; v]);
    // The first vertex whose bits differ, if any.
    let first_off = |a: &[f32], b: &[f32], width: usize| {
        let bits = |x: &f32| x.to_bits();
        a.iter()
            .map(bits)
            .zip(b.iter().map(bits))
            .position(|(x, y)| x != y)
            .map(|i| i / width)
    };
    for f in 0..all.len() / v {
        let frame = f * v..(f + 1) * v;
        normals.frame(&all[frame.clone()], &mut n1, &mut t1);
        let off = first_off(n[frame.clone()].as_flattened(), n1.as_flattened(), 3);
        assert_eq!(
            off, None,
            "{name}: normals of frame {f} differ from vertex {off:?} on"
        );
        let off = first_off(t[frame.clone()].as_flattened(), t1.as_flattened(), 4);
        assert_eq!(
            off, None,
            "{name}: tangents of frame {f} differ from vertex {off:?} on"
        );
    }
    n
}

/// 37 frames of the embedded head (two groups of sixteen and five more; its 9 279 vertices
/// end in a short tile), each bent by its own smooth field, one with a patch collapsed to a
/// point (zero-length normals): the batch equals one frame at a time bit for bit, whichever
/// kernel the processor runs.
#[test]
fn a_batch_of_frames_equals_one_frame_at_a_time_bit_for_bit() {
    let mesh = crate::mesh::load_mesh(&crate::defaults::asset("assets/LeePerrySmith.glb"), None)
        .expect("the embedded head");
    let topo = Topology::new(&mesh);
    let v = mesh.vertex_count();
    let frames = 37;
    let mut all = Vec::with_capacity(frames * v);
    for f in 0..frames {
        let a = 0.02 * (f as f32 + 1.0);
        all.extend(mesh.positions.iter().map(|p| {
            let w = (p[0] * 9.0 + f as f32).sin() * (p[1] * 7.0).cos();
            let p = [
                p[0] + a * w,
                p[1] - a * w * w,
                p[2] + a * (p[0] * p[1] * 40.0).sin(),
            ];
            if f == 20 && p[1] > 0.2 {
                [0.0, 0.3, 0.1]
            } else {
                p
            }
        }));
    }
    let mut normals = Normals::new(&mesh, &topo);
    let batch = batch_equals_one_frame_at_a_time(&mut normals, &all, v);
    let zero = batch.iter().filter(|n| **n == [0.0; 3]).count();
    assert!(
        zero > 100,
        "the collapsed patch gives zero normals ({zero})"
    );
}

/// Every kernel this processor can run (the portable loops always; AVX2 and FMA for one
/// frame; the batches, sixteen frames in AVX-512 or AVX2 lanes), each against the normals computed here from
/// their definition in f64 (each vertex's area-weighted face normals summed over its welded
/// triangles, made unit), with unit tangents orthogonal to them; it says which ran.
#[test]
fn each_kernel_agrees_with_the_normals_definition() {
    let mesh = crate::mesh::load_mesh(&crate::defaults::asset("assets/LeePerrySmith.glb"), None)
        .expect("the embedded head");
    let topo = Topology::new(&mesh);
    let v = mesh.vertex_count();
    let frames = 17;
    let all: Vec<[f32; 3]> = (0..frames)
        .flat_map(|f| {
            let a = 0.03 * f as f32;
            mesh.positions
                .iter()
                .map(move |p| [p[0], p[1] + a * (p[0] * 5.0).sin(), p[2] + a * p[1]])
        })
        .collect();
    let want = |frame: &[[f32; 3]]| -> Vec<glam::DVec3> {
        let at = |i: u32| Vec3::from(frame[i as usize]).as_dvec3();
        (0..v as u32)
            .map(|u| {
                topo.triangles_of(u)
                    .iter()
                    .map(|&t| {
                        let [a, b, c] = mesh.triangles[t as usize].map(at);
                        (b - a).cross(c - a)
                    })
                    .sum::<glam::DVec3>()
                    .normalize_or_zero()
            })
            .collect()
    };
    let check = |kernel: &str, n: &[[f32; 3]], t: &[[f32; 4]], frame: &[[f32; 3]]| {
        let truth = want(frame);
        let mut worst = 0.0f64;
        for ((n, t), w) in n.iter().zip(t).zip(&truth) {
            let n = Vec3::from(*n).as_dvec3();
            worst = worst.max((n - *w).length());
            let t = glam::DVec3::new(t[0] as f64, t[1] as f64, t[2] as f64);
            if t != glam::DVec3::ZERO {
                assert!(
                    (t.length() - 1.0).abs() < 1e-5 && t.dot(n).abs() < 1e-5,
                    "{kernel}"
                );
            }
        }
        assert!(
            worst < 1e-5,
            "{kernel}: a normal {worst} off its definition"
        );
    };
    let mut normals = Normals::new(&mesh, &topo);
    let (mut n, mut t) = (vec![[0.0; 3]; v], vec![[0.0; 4]; v]);
    let last = &all[(frames - 1) * v..];
    normals.frame_portable(last, &mut n, &mut t);
    check("portable", &n, &t, last);
    let mut ran = vec!["portable"];
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        normals.frame(last, &mut n, &mut t);
        check("AVX2 and FMA", &n, &t, last);
        ran.push("AVX2 and FMA");
    }
    for (kernel, name) in batch_kernels() {
        // NaN-filled for each kernel, so none passes on another's results.
        let (mut nb, mut tb) = (
            vec![[f32::NAN; 3]; all.len()],
            vec![[f32::NAN; 4]; all.len()],
        );
        let lanes_ran = normals.frames_by(kernel, &all, &mut nb, &mut tb);
        assert_eq!(lanes_ran, kernel.is_some(), "{name}: the lanes ran");
        for f in 0..frames {
            let r = f * v..(f + 1) * v;
            check(name, &nb[r.clone()], &tb[r.clone()], &all[r]);
        }
        ran.push(name);
    }
    eprintln!("normals kernels checked: {}", ran.join(", "));
}

/// Meshes smaller than a tile and a vertex no triangle uses (zero normal and tangent) run
/// through the batch as through the one-frame pass, bit for bit, over 17 frames.
#[test]
fn tiny_meshes_and_unused_vertices_batch_as_one_frame_at_a_time() {
    for w in [1u32, 2, 4] {
        let mut mesh = grid(w, 1.0);
        mesh.positions.push([0.5, 0.5, 3.0]);
        mesh.uvs.as_mut().unwrap().push([0.0, 0.0]);
        let topo = Topology::new(&mesh);
        let v = mesh.vertex_count();
        let frames = 17;
        let all: Vec<[f32; 3]> = (0..frames)
            .flat_map(|f| {
                mesh.positions.iter().map(move |p| {
                    let a = 0.1 * f as f32;
                    [p[0], p[1] + a * p[0], p[2] + a * (p[0] * p[1]).sin()]
                })
            })
            .collect();
        let mut normals = Normals::new(&mesh, &topo);
        let batch = batch_equals_one_frame_at_a_time(&mut normals, &all, v);
        for frame in batch.chunks(v) {
            assert_eq!(frame[v - 1], [0.0; 3], "the unused vertex has no normal");
        }
    }
}

#[test]
fn a_flat_sheet_faces_up_with_its_tangent_along_u_and_frames_run_as_one() {
    for u_sign in [1.0f32, -1.0] {
        let mesh = grid(80, u_sign);
        let topo = Topology::new(&mesh);
        let v = mesh.vertex_count();
        let mut normals = Normals::new(&mesh, &topo);
        let (mut n, mut t) = (vec![[0.0; 3]; v], vec![[0.0; 4]; v]);
        normals.frame(&mesh.positions, &mut n, &mut t);
        assert!(n.iter().all(|n| *n == [0.0, 0.0, 1.0]), "{:?}", n[0]);
        assert!(
            t.iter().all(|t| *t == [u_sign, 0.0, 0.0, 1.0]),
            "{:?}",
            t[0]
        );
        // Two frames, the second lifted into a ramp z = x: its normal leans back along x.
        let ramp: Vec<[f32; 3]> = mesh.positions.iter().map(|p| [p[0], p[1], p[0]]).collect();
        let both = [mesh.positions.clone(), ramp.clone()].concat();
        let (mut n2, mut t2) = (vec![[0.0; 3]; 2 * v], vec![[0.0; 4]; 2 * v]);
        normals.frames(&both, &mut n2, &mut t2);
        normals.frame(&ramp, &mut n, &mut t);
        assert_eq!(n2[v..], n[..]);
        assert_eq!(t2[v..], t[..]);
        let lean = Vec3::from(n[v / 2]);
        let expected = Vec3::new(-1.0, 0.0, 1.0).normalize();
        assert!(lean.distance(expected) < 1e-6, "{lean}");
    }
}
