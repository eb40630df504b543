//! The finite-element part of one explicit step, without the relaxations: prescribed
//! velocities, displacement update, F of every element, internal forces, velocity update.
//! On the committed fine notched-bar mesh (9,358 tetrahedra); the time per element is
//! printed. The whole-run cost, relaxations included, is `scripts/bench.sh bar`.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use mstz::fe::dynamics::{Dof, Kinematics, Model};
use mstz::io::gmsh::read_msh;
use nalgebra::{Matrix3, Vector3};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("fe_step");
    g.sample_size(30);
    for name in ["coarse", "fine"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("configs/meshes/notched-bar-{name}.msh"));
        let mesh = read_msh(&path, 1e-3).unwrap();
        let n_el = mesh.element_count();
        let xmin = mesh.set("xmin").unwrap().to_vec();
        let xmax = mesh.set("xmax").unwrap().to_vec();
        let model = Model::new(mesh, vec![2052.0; n_el]);
        let mut dofs = vec![[Dof::Free; 3]; model.nodes()];
        for &n in &xmin {
            dofs[n as usize] = [Dof::Driven(-1.0), Dof::Fixed, Dof::Fixed];
        }
        for &n in &xmax {
            dofs[n as usize] = [Dof::Driven(1.0), Dof::Fixed, Dof::Fixed];
        }
        let mut kin = Kinematics::at_rest(model.nodes());
        let mut f_int = vec![Vector3::zeros(); model.nodes()];
        // A stand-in for the relaxed stresses: a linear response to F.
        let stress = |f: &Matrix3<f64>| (f - Matrix3::identity()) * 1e10;
        let dt = 1e-9;
        eprintln!("fe_step::{name}: {n_el} elements, {} nodes", model.nodes());
        g.bench_function(format!("notched_bar_{name}_{n_el}_elements"), |b| {
            b.iter(|| {
                model.apply_constraints(&mut kin.v, &dofs, 30.0);
                for (u, v) in kin.u.iter_mut().zip(&kin.v) {
                    *u += dt * v;
                }
                let fs = model.deformation_gradients(&kin.u);
                let p: Vec<Matrix3<f64>> = fs.iter().map(stress).collect();
                model.internal_forces(&p, &mut f_int);
                model.update_velocities(&mut kin.v, &f_int, &dofs, dt, 0.0, None);
                std::hint::black_box(&kin);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
