//! Pictures of what the wrinkle stage does: a deformed face lit per pixel through its wrinkle
//! map (the CPU picture path; the wgpu renderer samples the blended texture the same way), and
//! the region masks laid out in texture space over the mesh's UV wireframe.

use super::layout::RegionMaps;
use super::normal_map::NormalMap;
use crate::mesh::Mesh;
use crate::picture::{Canvas, MeshPicture, View};
use glam::Vec3;

/// Skin albedo (linear 0…1) and the lights, fixed in view space: a key from the upper left
/// that rakes across the forehead (wrinkles read in grazing light), a fill, a little ambient.
const ALBEDO: Vec3 = Vec3::new(0.86, 0.68, 0.60);

/// `mesh` (already at the frame's positions) with per-vertex `normals` and `tangents` of that
/// frame, lit per pixel; with `map`, its normals are perturbed by the map at the pixel's UV.
pub fn render_skin(
    mesh: &Mesh,
    normals: &[[f32; 3]],
    tangents: &[[f32; 4]],
    map: Option<&NormalMap>,
    view: View,
    width: u32,
    height: u32,
) -> Canvas {
    let uvs = mesh.uvs.as_deref();
    // The axes as the picture will draw them, for lights fixed to the viewer.
    let (right, up, forward) = view.axes();
    let to_viewer = -forward;
    let key = (up * 0.9 - right * 0.55 + to_viewer * 0.45).normalize();
    let fill = (right * 0.6 + to_viewer * 0.8 - up * 0.1).normalize();
    let at = |i: u32| i as usize;
    MeshPicture::render_with(mesh, view, width, height, |t, l| {
        let tri = mesh.triangles[t as usize];
        let lerp3 = |a: &[[f32; 3]]| {
            tri.iter()
                .zip(l)
                .map(|(&i, w)| Vec3::from(a[at(i)]) * w)
                .sum::<Vec3>()
        };
        let mut n = lerp3(normals).normalize_or_zero();
        if n.dot(to_viewer) < 0.0 {
            n = -n; // the inside of the mouth or a lid seen from behind
        }
        if let (Some(map), Some(uvs)) = (map, uvs) {
            let uv = tri.iter().zip(l).fold([0.0f32; 2], |acc, (&i, w)| {
                [acc[0] + uvs[at(i)][0] * w, acc[1] + uvs[at(i)][1] * w]
            });
            let tg = tri
                .iter()
                .zip(l)
                .map(|(&i, w)| Vec3::from_slice(&tangents[at(i)][..3]) * w)
                .sum::<Vec3>();
            let tg = (tg - n * n.dot(tg)).normalize_or_zero();
            if tg != Vec3::ZERO {
                // glTF: bitangent = cross(normal, tangent) · w, w = 1 here.
                let b = n.cross(tg);
                let m = Vec3::from(map.sample(uv));
                n = (tg * m.x + b * m.y + n * m.z).normalize_or_zero();
            }
        }
        let diffuse = 0.95 * n.dot(key).max(0.0) + 0.35 * n.dot(fill).max(0.0) + 0.12;
        let half = (key + to_viewer).normalize();
        let specular = 0.18 * n.dot(half).max(0.0).powf(24.0);
        let c = ALBEDO * diffuse + Vec3::splat(specular);
        // Linear to sRGB, roughly (γ 2.2), so the shading reads on a screen.
        Vec3::new(
            c.x.powf(1.0 / 2.2),
            c.y.powf(1.0 / 2.2),
            c.z.powf(1.0 / 2.2),
        ) * 255.0
    })
    .canvas
}

/// The region masks in texture space, one colour per pair, over the UV wireframe, with names.
pub fn draw_region_masks(mesh: &Mesh, maps: &RegionMaps, size: u32) -> Canvas {
    let mut c = Canvas::new(size, size, [255, 255, 255]);
    let scale = size as f32;
    if let Some(uvs) = &mesh.uvs {
        for tri in &mesh.triangles {
            for e in 0..3 {
                let (a, b) = (uvs[tri[e] as usize], uvs[tri[(e + 1) % 3] as usize]);
                c.line(
                    (a[0] * scale, a[1] * scale),
                    (b[0] * scale, b[1] * scale),
                    [215, 215, 215],
                );
            }
        }
    }
    let r = maps.resolution as f32;
    for (k, mask) in maps.masks.iter().enumerate() {
        let colour = crate::picture::weight_colour((k as f32 + 0.5) / maps.masks.len() as f32);
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for y in 0..size {
            for x in 0..size {
                let (mx, my) = ((x as f32 + 0.5) / scale * r, (y as f32 + 0.5) / scale * r);
                let v = mask[(my as u32 * maps.resolution + mx as u32) as usize];
                if v > 0.2 {
                    let old = c.image.get_pixel(x, y).0;
                    let mix = |i: usize| (old[i] as f32 * (1.0 - v) + colour[i] as f32 * v) as u8;
                    c.image
                        .put_pixel(x, y, image::Rgb([mix(0), mix(1), mix(2)]));
                    (sx, sy, n) = (sx + x as f32, sy + y as f32, n + 1.0);
                }
            }
        }
        if n > 0.0 {
            let label = &maps.pairs[k];
            c.text(
                (sx / n) as i32 - 4 * label.len() as i32,
                (sy / n) as i32 + 8,
                label,
                1,
                [0, 0, 0],
                [255, 255, 255],
            );
        }
    }
    c
}

/// One frame of a deformed mesh as `render_skin` draws it, with the frame's `normals` and
/// `tangents` over the whole mesh (`deform::normals::Normals`, prepared once per mesh), drawn
/// for the triangles of `face` (a crop of the mesh).
#[allow(clippy::too_many_arguments)]
pub fn render_deformed(
    face: &Mesh,
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    tangents: &[[f32; 4]],
    map: Option<&NormalMap>,
    view: View,
    width: u32,
    height: u32,
) -> Canvas {
    let mut frame = face.clone();
    frame.positions = positions.to_vec();
    render_skin(&frame, normals, tangents, map, view, width, height)
}
