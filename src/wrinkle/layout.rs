//! Default wrinkle maps generated from the marker layout, for meshes with UVs and no hand-drawn
//! maps: each wrinkle pair gets line masks in texture space, placed by its two markers' UVs the
//! way the thesis drew them (Fig. 8.25): forehead and brow-ridge lines across the pair, frown
//! lines between the brows, crow's feet fanning out from the eye corner, the nasolabial fold
//! along the pair from the nose wing to the mouth corner.

use super::normal_map::{LineOptions, NormalMap};
use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use crate::mesh::Mesh;
use crate::retarget::Retarget;
use glam::Vec2;

/// One region map per wrinkle pair, in the marker set's order.
#[derive(Clone, Debug)]
pub struct RegionMaps {
    /// Wrinkle pair names, one per mask and map.
    pub pairs: Vec<String>,
    /// Width and height of every mask and map, in pixels.
    pub resolution: u32,
    /// Line darkness per pair (0…1, row-major), what the normal maps were made from.
    pub masks: Vec<Vec<f32>>,
    /// Normal map per pair, made from its mask.
    pub maps: Vec<NormalMap>,
}

/// A stroke: a polyline in pixels, dark in the middle and tapering to nothing at both ends.
struct Stroke(Vec<Vec2>);

fn straight(centre: Vec2, dir: Vec2, half: f32) -> Stroke {
    Stroke(vec![centre - dir * half, centre + dir * half])
}

/// The strokes of one pair, from its markers' UVs in pixels `a`, `b` and the face's centre `c`.
fn strokes(area: &str, a: Vec2, b: Vec2, c: Vec2) -> Vec<Stroke> {
    let d = b - a;
    let len = d.length();
    let dir = d / len;
    let across = dir.perp();
    let mid = (a + b) * 0.5;
    // The side of the pair facing away from the face's centre.
    let out = if (mid - c).dot(across) >= 0.0 {
        across
    } else {
        -across
    };
    let across_at = |ts: &[f32], half: f32| -> Vec<Stroke> {
        ts.iter()
            .map(|&t| straight(a + d * t, across, half * len))
            .collect()
    };
    match area {
        "forehead" => across_at(&[0.3, 0.5, 0.7], 0.8),
        "brow_ridge" => across_at(&[0.4, 0.65], 0.45),
        "frown_lines" => across_at(&[0.35, 0.6], 0.55),
        "crows_feet" => {
            // Fanning outwards from the eye corner (a), across the pair's first half.
            let start = a + out * 0.15 * len;
            [-0.45f32, 0.0, 0.45]
                .iter()
                .map(|&turn| {
                    let r = Vec2::from_angle(turn).rotate(out);
                    Stroke(vec![start, start + r * 0.75 * len])
                })
                .collect()
        }
        "nasolabial_folds" => {
            // Along the pair, bowed away from the face's centre like the fold itself.
            let bow = out * 0.12 * len;
            let points = (0..=12)
                .map(|i| {
                    let t = 0.1 + 0.85 * i as f32 / 12.0;
                    a + d * t + bow * (4.0 * t * (1.0 - t))
                })
                .collect();
            vec![Stroke(points)]
        }
        _ => across_at(&[0.4, 0.6], 0.5),
    }
}

/// Paints `strokes` into `mask` (max-blended), σ pixels wide.
fn paint(mask: &mut [f32], size: u32, strokes: &[Stroke], sigma: f32) {
    for Stroke(points) in strokes {
        let total: f32 = points.windows(2).map(|s| s[0].distance(s[1])).sum();
        if total <= 0.0 {
            continue;
        }
        let reach = 3.0 * sigma;
        let lo = points
            .iter()
            .fold(Vec2::splat(f32::INFINITY), |m, p| m.min(*p))
            - reach;
        let hi = points
            .iter()
            .fold(Vec2::splat(f32::NEG_INFINITY), |m, p| m.max(*p))
            + reach;
        let clampi = |v: f32| v.clamp(0.0, size as f32 - 1.0) as u32;
        for y in clampi(lo.y)..=clampi(hi.y) {
            for x in clampi(lo.x)..=clampi(hi.x) {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                // Nearest point on the polyline, and how far along the stroke it lies.
                let (mut best, mut along, mut walked) = (f32::INFINITY, 0.0, 0.0);
                for s in points.windows(2) {
                    let seg = s[1] - s[0];
                    let l2 = seg.length_squared().max(1e-12);
                    let t = ((p - s[0]).dot(seg) / l2).clamp(0.0, 1.0);
                    let dist = p.distance(s[0] + seg * t);
                    if dist < best {
                        best = dist;
                        along = walked + t * l2.sqrt();
                    }
                    walked += l2.sqrt();
                }
                let u = along / total;
                // Smooth taper over the outer quarter at each end.
                let taper = (u.min(1.0 - u) * 4.0).clamp(0.0, 1.0);
                let taper = taper * taper * (3.0 - 2.0 * taper);
                let v = (-best * best / (2.0 * sigma * sigma)).exp() * taper;
                let cell = &mut mask[(y * size + x) as usize];
                *cell = cell.max(v);
            }
        }
    }
}

