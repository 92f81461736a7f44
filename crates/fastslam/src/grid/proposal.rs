//! The three proposals of grid FastSLAM, each drawing one particle's pose
//! at a processed scan and returning the log of its weight factor.

use super::config::GridFastSlamConfig;
use diptych_core::LaserScan;
use diptych_geometry::{LieGroup, Se2};
use diptych_laser::likelihood::strided_points_in_body;
use diptych_laser::matcher::prepare_for_scan_into;
use diptych_laser::{DistanceMap, LookupMap, OccupancyGrid, match_scan_to_lookup};
use diptych_models::noise::sample_semidefinite;
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::{Rng, RngExt};

/// The odometry since the last processed scan: the increment, its
/// covariance in the increment's right tangent, and the controls to sample
/// the motion model on.
pub(crate) struct Motion<'a> {
    pub model: &'a diptych_models::AnyMotionModel,
    pub controls: &'a [diptych_models::Control],
    pub increment: Se2,
    pub covariance: Matrix3<f64>,
}

/// A drawn pose and the log of its weight factor.
pub(crate) struct Draw {
    pub pose: Se2,
    pub log_weight: f64,
    /// Whether the improved proposal fell back to the motion model.
    pub fell_back: bool,
}

/// The scan's returns in the body frame and its maximum range.
pub(crate) struct ScanPoints {
    pub points: Vec<Vector2<f64>>,
    pub range_max: f64,
}

impl ScanPoints {
    pub fn of(scan: &LaserScan, config: &GridFastSlamConfig) -> Self {
        Self {
            points: strided_points_in_body(scan, config.field.beam_stride, f64::INFINITY),
            range_max: scan.geometry.range_max,
        }
    }

    /// Log-likelihood of the returns at `pose` on `distance` (the
    /// likelihood field on the bilinearly interpolated distances, smooth in
    /// the pose as the fitted Gaussian needs).
    fn log_likelihood(
        &self,
        config: &GridFastSlamConfig,
        distance: &DistanceMap,
        pose: &Se2,
    ) -> f64 {
        self.points
            .iter()
            .map(|p| {
                config
                    .field
                    .point_log_likelihood(distance.interpolate(&pose.act(p)).0, self.range_max)
            })
            .sum()
    }
}

/// Samples the motion model over the controls, from `pose`.
fn sample_motion<R: Rng>(motion: &Motion<'_>, pose: &Se2, rng: &mut R) -> Se2 {
    use diptych_models::MotionModel;
    motion
        .controls
        .iter()
        .fold(*pose, |x, u| motion.model.sample(&x, u, rng))
}

/// Log-likelihood of `scan` at `pose` against `map`, on a distance map of
/// the window around the scan's end points; 0 for an empty map.
fn scan_log_likelihood(
    config: &GridFastSlamConfig,
    map: &OccupancyGrid,
    scan: &LaserScan,
    pose: &Se2,
) -> Result<f64, String> {
    config
        .field
        .log_likelihood_on_grid(map, scan, pose)
        .map_err(|e| e.to_string())
}

/// Table 13.4: a motion sample weighted by the scan's likelihood.
pub(crate) fn motion<R: Rng>(
    config: &GridFastSlamConfig,
    motion: &Motion<'_>,
    pose: &Se2,
    map: &OccupancyGrid,
    scan: &LaserScan,
    rng: &mut R,
) -> Result<Draw, String> {
    let pose = sample_motion(motion, pose, rng);
    let log_likelihood = scan_log_likelihood(config, map, scan, &pose)?;
    Ok(Draw {
        pose,
        log_weight: log_likelihood / config.likelihood_temperature,
        fell_back: false,
    })
}

/// Hähnel et al. 2003: the scan-matched increment with scaled motion noise,
/// weighted by the scan's likelihood.
pub(crate) fn scan_odometry<R: Rng>(
    config: &GridFastSlamConfig,
    corrected: &Se2,
    covariance: &Matrix3<f64>,
    pose: &Se2,
    map: &OccupancyGrid,
    scan: &LaserScan,
    rng: &mut R,
) -> Result<Draw, String> {
    let scale = config.scan_odometry_noise;
    let noise = sample_semidefinite(&(covariance * (scale * scale)), rng);
    let pose = pose.compose(corrected).retract(&noise);
    let log_likelihood = scan_log_likelihood(config, map, scan, &pose)?;
    Ok(Draw {
        pose,
        log_weight: log_likelihood / config.likelihood_temperature,
        fell_back: false,
    })
}

