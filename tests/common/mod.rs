//! Shared helpers for the integration tests: the reference glass and a LAMMPS runner.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::Matrix3;

use mstz::atomistic::voigt::from_voigt;
use mstz::atomistic::{CutoffKind, LennardJones, Mixture, System};
use mstz::io::lammps_data::{format_data, read_data_file};

/// The committed 250-atom Kob–Andersen glass (see tests/data/README.md).
pub fn reference_glass() -> System {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data");
    read_data_file(&path, 2).expect("reference glass loads")
}

/// Row-major 3×3 from nine numbers.
pub fn mat(v: [f64; 9]) -> Matrix3<f64> {
    Matrix3::from_row_slice(&v)
}

/// A fresh scratch directory under target/.
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The LAMMPS executable, or a panic explaining how to get it.
pub fn lammps_binary() -> String {
    for name in ["lmp", "lmp_serial", "lmp_mpi"] {
        if Command::new(name).arg("-h").output().is_ok() {
            return name.to_string();
        }
    }
    panic!(
        "LAMMPS not found (lmp): the parity tests need it; scripts/test.sh installs the Debian \
         package `lammps`"
    );
}

/// LAMMPS pair-style lines for a potential.
pub fn lammps_pair_lines(pot: &LennardJones) -> String {
    let m: &Mixture = pot.mixture();
    let (style, modify) = match pot.cutoff_kind() {
        CutoffKind::Smooth => ("lj/smooth/linear", ""),
        CutoffKind::Shifted => ("lj/cut", "pair_modify shift yes\n"),
        CutoffKind::Truncated => ("lj/cut", ""),
    };
    format!(
        "pair_style {style} {rc:e}\n{modify}pair_coeff 1 1 {:e} {:e}\npair_coeff 1 2 {:e} {:e}\npair_coeff 2 2 {:e} {:e}\n",
        m.eps_aa,
        m.sigma_aa,
        m.eps_ab,
        m.sigma_ab,
        m.eps_bb,
        m.sigma_bb,
        rc = m.cutoff
    )
}

/// What LAMMPS reports, already rotated back into mstz's frame and sign convention.
#[derive(Debug, Clone)]
pub struct LammpsResult {
    pub energy_per_atom: f64,
    /// Cauchy stress, tension positive, mstz's frame.
    pub stress: Matrix3<f64>,
    /// Final data file written by LAMMPS (after any minimisation).
    pub data_file: PathBuf,
    pub log: String,
}

/// Run LAMMPS on `system` with `body` (commands after setup, e.g. `run 0` or `minimize`),
/// printing energy and pressure at the end.
pub fn run_lammps(system: &System, pot: &LennardJones, body: &str, dir: &Path) -> LammpsResult {
    let export = format_data(system, "mstz test configuration", 2);
    let data = dir.join("in.data");
    std::fs::write(&data, &export.text).unwrap();
    let out_data = dir.join("out.data");
    let script = format!(
        "units lj\natom_style atomic\nboundary p p p\natom_modify map array\nread_data {data}\n\
         mass * 1.0\n{pair}neighbor 0.3 bin\nneigh_modify delay 0 every 1 check yes\n\
         thermo_style custom step pe pxx\nthermo_modify norm no\n{body}\n\
         variable e equal pe/atoms\nvariable pxx equal pxx\nvariable pyy equal pyy\n\
         variable pzz equal pzz\nvariable pyz equal pyz\nvariable pxz equal pxz\n\
         variable pxy equal pxy\nrun 0\n\
         print \"MSTZRESULT ${{e}} ${{pxx}} ${{pyy}} ${{pzz}} ${{pyz}} ${{pxz}} ${{pxy}}\"\n\
         write_data {out} nocoeff\n",
        data = data.display(),
        pair = lammps_pair_lines(pot),
        out = out_data.display(),
    );
    let input = dir.join("in.lmp");
    std::fs::write(&input, script).unwrap();
    let output = Command::new(lammps_binary())
        .args(["-in", input.to_str().unwrap(), "-log", "none", "-nocite"])
        .current_dir(dir)
        .output()
        .expect("LAMMPS runs");
    let log = String::from_utf8_lossy(&output.stdout).into_owned()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "LAMMPS failed:\n{log}");
    let line = log
        .lines()
        .find(|l| l.starts_with("MSTZRESULT"))
        .unwrap_or_else(|| panic!("no result line in LAMMPS output:\n{log}"));
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    // LAMMPS pressure p = −σ, in LAMMPS's rotated frame.
    let p = from_voigt(&[v[1], v[2], v[3], v[4], v[5], v[6]]);
    let q = export.rotation;
    let stress = -(q * p * q.transpose());
    LammpsResult {
        energy_per_atom: v[0],
        stress,
        data_file: out_data,
        log,
    }
}

