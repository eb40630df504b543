use mstz::atomistic::LennardJones;
use mstz::atomistic::minimise::MinimiseSettings;
use mstz::stress::{ExactService, PointState, ServiceSettings, StressService};
use nalgebra::Matrix3;
fn main() {
    let glass = mstz::io::lammps_data::read_data_file(
        std::path::Path::new("tests/data/ka250_glass.data"),
        2,
    )
    .unwrap();
    for ftol in [1e-10, 1e-12] {
        let svc = ExactService::new(
            LennardJones::kob_andersen_smooth(),
            ServiceSettings {
                minimise: MinimiseSettings {
                    ftol,
                    ..Default::default()
                },
                ..Default::default()
            },
        );
        let mut base = PointState::from_system(0, 0, &glass);
        svc.evaluate(&mut base, &Matrix3::identity()).unwrap();
        let relaxed = base.system_at(&Matrix3::identity()).unwrap();
        let t = mstz::atomistic::elastic::relaxed_tangent(
            &svc.potential,
            &relaxed,
            &Matrix3::identity(),
        )
        .unwrap();
        for h in [1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6] {
            let mut e = Matrix3::zeros();
            e[(0, 0)] = h;
            let mut sp = base.clone();
            let mut sm = base.clone();
            let pp = svc.evaluate(&mut sp, &(Matrix3::identity() + e)).unwrap();
            let pm = svc.evaluate(&mut sm, &(Matrix3::identity() - e)).unwrap();
            let fd = (pp.p[(0, 0)] - pm.p[(0, 0)]) / (2.0 * h);
            let mut e2 = Matrix3::zeros();
            e2[(0, 2)] = h;
            let mut sp = base.clone();
            let mut sm = base.clone();
            let pp2 = svc.evaluate(&mut sp, &(Matrix3::identity() + e2)).unwrap();
            let pm2 = svc.evaluate(&mut sm, &(Matrix3::identity() - e2)).unwrap();
            let fd2 = (pp2.p[(0, 2)] - pm2.p[(0, 2)]) / (2.0 * h);
            println!(
                "ftol {ftol:e} h {h:e}: fd00 {fd:.9} tan {:.9} | fd0202 {fd2:.9} tan {:.9}",
                t.relaxed[0][0], t.relaxed[2][2]
            );
        }
    }
}
