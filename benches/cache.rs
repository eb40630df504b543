//! Cost of the cache against one exact relaxation: a hit (lookup in a branch of 10,000
//! entries, prediction, P), an insert, and the exact relaxation it replaces (shear step
//! 1e-4 from the committed glass, L-BFGS, ftol 1e-8).

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use mstz::atomistic::{CutoffKind, LennardJones, Mixture};
use mstz::io::lammps_data::read_data_file;
use mstz::rs_cell::{GlassCell, Library, LibrarySpec};
use mstz::stress::{
    CacheSettings, CachedService, ExactService, PointState, ServiceSettings, StressService,
};
use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data");
    let glass = read_data_file(&path, 2).unwrap();
    let potential = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let library = Library {
        spec: LibrarySpec::default(),
        cells: vec![GlassCell::from_system(0, &glass, &potential)],
        built_by: "bench".into(),
        build_seconds: 0.0,
        sources: Vec::new(),
        fingerprint: Default::default(),
    };
    let settings = ServiceSettings {
        minimise: mstz::atomistic::minimise::MinimiseSettings {
            ftol: 1e-8,
            ..Default::default()
        },
        ..Default::default()
    };
    let exact = ExactService::new(potential, settings);
    let cache = CachedService::new(
        exact.clone(),
        &library,
        CacheSettings {
            enabled: true,
            recheck_fraction: 0.0,
            trust_radius: 4e-3,
            max_radius: 4e-3,
            ..Default::default()
        },
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for _ in 0..10_000 {
        let e: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-0.05..0.05));
        cache.insert_synthetic(0, 0, e, [0.0; 6]);
    }
    let f = Matrix3::new(1.0, 0.0, 1e-4, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    // One stored entry right at the query, so every lookup is a hit.
    cache.insert_synthetic(
        0,
        0,
        [0.0, 0.0, 0.0, 0.0, 1e-4 / 2f64.sqrt(), 0.0],
        [0.0; 6],
    );
    let fresh = PointState::new(0, &library.cells[0], Matrix3::identity());
    let mut g = c.benchmark_group("cache");
    g.sample_size(30);
    g.bench_function("hit_10k_entries", |b| {
        b.iter(|| {
            let mut s = fresh.clone();
            let r = cache.evaluate(&mut s, &f).unwrap();
            assert!(r.provenance.is_served());
        })
    });
    g.bench_function("insert", |b| {
        b.iter(|| {
            let e: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-0.05..0.05));
            cache.insert_synthetic(0, 0, e, [0.0; 6]);
        })
    });
    g.bench_function("exact_relaxation_shear_1e-4", |b| {
        b.iter(|| {
            let mut s = fresh.clone();
            exact.evaluate(&mut s, &f).unwrap();
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
