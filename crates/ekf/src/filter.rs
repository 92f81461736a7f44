//! The filter: prediction, update, augmentation and association.

use crate::config::{ConfigError, EkfConfig};
use diptych_core::association::{Choice, Exclusion, Gates, Rule, Verdict, decide_by_distance};
use diptych_core::{
    Estimate, EstimatorError, Observation, OnlineEstimator, SetupError, Step, Stream,
};
use diptych_geometry::Se2;
use diptych_models::world::{
    covariance_to_tangent, covariance_to_world, motion_jacobian_to_world, to_world_jacobian,
};
use diptych_models::{AnyMotionModel, AnySensorModel, Control, MeasurementModel, MotionModel};
use nalgebra::{DMatrix, DMatrixView, DVector, Matrix2, Matrix2x3, Matrix3, MatrixXx2, Vector2};
use std::collections::BTreeMap;

/// Size of the pose block `[x, y, theta]` at the head of the state.
const POSE: usize = 3;

/// Landmarks the covariance storage has room for when a filter starts.
const INITIAL_LANDMARK_CAPACITY: usize = 16;

/// EKF-SLAM over a [`Stream`]; see the crate documentation for the state,
/// conventions and costs.
///
/// Call [`OnlineEstimator::reset`] with a stream before stepping it; it
/// rejects a stream whose motion parameters or sensor covariance are
/// invalid, and a step before a successful reset is an error.
#[derive(Clone, Debug)]
pub struct EkfSlam {
    config: EkfConfig,
    filter: Option<Filter>,
}

/// The running filter for one stream.
#[derive(Clone, Debug)]
struct Filter {
    motion: AnyMotionModel,
    sensor: AnySensorModel,
    /// `[x, y, theta, l1x, l1y, ...]`.
    mean: DVector<f64>,
    /// Storage of the covariance over `mean` (world-frame additive
    /// parameterisation): its leading `n x n` block, `n = mean.len()`, is
    /// the covariance ([`Filter::covariance`]); the rest is room for new
    /// landmarks, so that adding one writes its rows and columns without
    /// copying the matrix. When full it grows by half (amortised O(n) per
    /// landmark instead of an O(n^2) copy each time).
    storage: DMatrix<f64>,
    /// Landmark id of each state slot.
    ids: Vec<u64>,
    /// State slot of each landmark id.
    slot_of: BTreeMap<u64, usize>,
    /// Filtered pose after each step (index 0: initial pose).
    trajectory: Vec<Se2>,
    /// Landmark id given to each observation of each step (`None`: rejected).
    associations: Vec<Vec<Option<u64>>>,
    /// Next id for a landmark made by maximum-likelihood association.
    next_id: u64,
}

/// The linearised innovation of one observation against one landmark slot.
struct Innovation {
    slot: usize,
    /// `nu = z - h(mean)`, angles wrapped.
    nu: Vector2<f64>,
    /// `S = H Sigma H^T + R`.
    s: Matrix2<f64>,
    /// `S^-1`.
    s_inverse: Matrix2<f64>,
    /// `nu^T S^-1 nu`.
    distance_squared: f64,
    /// `dh / d[x, y, theta]_world`.
    h_pose: Matrix2x3<f64>,
    /// `dh / d landmark`.
    h_landmark: Matrix2<f64>,
}

/// What maximum-likelihood association makes of an observation's smallest `d^2`.
impl EkfSlam {
    /// A filter with `config`; errors for inconsistent gates.
    pub fn new(config: EkfConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            filter: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EkfConfig {
        &self.config
    }

    fn running(&self) -> Option<&Filter> {
        self.filter.as_ref()
    }

    /// The landmark id given to each observation of each step so far (`None`
    /// for a rejected observation), in the stream's order; ids are the
    /// stream's under known association and the filter's own otherwise.
    pub fn associations(&self) -> &[Vec<Option<u64>>] {
        self.running().map_or(&[], |f| &f.associations)
    }

    /// The state mean `[x, y, theta, l1x, l1y, ...]` (world frame), once reset.
    pub fn mean(&self) -> Option<&DVector<f64>> {
        self.running().map(|f| &f.mean)
    }

    /// The joint covariance over [`EkfSlam::mean`], once reset.
    pub fn covariance(&self) -> Option<DMatrixView<'_, f64>> {
        self.running().map(Filter::covariance)
    }

