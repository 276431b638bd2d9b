//! Labelled marker pictures: a take's markers at one frame, and a correspondence drawn on its mesh.

use super::{Canvas, MeshPicture, View};
use crate::markerset::{Correspondence, MarkerSet, Region};
use crate::mesh::Mesh;
use crate::mocap::Take;
use glam::Vec3;

/// A colour per facial region, so a misplaced marker stands out.
pub fn region_colour(region: Option<Region>) -> [u8; 3] {
    match region {
        Some(Region::Forehead) => [200, 40, 40],
        Some(Region::Brows) => [220, 120, 0],
        Some(Region::Eyes) => [0, 140, 0],
        Some(Region::Eyelids) => [0, 170, 140],
        Some(Region::Cheeks) => [150, 0, 170],
        Some(Region::Nose) => [0, 70, 220],
        Some(Region::Mouth) => [220, 0, 110],
        Some(Region::Chin) => [110, 80, 30],
        Some(Region::Ears) | Some(Region::HeadRig) => [90, 90, 90],
        None => [0, 0, 0],
    }
}

/// A marker to draw: position in pixels, name, colour.
struct Mark<'a> {
    x: f32,
    y: f32,
    name: &'a str,
    colour: [u8; 3],
}

/// Draws the dots, then places each label at the candidate offset that overlaps least with the
/// dots and the labels already placed (greedy; enough to keep 41 labels readable).
fn draw_marks(canvas: &mut Canvas, marks: &[Mark]) {
    for m in marks {
        canvas.dot(m.x, m.y, 3.5, m.colour);
    }
    let mut taken: Vec<[f32; 4]> = marks
        .iter()
        .map(|m| [m.x - 4.0, m.y - 4.0, m.x + 4.0, m.y + 4.0])
        .collect();
    let overlap = |a: &[f32; 4], b: &[f32; 4]| {
        ((a[2].min(b[2]) - a[0].max(b[0])).max(0.0)) * ((a[3].min(b[3]) - a[1].max(b[1])).max(0.0))
    };
    for m in marks {
        let w = 8.0 * m.name.len() as f32;
        let candidates = [
            (5.0, -12.0),
            (5.0, 4.0),
            (-w - 5.0, -12.0),
            (-w - 5.0, 4.0),
            (-w / 2.0, -18.0),
            (-w / 2.0, 9.0),
            (8.0, -4.0),
            (-w - 8.0, -4.0),
        ];
        let best = candidates
            .iter()
            .map(|&(dx, dy)| [m.x + dx, m.y + dy, m.x + dx + w, m.y + dy + 8.0])
            .min_by(|a, b| {
                let cost = |r: &[f32; 4]| taken.iter().map(|t| overlap(r, t)).sum::<f32>();
                cost(a).total_cmp(&cost(b))
            })
            .unwrap_or([m.x, m.y, m.x, m.y]);
        canvas.text(
            best[0] as i32,
            best[1] as i32,
            m.name,
            1,
            m.colour,
            [255, 255, 255],
        );
        taken.push(best);
    }
}

