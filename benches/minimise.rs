//! One fixed-cell relaxation after a simple-shear increment of 1e-3 (ftol 1e-10), per
//! minimiser, from the committed 250-atom glass; and the pieces of a `newton` step.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use mstz::atomistic::minimise::{LowerFactor, MinimiseSettings, MinimiserKind};
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::DEFAULT_SKIN;
use mstz::atomistic::{LennardJones, PairPotential, Workspace};
use mstz::io::lammps_data::read_data_file;
use nalgebra::Matrix3;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data");
    let mut start = read_data_file(&path, 2).unwrap();
    start
        .deform(&Matrix3::new(1.0, 0.0, 1e-3, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
        .unwrap();
    let pot = LennardJones::kob_andersen_smooth();
    let settings = MinimiseSettings {
        ftol: 1e-10,
        ..Default::default()
    };
    let mut g = c.benchmark_group("minimise");
    g.sample_size(20);
    for kind in MinimiserKind::all() {
        // report the work once, outside the timing
        let mut sys = start.clone();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let r = relax_fixed_cell(&pot, &mut sys, &mut ws, kind.build().as_mut(), &settings);
        eprintln!(
            "minimise::{}: {:?}, {} iterations, {} force evaluations",
            kind.name(),
            r.stop,
            r.iterations,
            r.evaluations
        );
        g.bench_function(format!("shear_1e-3_{}", kind.name()), |b| {
            b.iter(|| {
                let mut sys = start.clone();
                let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
                relax_fixed_cell(&pot, &mut sys, &mut ws, kind.build().as_mut(), &settings)
            })
        });
    }
    g.finish();

    // The pieces of a `newton` step at 750 unknowns: the single-precision Hessian (lower
    // triangle, from a kept neighbour list), its factorisation, one solve with the factor.
    let mut g = c.benchmark_group("newton");
    g.sample_size(20);
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let h = ws.lifted_hessian_lower_f32(&pot, &start.cell, &start.types, &start.positions);
    g.bench_function("hessian_lower_f32_750", |b| {
        b.iter(|| ws.lifted_hessian_lower_f32(&pot, &start.cell, &start.types, &start.positions))
    });
    g.bench_function("factorise_750", |b| {
        b.iter(|| LowerFactor::factorise_lower(h.clone()).expect("positive definite"))
    });
    let factor = LowerFactor::factorise_lower(h.clone()).expect("positive definite");
    let rhs: Vec<f64> = (0..h.nrows())
        .map(|i| ((i * 37) % 11) as f64 - 5.0)
        .collect();
    g.bench_function("solve_750", |b| {
        b.iter(|| {
            let mut x = rhs.clone();
            factor.solve_in_place(&mut x);
            x
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
