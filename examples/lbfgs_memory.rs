use mstz::atomistic::minimise::{Lbfgs, MinimiseSettings};
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::DEFAULT_SKIN;
use mstz::atomistic::{LennardJones, PairPotential, Workspace};
use nalgebra::Matrix3;
fn main() {
    let mut start = mstz::io::lammps_data::read_data_file(
        std::path::Path::new("tests/data/ka250_glass.data"),
        2,
    )
    .unwrap();
    start
        .deform(&Matrix3::new(1.0, 0.0, 1e-3, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
        .unwrap();
    let pot = LennardJones::kob_andersen_smooth();
    let settings = MinimiseSettings {
        ftol: 1e-10,
        ..Default::default()
    };
    for m in [4, 8, 16, 32, 64] {
        let mut sys = start.clone();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let mut l = Lbfgs::default();
        l.memory = m;
        let t = std::time::Instant::now();
        let r = relax_fixed_cell(&pot, &mut sys, &mut ws, &mut l, &settings);
        println!(
            "m={m}: {:?} its {} evals {} {:?}",
            r.stop,
            r.iterations,
            r.evaluations,
            t.elapsed()
        );
    }
    let sys = start.clone();
    let t = std::time::Instant::now();
    let tan = mstz::atomistic::elastic::relaxed_tangent(&pot, &sys, &Matrix3::identity());
    println!(
        "tangent (unrelaxed, may fail) {:?} ok={}",
        t.elapsed(),
        tan.is_ok()
    );
}
