//! Raw takes as exporters write them (issue 19): each AnimFace take with its rigid markers made
//! exactly rigid, corrupted with dropouts of 3–90 frames that may overlap (gaps up to seconds),
//! re-registered and shuffled, 0.15 mm jitter and 17° of head motion, written as TRC with lost
//! samples as 0 0 0 and as C3D, read back, cleaned, scored against the truth, animated and (one)
//! rendered.

use crate::command::scratch_dir;
use glam::DVec3;
use markerskin::clean::corrupt::{corrupt, rigid_head, CorruptionSpec, Truth};
use markerskin::clean::evaluate::evaluate;
use markerskin::clean::label::Reference;
use markerskin::clean::{clean_take, rigid_indices, CleanOptions, CleanResult};
use markerskin::markerset::MarkerSet;
use markerskin::mocap::{read_take, write_take, Provenance, Take};
use std::path::Path;

const TAKES: [&str; 3] = ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"];

use crate::shared::take_asset as asset;

/// RMS (m) of the samples of gaps longer than a second against the truth (as `evaluate`
/// scores fills: the labelled take, before the head motion comes off), and how many.
fn long_fill_rms(result: &CleanResult, truth: &Truth) -> (f64, usize) {
    let labelled = &result.labelled;
    let (mut sum, mut n) = (0.0, 0usize);
    for fill in result.report.fill.fills.iter().filter(|f| f.long) {
        let (Some(m), Some(c)) = (
            labelled.marker_index(&fill.marker),
            truth.clean.marker_index(&fill.marker),
        ) else {
            continue;
        };
        for f in fill.first_frame..=fill.last_frame {
            assert_eq!(labelled.provenance(f, m), Provenance::FilledLong);
            let (q, t) = truth.head[f];
            let want = q * DVec3::from(truth.clean.position(f, c)) + t;
            sum += (DVec3::from(labelled.position(f, m)) - want).length_squared();
            n += 1;
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// `markerskin animate` on the cleaned take: the chain takes it as it comes.
fn animate(take: &Take, path: &Path, out: &Path) {
    // Only the set's markers go on: extra fragments the labelling left have no name.
    let set = MarkerSet::preset("animface41").unwrap();
    let keep: Vec<usize> = (0..take.markers())
        .filter(|&m| set.get(&take.labels[m]).is_some())
        .collect();
    let positions = (0..take.frames())
        .flat_map(|f| keep.iter().map(move |&m| take.position(f, m)))
        .collect();
    let labels = keep.iter().map(|&m| take.labels[m].clone()).collect();
    let named = Take::new(labels, take.rate_hz, positions).unwrap();
    write_take(&named, path).unwrap();
    let glb = out.join("animated.glb");
    on_the_embedded_head("animate", path, &["--every", "400"], &glb);
    assert!(glb.metadata().unwrap().len() > 0);
}

/// `markerskin render` of a short stretch of the cleaned take: frames come out.
fn render(path: &Path, out: &Path) {
    let dir = out.join("render");
    let size = [
        "--seconds",
        "1,1.1",
        "--width",
        "160",
        "--height",
        "120",
        "--no-video",
    ];
    on_the_embedded_head("render", path, &size, &dir);
    let manifest = std::fs::read_to_string(dir.join("manifest.csv")).unwrap();
    assert_eq!(manifest.lines().count(), 2, "{manifest}");
}

/// Runs `markerskin COMMAND` with `take` on the embedded head (CPU, no wrinkles) into `output`.
fn on_the_embedded_head(command: &str, take: &Path, extra: &[&str], output: &Path) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = crate::command::markerskin()
        .args([command, "--mesh"])
        .arg(root.join("assets/LeePerrySmith.glb"))
        .arg("--correspondence")
        .arg(root.join("assets/correspondences/LeePerrySmith.toml"))
        .arg("--take")
        .arg(take)
        .args(extra)
        .args(["--no-wrinkles", "--cpu", "-o"])
        .arg(output)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{command}: {stderr}");
}

#[test]
fn raw_takes_with_zeros_or_residuals_clean_into_takes_the_chain_accepts() {
    let set = MarkerSet::preset("animface41").unwrap();
    let out = scratch_dir("raw-takes");
    for (i, name) in TAKES.iter().enumerate() {
        let original = read_take(&asset(name)).unwrap();
        let clean = rigid_head(&original, &rigid_indices(&original, &set).unwrap());
        let spec = CorruptionSpec {
            seed: 101 + i as u64,
            gap_frames: (3, 90),
            overlapping: true,
            jitter_m: 0.000_15,
            head_rotation_deg: 17.0,
            ..CorruptionSpec::default()
        };
        let (raw, truth) = corrupt(&clean, &spec);
        let reference =
            Reference::from_take_frame(&read_take(&asset(TAKES[(i + 1) % 3])).unwrap(), 0).unwrap();
        let zeros = out.join(format!("{i}.raw.trc"));
        markerskin::mocap::trc::write_trc_zeros(&raw, &zeros).unwrap();
        let c3d = out.join(format!("{i}.raw.c3d"));
        write_take(&raw, &c3d).unwrap();
        for file in [&zeros, &c3d] {
            let back = read_take(file).unwrap();
            assert!(
                (back.missing_fraction() - raw.missing_fraction()).abs() < 1e-9,
                "{}: zeros are missing",
                file.display()
            );
            let result =
                clean_take(&back, &set, Some(&reference), &CleanOptions::default()).unwrap();
            let e = evaluate(&back, &truth, &result, &set).unwrap();
            let (long_rms, long_n) = long_fill_rms(&result, &truth);
            eprintln!(
                "{name} from {}: {} raw markers -> {}, {} unresolved, missing {:.4}, labels {:.4}, \
                 fill RMS {:?} mm, long fills {long_n} at {:.2} mm RMS, head p95 {:.3}° worst {:.3}°",
                file.extension().unwrap().to_string_lossy(),
                back.markers(),
                result.take.markers(),
                e.unresolved,
                result.take.missing_fraction(),
                e.labelled_correctly,
                e.fill_rms_m.iter().map(|r| r.map(|r| (r * 1e4).round() / 10.0)).collect::<Vec<_>>(),
                long_rms * 1000.0,
                e.head_rotation_error_p95_deg,
                e.head_rotation_error_max_deg,
            );
            assert_eq!(
                result.take.missing_fraction(),
                0.0,
                "{name}: every sample present"
            );
            // The targets.
            assert_eq!(result.take.markers(), 41, "{name}");
            assert_eq!(e.unresolved, 0, "{name}");
            assert!(
                e.labelled_correctly >= 0.995,
                "{name}: {:.4}",
                e.labelled_correctly
            );
            assert!(e.head_rotation_error_max_deg < 0.5, "{name}");
            assert!(e.head_rotation_error_p95_deg < 0.2, "{name}");
            assert!(
                long_n > 0 && long_rms < 0.003,
                "{name}: long fills {long_rms} m"
            );
            assert!(e.fill_rms_m[0].unwrap() < 0.001, "{name}: short fills");
            // The C3D output keeps which samples are long fills (MARKERSKIN:LONG_FILLS).
            let long = |t: &Take| {
                t.provenances()
                    .iter()
                    .filter(|p| **p == Provenance::FilledLong)
                    .count()
            };
            let written = out.join(format!("{i}.clean.c3d"));
            write_take(&result.take, &written).unwrap();
            let back = read_take(&written).unwrap();
            assert!(long(&result.take) > 0, "{name}");
            assert_eq!(long(&back), long(&result.take), "{name}");
            if file == &zeros {
                let cleaned = out.join(format!("{i}.clean.trc"));
                animate(&result.take, &cleaned, &out);
                if i == 0 {
                    render(&cleaned, &out);
                }
            }
        }
    }
    std::fs::remove_dir_all(&out).ok();
}
