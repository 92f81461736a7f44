//! FastSLAM on simulated worlds with ground truth (the dataset simulator).
//! Their error figures against ground truth are `diptych-eval`'s job: the
//! tests that score the estimate (ATE, association accuracy, map) are in
//! `crates/eval/tests/fastslam.rs`.

use diptych_core::{Association, OnlineEstimator, Rule, Stream};
use diptych_datasets::simulator::{SimConfig, simulate};
use diptych_fastslam::{FastSlam, FastSlamConfig, FastSlamVersion};
use nalgebra::Matrix2;

/// A filter of `config` run over every step of `stream`.
fn run_config(stream: &Stream, config: FastSlamConfig) -> FastSlam {
    let mut filter = FastSlam::from_stream(config, stream).expect("valid config");
    for step in &stream.steps {
        filter.step(step).expect("stream runs");
    }
    filter
}

/// The `loop` world with a quarter of the default motion noise variance and
/// half the measurement noise standard deviations, no clutter.
fn low_noise_loop(seed: u64) -> Stream {
    let mut sim = SimConfig {
        seed,
        clutter_rate: 0.0,
        ..SimConfig::default()
    };
    sim.alphas = sim.alphas.map(|a| a / 4.0);
    sim.sensor.covariance /= 4.0;
    simulate(&sim).expect("valid simulation")
}

fn known(version: FastSlamVersion, particles: usize) -> FastSlamConfig {
    FastSlamConfig {
        version,
        particles,
        association: Association::known(),
        ..FastSlamConfig::default()
    }
}

