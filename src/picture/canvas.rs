//! An RGB canvas with dots, lines and 8×8 bitmap text (font8x8: public-domain glyphs, so
//! pictures need no font file).

use crate::error::Result;
use font8x8::UnicodeFonts;
use std::path::Path;

/// An RGB picture to draw on: pixel (0, 0) is the top-left corner.
#[derive(Clone)]
pub struct Canvas {
    /// The pixels, row-major from the top row.
    pub image: image::RgbImage,
}

impl Canvas {
    /// A `width × height` canvas filled with `background`.
    pub fn new(width: u32, height: u32, background: [u8; 3]) -> Canvas {
        Canvas {
            image: image::RgbImage::from_pixel(width, height, image::Rgb(background)),
        }
    }
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.image.width()
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.image.height()
    }

    /// Sets one pixel; a pixel outside the canvas is ignored.
    pub fn put(&mut self, x: i32, y: i32, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width() && (y as u32) < self.height() {
            self.image.put_pixel(x as u32, y as u32, image::Rgb(colour));
        }
    }

    /// A filled disc `radius` pixels round (x, y), clipped to the canvas.
    pub fn dot(&mut self, x: f32, y: f32, radius: f32, colour: [u8; 3]) {
        let r = radius.ceil() as i32;
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f32) <= radius * radius {
                    self.put(x.round() as i32 + dx, y.round() as i32 + dy, colour);
                }
            }
        }
    }

    /// A one-pixel line from `a` to `b` (pixel coordinates), clipped to the canvas.
    pub fn line(&mut self, a: (f32, f32), b: (f32, f32), colour: [u8; 3]) {
        let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as i32;
        for i in 0..=steps {
            let t = i as f32 / steps as f32;
            self.put(
                (a.0 + t * (b.0 - a.0)).round() as i32,
                (a.1 + t * (b.1 - a.1)).round() as i32,
                colour,
            );
        }
    }

    /// Draws `text` with its top-left corner at (x, y), each font pixel `scale` pixels wide, over
    /// a one-pixel halo so labels stay readable on any background.
    pub fn text(&mut self, x: i32, y: i32, text: &str, scale: i32, colour: [u8; 3], halo: [u8; 3]) {
        for pass in 0..2 {
            for (i, ch) in text.chars().enumerate() {
                let glyph = font8x8::BASIC_FONTS.get(ch).unwrap_or([0; 8]);
                for (row, bits) in glyph.iter().enumerate() {
                    for col in 0..8 {
                        if bits & (1 << col) == 0 {
                            continue;
                        }
                        for sy in 0..scale {
                            for sx in 0..scale {
                                let px = x + (i as i32 * 8 + col) * scale + sx;
                                let py = y + row as i32 * scale + sy;
                                if pass == 0 {
                                    for (ox, oy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                                        self.put(px + ox, py + oy, halo);
                                    }
                                } else {
                                    self.put(px, py, colour);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Writes the canvas as PNG, atomically.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::io::write_png(path, &image::DynamicImage::ImageRgb8(self.image.clone()))
    }
}