/// Grisetti et al. 2007, as in the paper (the matched mode, `K` samples
/// around it, a Gaussian fitted to the motion-times-observation product,
/// the weight its normaliser); see [`super::config::Proposal::Improved`].
///
/// The samples are `mode * Exp(L u_j)`, `L` the Cholesky factor of the
/// matcher's covariance and `u_j` uniform in `[-c, c]^3` (`c` =
/// `sample_interval`), the first at the mode itself; the normaliser is the
/// Monte Carlo integral `V / K sum_j tau_j` over that interval, `V = (2c)^3
/// det L`, so that particles whose intervals differ are weighted
/// consistently.
///
/// `lookup` is the buffer the window is prepared in (one per worker, so
/// that its allocations are reused).
#[allow(clippy::too_many_arguments)]
pub(crate) fn improved<R: Rng>(
    config: &GridFastSlamConfig,
    motion: &Motion<'_>,
    points: &ScanPoints,
    pose: &Se2,
    map: &OccupancyGrid,
    scan: &LaserScan,
    lookup: &mut LookupMap,
    rng: &mut R,
) -> Result<Draw, String> {
    let predicted = pose.compose(&motion.increment);
    let matched = prepare_for_scan_into(lookup, map, scan, &predicted, &config.matcher)
        .and_then(|()| match_scan_to_lookup(lookup, scan, &predicted, &config.matcher));
    let Ok(matched) = matched else {
        return fallback(config, motion, pose, map, scan, rng);
    };
    if matched.points == 0
        || matched.score / (matched.points as f64) < config.min_match_log_likelihood
    {
        return fallback(config, motion, pose, map, scan, rng);
    }
    let floor = Matrix3::from_diagonal(&Vector3::from(config.variance_floor));
    let motion_information = (motion.covariance + floor)
        .try_inverse()
        .ok_or("the motion covariance is singular")?;
    let Some(cholesky) = (matched.covariance + floor).cholesky() else {
        return fallback(config, motion, pose, map, scan, rng);
    };
    let l = cholesky.l();
    let c = config.sample_interval;
    let samples: Vec<Se2> = (0..config.samples)
        .map(|j| {
            if j == 0 {
                matched.pose
            } else {
                let u = Vector3::from_fn(|_, _| rng.random_range(-c..c));
                matched.pose.retract(&(l * u))
            }
        })
        .collect();
    let log_tau: Vec<f64> = samples
        .iter()
        .map(|x| {
            let e = predicted.local(x);
            points.log_likelihood(config, &lookup.distance, x) / config.likelihood_temperature
                - 0.5 * (e.transpose() * motion_information * e)[0]
        })
        .collect();
    let max = log_tau.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tau: Vec<f64> = log_tau.iter().map(|t| (t - max).exp()).collect();
    let total: f64 = tau.iter().sum();
    let weights: Vec<f64> = tau.iter().map(|t| t / total).collect();
    let (mean, covariance) = crate::filter::weighted_pose_moments(&samples, &weights);
    let fitted_floor = Matrix3::from_diagonal(&Vector3::from(config.proposal_floor));
    let draw = mean.retract(&sample_semidefinite(&(covariance + fitted_floor), rng));
    let log_volume = 3.0 * (2.0 * c).ln() + l.diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let log_normaliser = max + (total / config.samples as f64).ln() + log_volume
        - 0.5 * (3.0 * std::f64::consts::TAU.ln() + (motion.covariance + floor).determinant().ln());
    Ok(Draw {
        pose: draw,
        log_weight: log_normaliser,
        fell_back: false,
    })
}

/// The motion proposal in place of a failed match.
fn fallback<R: Rng>(
    config: &GridFastSlamConfig,
    motion: &Motion<'_>,
    pose: &Se2,
    map: &OccupancyGrid,
    scan: &LaserScan,
    rng: &mut R,
) -> Result<Draw, String> {
    let draw = self::motion(config, motion, pose, map, scan, rng)?;
    Ok(Draw {
        fell_back: true,
        ..draw
    })
}