/// A marker's texture coordinate: its correspondence vertex's, or the nearest vertex's.
fn marker_uv(mesh: &Mesh, uvs: &[[f32; 2]], r: &Retarget, name: &str) -> Result<Vec2> {
    let m = r.markers.iter().find(|m| m.name == name).ok_or_else(|| {
        Error::invalid_field(
            "wrinkle maps",
            format!("markers[{name}]"),
            format!("marker '{name}' was not retargeted"),
        )
    })?;
    let vertex = m.vertex.map(|v| v as usize).unwrap_or_else(|| {
        let p = glam::DVec3::from(m.position).as_vec3();
        (0..mesh.vertex_count())
            .min_by(|&i, &j| {
                let d = |k: usize| glam::Vec3::from(mesh.positions[k]).distance_squared(p);
                d(i).total_cmp(&d(j))
            })
            .unwrap_or(0)
    });
    uvs.get(vertex).map(|&uv| Vec2::from(uv)).ok_or_else(|| {
        Error::invalid_field(
            "wrinkle maps",
            format!("markers[{name}]"),
            format!("marker '{name}' has vertex {vertex} beyond the mesh"),
        )
    })
}

/// The default region maps of `set`'s wrinkle pairs on `mesh`, `resolution` pixels square.
pub fn default_region_maps(
    mesh: &Mesh,
    retarget: &Retarget,
    set: &MarkerSet,
    resolution: u32,
    opts: &LineOptions,
) -> Result<RegionMaps> {
    let uvs = mesh.uvs.as_ref().ok_or_else(|| {
        Error::invalid_field(
            "wrinkle maps",
            "uvs",
            format!(
                "mesh '{}' has no texture coordinates: wrinkle maps live in UV space",
                mesh.name
            ),
        )
    })?;
    if !(16..=8192).contains(&resolution) {
        return Err(Error::invalid_field(
            "wrinkle maps",
            "resolution",
            format!("wrinkle map resolution {resolution} is outside 16…8192"),
        ));
    }
    let px = |uv: Vec2| uv * resolution as f32;
    let all: Vec<Vec2> = retarget
        .markers
        .iter()
        .map(|m| marker_uv(mesh, uvs, retarget, &m.name).map(px))
        .collect::<Result<_>>()?;
    let centre = all.iter().copied().sum::<Vec2>() / all.len().max(1) as f32;
    let sigma = (resolution as f32 * 0.0022).max(1.0);
    let mut out = RegionMaps {
        pairs: Vec::new(),
        resolution,
        masks: Vec::new(),
        maps: Vec::new(),
    };
    for pair in &set.wrinkle_pairs {
        let a = px(marker_uv(mesh, uvs, retarget, &pair.markers[0])?);
        let b = px(marker_uv(mesh, uvs, retarget, &pair.markers[1])?);
        let mut mask = vec![0.0f32; (resolution * resolution) as usize];
        if a.distance(b) > 0.5 {
            paint(
                &mut mask,
                resolution,
                &strokes(&pair.area, a, b, centre),
                sigma,
            );
        }
        let lines = LineOptions {
            width_px: opts.width_px * resolution as f32 / 1024.0,
            ..*opts
        };
        out.maps.push(NormalMap::from_darkness(
            &mask, resolution, resolution, &lines,
        ));
        out.masks.push(mask);
        out.pairs.push(pair.name.clone());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strokes_taper_and_stay_near_their_pair() {
        let size = 128;
        let (a, b) = (Vec2::new(40.0, 40.0), Vec2::new(40.0, 80.0));
        let mut mask = vec![0.0; size * size];
        paint(
            &mut mask,
            size as u32,
            &strokes("forehead", a, b, Vec2::new(64.0, 64.0)),
            1.5,
        );
        let at = |x: usize, y: usize| mask[y * size + x];
        // Three lines across the pair at 30 %, 50 % and 70 % of the way: y = 52, 60, 68.
        assert!(at(40, 60) > 0.9 && at(40, 52) > 0.9 && at(40, 68) > 0.9);
        assert!(at(40, 56) < 0.2, "between lines");
        assert!(at(120, 60) == 0.0 && at(40, 110) == 0.0, "far away");
        // Tapered: fainter towards a line's end (it spans x = 8…72).
        assert!(at(12, 60) < at(30, 60));
    }
}
