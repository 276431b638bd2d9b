//! Orthographic mesh rasterizer with a z-buffer and a triangle-id buffer.

use super::Canvas;
use crate::mesh::Mesh;
use glam::Vec3;

/// Where the picture looks from: `forward` points from the face towards the viewer, `up` is the
/// picture's up. Screen right is `up × forward` (the performer's left for a front view).
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// From the face towards the viewer; need not be unit length.
    pub forward: Vec3,
    /// The picture's up; made orthogonal to `forward` when drawn.
    pub up: Vec3,
}

impl View {
    /// The glTF convention: +Y up, +Z out of the face.
    pub const FRONT: View = View {
        forward: Vec3::Z,
        up: Vec3::Y,
    };
    fn right(&self) -> Vec3 {
        self.up.cross(self.forward).normalize()
    }

    /// The axes (right, up, forward) as a picture draws them: up made orthogonal to forward.
    pub fn axes(&self) -> (Vec3, Vec3, Vec3) {
        let right = self.right();
        (
            right,
            right.cross(-self.forward).normalize(),
            self.forward.normalize(),
        )
    }
}

impl View {
    /// Looking at the face of `frame` (its forward axis towards the viewer, its up axis up).
    pub fn facing(frame: &crate::face_frame::FaceFrame) -> View {
        View {
            forward: frame.forward.as_vec3(),
            up: frame.up.as_vec3(),
        }
    }
}

/// The mesh cropped to the box of `points` grown by `grow` times its size on every side, so
/// they fill a picture; the whole mesh when no triangle would remain.
pub fn crop_around(mesh: &Mesh, points: impl IntoIterator<Item = Vec3>, grow: f32) -> Mesh {
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for p in points {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let margin = (hi - lo) * grow;
    let cropped = crop(mesh, lo - margin, hi + margin);
    if cropped.triangles.is_empty() {
        mesh.clone()
    } else {
        cropped
    }
}

/// The mesh with only the triangles that lie wholly inside the box `lo..hi`; vertices keep
/// their indices, so a picture of the crop still picks vertices of the whole mesh.
pub fn crop(mesh: &Mesh, lo: Vec3, hi: Vec3) -> Mesh {
    let inside = |i: u32| {
        mesh.positions.get(i as usize).is_some_and(|p| {
            let p = Vec3::from(*p);
            p.cmpge(lo).all() && p.cmple(hi).all()
        })
    };
    Mesh {
        triangles: mesh
            .triangles
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&i| inside(i)))
            .collect(),
        morph_targets: Vec::new(),
        ..mesh.clone()
    }
}

/// A rendered mesh: the shaded picture plus what lies under every pixel.
pub struct MeshPicture {
    /// The shaded picture, white where no triangle lies.
    pub canvas: Canvas,
    /// Triangle index under each pixel (row-major), `u32::MAX` for background.
    pub triangle_ids: Vec<u32>,
    depth: Vec<f32>,
    view: View,
    centre: Vec3,
    pixels_per_unit: f32,
}

impl MeshPicture {
    /// Renders `mesh` seen from `view`, fitted into `width × height` with a margin.
    pub fn render(mesh: &Mesh, view: View, width: u32, height: u32) -> MeshPicture {
        MeshPicture::render_coloured(mesh, view, width, height, None)
    }

