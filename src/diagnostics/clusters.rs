//! k-means labelling of a cell's atoms (linfa-clustering), aware of periodicity, and the
//! per-cluster measures followed through a deformation.
//!
//! Plain Euclidean k-means on wrapped coordinates cuts every cluster that touches a box face
//! in two. Here each scaled coordinate `s` is embedded on a circle of the box's
//! circumference, `(L/2π)(cos 2πs, sin 2πs)`: distances in the 6-D embedding are chord
//! lengths on the 3-torus, equal to Euclidean distances for nearby atoms and continuous
//! across the faces, so k-means sees the periodic cell as it is.

use linfa::DatasetBase;
use linfa::traits::{Fit, Predict};
use linfa_clustering::KMeans;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use ndarray::Array2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::DiagnosticsError;
use super::local::{LocalFit, Neighbour, Pair};

/// Seeded, periodic k-means labels (0..k) of atoms at scaled positions `s` in cell `h`.
/// The same inputs and seed give the same labels on any machine and thread count.
pub fn periodic_kmeans(
    h: &Matrix3<f64>,
    s: &[[f64; 3]],
    k: usize,
    seed: u64,
) -> Result<Vec<usize>, DiagnosticsError> {
    if k == 0 || k > s.len() {
        return Err(DiagnosticsError::ClusterCount { k, atoms: s.len() });
    }
    let lengths: [f64; 3] = std::array::from_fn(|d| h.column(d).norm());
    let tau = std::f64::consts::TAU;
    let mut data = Array2::<f64>::zeros((s.len(), 6));
    for (i, a) in s.iter().enumerate() {
        for d in 0..3 {
            let r = lengths[d] / tau;
            data[(i, 2 * d)] = r * (tau * a[d]).cos();
            data[(i, 2 * d + 1)] = r * (tau * a[d]).sin();
        }
    }
    let dataset = DatasetBase::from(data);
    let model = KMeans::params_with_rng(k, ChaCha8Rng::seed_from_u64(seed))
        .n_runs(10)
        .max_n_iterations(300)
        .tolerance(1e-8)
        .fit(&dataset)
        .map_err(|e| DiagnosticsError::KMeans(e.to_string()))?;
    let labels = model.predict(&dataset);
    Ok(canonical_order(labels.iter().copied().collect(), k))
}

/// Renumbers labels by first appearance in atom order, so label numbers do not depend on
/// k-means' internal centroid order.
fn canonical_order(labels: Vec<usize>, k: usize) -> Vec<usize> {
    let mut map = vec![usize::MAX; k];
    let mut next = 0;
    for &l in &labels {
        if map[l] == usize::MAX {
            map[l] = next;
            next += 1;
        }
    }
    labels.into_iter().map(|l| map[l]).collect()
}

/// Circular mean of scaled coordinates (each axis on its own circle): the centre of a
/// cluster that straddles a box face.
pub fn periodic_centre(s: &[Vector3<f64>]) -> Vector3<f64> {
    let tau = std::f64::consts::TAU;
    Vector3::from_fn(|d, _| {
        let (c, sn) = s.iter().fold((0.0, 0.0), |(c, sn), a| {
            (c + (tau * a[d]).cos(), sn + (tau * a[d]).sin())
        });
        let angle = sn.atan2(c) / tau;
        angle - angle.floor()
    })
}

/// Scaled reference positions of each atom, unwrapped about its cluster's periodic centre,
/// so a cluster is one compact piece in space.
pub fn unwrap_clusters(s0: &[Vector3<f64>], labels: &[usize], k: usize) -> Vec<Vector3<f64>> {
    let mut out = s0.to_vec();
    for c in 0..k {
        let members: Vec<Vector3<f64>> = s0
            .iter()
            .zip(labels)
            .filter(|(_, l)| **l == c)
            .map(|(s, _)| *s)
            .collect();
        if members.is_empty() {
            continue;
        }
        let centre = periodic_centre(&members);
        for (o, (s, l)) in out.iter_mut().zip(s0.iter().zip(labels)) {
            if *l == c {
                *o = centre + (s - centre).map(|x| x - x.round());
            }
        }
    }
    out
}

