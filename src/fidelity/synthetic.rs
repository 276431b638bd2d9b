//! A performance with a known truth on any head with a correspondence: a jaw that opens about
//! a hinge with the lower lip (the lips part along the lip line, closed mouth or not), brows
//! that rise and mouth corners that pull, each a smooth field of the face frame with its own
//! timing. Lets the fidelity benchmark run on the repository's own head where no recorded
//! blendshape performance exists.

use super::Performance;
use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::geodesic::surface_distances;
use crate::mesh::Mesh;
use glam::{DMat3, DVec3};

/// Amplitudes and timings of the field. `face height` is forehead top to chin.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Name of the motion, as `Motion::named` finds it and the performance is called.
    pub name: &'static str,
    /// Number of frames; frame 0 is the rest pose.
    pub frames: usize,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Peak jaw opening, degrees.
    pub jaw_deg: f64,
    /// Period of the jaw's opening and closing (sin² of π·t / period), seconds.
    pub jaw_period_s: f64,
    /// Peak brow raise, share of the face height, per side (left, right).
    pub brow: [f64; 2],
    /// Period of the brow raise, seconds.
    pub brow_period_s: f64,
    /// Peak pull of each mouth corner (left, right), share of the face height.
    pub smile: [f64; 2],
    /// Period of the smile (and of the sneer), seconds.
    pub smile_period_s: f64,
    /// Peak raise of the upper lip on the left (a sneer), share of the face height.
    pub sneer: f64,
}

impl Motion {
    /// The case the benchmark is developed on.
    pub const JAW_BROWS_SMILE: Motion = Motion {
        name: "jaw-brows-smile",
        frames: 90,
        rate_hz: 30.0,
        jaw_deg: 12.0,
        jaw_period_s: 2.0,
        brow: [0.04, 0.04],
        brow_period_s: 1.3,
        smile: [0.03, 0.03],
        smile_period_s: 1.7,
        sneer: 0.0,
    };
    /// Kept aside: asymmetric brows and smile, a sneer, other timings.
    pub const ASYMMETRIC: Motion = Motion {
        name: "asymmetric",
        frames: 120,
        rate_hz: 30.0,
        jaw_deg: 8.0,
        jaw_period_s: 3.1,
        brow: [0.05, 0.01],
        brow_period_s: 2.3,
        smile: [0.0, 0.04],
        smile_period_s: 1.1,
        sneer: 0.02,
    };
    /// Every predefined motion.
    pub const ALL: [Motion; 2] = [Motion::JAW_BROWS_SMILE, Motion::ASYMMETRIC];

