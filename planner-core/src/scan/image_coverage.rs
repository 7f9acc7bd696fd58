//! What a plan's images cover, image by image and sample by sample: the figures of the
//! plan report's `images` and `surface_samples` (`docs/plan-report.md`).
//!
//! The images are those of the flown trajectory ([`flown_images`]: one at each camera
//! trigger, where the camera is and where it looks then) or, for a path without a
//! trajectory (a baseline, or a plan whose trajectory could not be built), every
//! `image_interval_m` along the camera path ([`path_images`]). They are scored with fresh ray
//! casts ([`Visibility::pose_pairs`]), not from the planner's precomputed model: the images
//! as flown are not the grid's cameras.

use super::camera_path::CameraPath;
use super::coverage::{CameraPose, CoverageState, Mask, Visibility, hemisphere};
use super::flyable::FlyableScan;
use super::settings::HEMISPHERE_DIRECTIONS as K;
use crate::trajectory::Trajectory;

/// One image of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedImage {
    /// Plan time the image is taken at in the timing flown, s (`None`: a path without a
    /// trajectory).
    pub t_s: Option<f64>,
    /// Distance along the path (the trajectory's look-from curve, or the camera path's
    /// polyline), m.
    pub s_m: f64,
    /// Where the camera is (local ENU, m) and its unit look direction.
    pub pose: CameraPose,
}

/// The images of a plan with their coverage.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageCoverage {
    /// The images, in the order they are taken.
    pub images: Vec<PlannedImage>,
    /// Coverage each image adds to those before it, sr (sums to `total_sr`).
    pub gains_sr: Vec<f64>,
    /// Coverage of each surface sample by all the images, sr (at most
    /// [`max_per_sample_sr`]).
    pub per_sample_sr: Vec<f64>,
    /// Coverage of all the images: the sum of `per_sample_sr`, sr.
    pub total_sr: f64,
}

/// The images of the flown trajectory: one at each trigger (every `image_interval_m` of
/// the look-from curve from its start), at the trigger's time in the timing flown, with the
/// camera's position and look there.
pub fn flown_images(f: &FlyableScan, image_interval_m: f64) -> Vec<PlannedImage> {
    f.flown_triggers_s
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let s = (k as f64 * image_interval_m).min(f.trajectory.length_m());
            let (position, offset) = f.trajectory.at_length(s);
            PlannedImage {
                t_s: Some(t),
                s_m: s,
                pose: CameraPose {
                    position,
                    look: offset.normalize(),
                },
            }
        })
        .collect()
}

/// The images every `image_interval_m` (m) along a camera path, the look interpolated
/// between its vertices ([`CameraPath::images`]); no times.
pub fn path_images(path: &CameraPath, image_interval_m: f64) -> Vec<PlannedImage> {
    path.images(image_interval_m)
        .into_iter()
        .enumerate()
        .map(|(k, pose)| PlannedImage {
            t_s: None,
            s_m: (k as f64 * image_interval_m).min(path.length_m()),
            pose,
        })
        .collect()
}

/// Plan time (s) in the timing flown at which the designed trajectory of `f` reaches its
/// designed time `t_designed_s` (s): the same time without a retime.
pub fn flown_time(f: &FlyableScan, t_designed_s: f64) -> f64 {
    match &f.progress {
        Some(p) => p.time_at(t_designed_s / f.trajectory.duration()),
        None => t_designed_s,
    }
}

/// Coverage a sample has with every hemisphere direction covered: Σₖ wₖ (≈ π), sr.
pub fn max_per_sample_sr() -> f64 {
    hemisphere().1.iter().sum()
}

/// Weight (sr) of the directions set in `m`, summed in direction order.
fn weight(m: &Mask, w: &[f64; K]) -> f64 {
    (0..K)
        .filter(|&k| m[k >> 6] & (1 << (k & 63)) != 0)
        .map(|k| w[k])
        .sum()
}

/// Scores `images`: the ray casts one image per task on the current rayon pool, the gains
/// summed in image order.
pub fn score(vis: &Visibility, images: Vec<PlannedImage>) -> ImageCoverage {
    use rayon::prelude::*;
    let pairs: Vec<Vec<(u32, Mask)>> = images
        .par_iter()
        .map(|img| vis.pose_pairs(&img.pose))
        .collect();
    let w = hemisphere().1;
    let mut state = CoverageState::new(vis.samples());
    let gains_sr: Vec<f64> = pairs
        .iter()
        .map(|ps| {
            let gain: f64 = ps
                .iter()
                .map(|(j, m)| {
                    let c = state.mask(*j as usize);
                    weight(
                        &[m[0] & !c[0], m[1] & !c[1], m[2] & !c[2], m[3] & !c[3]],
                        &w,
                    )
                })
                .sum();
            state.add_pairs(ps);
            gain
        })
        .collect();
    let per_sample_sr: Vec<f64> = (0..vis.samples())
        .map(|j| weight(&state.mask(j), &w))
        .collect();
    ImageCoverage {
        images,
        gains_sr,
        total_sr: per_sample_sr.iter().sum(),
        per_sample_sr,
    }
}