    /// As `render`, with a colour per vertex interpolated across each triangle and shaded.
    pub fn render_coloured(
        mesh: &Mesh,
        view: View,
        width: u32,
        height: u32,
        colours: Option<&[[u8; 3]]>,
    ) -> MeshPicture {
        let mut pic = MeshPicture::fitted(mesh, view, width, height);
        let pts: Vec<Vec3> = mesh.positions.iter().map(|p| Vec3::from(*p)).collect();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|i| pts.get(i as usize).copied().unwrap_or(Vec3::ZERO));
            let n = (b - a).cross(c - a).normalize_or_zero();
            // Two-sided Lambert with a little ambient: enough to read the shape.
            let shade = 0.25 + 0.75 * n.dot(pic.view.forward).abs();
            let vc = colours.map(|cs| {
                tri.map(|i| {
                    let c = cs.get(i as usize).copied().unwrap_or([255; 3]);
                    Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)
                })
            });
            let g = shade.clamp(0.0, 1.0);
            pic.fill_triangle(t as u32, [a, b, c], |l| match vc {
                Some(c) => (c[0] * l[0] + c[1] * l[1] + c[2] * l[2]) * (0.35 + 0.65 * g),
                None => Vec3::new(235.0, 235.0, 211.5 + 20.0 / g.max(1e-3)) * g,
            });
        }
        pic
    }

    /// Renders `mesh` with a colour (0…255) per pixel from `shade(triangle, barycentric)`:
    /// per-pixel lighting, normal mapping and the like belong to the caller.
    pub fn render_with(
        mesh: &Mesh,
        view: View,
        width: u32,
        height: u32,
        shade: impl Fn(u32, [f32; 3]) -> Vec3,
    ) -> MeshPicture {
        let mut pic = MeshPicture::fitted(mesh, view, width, height);
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let corners = tri.map(|i| {
                mesh.positions
                    .get(i as usize)
                    .map_or(Vec3::ZERO, |p| Vec3::from(*p))
            });
            pic.fill_triangle(t as u32, corners, |l| shade(t as u32, l));
        }
        pic
    }

    /// A blank picture whose projection fits `mesh` into `width × height` with a margin.
    fn fitted(mesh: &Mesh, view: View, width: u32, height: u32) -> MeshPicture {
        let (right, up, forward) = view.axes();
        let view = View { forward, up };
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        // Fit what is drawn: vertices that some triangle uses (see `crop`).
        for p in mesh
            .triangles
            .iter()
            .flatten()
            .filter_map(|&i| mesh.positions.get(i as usize))
        {
            let p = Vec3::from(*p);
            let s = Vec3::new(p.dot(right), p.dot(up), p.dot(view.forward));
            lo = lo.min(s);
            hi = hi.max(s);
        }
        let extent = (hi - lo).max(Vec3::splat(1e-9));
        let pixels_per_unit = 0.92 * (width as f32 / extent.x).min(height as f32 / extent.y);
        let mid = (lo + hi) * 0.5;
        let centre = right * mid.x + up * mid.y + view.forward * mid.z;
        MeshPicture {
            canvas: Canvas::new(width, height, [255, 255, 255]),
            triangle_ids: vec![u32::MAX; width as usize * height as usize],
            depth: vec![f32::NEG_INFINITY; width as usize * height as usize],
            view,
            centre,
            pixels_per_unit,
        }
    }

    /// Pixel coordinates and depth of a world point.
    pub fn project(&self, p: Vec3) -> (f32, f32, f32) {
        let d = p - self.centre;
        let w = self.canvas.width() as f32;
        let h = self.canvas.height() as f32;
        (
            w * 0.5 + d.dot(self.view.right()) * self.pixels_per_unit,
            h * 0.5 - d.dot(self.view.up) * self.pixels_per_unit,
            d.dot(self.view.forward),
        )
    }

    /// Whether a world point is visible (not behind the rendered surface).
    pub fn visible(&self, p: Vec3, tolerance: f32) -> bool {
        let (x, y, z) = self.project(p);
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        if xi < 0 || yi < 0 || xi >= self.canvas.width() as i64 || yi >= self.canvas.height() as i64
        {
            return false;
        }
        z >= self.depth[(yi as u32 * self.canvas.width() + xi as u32) as usize] - tolerance
    }

    /// The triangle under a pixel, if any.
    pub fn triangle_at(&self, x: u32, y: u32) -> Option<u32> {
        if x >= self.canvas.width() || y >= self.canvas.height() {
            return None;
        }
        Some(self.triangle_ids[(y * self.canvas.width() + x) as usize]).filter(|&t| t != u32::MAX)
    }

    fn fill_triangle(&mut self, id: u32, tri: [Vec3; 3], colour: impl Fn([f32; 3]) -> Vec3) {
        let s = tri.map(|p| self.project(p));
        let (w, h) = (self.canvas.width(), self.canvas.height());
        for_each_pixel(
            [(s[0].0, s[0].1), (s[1].0, s[1].1), (s[2].0, s[2].1)],
            w,
            h,
            |x, y, l| {
                let z = l[0] * s[0].2 + l[1] * s[1].2 + l[2] * s[2].2;
                let i = y as usize * w as usize + x as usize;
                if z > self.depth[i] {
                    self.depth[i] = z;
                    self.triangle_ids[i] = id;
                    let c = colour(l).clamp(Vec3::ZERO, Vec3::splat(255.0));
                    self.canvas.image.put_pixel(
                        x,
                        y,
                        image::Rgb([c.x as u8, c.y as u8, c.z as u8]),
                    );
                }
            },
        );
    }
}

/// Calls `f(x, y, barycentric)` for every pixel centre inside the screen-space triangle `s`
/// (clipped to `width × height`).
pub fn for_each_pixel(
    s: [(f32, f32); 3],
    width: u32,
    height: u32,
    mut f: impl FnMut(u32, u32, [f32; 3]),
) {
    let (w, h) = (width as i32, height as i32);
    let lo = |k: fn(&(f32, f32)) -> f32| s.iter().map(k).fold(f32::INFINITY, f32::min);
    let hi = |k: fn(&(f32, f32)) -> f32| s.iter().map(k).fold(f32::NEG_INFINITY, f32::max);
    let (min_x, max_x) = (
        lo(|p| p.0).floor().max(0.0) as i32,
        (hi(|p| p.0).ceil() as i32).min(w - 1),
    );
    let (min_y, max_y) = (
        lo(|p| p.1).floor().max(0.0) as i32,
        (hi(|p| p.1).ceil() as i32).min(h - 1),
    );
    let area = (s[1].0 - s[0].0) * (s[2].1 - s[0].1) - (s[2].0 - s[0].0) * (s[1].1 - s[0].1);
    if area.abs() < 1e-12 {
        return;
    }
    for y in min_y..=max_y {
        for x in min_x..=max_x {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let e = |i: usize, j: usize| {
                ((s[j].0 - s[i].0) * (py - s[i].1) - (px - s[i].0) * (s[j].1 - s[i].1)) / area
            };
            let l = [e(1, 2), e(2, 0), e(0, 1)];
            if l.iter().all(|v| *v >= 0.0) {
                f(x as u32, y as u32, l);
            }
        }
    }
}