/// The markers of `frame` seen from `view`, labelled and coloured by region.
pub fn draw_take_frame(
    take: &Take,
    frame: usize,
    set: Option<&MarkerSet>,
    view: View,
    size: u32,
) -> Canvas {
    let pts: Vec<Option<Vec3>> = take
        .frame(frame)
        .iter()
        .map(|p| {
            p.iter()
                .all(|v| v.is_finite())
                .then(|| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
        })
        .collect();
    let right = view.up.cross(view.forward).normalize();
    let up = view.up.normalize();
    let (mut lo, mut hi) = (
        (f32::INFINITY, f32::INFINITY),
        (f32::NEG_INFINITY, f32::NEG_INFINITY),
    );
    for p in pts.iter().flatten() {
        let (x, y) = (p.dot(right), p.dot(up));
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let scale = 0.8 * size as f32 / (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-9);
    let mut canvas = Canvas::new(size, size, [255, 255, 255]);
    let mut marks = Vec::new();
    for (i, p) in pts.iter().enumerate() {
        let Some(p) = p else { continue };
        let x = size as f32 * 0.5 + (p.dot(right) - 0.5 * (lo.0 + hi.0)) * scale;
        let y = size as f32 * 0.5 - (p.dot(up) - 0.5 * (lo.1 + hi.1)) * scale;
        let region = set.and_then(|s| s.get(&take.labels[i])).map(|m| m.region);
        marks.push(Mark {
            x,
            y,
            name: &take.labels[i],
            colour: region_colour(region),
        });
    }
    draw_marks(&mut canvas, &marks);
    canvas
}

/// The mesh shaded from `view` with each corresponding vertex marked and labelled; markers on
/// the far side of the surface are drawn hollow-grey so a wrong pick is visible.
pub fn draw_correspondence(
    mesh: &Mesh,
    correspondence: &Correspondence,
    set: Option<&MarkerSet>,
    view: View,
    size: u32,
) -> Canvas {
    let points: Vec<SurfacePoint> = correspondence
        .vertices
        .iter()
        .filter_map(|(name, &v)| {
            Some(SurfacePoint {
                name,
                position: Vec3::from(*mesh.positions.get(v as usize)?),
                region: set.and_then(|s| s.get(name)).map(|m| m.region),
                ringed: false,
            })
        })
        .collect();
    draw_points_on_mesh(mesh, &points, view, size)
}

/// A named point on (or near) a mesh.
pub struct SurfacePoint<'a> {
    /// Label drawn next to the point, usually a marker name.
    pub name: &'a str,
    /// Where it lies, in the mesh's coordinates.
    pub position: Vec3,
    /// Facial region that picks its colour (`region_colour`); None draws it black.
    pub region: Option<Region>,
    /// Drawn with a dark ring (e.g. placed by the network rather than given).
    pub ringed: bool,
}

/// The mesh shaded from `view` with each point marked in its region's colour and labelled;
/// points on the far side of the surface are drawn grey so a wrong placement is visible.
pub fn draw_points_on_mesh(mesh: &Mesh, points: &[SurfacePoint], view: View, size: u32) -> Canvas {
    let picture = MeshPicture::render(mesh, view, size, size);
    let (lo, hi) = mesh.bounds();
    let tolerance = 0.01 * (Vec3::from(hi) - Vec3::from(lo)).length();
    let mut canvas = picture.canvas.clone();
    let mut marks = Vec::new();
    for p in points {
        let (x, y, _) = picture.project(p.position);
        let colour = if picture.visible(p.position, tolerance) {
            region_colour(p.region)
        } else {
            [160, 160, 160]
        };
        if p.ringed {
            canvas.dot(x, y, 6.0, [20, 20, 20]);
        }
        marks.push(Mark {
            x,
            y,
            name: p.name,
            colour,
        });
    }
    draw_marks(&mut canvas, &marks);
    canvas
}

/// The mesh from `view` with a grid every `step` pixels, each grid point labelled with the
/// index of the vertex nearest to it on screen among the triangle there: what a person reads
/// landmark vertices from (`inspect --grid-picture`).
pub fn draw_vertex_grid(mesh: &Mesh, view: View, size: u32, step: u32) -> Canvas {
    let picture = MeshPicture::render(mesh, view, size, size);
    let mut canvas = picture.canvas.clone();
    let step = step.max(8);
    for y in (step / 2..size).step_by(step as usize) {
        for x in (step / 2..size).step_by(step as usize) {
            let Some(t) = picture.triangle_at(x, y) else {
                continue;
            };
            let nearest = mesh.triangles[t as usize].into_iter().min_by(|&a, &b| {
                let d = |v: u32| {
                    let (px, py, _) = picture.project(Vec3::from(mesh.positions[v as usize]));
                    (px - x as f32).powi(2) + (py - y as f32).powi(2)
                };
                d(a).total_cmp(&d(b))
            });
            if let Some(v) = nearest {
                let (px, py, _) = picture.project(Vec3::from(mesh.positions[v as usize]));
                canvas.dot(px, py, 2.0, [200, 0, 0]);
                canvas.text(
                    px as i32 + 3,
                    py as i32 - 4,
                    &v.to_string(),
                    1,
                    [140, 0, 0],
                    [255, 255, 255],
                );
            }
        }
    }
    canvas
}
