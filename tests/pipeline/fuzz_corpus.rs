//! The fuzz corpus (fuzz/corpus/<reader>/: valid seeds) and what fuzzing found
//! (fuzz/regressions/<reader>/: inputs that once crashed a reader) run through the readers on
//! every `cargo test`: seeds must still be accepted, regressions must not panic.

use std::path::Path;

fn each(dir: &str, check: impl Fn(&str, &Path, bool)) -> usize {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut n = 0;
    let Ok(readers) = std::fs::read_dir(&root) else {
        return 0;
    };
    for reader in readers {
        let reader = reader.unwrap().path();
        let name = reader.file_name().unwrap().to_str().unwrap().to_string();
        for file in std::fs::read_dir(&reader).unwrap() {
            let file = file.unwrap().path();
            let bytes = std::fs::read(&file).unwrap();
            check(&name, &file, markerskin::fuzzing::reader(&name, &bytes));
            n += 1;
        }
    }
    n
}

#[test]
fn seeds_are_accepted_and_regressions_do_not_panic() {
    let seeds = each("fuzz/corpus", |name, file, ok| {
        assert!(ok, "{name} refuses its seed {}", file.display());
    });
    assert!(seeds >= 9, "a seed per reader: {seeds}");
    let found = each("fuzz/regressions", |_, _, _| {});
    eprintln!("{seeds} seeds accepted, {found} regression inputs read without a panic");
}
