//! The per-frame wrinkle map (thesis §8.6): region maps weighted by their pairs' compression p,
//! blended over a base map in texture space. The CPU reference of shaders/wrinkle.wgsl.
//!
//! Normals are blended as height slopes (n.xy / n.z summed, weighted), which is how heights add;
//! averaging the normals themselves would flatten overlapping wrinkles. A texel no weighted
//! region touches keeps the base map's bytes, so all-zero weights give the base map exactly.

use super::normal_map::{encode_normal, slopes, NormalMap, FLAT};
use crate::error::{Error, Result};

/// Checks the maps share one size and there is a weight per region.
pub fn check_maps(base: &NormalMap, regions: &[NormalMap], weights: Option<&[f32]>) -> Result<()> {
    if let Some(i) = regions
        .iter()
        .position(|r| (r.width, r.height) != (base.width, base.height))
    {
        return Err(Error::invalid_field(
            "wrinkle blend",
            format!("regions[{i}]"),
            format!(
                "wrinkle region map {i} is {}×{}, the base map {}×{}",
                regions[i].width, regions[i].height, base.width, base.height
            ),
        ));
    }
    if let Some(w) = weights {
        if w.len() != regions.len() {
            return Err(Error::invalid_field(
                "wrinkle blend",
                "weights",
                format!(
                    "{} wrinkle weights for {} region maps",
                    w.len(),
                    regions.len()
                ),
            ));
        }
        if let Some(i) = w.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid_field(
                "wrinkle blend",
                format!("weights[{i}]"),
                format!("wrinkle weight {i} is {}", w[i]),
            ));
        }
    }
    Ok(())
}

/// One blended texel: the same operations, in the same order, as the shader's `blend`.
pub fn blend_texel(
    base: [u8; 4],
    regions: impl Iterator<Item = [u8; 4]>,
    weights: &[f32],
) -> [u8; 4] {
    let mut s = slopes(base);
    let mut touched = false;
    for (t, &w) in regions.zip(weights) {
        if w > 0.0 && t[..3] != FLAT[..3] {
            let r = slopes(t);
            s[0] += w * r[0];
            s[1] += w * r[1];
            touched = true;
        }
    }
    if !touched {
        return base;
    }
    let len = (s[0] * s[0] + s[1] * s[1] + 1.0).sqrt();
    encode_normal([s[0] / len, s[1] / len, 1.0 / len])
}

/// The blended map of one frame.
pub fn blend(base: &NormalMap, regions: &[NormalMap], weights: &[f32]) -> Result<NormalMap> {
    check_maps(base, regions, Some(weights))?;
    let texels = (0..base.texels.len())
        .map(|i| blend_texel(base.texels[i], regions.iter().map(|r| r.texels[i]), weights))
        .collect();
    Ok(NormalMap {
        texels,
        ..base.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wrinkle::normal_map::{LineOptions, NormalMap};

    fn line_map(x: u32) -> NormalMap {
        let (w, h) = (32u32, 8u32);
        let d: Vec<f32> = (0..w * h).map(|i| f32::from(i % w == x)).collect();
        NormalMap::from_darkness(&d, w, h, &LineOptions::default())
    }

    #[test]
    fn zero_weights_give_the_base_and_weights_add_slopes() {
        let base = line_map(1);
        let regions = [line_map(12), line_map(26)];
        assert_eq!(blend(&base, &regions, &[0.0, 0.0]).unwrap(), base);
        let full = blend(&base, &regions, &[1.0, 0.0]).unwrap();
        let at = |m: &NormalMap, x: u32| m.texels[(4 * 32 + x) as usize];
        // Where only the first region has a wrinkle, the blend is that region's texel (within
        // the byte the renormalisation may move).
        let (a, b) = (at(&full, 14), at(&regions[0], 14));
        assert!(
            b[0] < 116 && (0..3).all(|i| a[i].abs_diff(b[i]) <= 1),
            "{a:?} {b:?}"
        );
        assert_eq!(
            at(&full, 28),
            at(&base, 28),
            "the unweighted region adds nothing"
        );
        let half = blend(&base, &regions, &[0.5, 0.0]).unwrap();
        assert!(at(&half, 14)[0] < 128 && at(&half, 14)[0] > at(&full, 14)[0]);
        assert!(blend(&base, &regions, &[1.0]).is_err());
        assert!(blend(&base, &regions, &[f32::NAN, 0.0]).is_err());
    }
}
