//! Wrinkles: the compression CSV against an independent reading of the TRC file, and the GPU
//! blend (shaders/wrinkle.wgsl) against its CPU reference on the head's default region maps.

use crate::command::scratch_dir;
use markerskin::markerset::MarkerSet;
use markerskin::wrinkle::blend::blend;
use markerskin::wrinkle::gpu::WrinkleBlender;
use markerskin::wrinkle::{self, CompressionOptions, LineOptions, NormalMap};
use std::collections::HashMap;
use std::path::Path;

/// Marker name → per-frame positions, read straight from the TRC text (tab separated: five
/// header lines, names on line 4 every third column from column 3, data from line 6).
fn read_trc_by_hand(path: &Path) -> HashMap<String, Vec<[f64; 3]>> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let names: Vec<&str> = lines[3].split('\t').skip(2).step_by(3).collect();
    let mut out: HashMap<String, Vec<[f64; 3]>> = HashMap::new();
    for row in lines[5..].iter().filter(|l| !l.trim().is_empty()) {
        let cells: Vec<&str> = row.split('\t').collect();
        for (m, name) in names.iter().enumerate() {
            let value = |k: usize| {
                cells[2 + 3 * m + k]
                    .trim()
                    .parse::<f64>()
                    .unwrap_or(f64::NAN)
            };
            out.entry(name.trim().to_string())
                .or_default()
                .push([value(0), value(1), value(2)]);
        }
    }
    out
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn compression_csv_matches_an_independent_reading_of_the_take() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let take = root.join("assets/takes/CheeksMoCap.trc");
    let dir = scratch_dir("compression");
    let csv = dir.join("p.csv");
    for amplify in [1.0, 1.7] {
        let out = crate::command::markerskin()
            .args(["compression", "--take", take.to_str().unwrap(), "--amplify"])
            .arg(amplify.to_string())
            .args(["--scale", "6", "-o", csv.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut rows = text.lines();
        let header: Vec<&str> = rows.next().unwrap().split(',').collect();
        let set = MarkerSet::preset("animface41").unwrap();
        let names: Vec<&str> = set.wrinkle_pairs.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(header[2..], names[..]);
        let trc = read_trc_by_hand(&take);
        let (mut worst, mut frames, mut nonzero) = (0.0f64, 0, 0);
        for (f, row) in rows.enumerate() {
            let cells: Vec<&str> = row.split(',').collect();
            assert_eq!(cells[0].parse::<usize>().unwrap(), f);
            for (i, pair) in set.wrinkle_pairs.iter().enumerate() {
                let (a, b) = (&trc[&pair.markers[0]], &trc[&pair.markers[1]]);
                // Eq. 8.33 with the markers where the amplified expression puts them; the
                // head's rigid motion leaves distances alone, so the raw take serves at A = 1.
                let d0 = distance(a[0], b[0]);
                let df = if amplify == 1.0 {
                    distance(a[f], b[f])
                } else {
                    f64::NAN
                };
                let got: f64 = cells[2 + i].parse().unwrap();
                assert!((0.0..=1.0).contains(&got));
                if df.is_finite() {
                    let want = (6.0 * (d0 - df).abs() / d0).clamp(0.0, 1.0);
                    worst = worst.max((got - want).abs());
                }
                nonzero += usize::from(got > 0.05);
            }
            frames += 1;
        }
        assert_eq!(frames, 1499);
        if amplify == 1.0 {
            eprintln!("CheeksMoCap: worst |p_csv − p_independent| = {worst:.2e}");
            assert!(worst < 1e-8, "{worst}");
            assert!(
                nonzero > 1000,
                "the take compresses: {nonzero} values above 0.05"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn amplified_compression_measures_the_amplified_markers() {
    let scene = markerskin::defaults::default_scene("EyebrowsMoCap.trc", None).unwrap();
    let (take, set) = (scene.take, scene.set);
    let opts = |amplify| CompressionOptions {
        amplify,
        scale: 1.0,
        ..CompressionOptions::default()
    };
    let one = wrinkle::compression_track(&take, &set, &opts(1.0)).unwrap();
    let two = wrinkle::compression_track(&take, &set, &opts(2.0)).unwrap();
    // With the markers moved twice as far, p grows for every pair the take compresses.
    let n = one.pairs.len();
    let total = |t: &wrinkle::CompressionTrack| t.p.iter().sum::<f64>();
    assert!(
        total(&two) > 1.5 * total(&one),
        "{} {}",
        total(&two),
        total(&one)
    );
    assert!(
        one.p[..n].iter().all(|&p| p == 0.0),
        "the reference frame is neutral"
    );
    let bad = CompressionOptions {
        reference_frame: take.frames(),
        ..CompressionOptions::default()
    };
    let e = wrinkle::compression_track(&take, &set, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("reference frame"), "{e}");
}

#[test]
fn gpu_blend_equals_cpu_and_zero_weights_give_the_base_exactly() {
    let Some(ctx) = crate::device("wrinkle: GPU blend against the CPU") else {
        return;
    };
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap();
    let size = 512;
    let regions = wrinkle::default_region_maps(
        &scene.mesh,
        &scene.retarget,
        &scene.set,
        size,
        &LineOptions::default(),
    )
    .unwrap();
    // A base with its own relief (diagonal stripes), so "the base" is not just flat.
    let stripes: Vec<f32> = (0..size * size)
        .map(|i| f32::from((i % size + i / size) % 64 < 3))
        .collect();
    let base = NormalMap::from_darkness(&stripes, size, size, &LineOptions::default());
    let blender = WrinkleBlender::new(&ctx, &base, &regions.maps).unwrap();
    let zeros = vec![0.0; regions.maps.len()];
    blender.blend(&ctx, &zeros).unwrap();
    assert!(
        blender.read(&ctx).unwrap() == base,
        "GPU: zero weights change the base"
    );
    assert!(
        blend(&base, &regions.maps, &zeros).unwrap() == base,
        "CPU: zero weights change the base"
    );
    let track = wrinkle::compression_track(&scene.take, &scene.set, &CompressionOptions::default())
        .unwrap();
    for frame in [200, 700, 1100] {
        let w = track.weights(frame);
        blender.blend(&ctx, &w).unwrap();
        let gpu = blender.read(&ctx).unwrap();
        let cpu = blend(&base, &regions.maps, &w).unwrap();
        let diff: Vec<u8> = gpu
            .texels
            .iter()
            .zip(&cpu.texels)
            .flat_map(|(a, b)| (0..4).map(move |i| a[i].abs_diff(b[i])))
            .collect();
        let worst = diff.iter().copied().max().unwrap();
        let off = diff.iter().filter(|&&d| d > 0).count();
        let changed = cpu
            .texels
            .iter()
            .zip(&base.texels)
            .filter(|(a, b)| a != b)
            .count();
        eprintln!(
            "frame {frame}: {changed} texels wrinkled; GPU/CPU worst {worst} LSB, {off} of {} channels differ",
            diff.len()
        );
        assert!(changed > 500, "the frame wrinkles something");
        assert!(worst <= 1, "frame {frame}: {worst} LSB");
        assert!(
            off * 1000 < diff.len(),
            "frame {frame}: {off} channels differ"
        );
    }
}
