//! A camera multiset's coverage with a count per (surface sample, hemisphere direction), so
//! that cameras can be removed as cheaply as they are added: the loss of removing a camera
//! is the weight of the directions only it covers (count 1), its gain the weight of the
//! directions nobody covers. This is what local search on the TRUE (submodular) coverage of
//! a tour needs; the greedy only ever adds and uses [`CoverageState`] alone.

use super::coverage::{CoverageModel, CoverageState};
use super::settings::HEMISPHERE_DIRECTIONS as K;

/// Coverage counts of a multiset of the model's cameras.
#[derive(Clone, Debug)]
pub struct CoverageCounts {
    counts: Vec<u16>,
    covered: CoverageState,
    value: f64,
}

impl CoverageCounts {
    /// Nothing covered, for `model`'s samples.
    pub fn new(model: &CoverageModel) -> Self {
        CoverageCounts {
            counts: vec![0; model.samples() * K],
            covered: CoverageState::new(model.samples()),
            value: 0.0,
        }
    }

    /// Coverage of the multiset, sr (kept up to date incrementally).
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Gain (sr) of adding camera `cam`.
    pub fn gain(&self, model: &CoverageModel, cam: usize) -> f64 {
        model.gain(cam, &self.covered)
    }

    /// The orientation of largest gain for one more camera at `node`, and that gain (sr):
    /// starting from `start` (gain, orientation), each orientation in turn replaces the best
    /// so far only when it gains more than 1e-12 sr more (ties keep the earlier one).
    pub fn best_orientation(
        &self,
        model: &CoverageModel,
        node: usize,
        start: (f64, Option<usize>),
    ) -> (f64, Option<usize>) {
        let mut gains = vec![0.0; model.orientations()];
        model.node_gains(node, &self.covered, &mut gains);
        let mut best = start;
        for (o, &g) in gains.iter().enumerate() {
            if g > best.0 + 1e-12 {
                best = (g, Some(o));
            }
        }
        best
    }

    /// Loss (sr) of removing one copy of camera `cam` (which must be in the multiset).
    pub fn loss(&self, model: &CoverageModel, cam: usize) -> f64 {
        let w = model.weights();
        let mut l = 0.0;
        for (j, m) in model.camera_pairs(cam) {
            let c = &self.counts[j * K..(j + 1) * K];
            for (word, &bits) in m.iter().enumerate() {
                let mut x = bits;
                while x != 0 {
                    let k = 64 * word + x.trailing_zeros() as usize;
                    if c[k] == 1 {
                        l += w[k];
                    }
                    x &= x - 1;
                }
            }
        }
        l
    }

    /// Adds one copy of camera `cam`; returns its gain, sr.
    pub fn add(&mut self, model: &CoverageModel, cam: usize) -> f64 {
        let w = model.weights();
        let mut g = 0.0;
        for_each_bit(model, cam, |j, k| {
            let c = &mut self.counts[j * K + k];
            if *c == 0 {
                g += w[k];
                self.covered.set(j, k, true);
            }
            *c = c.saturating_add(1);
        });
        self.value += g;
        g
    }

    /// Removes one copy of camera `cam` (which must be in the multiset); returns its loss, sr.
    pub fn remove(&mut self, model: &CoverageModel, cam: usize) -> f64 {
        let w = model.weights();
        let mut l = 0.0;
        for_each_bit(model, cam, |j, k| {
            let c = &mut self.counts[j * K + k];
            debug_assert!(*c > 0, "removing a camera that is not in the multiset");
            *c = c.saturating_sub(1);
            if *c == 0 {
                l += w[k];
                self.covered.set(j, k, false);
            }
        });
        self.value -= l;
        l
    }
}

/// Calls `f(j, k)` for every (surface sample j, hemisphere direction k) camera `cam` covers.
fn for_each_bit(model: &CoverageModel, cam: usize, mut f: impl FnMut(usize, usize)) {
    for (j, m) in model.camera_pairs(cam) {
        for (word, &bits) in m.iter().enumerate() {
            let mut x = bits;
            while x != 0 {
                f(j, 64 * word + x.trailing_zeros() as usize);
                x &= x - 1;
            }
        }
    }
}
