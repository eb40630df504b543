//! Property-based fuzzing of every parser: mutated scenes, LAMMPS data files, mixture files,
//! Gmsh meshes and
//! framed binary files (library, cache, checkpoint, snapshots) must give `Ok` or an error,
//! never a panic. Mutations start from valid files so they reach deep into each parser;
//! binary mutations are also re-framed with a correct checksum so the decoders themselves see
//! the damage. `PROPTEST_CASES=N` runs longer (see tests/corpus/README.md for the last long
//! run and what it found).

mod common;

use std::path::Path;

use proptest::prelude::*;

use mstz::io::framed::{frame, unframe};
use mstz::scene::Scene;

const SCENE: &str = include_str!("../configs/cube-shear-clusters.toml");

fn glass_text() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data"),
    )
    .unwrap()
}

fn msh_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/two-tets.msh"))
        .unwrap()
}

/// Interesting replacement tokens for text formats.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e308".to_string()),
        Just("99999999999999999999".to_string()),
        Just("\"x\"".to_string()),
        Just("[".to_string()),
        Just("".to_string()),
        "[ -~]{0,12}",
        any::<i64>().prop_map(|i| i.to_string()),
        any::<f64>().prop_map(|f| format!("{f:e}")),
    ]
}

/// A text edit: (position fraction, kind, token).
fn text_edit() -> impl Strategy<Value = (f64, u8, String)> {
    (0.0..1.0f64, 0u8..4, token())
}

/// Applies edits at whitespace-separated token positions: replace, delete, insert, or cut.
fn mutate_text(text: &str, edits: &[(f64, u8, String)]) -> String {
    let mut words: Vec<String> = text
        .split_inclusive(char::is_whitespace)
        .map(String::from)
        .collect();
    for (at, kind, tok) in edits {
        if words.is_empty() {
            break;
        }
        let i = ((*at * words.len() as f64) as usize).min(words.len() - 1);
        let tail: String = words[i].chars().filter(|c| c.is_whitespace()).collect();
        match kind {
            0 => words[i] = format!("{tok}{tail}"),
            1 => {
                words.remove(i);
            }
            2 => words.insert(i, format!("{tok} ")),
            _ => words.truncate(i),
        }
    }
    words.concat()
}

fn binary_edit() -> impl Strategy<Value = (f64, u8, u8)> {
    (0.0..1.0f64, 0u8..4, any::<u8>())
}

fn mutate_bytes(bytes: &[u8], edits: &[(f64, u8, u8)]) -> Vec<u8> {
    let mut v = bytes.to_vec();
    for (at, kind, b) in edits {
        if v.is_empty() {
            break;
        }
        let i = ((*at * v.len() as f64) as usize).min(v.len() - 1);
        match kind {
            0 => v[i] ^= b | 1,
            1 => {
                v.remove(i);
            }
            2 => v.insert(i, *b),
            _ => v.truncate(i),
        }
    }
    v
}

proptest! {
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn scenes_never_panic(edits in prop::collection::vec(text_edit(), 1..6)) {
        let text = mutate_text(SCENE, &edits);
        let _ = Scene::parse(&text, Path::new("fuzz.toml"), &[]);
    }

    #[test]
    fn scene_overrides_never_panic(key in "[a-z_.]{1,30}", value in token()) {
        let _ = Scene::parse(SCENE, Path::new("fuzz.toml"), &[format!("{key}={value}")]);
        let _ = Scene::parse(SCENE, Path::new("fuzz.toml"), &[format!("loading.{key}={value}")]);
    }

    #[test]
    fn lammps_data_never_panics(edits in prop::collection::vec(text_edit(), 1..6)) {
        let text = mutate_text(&glass_text(), &edits);
        let _ = mstz::io::lammps_data::parse_data(&text, Path::new("fuzz.data"), 2);
    }

    /// A mutated mixture file is refused or gives a potential that evaluates the reference
    /// glass (its cutoff checked against the cell first, as `mstz point` does).
    #[test]
    fn mixtures_never_panic(edits in prop::collection::vec(text_edit(), 1..6)) {
        use mstz::atomistic::{CutoffKind, LennardJones, Mixture, Request, Workspace};
        let dir = std::env::temp_dir().join(format!("mstz-fuzz-mixture-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = mutate_text(&toml::to_string(&Mixture::kob_andersen()).unwrap(), &edits);
        let path = dir.join("mixture.toml");
        std::fs::write(&path, text).unwrap();
        if let Ok(m) = Mixture::from_toml_file(&path) {
            let glass = common::reference_glass();
            if glass.check_range(m.cutoff).is_ok() {
                let potential = LennardJones::new(m, CutoffKind::Smooth);
                let mut ws = Workspace::new(potential.mixture().cutoff, 0.3);
                let mut forces = vec![[0.0; 3]; glass.len()];
                let _ = ws.evaluate_system(&potential, &glass, &mut forces, Request::ALL);
            }
        }
    }

    #[test]
    fn gmsh_never_panics(edits in prop::collection::vec(text_edit(), 1..6), bytes in prop::collection::vec(binary_edit(), 0..4)) {
        let text = mutate_text(&msh_text(), &edits);
        let b = mutate_bytes(text.as_bytes(), &bytes);
        let _ = mstz::io::gmsh::parse_msh(&b, "fuzz.msh", 1.0);
    }

    #[test]
    fn library_files_never_panic(edits in prop::collection::vec(binary_edit(), 1..5), reframe in any::<bool>()) {
        let lib = common::reference_library();
        let bytes = lib.to_bytes().unwrap();
        let damaged = if reframe {
            // Damage the payload but keep a valid frame: the decoder and the consistency
            // checks see it.
            let payload = &bytes[24..];
            let mut framed = frame(b"MSTZLIB\0", 1, &mutate_bytes(payload, &edits));
            framed[..8].copy_from_slice(&bytes[..8]);
            framed[8..12].copy_from_slice(&bytes[8..12]);
            framed
        } else {
            mutate_bytes(&bytes, &edits)
        };
        let r = mstz::rs_cell::Library::from_bytes(&damaged, Path::new("fuzz.mstzlib"));
        if damaged != bytes && !reframe {
            prop_assert!(r.is_err());
        }
    }

    #[test]
    fn frames_never_panic(payload in prop::collection::vec(any::<u8>(), 0..64), edits in prop::collection::vec(binary_edit(), 0..4)) {
        let framed = frame(b"MSTZTEST", 2, &payload);
        let damaged = mutate_bytes(&framed, &edits);
        let r = unframe(&damaged, b"MSTZTEST", 2, "test");
        if damaged == framed {
            prop_assert_eq!(r.unwrap(), &payload[..]);
        }
    }

    #[test]
    fn snapshot_and_checkpoint_decoders_never_panic(payload in prop::collection::vec(any::<u8>(), 0..512)) {
        let dir = common::scratch("fuzz-decoders");
        std::fs::write(dir.join("checkpoint.mstzckpt"), frame(b"MSTZCKPT", 1, &payload)).unwrap();
        prop_assert!(mstz::scene::checkpoint::Checkpoint::load(&dir).is_err());
        let snap = dir.join("s.mstzsnap");
        std::fs::write(&snap, frame(b"MSTZSNAP", 1, &payload)).unwrap();
        let _ = mstz::diagnostics::snapshots::Snapshots::load(&snap);
    }
}
