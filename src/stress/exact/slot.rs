//! What the exact service keeps for a point between its relaxations.

use serde::{Deserialize, Serialize};

use crate::atomistic::Workspace;
use crate::atomistic::minimise::HessianFactor;

/// The exact service's slot of a point.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RelaxSlot {
    /// Hessian factor kept between relaxations by the `newton` minimiser (saved in
    /// checkpoints so a resumed run relaxes exactly as the uninterrupted one).
    #[serde(default)]
    pub factor: Option<HessianFactor>,
    /// The lowest vibrational mode of the last relaxed configuration, when it was estimated
    /// (warm start of the next estimate).
    #[serde(default)]
    pub mode: Option<Vec<f64>>,
    /// The neighbour list of the last relaxation, reused while it stays valid (not saved: a
    /// list only decides which pairs are looked at, never the forces, so a rebuilt one gives
    /// bitwise the same relaxation). With `newton` it is kept with the factor, under the
    /// factor budget (stress/exact/pool.rs); otherwise not after the point's first
    /// relaxation, and only while it keeps relaxing.
    #[serde(skip)]
    pub list: KeptList,
    /// Set by the service when this point's relaxation made a factor the budget had no room
    /// for, which it dropped (counted and cleared after the batch: stress/exact/pool.rs).
    #[serde(skip)]
    pub no_new_factor: bool,
    /// The step of the point's last exact relaxation: the factor budget drops the factors of
    /// the points relaxed longest ago first.
    #[serde(default)]
    pub last_relaxed: usize,
    /// The budget dropped this point's factor (a later one is counted as rebuilt).
    #[serde(default)]
    pub dropped: bool,
}

impl RelaxSlot {
    /// A copy without the kept neighbour list (which checkpoints do not hold), and without the
    /// factor unless `factor`.
    pub fn copy_without_list(&self, factor: bool) -> Self {
        Self {
            factor: if factor { self.factor.clone() } else { None },
            mode: self.mode.clone(),
            list: KeptList::default(),
            no_new_factor: self.no_new_factor,
            last_relaxed: self.last_relaxed,
            dropped: self.dropped,
        }
    }

    /// Bytes of the kept Hessian factor (0 without one).
    pub fn factor_bytes(&self) -> usize {
        self.factor.as_ref().map_or(0, HessianFactor::bytes)
    }

    /// Bytes of the kept neighbour list (0 without one).
    pub fn list_bytes(&self) -> usize {
        self.list.0.as_ref().map_or(0, |w| w.bytes())
    }

    /// Bytes of what the slot keeps between relaxations that the factor budget holds: the
    /// factor and the neighbour list.
    pub fn kept_bytes(&self) -> usize {
        self.factor_bytes() + self.list_bytes()
    }

    /// Drops the factor and the neighbour list (the factor budget's eviction).
    pub fn drop_kept(&mut self) {
        self.factor = None;
        self.list.0 = None;
    }
}

/// A neighbour list kept between a point's relaxations. It is a cache: two slots are equal
/// whatever their kept lists are.
#[derive(Clone, Default)]
pub struct KeptList(pub Option<Box<Workspace>>);

impl PartialEq for KeptList {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for KeptList {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "KeptList(kept)"
        } else {
            "KeptList(none)"
        })
    }
}
