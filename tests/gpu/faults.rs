//! Faults during a batch, injected through MARKERSKIN_INJECT_FAULT: a GPU device lost (really
//! destroyed) or out of memory mid-stimulus fails that stimulus alone, the batch goes on (on a
//! new device after a loss), nothing half-written is left, and a rerun renders what failed.

use crate::command::fresh_dir;
use crate::common;

use std::path::{Path, PathBuf};
use std::process::Output;

/// Whether a GPU adapter is there; with MARKERSKIN_REQUIRE_GPU=1 its absence fails the test.
fn have_gpu(what: &str) -> bool {
    crate::device(what).is_some()
}

fn render(spec: &Path, out: &Path, fault: Option<&str>) -> Output {
    let mut c = crate::command::markerskin();
    c.args(["render", "--gpu", "--experiment"])
        .arg(spec)
        .arg("-o")
        .arg(out)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir());
    match fault {
        Some(f) => c.env("MARKERSKIN_INJECT_FAULT", f),
        None => c.env_remove("MARKERSKIN_INJECT_FAULT"),
    };
    c.output().unwrap()
}

/// The third of the four stimuli, which the faults hit.
const VICTIM: &str = "lee_brows_biharmonic_amp1.50_wrinkles-on_head-on_morph-none";
const LAST: &str = "lee_brows_biharmonic_amp1.50_wrinkles-off_head-on_morph-none";

fn setup(name: &str) -> (PathBuf, PathBuf) {
    let dir = fresh_dir(&format!("fault-{name}"));
    let spec = common::four_stimulus_spec(&dir, "10.0, 10.15", (96, 64));
    (spec, dir.join("out"))
}

fn manifest_ids(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("manifest.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect()
}

/// Runs the batch with `fault`, checks the victim alone failed and left nothing, then reruns.
fn fails_one_and_resumes(name: &str, fault: &str, says: &[&str]) {
    let (spec, out) = setup(name);
    let o = render(&spec, &out, Some(fault));
    let err = String::from_utf8_lossy(&o.stderr);
    // 3: the device failed, not the input.
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(&format!("stimulus {VICTIM} failed")), "{err}");
    for s in says {
        assert!(err.contains(s), "wanted '{s}' in:\n{err}");
    }
    assert!(
        err.contains("3 rendered, 0 already there, 1 failed"),
        "{err}"
    );
    let ids = manifest_ids(&out);
    assert_eq!(ids.len(), 3, "{ids:?}");
    assert!(
        !ids.iter().any(|i| i == VICTIM) && ids.iter().any(|i| i == LAST),
        "{ids:?}"
    );
    assert!(!out.join(VICTIM).exists(), "no half stimulus");
    assert!(!out.join(".partial").exists(), "no work left behind");
    let again = render(&spec, &out, None);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert!(
        err.contains("1 rendered, 3 already there, 0 failed"),
        "{err}"
    );
    assert_eq!(manifest_ids(&out).len(), 4);
    let frames = |id: &str| {
        std::fs::read_dir(out.join(id).join("frames"))
            .unwrap()
            .count()
    };
    assert_eq!(
        frames(VICTIM),
        frames(LAST),
        "the rerun renders every frame"
    );
    assert!(frames(VICTIM) > 3, "the faults hit mid-stimulus");
    std::fs::remove_dir_all(out.parent().unwrap()).ok();
}

#[test]
fn a_device_lost_mid_batch_fails_that_stimulus_and_the_batch_goes_on_on_a_new_device() {
    if have_gpu("faults: device lost mid-batch") {
        fails_one_and_resumes(
            "lost",
            &format!("device-lost:{VICTIM}:3"),
            &["device lost (Destroyed)", "opened '"],
        );
    }
}

#[test]
fn out_of_memory_mid_batch_fails_that_stimulus_and_the_batch_goes_on() {
    if have_gpu("faults: out of memory mid-batch") {
        fails_one_and_resumes(
            "oom",
            &format!("out-of-memory:{VICTIM}:2"),
            &["out of memory"],
        );
    }
}

#[test]
fn a_malformed_fault_spec_is_refused_up_front() {
    let (spec, out) = setup("spec");
    let o = render(&spec, &out, Some("melt:x:1"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("MARKERSKIN_INJECT_FAULT"), "{err}");
    std::fs::remove_dir_all(out.parent().unwrap()).ok();
}
