//! Energy + force (+ virial) evaluation of a 250-atom Kob–Andersen glass.
//! Reports pair interactions (pairs inside the cutoff) per second as the throughput.

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mstz::atomistic::system::DEFAULT_SKIN;
use mstz::atomistic::{LennardJones, PairPotential, Request, Workspace};
use mstz::io::lammps_data::read_data_file;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data");
    let sys = read_data_file(&path, 2).unwrap();
    let pot = LennardJones::kob_andersen_smooth();
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut f = vec![[0.0; 3]; sys.len()];
    let pairs = ws
        .evaluate_system(&pot, &sys, &mut f, Request::ALL)
        .pairs_in_range;
    let mut g = c.benchmark_group("lj_forces");
    g.throughput(Throughput::Elements(pairs));
    g.bench_function("energy_forces_250", |b| {
        b.iter(|| ws.evaluate_system(&pot, &sys, &mut f, Request::ENERGY_FORCES))
    });
    g.bench_function("energy_forces_virial_250", |b| {
        b.iter(|| ws.evaluate_system(&pot, &sys, &mut f, Request::ALL))
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("neighbour_build_250", |b| {
        b.iter(|| ws.list.build(&sys.cell, &sys.positions))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