/// LAMMPS's AQS path through `strains` along `path`, from `system` (which must be in
/// LAMMPS's frame, as an exported and re-read data file is): at every strain the box is set
/// to F·h0, remapping the atoms affinely, and minimised. Returns each state's energy per
/// atom and Cauchy stress.
pub fn lammps_aqs(
    system: &System,
    pot: &LennardJones,
    path: mstz::stress::aqs::AqsPath,
    strains: &[f64],
    dir: &Path,
) -> Vec<(f64, Matrix3<f64>)> {
    use std::fmt::Write as _;
    let export = format_data(system, "aqs start", 2);
    assert!(
        (export.rotation - Matrix3::identity()).abs().max() < 1e-12,
        "the start is already in LAMMPS's frame"
    );
    std::fs::write(dir.join("start.data"), &export.text).unwrap();
    let h0 = *system.cell.matrix();
    let mut script = format!(
        "units lj\natom_style atomic\nboundary p p p\natom_modify map array\n\
         read_data start.data\nmass * 1.0\n{}neighbor 0.3 bin\n\
         neigh_modify delay 0 every 1 check yes\nthermo_style custom step pe pxx\n\
         thermo_modify norm no\nmin_style cg\nmin_modify line quadratic\n\
         variable e equal pe/atoms\n",
        lammps_pair_lines(pot)
    );
    for (i, &strain) in strains.iter().enumerate() {
        let h = path.deformation(strain) * h0;
        let _ = writeln!(
            script,
            "change_box all x final 0 {:.17e} xy final {:.17e} xz final {:.17e} remap units box\n\
             minimize 0.0 1e-10 20000 100000\n\
             print \"AQSSTEP {i} ${{e}} $(pxx:%.17g) $(pyy:%.17g) $(pzz:%.17g) $(pyz:%.17g) \
             $(pxz:%.17g) $(pxy:%.17g)\"",
            h[(0, 0)],
            h[(0, 1)],
            h[(0, 2)]
        );
    }
    std::fs::write(dir.join("aqs.lmp"), script).unwrap();
    let output = Command::new(lammps_binary())
        .args([
            "-in", "aqs.lmp", "-log", "aqs.log", "-nocite", "-screen", "none",
        ])
        .current_dir(dir)
        .output()
        .expect("LAMMPS runs");
    let log = std::fs::read_to_string(dir.join("aqs.log")).unwrap_or_default()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "LAMMPS failed:\n{log}");
    let states: Vec<(f64, Matrix3<f64>)> = log
        .lines()
        .filter(|l| l.starts_with("AQSSTEP"))
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .skip(2)
                .map(|x| x.parse().unwrap())
                .collect();
            // LAMMPS's pressure p = −σ
            let p = from_voigt(&[v[1], v[2], v[3], v[4], v[5], v[6]]);
            (v[0], -p)
        })
        .collect();
    assert_eq!(
        states.len(),
        strains.len(),
        "LAMMPS printed every step:\n{log}"
    );
    states
}

/// Largest relative difference of two stress tensors, relative to `scale`.
pub fn rel_diff(a: &Matrix3<f64>, b: &Matrix3<f64>, scale: f64) -> f64 {
    (a - b).abs().max() / scale
}

/// A one-cell library holding the reference glass (no quench needed).
pub fn reference_library() -> mstz::rs_cell::Library {
    let potential = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let cell = mstz::rs_cell::GlassCell::from_system(0, &reference_glass(), &potential);
    mstz::rs_cell::Library {
        spec: mstz::rs_cell::LibrarySpec::default(),
        cells: vec![cell],
        built_by: "tests".into(),
        build_seconds: 0.0,
        sources: Vec::new(),
        fingerprint: Default::default(),
    }
}

/// Writes `lib` to a library file in `dir` and returns its path.
pub fn save_library(lib: &mstz::rs_cell::Library, dir: &Path) -> PathBuf {
    let path = dir.join("test.mstzlib");
    lib.save(&path).unwrap();
    path
}

/// Writes `dir/scene.toml`: a 100 nm box of 6 tetrahedra on the library file `library`, pulled
/// along z at 2e8 /s to `strain`, stopped after `max_steps`; returns its path.
pub fn small_box_scene(dir: &Path, library: &Path, strain: f64, max_steps: usize) -> PathBuf {
    let path = dir.join("scene.toml");
    let text = format!(
        "library = \"{}\"\n[mesh]\nkind = \"box\"\nsize = [1e-7, 1e-7, 1e-7]\n\
         divisions = [1, 1, 1]\n[loading]\naxis = \"z\"\ncomponent = \"z\"\nrate = 2e8\n\
         program = [{{ strain = {strain} }}]\n[time]\nmax_steps = {max_steps}\n[output]\n\
         progress = false\n",
        library.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// The head every two-element test scene shares: `title`, the library `LIB` (replaced by the
/// test), a cube of 100 nm in two tetrahedra, one library cell at random orientations (with
/// `cells_extra`, more keys of `[cells]`). The test appends its own tables.
pub fn two_element_box(title: &str, cells_extra: &str) -> String {
    format!(
        "\ntitle = \"{title}\"\nlibrary = \"LIB\"\n[mesh]\nkind = \"box\"\n\
         size = [1e-7, 1e-7, 1e-7]\ndivisions = [1, 1, 2]\n[cells]\nassignment = \"single\"\n\
         orientation = \"random\"\n{cells_extra}"
    )
}

/// Runs the `mstz` binary in the repository root: (success, stdout, stderr).
pub fn mstz(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mstz"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("mstz runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
