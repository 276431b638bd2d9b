//! Weight maps (thesis Fig. 8.15–8.20): a marker's weight per vertex, red for 1 to blue for 0,
//! on a rendered view of the mesh or in texture space, and contact sheets of several.

use super::raster::for_each_pixel;
use super::{Canvas, MeshPicture, View};
use crate::mesh::Mesh;

/// Blue (0) → cyan → green → yellow → red (1), the thesis' gradient.
pub fn weight_colour(w: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [40.0, 60.0, 220.0],
        [0.0, 200.0, 230.0],
        [40.0, 200.0, 60.0],
        [250.0, 220.0, 0.0],
        [230.0, 30.0, 30.0],
    ];
    let t = w.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f32;
    std::array::from_fn(|c| (STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f) as u8)
}

/// The mesh seen from `view`, each vertex coloured by its weight, with a title.
pub fn draw_weight_map(mesh: &Mesh, weights: &[f32], view: View, size: u32, title: &str) -> Canvas {
    let colours: Vec<[u8; 3]> = weights.iter().map(|w| weight_colour(*w)).collect();
    let mut canvas = MeshPicture::render_coloured(mesh, view, size, size, Some(&colours)).canvas;
    canvas.text(6, 6, title, 1, [0, 0, 0], [255, 255, 255]);
    canvas
}

/// The weights in texture space (u right, v up), like a texture the mesh could wear. `None`
/// for a mesh without UVs.
pub fn draw_uv_weight_map(mesh: &Mesh, weights: &[f32], size: u32) -> Option<Canvas> {
    let uvs = mesh.uvs.as_ref()?;
    let mut canvas = Canvas::new(size, size, [255, 255, 255]);
    let s = size as f32;
    for tri in &mesh.triangles {
        let Some(uv) = tri
            .iter()
            .map(|&i| uvs.get(i as usize).copied())
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let pts = [0, 1, 2].map(|k| (uv[k][0] * s, (1.0 - uv[k][1]) * s));
        let w = tri.map(|i| weights.get(i as usize).copied().unwrap_or(0.0));
        for_each_pixel(pts, size, size, |x, y, l| {
            let c = weight_colour(w[0] * l[0] + w[1] * l[1] + w[2] * l[2]);
            canvas.image.put_pixel(x, y, image::Rgb(c));
        });
    }
    Some(canvas)
}

/// Up to `tiles` frame indices spread evenly over `frames`, first and last included, each once
/// (a take shorter than the sheet gets one tile per frame).
pub fn sheet_indices(frames: usize, tiles: usize) -> Vec<usize> {
    if frames == 0 || tiles == 0 {
        return Vec::new();
    }
    let mut picked: Vec<usize> = (0..tiles)
        .map(|i| i * (frames - 1) / (tiles - 1).max(1))
        .collect();
    picked.dedup();
    picked
}

/// Tiles of equal size in rows of `columns`.
pub fn contact_sheet(tiles: &[Canvas], columns: usize) -> Canvas {
    let columns = columns.max(1);
    let (w, h) = tiles.first().map_or((1, 1), |t| (t.width(), t.height()));
    let rows = tiles.len().div_ceil(columns).max(1);
    let mut sheet = Canvas::new(w * columns as u32, h * rows as u32, [255, 255, 255]);
    for (i, t) in tiles.iter().enumerate() {
        let (x0, y0) = ((i % columns) as u32 * w, (i / columns) as u32 * h);
        for (x, y, p) in t.image.enumerate_pixels() {
            if x < w && y < h {
                sheet.image.put_pixel(x0 + x, y0 + y, *p);
            }
        }
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::sheet_indices;

    #[test]
    fn sheet_indices_are_distinct_and_span_the_take() {
        assert_eq!(sheet_indices(1, 8), vec![0]);
        assert_eq!(sheet_indices(3, 8), vec![0, 1, 2]);
        assert_eq!(sheet_indices(7, 8), (0..7).collect::<Vec<_>>());
        assert_eq!(sheet_indices(100, 8), vec![0, 14, 28, 42, 56, 70, 84, 99]);
        assert!(sheet_indices(0, 8).is_empty());
    }
}
