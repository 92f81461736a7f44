//! FastSLAM on simulated worlds with ground truth (the dataset simulator).

use diptych_core::{Association, Exclusion, OnlineEstimator, Rule, Stream};
use diptych_datasets::simulator::{LandmarkField, Route, SimConfig, SimWorld, simulate};
use diptych_fastslam::{
    FastSlam, FastSlamConfig, FastSlamVersion, LogOddsConfig, RunSummary, run,
    summary::rigid_alignment,
};
use nalgebra::{Matrix2, Vector2};

fn run_config(stream: &Stream, config: FastSlamConfig) -> (FastSlam, RunSummary) {
    let mut filter = FastSlam::from_stream(config, stream).expect("valid config");
    let summary = run(&mut filter, stream, |_, _| {}).expect("stream runs");
    (filter, summary)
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

/// ATE bound of the known-association, low-noise loop (m).
const LOW_NOISE_ATE: f64 = 0.6;

#[test]
fn fastslam2_with_one_particle_tracks_a_low_noise_loop() {
    let stream = low_noise_loop(1);
    let (_, summary) = run_config(&stream, known(FastSlamVersion::V2, 1));
    let ate = summary.ate_m.expect("ground truth");
    assert!(ate < LOW_NOISE_ATE, "FastSLAM 2.0, 1 particle: ATE {ate}");
    assert_eq!(summary.association_accuracy, Some(1.0));
}

#[test]
fn fastslam1_needs_more_particles_for_the_same_bound() {
    let stream = low_noise_loop(1);
    let (_, one) = run_config(&stream, known(FastSlamVersion::V1, 1));
    let (_, many) = run_config(&stream, known(FastSlamVersion::V1, 40));
    let (ate_one, ate_many) = (one.ate_m.expect("truth"), many.ate_m.expect("truth"));
    assert!(
        ate_one > LOW_NOISE_ATE,
        "FastSLAM 1.0, 1 particle: ATE {ate_one}"
    );
    assert!(
        ate_many < LOW_NOISE_ATE,
        "FastSLAM 1.0, 40 particles: ATE {ate_many}"
    );
}

/// One lap of a figure eight of 8 m circles with 16 pairs of landmarks
/// 0.8 m apart, stepping at 1 Hz.
fn close_pairs_world() -> Stream {
    let sim = SimConfig {
        seed: 3,
        world: SimWorld {
            name: "pairs".into(),
            route: Route::FigureEight {
                radius: 8.0,
                laps: 1,
            },
            landmarks: LandmarkField::ClosePairs {
                pairs: 16,
                separation: 0.8,
            },
            margin: 6.0,
        },
        dt: 1.0,
        clutter_rate: 0.0,
        ..SimConfig::default()
    };
    simulate(&sim).expect("valid simulation")
}

#[test]
fn unknown_association_resolves_close_landmark_pairs() {
    let stream = close_pairs_world();
    let config = FastSlamConfig {
        particles: 100,
        association: Association::maximum_likelihood().with_exclusion(Exclusion::Optimal),
        ..FastSlamConfig::default()
    };
    let (_, summary) = run_config(&stream, config);
    let accuracy = summary.association_accuracy.expect("truth");
    let ate = summary.ate_m.expect("truth");
    assert!(accuracy >= 0.95, "association accuracy {accuracy}");
    assert!(ate < 0.5, "ATE {ate}");
}

/// Landmarks of the best particle farther than 1 m from every true one, and
/// true landmarks seen at least 3 times with no estimate within 1 m.
fn spurious_and_lost(stream: &Stream, filter: &FastSlam) -> (usize, usize) {
    let truth = stream.truth.as_ref().expect("truth");
    let estimate = filter.estimate();
    // Compare maps in the frame that best aligns the path with the truth.
    let pairs: Vec<_> = estimate
        .trajectory
        .iter()
        .zip(&truth.poses)
        .filter_map(|(e, t)| t.map(|t| (e.translation, t.translation)))
        .collect();
    let (rotation, shift) = rigid_alignment(&pairs).expect("poses");
    let near = |a: &Vector2<f64>, b: &Vector2<f64>| (rotation * a + shift - b).norm() < 1.0;
    let spurious = estimate
        .landmarks
        .iter()
        .filter(|(_, e)| !truth.landmarks.values().any(|t| near(e, t)))
        .count();
    let lost = truth
        .landmarks
        .iter()
        .filter(|(id, _)| {
            let sightings = truth
                .associations
                .iter()
                .flatten()
                .filter(|a| **a == Some(**id))
                .count();
            sightings >= 3
        })
        .filter(|(_, t)| !estimate.landmarks.iter().any(|(_, e)| near(e, t)))
        .count();
    (spurious, lost)
}

#[test]
fn negative_evidence_removes_clutter_landmarks() {
    let sim = SimConfig {
        seed: 5,
        clutter_rate: 1.0,
        dt: 1.0,
        ..SimConfig::default()
    };
    let stream = simulate(&sim).expect("valid simulation");
    let base = FastSlamConfig {
        particles: 20,
        association: Association::maximum_likelihood().with_exclusion(Exclusion::Greedy),
        ..FastSlamConfig::default()
    };
    let (without, _) = run_config(&stream, base);
    let (with, _) = run_config(
        &stream,
        FastSlamConfig {
            negative_evidence: true,
            log_odds: LogOddsConfig {
                miss: -0.25,
                ..LogOddsConfig::default()
            },
            ..base
        },
    );
    let (spurious_without, lost_without) = spurious_and_lost(&stream, &without);
    let (spurious_with, lost_with) = spurious_and_lost(&stream, &with);
    assert!(
        spurious_without >= 10,
        "the clutter must leave landmarks: {spurious_without}"
    );
    assert!(
        (spurious_with as f64) <= 0.7 * spurious_without as f64,
        "spurious landmarks: {spurious_with} with vs {spurious_without} without"
    );
    assert!(
        lost_with <= lost_without + 3,
        "true landmarks lost: {lost_with} with vs {lost_without} without"
    );
}

#[test]
fn an_observation_100_sigma_away_keeps_weights_finite() {
    let mut stream = low_noise_loop(2);
    stream.steps.truncate(40);
    let sigma_range = stream.sensor.covariance[(0, 0)].sqrt();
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
            let (filter, summary) = run_config(&stream, config);
            (
                filter.estimate(),
                filter.neff_history().to_vec(),
                summary.resamples,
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
    let (filter, summary) = run_config(&stream, known(FastSlamVersion::V1, 20));
    assert!(summary.resamples > 0);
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
    let (filter, _) = run_config(&stream, config);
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
