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

#[test]
fn takes_that_read_come_back_the_same_through_their_writer() {
    // `fuzzing::reader` asserts the round trip for C3D and TRC: real files from eight systems
    // and the embedded takes, then seeds damaged the way a fuzzer would (bytes flipped, lines
    // cut or doubled), each of which either fails to read or comes back the same.
    use markerskin::clean::corrupt::Rng;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut real = 0;
    for dir in ["tests/data/c3d", "assets/takes"] {
        for file in std::fs::read_dir(root.join(dir)).unwrap() {
            let file = file.unwrap().path();
            let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("");
            if ext == "c3d" || ext == "trc" {
                let bytes = std::fs::read(&file).unwrap();
                real += usize::from(markerskin::fuzzing::reader(ext, &bytes));
            }
        }
    }
    let mut rng = Rng::new(17);
    let (mut tried, mut read) = (0, 0);
    for name in ["trc", "c3d"] {
        for seed in std::fs::read_dir(root.join("fuzz/corpus").join(name)).unwrap() {
            let seed = std::fs::read(seed.unwrap().path()).unwrap();
            for _ in 0..1500 {
                let mut bytes = seed.clone();
                match rng.range(0, 2) {
                    0 => {
                        // `range` is inclusive at both ends.
                        for _ in 0..rng.range(1, 3) {
                            let at = rng.range(0, bytes.len() - 1);
                            bytes[at] ^= 1u8 << rng.range(0, 7);
                        }
                    }
                    1 => bytes.truncate(rng.range(0, bytes.len() - 1)),
                    _ => {
                        let (a, b) = (rng.range(0, bytes.len()), rng.range(0, bytes.len()));
                        let piece = bytes[a.min(b)..a.max(b)].to_vec();
                        let at = rng.range(0, bytes.len());
                        bytes.splice(at..at, piece);
                    }
                }
                tried += 1;
                read += usize::from(markerskin::fuzzing::reader(name, &bytes));
            }
        }
    }
    eprintln!("{real} real takes and {read} of {tried} damaged seeds read and came back the same");
    assert!(real >= 10, "{real}");
    // The check has something to check: a good share of the damage still reads.
    assert!(read > tried / 10, "{read} of {tried}");
}
