//! Supports for a static solve: the rigid-body motions the prescribed degrees of freedom
//! leave free (free grips hold only the driven component, so the body may still slide
//! across the grips and spin about the axis) are removed by holding as few free degrees of
//! freedom as there are such motions, chosen so that each kills one of them. Holding no
//! more than that keeps the supports statically determinate: they carry no force in
//! equilibrium, and nothing stops the body's Poisson contraction. Explicit dynamics needs
//! none of this (inertia fixes the rigid motions).

use nalgebra::{Matrix6, SymmetricEigen, Vector3, Vector6};

use super::dynamics::Dof;
use super::mesh::Mesh;

/// The six rigid motions' values at `x` in component `c`: three translations, then three
/// rotations about the centroid `xc` scaled by `1/length`.
fn rigid_row(x: &Vector3<f64>, xc: &Vector3<f64>, length: f64, c: usize) -> Vector6<f64> {
    let mut row = Vector6::zeros();
    row[c] = 1.0;
    let r = (x - xc) / length;
    for axis in 0..3 {
        let v = Vector3::ith(axis, 1.0).cross(&r);
        row[3 + axis] = v[c];
    }
    row
}

/// Holds (sets to [`Dof::Fixed`]) the free degrees of freedom that remove the rigid motions
/// `dofs` leave free, preferring the nodes of `prefer` (the minus grip), then any node.
/// Returns the held `(node, component)`s, in the order chosen (none when the prescribed
/// degrees of freedom already hold every rigid motion).
pub fn hold_rigid_motions(mesh: &Mesh, dofs: &mut [[Dof; 3]], prefer: &[u32]) -> Vec<(u32, usize)> {
    let nodes = &mesh.nodes;
    let xc = nodes.iter().sum::<Vector3<f64>>() / nodes.len().max(1) as f64;
    let (lo, hi) = mesh.bounds();
    let length = (hi - lo).norm().max(f64::MIN_POSITIVE);
    let mut held_modes = Matrix6::<f64>::zeros();
    for (n, d) in dofs.iter().enumerate() {
        for (c, dof) in d.iter().enumerate() {
            if *dof != Dof::Free {
                let row = rigid_row(&nodes[n], &xc, length, c);
                held_modes += row * row.transpose();
            }
        }
    }
    let eig = SymmetricEigen::new(held_modes);
    let threshold = 1e-9 * eig.eigenvalues.max().max(1.0);
    let free_modes: Vec<Vector6<f64>> = (0..6)
        .filter(|&k| eig.eigenvalues[k] < threshold)
        .map(|k| eig.eigenvectors.column(k).into_owned())
        .collect();
    if free_modes.is_empty() {
        return Vec::new();
    }
    // candidates: the free degrees of freedom, the preferred nodes' first
    let mut candidates: Vec<(u32, usize, bool)> = Vec::new();
    for &n in prefer {
        for (c, dof) in dofs[n as usize].iter().enumerate() {
            if *dof == Dof::Free {
                candidates.push((n, c, true));
            }
        }
    }
    for (n, d) in dofs.iter().enumerate() {
        let n = n as u32;
        for (c, dof) in d.iter().enumerate() {
            if *dof == Dof::Free && prefer.binary_search(&n).is_err() {
                candidates.push((n, c, false));
            }
        }
    }
    // each candidate's values of the free motions, orthogonalised as the holds are chosen
    let mut rows: Vec<Vec<f64>> = candidates
        .iter()
        .map(|&(n, c, _)| {
            let row = rigid_row(&nodes[n as usize], &xc, length, c);
            free_modes.iter().map(|m| m.dot(&row)).collect()
        })
        .collect();
    let norm = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut held = Vec::new();
    for _ in 0..free_modes.len() {
        let best = |preferred_only: bool| {
            let mut best: Option<(usize, f64)> = None;
            for (k, r) in rows.iter().enumerate() {
                if preferred_only && !candidates[k].2 {
                    continue;
                }
                let v = norm(r);
                if v > 1e-6 && best.is_none_or(|(_, b)| v > b * (1.0 + 1e-9)) {
                    best = Some((k, v));
                }
            }
            best
        };
        let Some((k, v)) = best(true).or_else(|| best(false)) else {
            break;
        };
        let q: Vec<f64> = rows[k].iter().map(|x| x / v).collect();
        for r in rows.iter_mut() {
            let d: f64 = r.iter().zip(&q).map(|(a, b)| a * b).sum();
            r.iter_mut().zip(&q).for_each(|(a, b)| *a -= d * b);
        }
        let (n, c, _) = candidates[k];
        dofs[n as usize][c] = Dof::Fixed;
        held.push((n, c));
    }
    held
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::box_mesh;

    #[test]
    fn free_grips_leave_two_slides_and_a_spin_clamped_grips_none() {
        let mesh = box_mesh([1.0, 1.0, 1.0], [2, 2, 2]).unwrap();
        let minus = mesh.set("zmin").unwrap().to_vec();
        let plus = mesh.set("zmax").unwrap().to_vec();
        let mut dofs = vec![[Dof::Free; 3]; mesh.node_count()];
        for &n in &minus {
            dofs[n as usize][2] = Dof::Fixed;
        }
        for &n in &plus {
            dofs[n as usize][2] = Dof::Driven(1.0);
        }
        let mut clamped = dofs.clone();
        let held = hold_rigid_motions(&mesh, &mut dofs, &minus);
        assert_eq!(held.len(), 3, "{held:?}");
        assert!(held.iter().all(|(n, c)| minus.contains(n) && *c < 2));
        // held again: nothing left to hold
        assert!(hold_rigid_motions(&mesh, &mut dofs, &minus).is_empty());
        for &n in minus.iter().chain(&plus) {
            clamped[n as usize] = [Dof::Fixed, Dof::Fixed, clamped[n as usize][2]];
        }
        assert!(hold_rigid_motions(&mesh, &mut clamped, &minus).is_empty());
        // shear of free grips (x driven across z): a slide in y and z and a spin about x
        let mut shear = vec![[Dof::Free; 3]; mesh.node_count()];
        for &n in &minus {
            shear[n as usize][0] = Dof::Fixed;
        }
        for &n in &plus {
            shear[n as usize][0] = Dof::Driven(1.0);
        }
        assert_eq!(hold_rigid_motions(&mesh, &mut shear, &minus).len(), 3);
    }
}
