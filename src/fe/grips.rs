//! Grip boundary conditions: two node sets of the mesh, the *minus* and the *plus* grip,
//! across which the body is loaded. One displacement component is driven on the grips (the
//! plus grip moves, and the minus grip is held or moves the opposite way); clamped grips also
//! hold the other two components. From the grips come the gauge length, the loaded area,
//! the nominal strain and the reaction force.

use nalgebra::Vector3;
use thiserror::Error;

use super::dynamics::Dof;
use super::mesh::{Mesh, MeshError};

/// The grips a run asks for.
#[derive(Debug, Clone, Copy)]
pub struct GripSpec<'a> {
    pub minus: &'a str,
    pub plus: &'a str,
    /// Axis normal to the gripped faces (0, 1, 2): the gauge length runs along it.
    pub axis: usize,
    /// The driven displacement component.
    pub component: usize,
    /// Both grips move, with opposite velocities (else the minus grip is held).
    pub both_ends: bool,
    /// The other two components are held on the grips.
    pub clamped: bool,
}

/// Grips that cannot load the mesh.
#[derive(Debug, Error)]
pub enum GripError {
    #[error("loading: {0}")]
    Set(#[from] MeshError),
    #[error(
        "loading: the grip sets '{minus}' ({minus_nodes} nodes) and '{plus}' ({plus_nodes} nodes) must not be empty"
    )]
    Empty {
        minus: String,
        minus_nodes: usize,
        plus: String,
        plus_nodes: usize,
    },
    #[error("loading: node {node} is in both grips '{minus}' and '{plus}'")]
    Shared {
        node: u32,
        minus: String,
        plus: String,
    },
    #[error(
        "loading: the plus grip '{plus}' must lie above the minus grip '{minus}' along {axis} (gauge length {gauge:e} m)"
    )]
    Order {
        plus: String,
        minus: String,
        axis: &'static str,
        gauge: f64,
    },
    #[error("loading: the grip '{plus}' has no boundary faces, so no area for the nominal stress")]
    NoArea { plus: String },
}

/// The grips of a mesh.
#[derive(Debug, Clone)]
pub struct Grips {
    /// Every node's degrees of freedom: free, fixed, or driven with a weight.
    pub dofs: Vec<[Dof; 3]>,
    pub minus: Vec<u32>,
    pub plus: Vec<u32>,
    pub axis: usize,
    pub component: usize,
    pub both_ends: bool,
    /// Mean distance between the grips along the axis (m).
    pub gauge: f64,
    /// Boundary area of the plus grip (m²).
    pub area: f64,
}

fn mean_of(set: &[u32], x: &[Vector3<f64>], c: usize) -> f64 {
    set.iter().map(|&n| x[n as usize][c]).sum::<f64>() / set.len() as f64
}

impl Grips {
    pub fn new(mesh: &Mesh, spec: &GripSpec) -> Result<Self, GripError> {
        let minus = mesh.set(spec.minus)?.to_vec();
        let plus = mesh.set(spec.plus)?.to_vec();
        if minus.is_empty() || plus.is_empty() {
            return Err(GripError::Empty {
                minus: spec.minus.into(),
                minus_nodes: minus.len(),
                plus: spec.plus.into(),
                plus_nodes: plus.len(),
            });
        }
        if let Some(&node) = minus.iter().find(|n| plus.binary_search(n).is_ok()) {
            return Err(GripError::Shared {
                node,
                minus: spec.minus.into(),
                plus: spec.plus.into(),
            });
        }
        let c = spec.component;
        let mut dofs = vec![[Dof::Free; 3]; mesh.node_count()];
        let (w_minus, w_plus) = if spec.both_ends {
            (Dof::Driven(-1.0), Dof::Driven(1.0))
        } else {
            (Dof::Fixed, Dof::Driven(1.0))
        };
        for (set, w) in [(&minus, w_minus), (&plus, w_plus)] {
            for &n in set {
                dofs[n as usize][c] = w;
                if spec.clamped {
                    for other in (0..3).filter(|&o| o != c) {
                        dofs[n as usize][other] = Dof::Fixed;
                    }
                }
            }
        }
        let gauge =
            mean_of(&plus, &mesh.nodes, spec.axis) - mean_of(&minus, &mesh.nodes, spec.axis);
        if !(gauge > 0.0) {
            return Err(GripError::Order {
                plus: spec.plus.into(),
                minus: spec.minus.into(),
                axis: ["x", "y", "z"][spec.axis],
                gauge,
            });
        }
        let area = mesh.set_area(&plus);
        if !(area > 0.0) {
            return Err(GripError::NoArea {
                plus: spec.plus.into(),
            });
        }
        Ok(Self {
            dofs,
            minus,
            plus,
            axis: spec.axis,
            component: c,
            both_ends: spec.both_ends,
            gauge,
            area,
        })
    }

    /// The nominal strain: the grips' mean relative displacement over the gauge length.
    pub fn nominal_strain(&self, u: &[Vector3<f64>]) -> f64 {
        let c = self.component;
        (mean_of(&self.plus, u, c) - mean_of(&self.minus, u, c)) / self.gauge
    }

    /// The internal force on the plus grip in the driven component (N).
    pub fn plus_reaction(&self, f_int: &[Vector3<f64>]) -> f64 {
        self.plus
            .iter()
            .map(|&n| f_int[n as usize][self.component])
            .sum()
    }

    /// The reaction on the minus grip, signed as the plus grip's (N).
    pub fn minus_reaction(&self, f_int: &[Vector3<f64>]) -> f64 {
        -self
            .minus
            .iter()
            .map(|&n| f_int[n as usize][self.component])
            .sum::<f64>()
    }

    /// The velocity field interpolated linearly between the grips when the plus grip moves at
    /// `v_drive` (the damping's reference for `time.damping_reference = "grips"`).
    pub fn reference_velocities(&self, nodes: &[Vector3<f64>], v_drive: f64) -> Vec<Vector3<f64>> {
        let (v_minus, v_plus) = if self.both_ends {
            (-v_drive, v_drive)
        } else {
            (0.0, v_drive)
        };
        let x_minus = mean_of(&self.minus, nodes, self.axis);
        nodes
            .iter()
            .map(|x| {
                let t = (x[self.axis] - x_minus) / self.gauge;
                let mut v = Vector3::zeros();
                v[self.component] = v_minus + (v_plus - v_minus) * t;
                v
            })
            .collect()
    }

    /// How the grips' speed changes: at once (`ramp` 0), or reaching `direction × speed`
    /// at `speed/ramp`, and slowing ahead of a strain target so that the grips stop on it.
    /// `v` is the current speed; `to_target` the strain still to go to a target, if any.
    pub fn drive(&self, d: &Drive, v: &mut f64, direction: f64, to_target: Option<f64>, dt: f64) {
        if d.ramp == 0.0 {
            *v = direction * d.speed;
            return;
        }
        let accel = d.speed / d.ramp;
        let mut target = direction * d.speed;
        if let Some(strain) = to_target {
            let per_grip = if self.both_ends { 0.5 } else { 1.0 };
            let distance = strain.abs() * self.gauge * per_grip;
            let cap = (2.0 * accel * distance).sqrt().max(0.02 * d.speed);
            target = target.clamp(-cap, cap);
        }
        let dv = (target - *v).clamp(-accel * dt, accel * dt);
        *v += dv;
    }
}

/// The grips' speed program: full speed (m/s) and the time to reach it (s).
#[derive(Debug, Clone, Copy)]
pub struct Drive {
    pub speed: f64,
    pub ramp: f64,
}