    /// The predefined motion called `name`, if any.
    pub fn named(name: &str) -> Option<Motion> {
        Motion::ALL.into_iter().find(|m| m.name == name)
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn gauss(d: DVec3, sigma: f64) -> f64 {
    (-d.length_squared() / (2.0 * sigma * sigma)).exp()
}

/// A correspondence marker's rest position in the mesh's face frame.
fn local_at(mesh: &Mesh, corr: &Correspondence, frame: &FaceFrame, name: &str) -> Result<DVec3> {
    let v = corr.vertices.get(name).ok_or_else(|| {
        Error::invalid_field(
            "synthetic performance",
            format!("vertices[{name}]"),
            format!("the correspondence lacks '{name}'"),
        )
    })?;
    let p = mesh.positions.get(*v as usize).ok_or_else(|| {
        Error::invalid_field(
            "synthetic performance",
            format!("vertices[{name}]"),
            format!("'{name}' names vertex {v} of {}", mesh.vertex_count()),
        )
    })?;
    Ok(frame.to_local(glam::Vec3::from(*p).as_dvec3()))
}

/// The synthetic jaw's hinge in the face frame: at the nose's height, 0.45 face heights
/// behind the upper lip.
fn hinge_local(nose: DVec3, up_lip: DVec3, face_height: f64) -> DVec3 {
    DVec3::new(0.0, nose.y, up_lip.z - 0.45 * face_height)
}

/// A point on the line the synthetic jaw turns about, mesh units (world space): what a
/// correspondence's `jaw_hinge` would name for this performance.
pub fn jaw_hinge(mesh: &Mesh, corr: &Correspondence, set: &MarkerSet) -> Result<DVec3> {
    let frame = crate::mesh::morph::mesh_face_frame(mesh, corr, set)?;
    let at = |name: &str| local_at(mesh, corr, &frame, name);
    let h = (at("ForeHead_M")?.y - at("Chin")?.y).abs().max(1e-9);
    Ok(frame.from_local(hinge_local(at("NoseHead")?, at("Mouth_Up")?, h)))
}

/// The performance of `motion` on `mesh` (frame 0 is the rest pose).
pub fn performance(
    mesh: &Mesh,
    corr: &Correspondence,
    set: &MarkerSet,
    motion: &Motion,
) -> Result<Performance> {
    let frame = crate::mesh::morph::mesh_face_frame(mesh, corr, set)?;
    let at = |name: &str| local_at(mesh, corr, &frame, name);
    let (up_lip, lend, rend) = (at("Mouth_Up")?, at("Mouth_Lend")?, at("Mouth_Rend")?);
    let (chin, forehead, nose) = (at("Chin")?, at("ForeHead_M")?, at("NoseHead")?);
    let brows = [at("Leyebrow_M")?, at("Reyebrow_M")?];
    let h = (forehead.y - chin.y).abs().max(1e-9);
    let mouth_x = 0.5 * (lend.x + rend.x);
    let front = up_lip.z;
    let lip_line = 0.5 * (lend.y + rend.y);
    let hinge = hinge_local(nose, up_lip, h);
    let to_world = DMat3::from_cols(frame.left(), frame.up, frame.forward);
    let locals: Vec<DVec3> = mesh
        .positions
        .iter()
        .map(|p| frame.to_local(glam::Vec3::from(*p).as_dvec3()))
        .collect();
    // Per vertex: the jaw's share. A vertex belongs to the jaw by how much nearer it lies,
    // along the surface, to the lower lip markers than to the upper ones, with the lip line
    // (the shortest path between the corners) cut open: sharp across the lips, gradual on the
    // cheeks beyond the corners.
    let topo = crate::mesh::topology::Topology::new(mesh);
    let vertex = |n: &str| corr.vertices[n];
    let slit = crate::mesh::geodesic::shortest_path(
        mesh,
        &topo,
        vertex("Mouth_Lend"),
        vertex("Mouth_Rend"),
        f32::INFINITY,
    )
    .map(|path| {
        let mut cut = vec![false; mesh.vertex_count()];
        for v in path {
            cut[v as usize] = true;
        }
        cut
    });
    let lips = |names: &[String]| -> Vec<u32> {
        names
            .iter()
            .filter_map(|n| corr.vertices.get(n).copied())
            .collect()
    };
    let (upper, lower) = (lips(&set.surface.upper_lip), lips(&set.surface.lower_lip));
    if upper.is_empty() || lower.is_empty() {
        return Err(Error::invalid(
            "synthetic performance",
            "the marker set names no lip markers",
        ));
    }
    let du = surface_distances(mesh, &topo, &upper, f32::INFINITY, slit.as_deref());
    let dl = surface_distances(mesh, &topo, &lower, f32::INFINITY, slit.as_deref());
    let jaw: Vec<f64> = locals
        .iter()
        .enumerate()
        .map(|(i, l)| {
            // A part no surface path reaches (teeth) goes with the jaw below the lip line.
            let lean = if du[i].is_finite() && dl[i].is_finite() {
                f64::from(du[i] - dl[i])
            } else if l.y < lip_line {
                h
            } else {
                -h
            };
            let back = front - l.z;
            smoothstep(-0.04 * h, 0.04 * h, lean)
                * (1.0 - smoothstep(0.35 * h, 0.6 * h, back))
                * (1.0 - smoothstep(0.2 * h, 0.5 * h, chin.y - l.y))
        })
        .collect();
    let mask: Vec<f64> = locals
        .iter()
        .map(|l| 1.0 - smoothstep(0.25 * h, 0.5 * h, front - l.z))
        .collect();
    let wave =
        |period: f64, t: f64, phase: f64| (std::f64::consts::PI * t / period + phase).sin().powi(2);
    let frames = (0..motion.frames)
        .map(|f| {
            let t = f as f64 / motion.rate_hz;
            let theta = motion.jaw_deg.to_radians() * wave(motion.jaw_period_s, t, 0.0);
            let (b, s) = (
                wave(motion.brow_period_s, t, 0.0),
                wave(motion.smile_period_s, t, 0.0),
            );
            let rot = DMat3::from_rotation_x(theta);
            locals
                .iter()
                .zip(&mesh.positions)
                .enumerate()
                .map(|(i, (l, p))| {
                    let mut d = jaw[i] * (hinge + rot * (*l - hinge) - *l);
                    for (side, c) in brows.iter().enumerate() {
                        let g = gauss(DVec3::new((l.x - c.x) / 1.2, l.y - c.y, 0.0), 0.1 * h);
                        d.y += motion.brow[side] * h * b * g * mask[i];
                    }
                    for (side, (c, out)) in [(lend, 1.0), (rend, -1.0)].into_iter().enumerate() {
                        let g = gauss(*l - c, 0.08 * h) * mask[i];
                        let pull = motion.smile[side] * h * s * g;
                        d += DVec3::new(out * pull, 0.6 * pull, -0.3 * pull);
                    }
                    if motion.sneer > 0.0 {
                        let c = DVec3::new(0.5 * (lend.x + mouth_x), up_lip.y, up_lip.z);
                        let g = gauss(*l - c, 0.07 * h) * mask[i] * (1.0 - jaw[i]);
                        d.y += motion.sneer * h * s * g;
                    }
                    let w = glam::Vec3::from(*p).as_dvec3() + to_world * d;
                    w.as_vec3().to_array()
                })
                .collect()
        })
        .collect();
    Ok(Performance {
        name: format!("synthetic {} on {}", motion.name, mesh.name),
        mesh: mesh.clone(),
        rate_hz: motion.rate_hz,
        frames,
        weights: None,
        segments: Vec::new(),
    })
}

/// The synthetic motion's parts as a blendshape rig: `mesh` with one morph target per part at
/// its peak (the jaw opened, each brow raised, each mouth corner pulled, a left sneer), for the
/// rig paths (`solve-blendshapes`, `bind --method rig`) on any head with a correspondence.
pub fn rig(mesh: &Mesh, corr: &Correspondence, set: &MarkerSet) -> Result<Mesh> {
    let still = Motion {
        name: "rig target",
        frames: 2,
        rate_hz: 30.0,
        // Every wave sin²(π t / period) peaks at frame 1, t = period / 2.
        jaw_period_s: 2.0 / 30.0,
        brow_period_s: 2.0 / 30.0,
        smile_period_s: 2.0 / 30.0,
        jaw_deg: 0.0,
        brow: [0.0; 2],
        smile: [0.0; 2],
        sneer: 0.0,
    };
    let parts: [(&str, Motion); 6] = [
        (
            "jawOpen",
            Motion {
                jaw_deg: 12.0,
                ..still.clone()
            },
        ),
        (
            "browRaise_L",
            Motion {
                brow: [0.04, 0.0],
                ..still.clone()
            },
        ),
        (
            "browRaise_R",
            Motion {
                brow: [0.0, 0.04],
                ..still.clone()
            },
        ),
        (
            "smile_L",
            Motion {
                smile: [0.03, 0.0],
                ..still.clone()
            },
        ),
        (
            "smile_R",
            Motion {
                smile: [0.0, 0.03],
                ..still.clone()
            },
        ),
        (
            "sneer_L",
            Motion {
                sneer: 0.02,
                ..still.clone()
            },
        ),
    ];
    let mut out = mesh.clone();
    out.morph_targets = parts
        .iter()
        .map(|(name, motion)| {
            let p = performance(mesh, corr, set, motion)?;
            Ok(crate::mesh::MorphTarget {
                name: name.to_string(),
                position_deltas: p.frames[1]
                    .iter()
                    .zip(&mesh.positions)
                    .map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
                    .collect(),
            })
        })
        .collect::<Result<_>>()?;
    Ok(out)
}

/// A performance of a rig's own targets: each weight a smooth random curve in [0, 1] (the mean
/// of two sin² waves of random periods, less a random share so that shapes rest at 0 for a
/// while), seeded. Frame 0 is the neutral face, as a performer's rest frame is.
pub fn rig_performance(rig: &Mesh, frames: usize, rate_hz: f64, seed: u64) -> Result<Performance> {
    let targets = rig.morph_targets.len();
    let mut rng = crate::clean::corrupt::Rng::new(seed);
    let waves: Vec<[f64; 3]> = (0..targets)
        .map(|_| {
            [
                0.6 + 2.0 * rng.uniform(),
                0.4 + 1.5 * rng.uniform(),
                0.3 * rng.uniform(),
            ]
        })
        .collect();
    let mut weights = Vec::with_capacity(frames * targets);
    for f in 0..frames {
        let t = f as f64 / rate_hz;
        for w in &waves {
            let a = (std::f64::consts::PI * t / w[0]).sin().powi(2);
            let b = (std::f64::consts::PI * t / w[1]).sin().powi(2);
            // Below `w[2]` the shape rests: weights sit on the lower bound as real curves do.
            weights.push(((0.5 * (a + b) - w[2]) / (1.0 - w[2])).clamp(0.0, 1.0) as f32);
        }
    }
    let anim = crate::mesh::gltf_animation::MorphAnimation {
        name: format!("synthetic rig performance (seed {seed})"),
        times_s: (0..frames).map(|f| (f as f64 / rate_hz) as f32).collect(),
        targets,
        weights,
    };
    Performance::from_morph_animation(rig.clone(), &anim)
}

/// A performance of a rig's own targets one at a time: after a neutral frame each target rises
/// to full weight and falls back (sin² over about `seconds_per_target`) while the others rest, so
/// every shape the rig holds is seen alone, in the file's order.
pub fn targets_in_turn(rig: &Mesh, rate_hz: f64, seconds_per_target: f64) -> Result<Performance> {
    let targets = rig.morph_targets.len();
    if targets == 0 {
        return Err(Error::invalid_field(
            "synthetic performance",
            "morph targets",
            "the mesh has no morph targets to play",
        ));
    }
    // An odd count puts one frame at the peak, so every target reaches full weight.
    let span = seconds_per_target * rate_hz;
    if !(span.is_finite() && span > 0.0 && span < 1e6) {
        return Err(Error::invalid_field(
            "synthetic performance",
            "seconds per target",
            format!("{seconds_per_target} s at {rate_hz} Hz is no span of frames"),
        ));
    }
    let per = (span.round() as usize).max(3) | 1;
    let frames = targets
        .checked_mul(per)
        .and_then(|f| f.checked_add(1))
        .filter(|f| f.checked_mul(targets).is_some())
        .ok_or_else(|| {
            Error::invalid_field("synthetic performance", "targets", "too many frames")
        })?;
    let mut weights = vec![0.0f32; frames * targets];
    for s in 0..targets {
        for i in 0..per {
            let phase = std::f64::consts::PI * (i + 1) as f64 / (per + 1) as f64;
            weights[(1 + s * per + i) * targets + s] = phase.sin().powi(2) as f32;
        }
    }
    let anim = crate::mesh::gltf_animation::MorphAnimation {
        name: format!("each of {targets} targets in turn"),
        times_s: (0..frames).map(|f| (f as f64 / rate_hz) as f32).collect(),
        targets,
        weights,
    };
    let mut perf = Performance::from_morph_animation(rig.clone(), &anim)?;
    perf.segments = rig
        .morph_targets
        .iter()
        .enumerate()
        .map(|(s, t)| (t.name.clone(), 1 + s * per..1 + (s + 1) * per))
        .collect();
    Ok(perf)
}

/// `mesh` with a lower-teeth part added inside the mouth: a strip bent as a dental arch, apart
/// from the skin (no shared position), behind the lower lip marker and below the lip line, as
/// a scanned or sculpted head's teeth are. The synthetic jaw carries it rigidly, so a chain
/// that leaves such parts behind is seen to.
pub fn with_lower_teeth(mesh: &Mesh, corr: &Correspondence, set: &MarkerSet) -> Result<Mesh> {
    let frame = crate::mesh::morph::mesh_face_frame(mesh, corr, set)?;
    let at = |name: &str| local_at(mesh, corr, &frame, name);
    let (lip, lend, rend) = (at("Mouth_Down")?, at("Mouth_Lend")?, at("Mouth_Rend")?);
    let h = (at("ForeHead_M")?.y - at("Chin")?.y).abs().max(1e-9);
    let (mid, r) = (0.5 * (lend.x + rend.x), 0.4 * (lend.x - rend.x).abs());
    let top = 0.5 * (lip.y + 0.5 * (lend.y + rend.y));
    let rows = [top, top - 0.03 * h, top - 0.06 * h];
    const SEGMENTS: usize = 16;
    let base = mesh.vertex_count() as u32;
    let mut out = mesh.clone();
    for i in 0..=SEGMENTS {
        let phi = (-75.0 + 150.0 * i as f64 / SEGMENTS as f64).to_radians();
        for &y in &rows {
            let l = DVec3::new(
                mid + r * phi.sin(),
                y,
                lip.z - 0.06 * h - r * (1.0 - phi.cos()),
            );
            out.positions.push(frame.from_local(l).as_vec3().to_array());
        }
    }
    let id = |i: usize, row: usize| base + (i * rows.len() + row) as u32;
    for i in 0..SEGMENTS {
        for row in 0..rows.len() - 1 {
            let (a, b, c, d) = (
                id(i, row),
                id(i + 1, row),
                id(i + 1, row + 1),
                id(i, row + 1),
            );
            out.triangles.push([a, b, c]);
            out.triangles.push([a, c, d]);
        }
    }
    let added = out.positions.len() - mesh.vertex_count();
    if let Some(n) = &mut out.normals {
        n.extend(std::iter::repeat_n(
            frame.forward.as_vec3().to_array(),
            added,
        ));
    }
    if let Some(uv) = &mut out.uvs {
        uv.extend(std::iter::repeat_n([0.0, 0.0], added));
    }
    for t in &mut out.morph_targets {
        t.position_deltas
            .extend(std::iter::repeat_n([0.0; 3], added));
    }
    out.name = format!("{} with lower teeth", mesh.name);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MorphTarget;

    #[test]
    fn each_target_plays_alone_in_its_own_span() {
        let target = |name: &str, d: [f32; 3]| MorphTarget {
            name: name.into(),
            position_deltas: vec![d; 3],
        };
        let mesh = Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            morph_targets: vec![target("a", [0.0, 0.0, 1.0]), target("b", [2.0, 0.0, 0.0])],
            ..Mesh::default()
        };
        let perf = targets_in_turn(&mesh, 10.0, 0.5).unwrap();
        assert_eq!(perf.frame_count(), 11);
        assert_eq!(perf.frames[0], mesh.positions);
        assert_eq!(perf.segments.len(), 2);
        assert_eq!(perf.segments[0], ("a".to_string(), 1..6));
        assert_eq!(perf.segments[1], ("b".to_string(), 6..11));
        for (s, (_, span)) in perf.segments.iter().enumerate() {
            let other = 1 - s;
            let peak = span
                .clone()
                .map(|f| perf.weights.as_ref().unwrap()[f * 2 + s])
                .fold(0.0f32, f32::max);
            assert!((peak - 1.0).abs() < 1e-6, "target {s} peaks at {peak}");
            for f in span.clone() {
                assert_eq!(perf.weights.as_ref().unwrap()[f * 2 + other], 0.0);
            }
        }
        assert!(targets_in_turn(&Mesh::default(), 30.0, 1.0).is_err());
        for (rate, seconds) in [
            (f64::NAN, 1.0),
            (30.0, -1.0),
            (30.0, f64::INFINITY),
            (1e300, 1e300),
        ] {
            assert!(
                targets_in_turn(&mesh, rate, seconds).is_err(),
                "{rate} Hz, {seconds} s"
            );
        }
    }
}
