//! Tangent-space normal maps (glTF's convention: +X along increasing u, +Y towards the top of
//! the image, +Z out of the surface), stored as RGBA8. Bytes map to components as
//! (b − 128) / 127, so 128 is exactly 0 and a flat texel is (128, 128, 255): flat areas of a
//! region map add nothing when maps are blended.
//!
//! `from_darkness` turns a drawing of dark lines (the thesis drew wrinkles by hand, §8.6) into
//! a map: the darkness is blurred into a height field of furrows, and the normals are the
//! height's gradient.

use crate::error::{Error, Result};
use std::path::Path;

/// A tangent-space normal map (a wrinkle map or a region map), RGBA8 as the module describes.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalMap {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Row-major from the top row, RGBA8 (alpha 255).
    pub texels: Vec<[u8; 4]>,
}

/// A flat texel: the normal (0, 0, 1), no wrinkle.
pub const FLAT: [u8; 4] = [128, 128, 255, 255];

/// A component in [−1, 1] as a byte.
pub fn encode(c: f32) -> u8 {
    (c * 127.0 + 128.0).round().clamp(0.0, 255.0) as u8
}

/// A byte as a component in [−1, 1]; 128 is exactly 0.
pub fn decode(b: u8) -> f32 {
    ((b as f32 - 128.0) / 127.0).clamp(-1.0, 1.0)
}

/// A unit normal as a texel (alpha 255).
pub fn encode_normal(n: [f32; 3]) -> [u8; 4] {
    [encode(n[0]), encode(n[1]), encode(n[2]), 255]
}

/// The height slopes (∂h/∂x, ∂h/∂y) a texel's normal stands for: n ∝ (−sx, −sy, 1)… kept as
/// n.xy / n.z, the quantity blending adds up (see `blend`).
pub fn slopes(t: [u8; 4]) -> [f32; 2] {
    let z = decode(t[2]).max(1.0 / 127.0);
    [decode(t[0]) / z, decode(t[1]) / z]
}

/// Options for turning line drawings into normal maps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineOptions {
    /// Width of a wrinkle in pixels: the blur's σ is half of it.
    pub width_px: f32,
    /// Slope of the furrow's walls (1: 45° at the steepest point of a line `width_px` wide).
    pub strength: f32,
    /// Light lines on a dark background instead.
    pub invert: bool,
}

impl Default for LineOptions {
    fn default() -> Self {
        LineOptions {
            width_px: 6.0,
            strength: 1.0,
            invert: false,
        }
    }
}

impl NormalMap {
    /// A `width × height` map of flat texels: no wrinkle anywhere.
    pub fn flat(width: u32, height: u32) -> NormalMap {
        NormalMap {
            width,
            height,
            texels: vec![FLAT; (width * height) as usize],
        }
    }

    /// Reads a normal map stored as an image file (PNG or another format the `image` crate reads).
    pub fn load(path: &Path) -> Result<NormalMap> {
        let img = image::load_from_memory(&crate::io::read(path)?)
            .map_err(|e| Error::format(path, "image", e.to_string()))?
            .to_rgba8();
        Ok(NormalMap {
            width: img.width(),
            height: img.height(),
            texels: img.pixels().map(|p| p.0).collect(),
        })
    }

