//! The explicit central-difference step of total-Lagrangian dynamics (paper section 5.2),
//! in two halves around the stress evaluation: [`Explicit::advance`] moves the nodes with
//! their velocities (the prescribed ones on the grips) and returns every element's F;
//! [`Explicit::correct`] turns the elements' first Piola–Kirchhoff stresses into nodal
//! forces and updates the velocities, with mass-proportional damping.

use nalgebra::{Matrix3, Vector3};

use super::dynamics::{Dof, Kinematics, Model};

/// An element whose F is not a deformation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inverted {
    pub element: usize,
    pub det: f64,
}

/// The time step and damping of the explicit scheme.
#[derive(Debug, Clone, Copy)]
pub struct Explicit {
    pub dt: f64,
    /// Mass-proportional damping coefficient α (1/s).
    pub damping: f64,
}

impl Explicit {
    /// Prescribes the grips' velocities (`v_drive` times each driven weight), advances the
    /// displacements by one step and returns the elements' F.
    pub fn advance(
        &self,
        model: &Model,
        kin: &mut Kinematics,
        dofs: &[[Dof; 3]],
        v_drive: f64,
    ) -> Vec<Matrix3<f64>> {
        model.apply_constraints(&mut kin.v, dofs, v_drive);
        for (u, v) in kin.u.iter_mut().zip(&kin.v) {
            *u += self.dt * v;
        }
        model.deformation_gradients(&kin.u)
    }

    /// The first element whose F is inverted, degenerate or not finite.
    pub fn first_inverted(f: &[Matrix3<f64>]) -> Option<Inverted> {
        f.iter().enumerate().find_map(|(element, f)| {
            let det = f.determinant();
            (!f.iter().all(|x| x.is_finite()) || !(det > 0.0)).then_some(Inverted { element, det })
        })
    }

    /// The nodal internal forces of the elements' P (into `f_int`) and the new velocities;
    /// `v_ref` is the velocity field the damping is measured from (none: rest).
    pub fn correct(
        &self,
        model: &Model,
        kin: &mut Kinematics,
        p: &[Matrix3<f64>],
        f_int: &mut [Vector3<f64>],
        dofs: &[[Dof; 3]],
        v_ref: Option<&[Vector3<f64>]>,
    ) {
        model.internal_forces(p, f_int);
        model.update_velocities(&mut kin.v, f_int, dofs, self.dt, self.damping, v_ref);
    }
}