    /// Number of landmarks in the state.
    pub fn landmark_count(&self) -> usize {
        self.running().map_or(0, |f| f.ids.len())
    }
}

impl OnlineEstimator for EkfSlam {
    fn name(&self) -> &str {
        "ekf"
    }

    fn reset(&mut self, stream: &Stream) -> Result<(), SetupError> {
        self.filter = None;
        self.filter = Some(Filter::new(stream)?);
        Ok(())
    }

    fn step(&mut self, step: &Step) -> Result<(), EstimatorError> {
        let config = self.config;
        let filter = self
            .filter
            .as_mut()
            .ok_or_else(|| "step before reset".to_string());
        let index = filter.as_ref().map_or(1, |f| f.associations.len() + 1);
        filter
            .and_then(|f| f.step(step, &config))
            .map_err(|message| EstimatorError {
                estimator: "ekf".into(),
                step: index,
                message,
            })
    }

    fn estimate(&self) -> Estimate {
        self.running()
            .map_or_else(Estimate::default, Filter::estimate)
    }
}

impl Filter {
    fn new(stream: &Stream) -> Result<Self, SetupError> {
        let motion = stream.motion;
        let sensor = stream.landmark_sensor()?.model()?;
        stream.validate_inputs()?;
        let pose = stream.initial_pose;
        let capacity = POSE + 2 * INITIAL_LANDMARK_CAPACITY;
        let mut storage = DMatrix::zeros(capacity, capacity);
        storage
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&covariance_to_world(&stream.initial_covariance, &pose));
        Ok(Self {
            motion,
            sensor,
            mean: DVector::from_column_slice(pose.to_vector().as_slice()),
            storage,
            ids: Vec::new(),
            slot_of: BTreeMap::new(),
            trajectory: vec![pose],
            associations: Vec::new(),
            next_id: 0,
        })
    }

    fn pose(&self) -> Se2 {
        Se2::new(self.mean[0], self.mean[1], self.mean[2])
    }

    /// The covariance over `mean`: the leading block of the storage.
    fn covariance(&self) -> DMatrixView<'_, f64> {
        let n = self.mean.len();
        self.storage.view((0, 0), (n, n))
    }

    /// Makes room in the storage for one more landmark, growing it by half
    /// (at least one landmark) when full.
    fn reserve_landmark(&mut self) {
        let n = self.mean.len();
        let capacity = self.storage.nrows();
        if n + 2 <= capacity {
            return;
        }
        let landmarks = (capacity - POSE) / 2;
        let grown = POSE + 2 * (landmarks + (landmarks / 2).max(1));
        let mut storage = DMatrix::zeros(grown, grown);
        storage
            .view_mut((0, 0), (n, n))
            .copy_from(&self.storage.view((0, 0), (n, n)));
        self.storage = storage;
    }

    fn landmark_index(slot: usize) -> usize {
        POSE + 2 * slot
    }

    fn landmark(&self, slot: usize) -> Vector2<f64> {
        self.mean
            .fixed_rows::<2>(Self::landmark_index(slot))
            .into_owned()
    }

    fn step(&mut self, step: &Step, config: &EkfConfig) -> Result<(), String> {
        if let Some(i) = step
            .observations
            .iter()
            .position(|o| !o.z.iter().all(|v| v.is_finite()))
        {
            return Err(format!("observation {i} is not finite"));
        }
        for control in &step.controls {
            self.predict(control)?;
        }
        let association = &config.association;
        let decided = match (association.rule, association.exclusion) {
            (Rule::Known, _) => self.observe_known(&step.observations, config.known_gate),
            (_, Exclusion::Off) => self.observe_sequential(&step.observations, &association.gates),
            (_, exclusion) => {
                self.observe_exclusive(&step.observations, &association.gates, exclusion)
            }
        };
        self.associations.push(decided);
        self.trajectory.push(self.pose());
        Ok(())
    }

    /// Prediction through one control; touches the pose block and the pose
    /// rows/columns of the cross covariance only, O(K):
    /// `Sigma_pp <- G Sigma_pp G^T + Q`, `Sigma_pm <- G Sigma_pm`.
    fn predict(&mut self, control: &Control) -> Result<(), String> {
        self.motion
            .check_controls(std::slice::from_ref(control))
            .map_err(|e| e.to_string())?;
        let pose = self.pose();
        let next = self.motion.predict(&pose, control);
        let f = self.motion.jacobian_pose(&pose, control);
        let q = self.motion.covariance(&pose, control);
        let finite = next
            .to_vector()
            .iter()
            .chain(f.iter())
            .chain(q.iter())
            .all(|v| v.is_finite());
        if !finite {
            return Err(format!("control {control:?} gives a non-finite prediction"));
        }
        let g = motion_jacobian_to_world(&f, &pose, &next);
        let q_world = covariance_to_world(&q, &next);
        let n = self.mean.len();
        let pose_block: Matrix3<f64> = self.storage.fixed_view::<3, 3>(0, 0).into_owned();
        let predicted_block = g * pose_block * g.transpose() + q_world;
        let cross = g * self.storage.view((0, POSE), (POSE, n - POSE));
        self.storage
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&((predicted_block + predicted_block.transpose()) * 0.5));
        self.storage
            .view_mut((0, POSE), (POSE, n - POSE))
            .copy_from(&cross);
        self.storage
            .view_mut((POSE, 0), (n - POSE, POSE))
            .copy_from(&cross.transpose());
        self.mean
            .fixed_rows_mut::<3>(0)
            .copy_from(&next.to_vector());
        Ok(())
    }

    /// Linearises the observation `z` of landmark `slot`; `None` when `S`
    /// is not positive definite.
    fn innovation(&self, z: &Vector2<f64>, slot: usize) -> Option<Innovation> {
        let pose = self.pose();
        let j = Self::landmark_index(slot);
        let (predicted, h_pose_right, h_landmark) = self
            .sensor
            .predict_with_jacobians(&pose, &self.landmark(slot));
        let h_pose = to_world_jacobian(&h_pose_right, &pose);
        let sigma = &self.storage;
        let pose_pose: Matrix3<f64> = sigma.fixed_view::<3, 3>(0, 0).into_owned();
        let pose_landmark: Matrix2x3<f64> = sigma.fixed_view::<3, 2>(0, j).transpose();
        let landmark_landmark: Matrix2<f64> = sigma.fixed_view::<2, 2>(j, j).into_owned();
        let mixed = h_landmark * pose_landmark * h_pose.transpose();
        let s = h_pose * pose_pose * h_pose.transpose()
            + mixed
            + mixed.transpose()
            + h_landmark * landmark_landmark * h_landmark.transpose()
            + self.sensor.noise().covariance();
        let s = (s + s.transpose()) * 0.5;
        let cholesky = s.cholesky()?;
        let s_inverse = cholesky.inverse();
        let nu = self.sensor.residual(z, &predicted);
        let distance_squared = nu.dot(&(s_inverse * nu));
        distance_squared.is_finite().then_some(Innovation {
            slot,
            nu,
            s,
            s_inverse,
            distance_squared,
            h_pose,
            h_landmark,
        })
    }

    /// Kalman update with one innovation, O(K^2).
    ///
    /// With `P H^T = Sigma[:, pose] H_p^T + Sigma[:, j] H_l^T` (the only
    /// non-zero columns of `H`) and `K = P H^T S^-1`, the covariance follows
    /// the Joseph form `(I - K H) Sigma (I - K H)^T + K R K^T`, expanded with
    /// `H Sigma = (P H^T)^T` and `H Sigma H^T + R = S` into
    /// `Sigma - K (P H^T)^T - (P H^T) K^T + K S K^T`, which costs O(n^2)
    /// instead of O(n^3). Like the product form it holds for any gain and is
    /// first-order insensitive to errors in `K`.
    ///
    /// The three rank-2 terms are applied in one pass over the covariance,
    /// column by column, with no n x n temporary. Each entry is evaluated
    /// so that entries `(i, j)` and `(j, i)` see the same products summed
    /// in the same order (`S` is exactly symmetric), so a symmetric
    /// covariance stays exactly symmetric without a symmetrising pass.
    fn update(&mut self, innovation: &Innovation) {
        let j = Self::landmark_index(innovation.slot);
        let n = self.mean.len();
        let p_ht: MatrixXx2<f64> = self.storage.view((0, 0), (n, POSE))
            * innovation.h_pose.transpose()
            + self.storage.view((0, j), (n, 2)) * innovation.h_landmark.transpose();
        let gain = &p_ht * innovation.s_inverse;
        let s = &innovation.s;
        let (s00, s01, s11) = (s[(0, 0)], s[(0, 1)], s[(1, 1)]);
        let capacity = self.storage.nrows();
        let (k0, k1) = (gain.column(0), gain.column(1));
        let (p0, p1) = (p_ht.column(0), p_ht.column(1));
        let (k0, k1, p0, p1) = (k0.as_slice(), k1.as_slice(), p0.as_slice(), p1.as_slice());
        for (c, column) in self
            .storage
            .as_mut_slice()
            .chunks_exact_mut(capacity)
            .take(n)
            .enumerate()
        {
            let (b0, b1, q0, q1) = (k0[c], k1[c], p0[c], p1[c]);
            for ((((entry, &a0), &a1), &r0), &r1) in
                column[..n].iter_mut().zip(k0).zip(k1).zip(p0).zip(p1)
            {
                let cross = (a0 * q0 + a1 * q1) + (r0 * b0 + r1 * b1);
                let quadratic = s00 * (a0 * b0) + s11 * (a1 * b1) + s01 * (a0 * b1 + a1 * b0);
                *entry = *entry - cross + quadratic;
            }
        }
        self.mean += gain * innovation.nu;
        self.mean[2] = diptych_models::wrap_angle(self.mean[2]);
    }

    /// Appends the landmark seen as `z` with the inverse model
    /// `l = g(x, z)`: `Sigma_ll = G_x Sigma_pp G_x^T + G_z R G_z^T`,
    /// `Sigma_l* = G_x Sigma_pose,*`. O(K) amortised (see
    /// [`Filter::storage`]). Returns false when the inverse is undefined.
    fn augment(&mut self, z: &Vector2<f64>, id: u64) -> bool {
        let pose = self.pose();
        let Some((landmark, g_pose_right, g_z)) = self.sensor.inverse_with_jacobians(&pose, z)
        else {
            return false;
        };
        let g_pose = to_world_jacobian(&g_pose_right, &pose);
        if !landmark
            .iter()
            .chain(g_pose.iter())
            .chain(g_z.iter())
            .all(|v| v.is_finite())
        {
            return false;
        }
        let n = self.mean.len();
        let cross = g_pose * self.storage.view((0, 0), (POSE, n));
        let pose_pose: Matrix3<f64> = self.storage.fixed_view::<3, 3>(0, 0).into_owned();
        let block = g_pose * pose_pose * g_pose.transpose()
            + g_z * self.sensor.noise().covariance() * g_z.transpose();
        self.reserve_landmark();
        self.storage.view_mut((n, 0), (2, n)).copy_from(&cross);
        self.storage
            .view_mut((0, n), (n, 2))
            .copy_from(&cross.transpose());
        self.storage
            .fixed_view_mut::<2, 2>(n, n)
            .copy_from(&((block + block.transpose()) * 0.5));
        self.mean.resize_vertically_mut(n + 2, 0.0);
        self.mean.fixed_rows_mut::<2>(n).copy_from(&landmark);
        self.slot_of.insert(id, self.ids.len());
        self.ids.push(id);
        true
    }

    /// Adds a landmark with the filter's next own id.
    fn augment_new(&mut self, z: &Vector2<f64>) -> Option<u64> {
        let id = self.next_id;
        self.augment(z, id).then(|| {
            self.next_id += 1;
            id
        })
    }

    fn observe_known(
        &mut self,
        observations: &[Observation],
        gate: Option<f64>,
    ) -> Vec<Option<u64>> {
        observations
            .iter()
            .map(|o| {
                let id = o.landmark?;
                let Some(&slot) = self.slot_of.get(&id) else {
                    return self.augment(&o.z, id).then_some(id);
                };
                let innovation = self.innovation(&o.z, slot)?;
                if gate.is_some_and(|g| innovation.distance_squared > g) {
                    return None;
                }
                self.update(&innovation);
                Some(id)
            })
            .collect()
    }

    /// The landmark of smallest `d^2` for `z`, with that `d^2`.
    fn best_match(&self, z: &Vector2<f64>) -> Option<Innovation> {
        (0..self.ids.len())
            .filter_map(|slot| self.innovation(z, slot))
            .min_by(|a, b| a.distance_squared.total_cmp(&b.distance_squared))
    }

    /// Table 10.2: each observation against the state updated by the ones before it.
    fn observe_sequential(
        &mut self,
        observations: &[Observation],
        gates: &Gates,
    ) -> Vec<Option<u64>> {
        observations
            .iter()
            .map(|o| {
                let best = self.best_match(&o.z);
                match gates.verdict(best.as_ref().map(|b| b.distance_squared)) {
                    Verdict::NewLandmark => self.augment_new(&o.z),
                    Verdict::Ambiguous => None,
                    Verdict::Match => best.map(|b| {
                        self.update(&b);
                        self.ids[b.slot]
                    }),
                }
            })
            .collect()
    }

    /// Mutual exclusion ([`decide_by_distance`]): every observation decided
    /// against the predicted state, each landmark given to at most one; the
    /// matches are then applied in order, and the new landmarks added.
    fn observe_exclusive(
        &mut self,
        observations: &[Observation],
        gates: &Gates,
        exclusion: Exclusion,
    ) -> Vec<Option<u64>> {
        let distances: Vec<Vec<(u64, f64)>> = observations
            .iter()
            .map(|o| {
                (0..self.ids.len())
                    .filter_map(|slot| {
                        let innovation = self.innovation(&o.z, slot)?;
                        Some((self.ids[slot], innovation.distance_squared))
                    })
                    .collect()
            })
            .collect();
        let choices = decide_by_distance(&distances, gates, exclusion);
        let mut result: Vec<Option<u64>> = observations
            .iter()
            .zip(&choices)
            .map(|(o, choice)| {
                let Choice::Existing(id) = *choice else {
                    return None;
                };
                let slot = *self.slot_of.get(&id)?;
                let innovation = self.innovation(&o.z, slot)?;
                self.update(&innovation);
                Some(id)
            })
            .collect();
        for ((o, choice), chosen) in observations.iter().zip(&choices).zip(&mut result) {
            if *choice == Choice::New(None) {
                *chosen = self.augment_new(&o.z);
            }
        }
        result
    }

    fn estimate(&self) -> Estimate {
        let pose = self.pose();
        let pose_block: Matrix3<f64> = self.storage.fixed_view::<3, 3>(0, 0).into_owned();
        let landmarks = self
            .ids
            .iter()
            .enumerate()
            .map(|(slot, id)| (*id, self.landmark(slot)))
            .collect();
        let covariances = (0..self.ids.len())
            .map(|slot| {
                let j = Self::landmark_index(slot);
                self.storage.fixed_view::<2, 2>(j, j).into_owned()
            })
            .collect();
        Estimate {
            trajectory: self.trajectory.clone(),
            landmarks,
            pose_covariance: Some(covariance_to_tangent(&pose_block, &pose)),
            landmark_covariances: Some(covariances),
            particles: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use diptych_core::{Sensor, SensorKind};
    use diptych_geometry::numerical::jacobian_vector;
    use diptych_models::{OdometryModel, VelocityControl, VelocityModel};
    use nalgebra::{Vector3, Vector5};

    fn filter(kind: SensorKind, motion: AnyMotionModel) -> Filter {
        let stream = Stream {
            name: "unit".into(),
            initial_pose: Se2::new(1.0, -2.0, 2.8),
            initial_covariance: Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.05)),
            initial_time: 0.0,
            motion,
            sensor: Some(Sensor {
                kind,
                covariance: Matrix2::new(0.04, 0.0, 0.0, 0.01),
                min_range: 0.0,
                max_range: 50.0,
                half_fov: std::f64::consts::PI,
                reliable_range: None,
                detection_probability: None,
            }),
            steps: Vec::new(),
            truth: None,
        };
        let mut f = Filter::new(&stream).expect("valid stream");
        assert!(f.augment(&Vector2::new(4.0, 0.7), 9));
        f
    }

    /// `h` as a function of the world-frame state `[x, y, theta, lx, ly]`.
    fn measurement_jacobian_matches_central_differences(kind: SensorKind) {
        let f = filter(kind, AnyMotionModel::Odometry(OdometryModel));
        let innovation = f
            .innovation(&Vector2::new(4.1, 0.65), 0)
            .expect("positive definite");
        let state = Vector5::new(f.mean[0], f.mean[1], f.mean[2], f.mean[3], f.mean[4]);
        let h = |s: &Vector5<f64>| {
            let (z, _, _) = f
                .sensor
                .predict_with_jacobians(&Se2::new(s[0], s[1], s[2]), &Vector2::new(s[3], s[4]));
            z
        };
        let numeric = jacobian_vector(h, &state, 1e-6);
        let pose_part = numeric.fixed_view::<2, 3>(0, 0);
        let landmark_part = numeric.fixed_view::<2, 2>(0, 3);
        assert!(
            (pose_part - innovation.h_pose).amax() < 1e-7,
            "{kind:?}: {numeric}"
        );
        assert!(
            (landmark_part - innovation.h_landmark).amax() < 1e-7,
            "{kind:?}"
        );
    }

    #[test]
    fn world_frame_measurement_jacobians() {
        measurement_jacobian_matches_central_differences(SensorKind::RangeBearing);
        measurement_jacobian_matches_central_differences(SensorKind::Position2);
    }

    /// The one-pass update against the dense Joseph form
    /// `(I - K H) Sigma (I - K H)^T + K R K^T` on a state with three
    /// correlated landmarks, updating the middle one.
    #[test]
    fn update_matches_the_dense_joseph_form_and_stays_symmetric() {
        let motion = AnyMotionModel::Velocity(
            VelocityModel::new([0.1, 0.01, 0.01, 0.1, 0.01, 0.01]).expect("valid alphas"),
        );
        let mut f = filter(SensorKind::RangeBearing, motion);
        let control = Control::Velocity(VelocityControl {
            v: 1.0,
            omega: 0.3,
            dt: 0.5,
        });
        f.predict(&control).expect("matching control");
        assert!(f.augment(&Vector2::new(6.0, -0.4), 11));
        f.predict(&control).expect("matching control");
        assert!(f.augment(&Vector2::new(3.0, 1.2), 12));
        f.predict(&control).expect("matching control");
        let innovation = f
            .innovation(&Vector2::new(5.5, -0.7), 1)
            .expect("positive definite");
        let n = f.mean.len();
        let mut h = DMatrix::zeros(2, n);
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&innovation.h_pose);
        let j = Filter::landmark_index(1);
        h.fixed_view_mut::<2, 2>(0, j)
            .copy_from(&innovation.h_landmark);
        let sigma = f.covariance().clone_owned();
        let gain = &sigma * h.transpose() * innovation.s_inverse;
        let i_kh = DMatrix::identity(n, n) - &gain * &h;
        let r = f.sensor.noise().covariance();
        let expected = &i_kh * &sigma * i_kh.transpose() + &gain * r * gain.transpose();
        let expected_mean = &f.mean + &gain * innovation.nu;
        f.update(&innovation);
        let updated = f.covariance().clone_owned();
        assert!(
            (&updated - &expected).amax() < 1e-12 * expected.amax(),
            "{updated} vs {expected}"
        );
        let mut mean_error = &f.mean - expected_mean;
        mean_error[2] = diptych_models::wrap_angle(mean_error[2]);
        assert!(mean_error.amax() < 1e-12, "{mean_error}");
        assert_eq!(updated, updated.transpose());
        assert!(updated[(j, j)] < sigma[(j, j)]);
    }

    /// Adding landmarks past the storage's capacity keeps the covariance
    /// already there and writes the new rows and columns as before.
    #[test]
    fn growing_the_storage_keeps_the_covariance() {
        let motion = AnyMotionModel::Velocity(
            VelocityModel::new([0.1, 0.01, 0.01, 0.1, 0.01, 0.01]).expect("valid alphas"),
        );
        let mut f = filter(SensorKind::RangeBearing, motion);
        let control = Control::Velocity(VelocityControl {
            v: 1.0,
            omega: 0.2,
            dt: 0.5,
        });
        let initial_capacity = f.storage.nrows();
        for id in 0..40u64 {
            f.predict(&control).expect("matching control");
            let before = f.covariance().clone_owned();
            let n = before.nrows();
            let z = Vector2::new(3.0 + 0.1 * id as f64, -1.0 + 0.05 * id as f64);
            let g_pose = to_world_jacobian(
                &f.sensor
                    .inverse_with_jacobians(&f.pose(), &z)
                    .expect("defined")
                    .1,
                &f.pose(),
            );
            assert!(f.augment(&z, 100 + id));
            let after = f.covariance().clone_owned();
            assert_eq!(after.nrows(), n + 2);
            assert_eq!(after.view((0, 0), (n, n)), before);
            let cross = g_pose * before.view((0, 0), (POSE, n));
            assert!((after.view((n, 0), (2, n)) - cross).amax() < 1e-12);
            assert_eq!(after, after.transpose());
        }
        assert!(f.storage.nrows() > initial_capacity);
        assert_eq!(f.ids.len(), 41);
    }

    #[test]
    fn world_frame_motion_jacobian_and_cross_covariance() {
        let motion = AnyMotionModel::Velocity(
            VelocityModel::new([0.1, 0.01, 0.01, 0.1, 0.01, 0.01]).expect("valid alphas"),
        );
        let mut f = filter(SensorKind::RangeBearing, motion);
        let control = Control::Velocity(VelocityControl {
            v: 1.5,
            omega: 0.4,
            dt: 0.5,
        });
        let pose = f.pose();
        let before = f.covariance().clone_owned();
        let g_numeric = jacobian_vector(
            |v: &Vector3<f64>| {
                let next = f
                    .motion
                    .predict(&Se2::new(v[0], v[1], v[2]), &control)
                    .to_vector();
                let reference = f.motion.predict(&pose, &control).to_vector();
                Vector3::new(
                    next[0],
                    next[1],
                    reference[2] + diptych_models::wrap_angle(next[2] - reference[2]),
                )
            },
            &pose.to_vector(),
            1e-6,
        );
        f.predict(&control).expect("matching control");
        let cross = f.covariance().fixed_view::<3, 2>(0, 3).into_owned();
        let expected_cross = g_numeric * before.fixed_view::<3, 2>(0, 3);
        assert!(
            (cross - expected_cross).amax() < 1e-7,
            "{cross} vs {expected_cross}"
        );
        assert_eq!(
            f.covariance().fixed_view::<2, 2>(3, 3),
            before.fixed_view::<2, 2>(3, 3)
        );
    }
}