/// One cluster's measures at one deformed state.
#[derive(Debug, Clone, PartialEq)]
pub struct ClusterMeasures {
    pub cluster: usize,
    pub atoms: usize,
    /// Centroid of the unwrapped cluster (reduced length, cell frame of the run).
    pub centroid: Vector3<f64>,
    /// Centroid displacement beyond the affine map of the reference centroid.
    pub nonaffine_displacement: Vector3<f64>,
    /// Gyration tensor eigenvalues, largest first (reduced length²).
    pub gyration: [f64; 3],
    /// Volume of the uniform ellipsoid with the same gyration tensor,
    /// `4π/3·√(125 λ1 λ2 λ3)` (reduced length³).
    pub ellipsoid_volume: f64,
    /// Bonds (pairs within the bond cutoff) of the cluster's atoms gained or lost since the
    /// reference, each counted once per cluster atom it touches.
    pub neighbour_changes: usize,
    /// Mean D²_min of the cluster's valid atoms (NaN when none is valid).
    pub mean_d2min: f64,
}

/// The measures of every cluster of `pair`'s deformed state.
///
/// `bonds` is the neighbour list within which bonds are looked for (it should reach beyond
/// `bond_cutoff` so new bonds are seen), `d2` the atoms' D²_min fits.
pub fn cluster_measures(
    pair: &Pair,
    labels: &[usize],
    k: usize,
    bonds: &[Vec<Neighbour>],
    bond_cutoff: f64,
    d2: &[Option<LocalFit>],
) -> Vec<ClusterMeasures> {
    let unwrapped = unwrap_clusters(&pair.s0, labels, k);
    let changes: Vec<usize> = bonds
        .iter()
        .enumerate()
        .map(|(i, list)| {
            list.iter()
                .filter(|nb| {
                    let before = pair.reference_vector(i, nb).norm() < bond_cutoff;
                    let after = pair.current_vector(i, nb).norm() < bond_cutoff;
                    before != after
                })
                .count()
        })
        .collect();
    (0..k)
        .map(|c| {
            let members: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c).collect();
            let n = members.len().max(1) as f64;
            let reference: Vec<Vector3<f64>> =
                members.iter().map(|&i| pair.h0 * unwrapped[i]).collect();
            let current: Vec<Vector3<f64>> = members
                .iter()
                .map(|&i| pair.h * (unwrapped[i] + pair.ds[i]))
                .collect();
            let mean = |v: &[Vector3<f64>]| v.iter().fold(Vector3::zeros(), |a, b| a + b) / n;
            let c0 = mean(&reference);
            let c1 = mean(&current);
            let affine = pair.cell_f() * c0;
            let mut g = Matrix3::zeros();
            for r in &current {
                let d = r - c1;
                g += d * d.transpose();
            }
            g /= n;
            let mut eig: Vec<f64> = SymmetricEigen::new(g).eigenvalues.iter().copied().collect();
            eig.sort_by(|a, b| b.total_cmp(a));
            let gyration = [eig[0], eig[1], eig[2]];
            let product = (gyration[0] * gyration[1] * gyration[2]).max(0.0);
            let valid: Vec<f64> = members
                .iter()
                .filter_map(|&i| d2[i].map(|f| f.residual))
                .collect();
            ClusterMeasures {
                cluster: c,
                atoms: members.len(),
                centroid: c1,
                nonaffine_displacement: c1 - affine,
                gyration,
                ellipsoid_volume: 4.0 / 3.0 * std::f64::consts::PI * (125.0 * product).sqrt(),
                neighbour_changes: members.iter().map(|&i| changes[i]).sum(),
                mean_d2min: if valid.is_empty() {
                    f64::NAN
                } else {
                    valid.iter().sum::<f64>() / valid.len() as f64
                },
            }
        })
        .collect()
}
