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
    // The fingerprint that cache files and checkpoints record is the glasses': the two builds
    // took different times, yet have the same; one atom moved by 1e-12 changes it.
    let (fa, fb) = (a.fingerprints(), b.fingerprints());
    assert_ne!(a.build_seconds, b.build_seconds);
    assert_eq!(a.fingerprint(), b.fingerprint());
    assert!(fb.names(fa.current()));
    let mut moved = a.clone();
    moved.cells[1].positions[7][2] += 1e-12;
    assert!(!fa.names(moved.fingerprint()));
    assert!(!moved.fingerprints().names(fa.current()));
    // What older files recorded, the CRC-32 of the file's bytes, still names the library.
    let file_crc = crc32fast::hash(&a.to_bytes().unwrap());
    assert!(fa.names(file_crc) && !fb.names(file_crc));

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

/// `mstz library import`: LAMMPS data files become a library that a run uses; a stressed
/// glass relaxed to zero stress returns to the reference glass's density; each bad file is
/// named, and nothing is written.
#[test]
fn imported_glasses_are_checked_relaxed_and_run() {
    use mstz::io::lammps_data::write_data_file;
    let dir = common::scratch("library-import");
    let glass = common::reference_glass();
    let good = dir.join("good.data");
    write_data_file(&glass, &good, "reference glass", 2).unwrap();
    // the same glass compressed by 2 % and sheared by 1 %: stressed
    let mut squeezed = glass.clone();
    squeezed
        .deform(&common::mat([
            0.98, 0.0, 0.01, 0.0, 0.98, 0.0, 0.0, 0.0, 0.98,
        ]))
        .unwrap();
    let stressed = dir.join("stressed.data");
    write_data_file(&squeezed, &stressed, "stressed glass", 2).unwrap();
    let out = dir.join("imported.mstzlib");
    let (ok, _, err) = common::mstz(&[
        "library",
        "import",
        good.to_str().unwrap(),
        stressed.to_str().unwrap(),
        "--relax-to-zero-stress",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let lib = Library::load(&out).unwrap();
    assert_eq!(lib.cells.len(), 2);
    assert_eq!(lib.sources.len(), 2);
    for c in &lib.cells {
        assert!(c.zero_stress.converged);
        let worst = c.residual_stress.iter().fold(0.0f64, |m, s| m.max(s.abs()));
        assert!(worst <= 1e-8, "cell {}: residual stress {worst:e}", c.id);
        let m = c.moduli.expect("moduli");
        assert!(m.shear > 5.0 && m.bulk > 20.0, "{m:?}");
    }
    let (d0, d1) = (lib.cells[0].density, lib.cells[1].density);
    assert!((d1 - d0).abs() < 1e-2 * d0, "densities {d0} and {d1}");
    assert!((d0 - glass.density()).abs() < 1e-6 * d0);

    // Without the flag the cell is kept: the stressed glass stays stressed.
    let fixed = dir.join("fixed.mstzlib");
    let (ok, _, err) = common::mstz(&[
        "library",
        "import",
        stressed.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("residual stress"), "no warning: {err}");
    let lib_fixed = Library::load(&fixed).unwrap();
    let c = &lib_fixed.cells[0];
    assert!((c.density - squeezed.density()).abs() < 1e-9 * c.density);
    assert!(c.residual_stress[0] < -0.5, "{:?}", c.residual_stress);
    assert!(c.max_force <= 1e-10);

    // The imported library feeds a run.
    let scene = common::small_box_scene(&dir, &out, 0.01, 4);
    let run = dir.join("run");
    let (ok, _, err) = common::mstz(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{err}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 4);

    // Bad files: each named, even after a good one; nothing written.
    let text = std::fs::read_to_string(&good).unwrap();
    let atoms_at = text.find("Atoms").unwrap();
    let (head, atoms) = text.split_at(atoms_at);
    let mut lines: Vec<String> = atoms.lines().map(String::from).collect();
    // the first atom line: "id type x y z"
    let first = lines
        .iter()
        .position(|l| l.split_whitespace().count() >= 5)
        .unwrap();
    let with_first = |f: &dyn Fn(&[&str]) -> String| {
        let mut l = lines.clone();
        let w: Vec<&str> = lines[first].split_whitespace().collect();
        l[first] = f(&w);
        format!("{head}{}\n", l.join("\n"))
    };
    let second: Vec<String> = lines[first + 1]
        .split_whitespace()
        .map(String::from)
        .collect();
    let overlap = with_first(&|w| {
        format!(
            "{} {} {} {} {}",
            w[0], w[1], second[2], second[3], second[4]
        )
    });
    let far = with_first(&|w| format!("{} {} 2e10 {} {}", w[0], w[1], w[3], w[4]));
    let nan = with_first(&|w| format!("{} {} nan {} {}", w[0], w[1], w[3], w[4]));
    let type3 = text.replacen("2 atom types", "3 atom types", 1);
    for l in lines.iter_mut() {
        let w: Vec<&str> = l.split_whitespace().collect();
        if w.len() >= 5 && w[1] == "2" {
            *l = format!("{} 1 {} {} {}", w[0], w[2], w[3], w[4]);
        }
    }
    let one_type = format!("{head}{}\n", lines.join("\n"));
    let cases = [
        ("overlap.data", overlap, "overlap"),
        ("far.data", far, "cell lengths"),
        ("nan.data", nan, "not finite"),
        ("type3.data", type3, "atom types"),
        ("one-type.data", one_type, "types 1 and 2"),
        (
            "truncated.data",
            text[..text.len() / 2].to_string(),
            "truncated.data",
        ),
    ];
    for (name, body, needle) in cases {
        let bad = dir.join(name);
        std::fs::write(&bad, body).unwrap();
        let target = dir.join(format!("{name}.mstzlib"));
        let (ok, _, err) = common::mstz(&[
            "library",
            "import",
            good.to_str().unwrap(),
            bad.to_str().unwrap(),
            "--out",
            target.to_str().unwrap(),
        ]);
        assert!(!ok, "{name} was accepted");
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!target.exists(), "{name}: a library was written");
    }
}

/// A checksum proves a library's bytes, not its values: one written with a negative cutoff
/// or a cell with zero moduli is refused on load, naming the field or the cell.
#[test]
fn a_library_with_nonsense_values_is_refused_on_load_by_name() {
    let dir = common::scratch("library-values");
    let good = common::reference_library();
    let path = dir.join("lib.mstzlib");
    let load_error = |lib: &Library| {
        lib.save(&path).unwrap();
        Library::load(&path).unwrap_err().to_string()
    };
    let mut bad = good.clone();
    bad.spec.mixture.cutoff = -1.0;
    let err = load_error(&bad);
    assert!(
        err.contains("spec.mixture.cutoff") && err.contains("lib.mstzlib"),
        "{err}"
    );
    let mut bad = good.clone();
    let m = bad.cells[0]
        .moduli
        .get_or_insert_with(|| good.cells[0].compute_moduli(&good.potential()).unwrap());
    m.shear = 0.0;
    let err = load_error(&bad);
    assert!(err.contains("cell 0") && err.contains("moduli"), "{err}");
    // the good one still loads
    good.save(&path).unwrap();
    assert!(Library::load(&path).is_ok());
}