#[test]
fn an_observation_100_sigma_away_keeps_weights_finite() {
    let mut stream = low_noise_loop(2);
    stream.steps.truncate(40);
    let sigma_range = stream
        .landmark_sensor()
        .expect("landmark sensor")
        .covariance[(0, 0)]
        .sqrt();
    // Every observation from step 20 on is pushed 100 sigma out in range.
    for step in &mut stream.steps[20..] {
        for o in &mut step.observations {
            o.z.x += 100.0 * sigma_range;
        }
    }
    for association in [Association::known(), Association::maximum_likelihood()] {
        for version in [FastSlamVersion::V1, FastSlamVersion::V2] {
            let config = FastSlamConfig {
                version,
                particles: 10,
                association,
                ..FastSlamConfig::default()
            };
            let mut filter = FastSlam::from_stream(config, &stream).expect("valid");
            for step in &stream.steps {
                filter.step(step).expect("step runs");
                let weights = filter.weights();
                assert!(
                    weights.iter().all(|w| w.is_finite() && *w >= 0.0),
                    "{weights:?}"
                );
                assert!((weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            }
            let particles = filter.estimate().particles.expect("particles");
            assert!(particles.iter().all(|p| p.weight.is_finite()));
            if association.rule == Rule::MaximumLikelihood {
                // The far observations started new landmarks instead of
                // corrupting the old ones.
                assert!(filter.best().map().len() > 10);
            }
        }
    }
}

#[test]
fn the_estimate_is_identical_for_one_and_two_threads() {
    let mut sim = SimConfig {
        seed: 9,
        ..SimConfig::default()
    };
    sim.sensor.covariance = Matrix2::new(0.04, 0.0, 0.0, 1e-3);
    let mut stream = simulate(&sim).expect("valid simulation");
    stream.steps.truncate(60);
    let config = FastSlamConfig {
        particles: 30,
        association: Association::monte_carlo(),
        negative_evidence: true,
        ..FastSlamConfig::default()
    };
    let run_in = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool");
        pool.install(|| {
            let filter = run_config(&stream, config);
            (
                filter.estimate(),
                filter.neff_history().to_vec(),
                filter.resamples(),
            )
        })
    };
    let one = run_in(1);
    let two = run_in(2);
    assert!(one.2 > 0, "the run should resample");
    assert_eq!(one.0, two.0);
    assert_eq!(one.1, two.1);
}

#[test]
fn every_particle_path_is_read_back_from_the_shared_tree() {
    let mut stream = low_noise_loop(4);
    stream.steps.truncate(50);
    let filter = run_config(&stream, known(FastSlamVersion::V1, 20));
    assert!(filter.resamples() > 0);
    let paths = filter.particle_paths();
    assert_eq!(paths.len(), 20);
    assert!(paths.iter().all(|p| p.len() == 51));
    assert!(paths.iter().all(|p| p[0] == stream.initial_pose));
    // After resampling the old history is shared: few distinct ancestors far back.
    assert!(filter.distinct_ancestors(49) < filter.distinct_ancestors(0));
    assert_eq!(filter.distinct_ancestors(50), 1);
    let estimate = filter.estimate();
    assert_eq!(estimate.trajectory, filter.best().path().poses());
    assert!(
        estimate
            .pose_covariance
            .is_some_and(|c| c.iter().all(|v| v.is_finite()))
    );
}

/// NEES of the weighted mean pose after step `k` against the true pose:
/// `e = Log(mean^-1 truth)` in the right tangent, `e^T P^-1 e` with `P` the
/// filter's pose covariance; `None` when `P` is not positive definite.
fn pose_nees(filter: &FastSlam, truth: &diptych_geometry::Se2) -> Option<f64> {
    use diptych_geometry::LieGroup;
    let (mean, covariance) = filter.mean_pose_and_covariance();
    let cholesky = covariance.cholesky()?;
    let error = mean.local(truth);
    Some(error.dot(&cholesky.solve(&error)))
}

#[test]
fn the_pose_covariance_stays_positive_definite_and_the_nees_bounded() {
    // Measured: the NEES of the weighted mean pose against the true pose
    // after each of the first 200 steps of the default loop (known
    // association, 100 particles, resampling many times), averaged over the
    // steps of each of 3 seeds. FastSLAM 2.0 gave about [288, 7, 9]; 1.0,
    // overconfident once its particles have few common ancestors (Bailey et
    // al. 2006), about [950, 2500, 10000], so only its covariance is checked.
    // A consistent filter averages 3; the covariance of the resampled copies
    // (the former estimate) collapsed and gave ~1e19.
    for version in [FastSlamVersion::V2, FastSlamVersion::V1] {
        let mut averages = Vec::new();
        for seed in [11, 12, 13] {
            let mut stream = simulate(&SimConfig {
                seed,
                clutter_rate: 0.0,
                ..SimConfig::default()
            })
            .expect("valid simulation");
            stream.steps.truncate(200);
            let truth = stream.truth.clone().expect("truth");
            let mut filter = FastSlam::from_stream(known(version, 100), &stream).expect("valid");
            let mut total = 0.0;
            for (k, step) in stream.steps.iter().enumerate() {
                filter.step(step).expect("step runs");
                let true_pose = truth.poses[k + 1].expect("true pose");
                total += pose_nees(&filter, &true_pose).unwrap_or_else(|| {
                    panic!("{version:?} seed {seed} step {}: covariance not PD", k + 1)
                });
            }
            assert!(
                filter.resamples() > 5,
                "{version:?}: {} resamples",
                filter.resamples()
            );
            averages.push(total / stream.steps.len() as f64);
        }
        assert!(
            averages.iter().all(|a| a.is_finite()),
            "{version:?}: {averages:?}"
        );
        let average = averages.iter().sum::<f64>() / averages.len() as f64;
        if version == FastSlamVersion::V2 {
            assert!(
                average < 1e3,
                "FastSLAM 2.0: time-averaged NEES per seed {averages:?}"
            );
        }
    }
}

/// The loop world with known association, negative evidence and a sensor
/// that looks at every `sense_every`-th step only; returns the landmarks
/// of the best particle's map and the true landmarks seen at least 3 times.
fn sparse_looks(seed: u64, sense_every: usize, version: FastSlamVersion) -> (usize, usize) {
    let sim = SimConfig {
        seed,
        clutter_rate: 0.0,
        detection_probability: 0.8,
        sense_every,
        ..SimConfig::default()
    };
    let stream = simulate(&sim).expect("valid simulation");
    assert_eq!(stream.steps.iter().any(|s| !s.looked), sense_every > 1);
    let config = FastSlamConfig {
        negative_evidence: true,
        ..known(version, 20)
    };
    let filter = run_config(&stream, config);
    let truth = stream.truth.as_ref().expect("truth");
    let seen = truth
        .landmarks
        .keys()
        .filter(|id| {
            let sightings = truth.associations.iter().flatten();
            sightings.filter(|a| **a == Some(**id)).count() >= 3
        })
        .count();
    (filter.best().map().len(), seen)
}

#[test]
fn steps_without_a_look_are_not_misses() {
    for seed in [1, 2, 3] {
        for version in [FastSlamVersion::V1, FastSlamVersion::V2] {
            // No clutter, known association: the map holds every landmark
            // ever seen unless negative evidence removed it. Counting the
            // three steps without a look as misses left 36-49 of them.
            let (kept, seen) = sparse_looks(seed, 4, version);
            assert!(
                kept >= seen,
                "seed {seed} {version:?}: {kept} landmarks kept, {seen} seen 3 times or more"
            );
        }
    }
}
