//! The RS-cell library: quench quality, determinism, storage round trip, refusal of bad files.

mod common;

use mstz::rs_cell::{Library, LibrarySpec, QuenchProtocol};

fn fast_spec(cells: usize) -> LibrarySpec {
    LibrarySpec {
        cells,
        seed: 7,
        protocol: QuenchProtocol {
            equilibrate_time: 2.0,
            quench_rate: 0.1,
            hold_time: 2.0,
            ..QuenchProtocol::default()
        },
        ..LibrarySpec::default()
    }
}

fn build_with_threads(spec: &LibrarySpec, threads: usize) -> Library {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| Library::build(spec, false).unwrap())
}

#[test]
fn glasses_are_stress_free_deterministic_and_round_trip() {
    let spec = fast_spec(3);
    let a = build_with_threads(&spec, 2);
    let b = build_with_threads(&spec, 1);
    assert_eq!(a.cells, b.cells, "library depends on the thread count");
    for c in &a.cells {
        assert_eq!(c.types.len(), 250);
        assert_eq!(
            c.types.iter().filter(|&&t| t == 1).count(),
            50,
            "80:20 mixture"
        );
        assert!(c.zero_stress.converged, "cell {} {:?}", c.id, c.zero_stress);
        let worst = c.residual_stress.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            worst <= spec.protocol.stress_tol,
            "cell {} residual {worst}",
            c.id
        );
        assert!(
            c.max_force <= 1e-9,
            "cell {} max force {}",
            c.id,
            c.max_force
        );
        assert!(
            (1.0..1.4).contains(&c.density),
            "cell {} density {}",
            c.id,
            c.density
        );
        assert!(
            c.energy_per_atom < -5.0,
            "cell {} energy {}",
            c.id,
            c.energy_per_atom
        );
    }
    // distinct glasses
    assert_ne!(a.cells[0].positions, a.cells[1].positions);

    let dir = common::scratch("library");
    let path = dir.join("lib.mstzlib");
    a.save(&path).unwrap();
    let back = Library::load(&path).unwrap();
    assert_eq!(back, a);

    let bytes = std::fs::read(&path).unwrap();
    // flipped byte in the payload
    let mut bad = bytes.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x40;
    let e = Library::from_bytes(&bad, &path).unwrap_err().to_string();
    assert!(e.contains("checksum") && e.contains("lib.mstzlib"), "{e}");
    // truncated
    let e = Library::from_bytes(&bytes[..bytes.len() - 10], &path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
    // older format version
    let mut old = bytes.clone();
    old[8..12].copy_from_slice(&0u32.to_le_bytes());
    let e = Library::from_bytes(&old, &path).unwrap_err().to_string();
    assert!(e.contains("version 0"), "{e}");
    // not a library at all
    let e = Library::from_bytes(b"hello world, not a library", &path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not an mstz library"), "{e}");
}

#[test]
fn every_library_config_loads_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.starts_with("library-") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let spec: LibrarySpec = toml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        spec.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        n += 1;
    }
    assert!(n >= 2);
    let default: LibrarySpec =
        toml::from_str(&std::fs::read_to_string("configs/library-default.toml").unwrap()).unwrap();
    assert_eq!(
        default,
        LibrarySpec::default(),
        "configs/library-default.toml is out of date"
    );
}

#[test]
fn unknown_library_keys_are_named() {
    let e = toml::from_str::<LibrarySpec>("cells = 3\n[protocol]\nquench_rat = 1e-3\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("quench_rat"), "{e}");
}
