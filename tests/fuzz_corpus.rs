//! The fuzz targets in every `cargo test`: each committed seed
//! (fuzz/corpus/<target>/) and each input that once crashed a target
//! (fuzz/known-crashes/<target>-<what>) goes through exactly the body the
//! libFuzzer binary runs (fuzz/bodies.rs, shared by path). This finds no new
//! inputs and runs without AddressSanitizer (scripts/fuzz.sh and
//! scripts/sanitize.sh do those); it keeps the targets compiling and their
//! corpus and past crashes passing (docs/reliability.md §3).

use std::fs;
use std::path::{Path, PathBuf};

#[path = "../fuzz/bodies.rs"]
mod bodies;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// Every target the fuzz crate builds has a body here, a seed corpus, and
/// nothing else: a target added to fuzz/fuzz_targets is replayed too.
#[test]
fn the_bodies_cover_every_fuzz_target() {
    let mut built: Vec<String> = files_in(&fuzz_dir().join("fuzz_targets"))
        .iter()
        .map(|p| p.file_stem().unwrap().to_str().unwrap().to_owned())
        .collect();
    built.sort();
    assert_eq!(built, bodies::TARGETS);
    let manifest = fs::read_to_string(fuzz_dir().join("Cargo.toml")).unwrap();
    for t in bodies::TARGETS {
        assert!(
            manifest.contains(&format!("path = \"fuzz_targets/{t}.rs\"")),
            "{t} is not a [[bin]] of fuzz/Cargo.toml"
        );
        assert!(
            !files_in(&fuzz_dir().join("corpus").join(t)).is_empty(),
            "{t} has no committed seed"
        );
    }
    assert!(!bodies::run("no_such_target", b""));
}

#[test]
fn every_committed_seed_passes_its_target() {
    let mut replayed = 0;
    for t in bodies::TARGETS {
        for seed in files_in(&fuzz_dir().join("corpus").join(t)) {
            let data = fs::read(&seed).unwrap();
            assert!(bodies::run(t, &data), "{t}");
            replayed += 1;
        }
    }
    eprintln!("{replayed} seeds replayed");
}

/// A crash once found by a target stays fixed: its input, named
/// `<target>-<what>`, passes that target's body.
#[test]
fn every_known_crash_stays_fixed() {
    let crashes = files_in(&fuzz_dir().join("known-crashes"));
    assert!(!crashes.is_empty());
    for input in crashes {
        let name = input.file_name().unwrap().to_str().unwrap();
        let target = bodies::TARGETS
            .iter()
            .find(|t| name.starts_with(&format!("{t}-")))
            .unwrap_or_else(|| panic!("{name} does not start with a target's name"));
        assert!(bodies::run(target, &fs::read(&input).unwrap()));
    }
}
