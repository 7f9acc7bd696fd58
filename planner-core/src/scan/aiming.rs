//! One look direction per camera position (the partition matroid "one orientation per
//! position"), chosen to maximise the coverage of all positions together: the better of a
//! given start assignment and lazy greedy, then coordinate ascent (each position in turn
//! takes the orientation of largest marginal gain given all the others) until a pass changes
//! nothing or the pass limit is reached. Coordinate ascent never lowers the coverage, so the
//! result is at least as good as the start and as the greedy. Deterministic; bounded by the
//! pass count.

use super::coverage::CoverageModel;
use super::coverage_counts::CoverageCounts;
use super::greedy::lazy_greedy;

/// The chosen orientations.
#[derive(Clone, Debug, PartialEq)]
pub struct Aim {
    /// Orientation index per position (`None`: no orientation adds coverage).
    pub orientation: Vec<Option<usize>>,
    /// Coverage of the assignment, sr.
    pub value: f64,
    /// Coordinate-ascent passes run.
    pub passes: usize,
}

fn value_of(model: &CoverageModel, o: &[Option<usize>]) -> f64 {
    let cams: Vec<usize> = o
        .iter()
        .enumerate()
        .filter_map(|(i, o)| o.map(|o| i * model.orientations() + o))
        .collect();
    model.value(&cams)
}

/// Orientations for every position of `model`, starting from `start` (one entry per
/// position), with at most `max_passes` coordinate-ascent passes.
pub fn aim(model: &CoverageModel, start: &[Option<usize>], max_passes: usize) -> Aim {
    assert_eq!(start.len(), model.nodes(), "one start entry per position");
    let per = model.orientations();
    let greedy = lazy_greedy(model);
    let mut from_greedy = greedy.node_orientations(model);
    for (g, s) in from_greedy.iter_mut().zip(start) {
        if g.is_none() {
            *g = *s;
        }
    }
    let mut o = if value_of(model, &from_greedy) > value_of(model, start) {
        from_greedy
    } else {
        start.to_vec()
    };
    let mut counts = CoverageCounts::new(model);
    for (i, oi) in o.iter().enumerate() {
        if let Some(x) = oi {
            counts.add(model, i * per + x);
        }
    }
    let mut passes = 0;
    while passes < max_passes {
        passes += 1;
        let mut changed = false;
        for (i, oi) in o.iter_mut().enumerate() {
            if let Some(x) = *oi {
                counts.remove(model, i * per + x);
            }
            let keep = (oi.map_or(0.0, |x| counts.gain(model, i * per + x)), *oi);
            let best = counts.best_orientation(model, i, keep);
            if best.1 != *oi {
                changed = true;
                *oi = best.1;
            }
            if let Some(x) = *oi {
                counts.add(model, i * per + x);
            }
        }
        if !changed {
            break;
        }
    }
    Aim {
        value: value_of(model, &o),
        orientation: o,
        passes,
    }
}