    /// The map as an RGB image, alpha dropped.
    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_fn(self.width, self.height, |x, y| {
            let t = self.texels[(y * self.width + x) as usize];
            image::Rgb([t[0], t[1], t[2]])
        })
    }

    /// Writes the map as an RGB PNG, atomically.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::picture::Canvas {
            image: self.to_image(),
        }
        .save_png(path)
    }

    /// The decoded unit normal at pixel (x, y), clamped to the map.
    pub fn normal_at(&self, x: i64, y: i64) -> [f32; 3] {
        let x = x.clamp(0, self.width as i64 - 1) as u32;
        let y = y.clamp(0, self.height as i64 - 1) as u32;
        let t = self.texels[(y * self.width + x) as usize];
        let n = glam::Vec3::new(decode(t[0]), decode(t[1]), decode(t[2])).normalize_or_zero();
        n.to_array()
    }

    /// The normal at texture coordinate `uv` (glTF: v = 0 at the top row), bilinear.
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 3] {
        let x = uv[0] * self.width as f32 - 0.5;
        let y = uv[1] * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at =
            |dx: i64, dy: i64| glam::Vec3::from(self.normal_at(x0 as i64 + dx, y0 as i64 + dy));
        let top = at(0, 0).lerp(at(1, 0), fx);
        let bottom = at(0, 1).lerp(at(1, 1), fx);
        top.lerp(bottom, fy).normalize_or_zero().to_array()
    }

    /// A normal map of the furrows drawn as `darkness` (0 paper … 1 ink), `width × height`.
    pub fn from_darkness(
        darkness: &[f32],
        width: u32,
        height: u32,
        opts: &LineOptions,
    ) -> NormalMap {
        let sigma = (opts.width_px * 0.5).max(0.0);
        let field = image::ImageBuffer::<image::Luma<f32>, Vec<f32>>::from_raw(
            width,
            height,
            darkness.to_vec(),
        )
        .expect("darkness holds width × height values");
        let blurred = if sigma > 0.0 {
            image::imageops::blur(&field, sigma)
        } else {
            field
        };
        let b = |x: i64, y: i64| {
            let x = x.clamp(0, width as i64 - 1) as u32;
            let y = y.clamp(0, height as i64 - 1) as u32;
            blurred.get_pixel(x, y).0[0]
        };
        // Height h = −darkness (a furrow); slopes scaled by σ so the wall steepness does not
        // depend on the line width. n ∝ (−∂h/∂x, −∂h/∂up, 1) with up = −y in the image.
        let k = opts.strength * sigma.max(0.5) * 1.6;
        let texels = (0..height as i64)
            .flat_map(|y| (0..width as i64).map(move |x| (x, y)))
            .map(|(x, y)| {
                let gx = 0.5 * (b(x + 1, y) - b(x - 1, y));
                let gy = 0.5 * (b(x, y + 1) - b(x, y - 1));
                let n = glam::Vec3::new(k * gx, -k * gy, 1.0).normalize();
                encode_normal(n.to_array())
            })
            .collect();
        NormalMap {
            width,
            height,
            texels,
        }
    }

    /// A normal map of the lines drawn in the image at `path` (dark on white unless inverted).
    pub fn from_line_drawing(path: &Path, opts: &LineOptions) -> Result<NormalMap> {
        let img = image::load_from_memory(&crate::io::read(path)?)
            .map_err(|e| Error::format(path, "image", e.to_string()))?
            .to_luma32f();
        if img.width() == 0 || img.height() == 0 {
            return Err(Error::format(path, "image", "the drawing is empty"));
        }
        let darkness: Vec<f32> = img
            .pixels()
            .map(|p| {
                let l = p.0[0].clamp(0.0, 1.0);
                if opts.invert {
                    l
                } else {
                    1.0 - l
                }
            })
            .collect();
        Ok(NormalMap::from_darkness(
            &darkness,
            img.width(),
            img.height(),
            opts,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_round_trip_and_128_is_zero() {
        assert_eq!(decode(128), 0.0);
        assert_eq!(decode(255), 1.0);
        for b in 1..=255u8 {
            assert_eq!(encode(decode(b)), b);
        }
        assert_eq!(slopes(FLAT), [0.0, 0.0]);
    }

    #[test]
    fn a_dark_vertical_line_tilts_normals_away_from_its_centre() {
        let (w, h) = (64u32, 16u32);
        let darkness: Vec<f32> = (0..w * h)
            .map(|i| if i % w == 32 { 1.0 } else { 0.0 })
            .collect();
        let map = NormalMap::from_darkness(&darkness, w, h, &LineOptions::default());
        let at = |x: u32| map.texels[(8 * w + x) as usize];
        // A furrow: left of the line the floor falls to the right (normal leans right, +x)...
        assert!(at(29)[0] > 140, "{:?}", at(29));
        assert!(at(35)[0] < 116, "{:?}", at(35));
        // ...the bottom of the furrow and far paper are flat, and nothing tilts in y.
        assert_eq!(at(32)[0], 128);
        assert_eq!(at(2), FLAT);
        assert!(map.texels.iter().all(|t| t[1] == 128));
    }
}
