//! The iSAM format, and GTSAM's covariance variant of it (the Victoria Park
//! file shipped with GTSAM).
//!
//! Lines are `NAME id1 id2 measurement... noise...`; there are no vertex
//! lines, so every variable gets its initial value from
//! [`initialise_by_chaining`](diptych_core::graph_ops::initialise_by_chaining).
//! Poses and landmarks have separate id spaces (pose 3 and landmark 3 are
//! different variables). iSAM's loader also adds a prior on the first
//! pose; no such factor is added here (the gauge is the solver's choice).
//!
//! - `ODOMETRY i j dx dy dtheta n1..n6` (`EDGE2`, `Constraint2` are
//!   synonyms, also used for loop closures): `Between2` from pose `i` to
//!   pose `j`.
//! - `LANDMARK i l dx dy n1..n3`: `Position2`, landmark `l` in the frame of
//!   pose `i`. GTSAM turns this line into a bearing-range factor; here it
//!   stays a Cartesian position factor in both variants.
//! - `EDGE3 i j x y z roll pitch yaw [n1..n21]`, rotation
//!   `Rz(yaw) Ry(pitch) Rx(roll)`: `Between3`. If `i > j` the measurement
//!   is inverted and the factor runs from `j` to `i`, as iSAM's loader
//!   does (the noise is kept as written, as there).
//! - `POINT3 i p x y z [n1..n6]`: `Position3`, point `p` in the frame of
//!   pose `i`.
//!
//! Noise, [`Noise::SqrtInformation`] (iSAM): the numbers are the upper
//! triangle, row by row, of the upper-triangular square root `R` of the
//! information, `Omega = R^T R`; a 3D line without them gets `R = I`. For
//! `EDGE3` the file orders the variables `[x, y, z, roll, pitch, yaw]` and
//! iSAM reverses the rotational block into its own `[yaw, pitch, roll]`
//! order: its `R'` has rotational rows `[r66 r56 r46; 0 r55 r45; 0 0 r44]`
//! and keeps the translation rows as written. We build that `R'`, take
//! `R'^T R'` over iSAM's `[x, y, z, yaw, pitch, roll]` and permute it into
//! `[omega, v]`, reading a small roll-pitch-yaw error as the rotation
//! vector `[omega_x, omega_y, omega_z]` (equal to first order at the
//! measurement). For a diagonal `R` (every iSAM 3D file) this is simply
//! `diag(r44, r55, r66, r11, r22, r33)^2`.
//!
//! Noise, [`Noise::Covariance`] (GTSAM): the numbers of the 2D lines are
//! the upper triangle, row by row, of the covariance; the information is
//! its inverse. The 3D lines are read as in iSAM.

use crate::builder::{Builder, IdSpace, ValueType};
use crate::error::{DatasetError, ParseError};
use crate::format::{ReadOptions, Warning};
use crate::lines::{
    Line, check_information, information_from_covariance, records, symmetric_from_upper,
    triangular_from_upper,
};
use diptych_core::graph::{FactorKind, PoseGraph, VarId};
use diptych_geometry::{LieGroup, Se2, Se3, So3};
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector2, Vector3};
use std::path::Path;

/// How the noise numbers of the 2D lines are to be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// iSAM: upper-triangular square-root information.
    SqrtInformation,
    /// GTSAM's Victoria Park file: covariance upper triangle.
    Covariance,
}

const TAGS: &str = "an iSAM tag (ODOMETRY, EDGE2, Constraint2, LANDMARK, EDGE3, POINT3)";

/// Reads iSAM text; `file` names the source in errors.
pub fn read(
    text: &str,
    file: &Path,
    noise: Noise,
    options: &ReadOptions,
) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
    let mut b = Builder::new(file, IdSpace::Separate);
    for mut line in records(file, text) {
        match line.tag() {
            "ODOMETRY" | "EDGE2" | "Constraint2" => odometry(&mut b, &mut line, noise)?,
            "LANDMARK" => landmark(&mut b, &mut line, noise)?,
            "EDGE3" => edge3(&mut b, &mut line)?,
            "POINT3" => point3(&mut b, &mut line)?,
            _ => b.unknown_tag(&line, options.lenient, TAGS)?,
        }
    }
    b.finish()
}

fn id_at(line: &mut Line<'_>, what: &str) -> Result<(u64, usize), ParseError> {
    let column = line.next_column();
    Ok((line.id(what)?, column))
}

/// `R^T R` for the upper-triangular `R` given by its upper triangle.
pub fn information_from_sqrt<const N: usize>(upper: &[f64]) -> SMatrix<f64, N, N> {
    let r = triangular_from_upper::<N>(upper);
    r.transpose() * r
}

/// Reads the `N(N+1)/2` noise numbers at the cursor as an information matrix.
fn noise_information<const N: usize, const K: usize>(
    line: &mut Line<'_>,
    noise: Noise,
) -> Result<SMatrix<f64, N, N>, ParseError> {
    let column = line.next_column();
    let upper = line.numbers::<K>("a noise entry (upper triangle)")?;
    line.finish()?;
    match noise {
        Noise::SqrtInformation => {
            let information = information_from_sqrt::<N>(&upper);
            check_information(line, column, &information)?;
            Ok(information)
        }
        Noise::Covariance => {
            information_from_covariance(line, column, &symmetric_from_upper::<N>(&upper))
        }
    }
}

fn odometry(b: &mut Builder<'_>, line: &mut Line<'_>, noise: Noise) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let [x, y, theta] = line.numbers::<3>("a number (dx dy dtheta)")?;
    let information = noise_information::<3, 6>(line, noise)?;
    let (from, to) = (VarId::Pose(i), VarId::Pose(j));
    let kind = FactorKind::Between2 {
        from,
        to,
        z: Se2::new(x, y, theta),
        information,
    };
    b.factor(
        line,
        kind,
        &[(from, ValueType::Pose2, ci), (to, ValueType::Pose2, cj)],
    );
    Ok(())
}

fn landmark(b: &mut Builder<'_>, line: &mut Line<'_>, noise: Noise) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (l, cl) = id_at(line, "a landmark id")?;
    let [x, y] = line.numbers::<2>("a number (dx dy)")?;
    let information = noise_information::<2, 3>(line, noise)?;
    let (pose, landmark) = (VarId::Pose(i), VarId::Landmark(l));
    let kind = FactorKind::Position2 {
        pose,
        landmark,
        z: Vector2::new(x, y),
        information,
    };
    b.factor(
        line,
        kind,
        &[
            (pose, ValueType::Pose2, ci),
            (landmark, ValueType::Point2, cl),
        ],
    );
    Ok(())
}

/// Information over `[omega, v]` from an iSAM `EDGE3` square root given
/// in file order `[x, y, z, roll, pitch, yaw]` (see the module notes).
pub fn edge3_information(upper: &[f64; 21]) -> Matrix6<f64> {
    let file = triangular_from_upper::<6>(upper);
    let mut reversed = file;
    for r in 3..6 {
        for c in 3..6 {
            // iSAM's rows 3..5 are [r66 r56 r46; 0 r55 r45; 0 0 r44].
            reversed[(r, c)] = if c >= r { file[(8 - c, 8 - r)] } else { 0.0 };
        }
    }
    let isam_order = reversed.transpose() * reversed;
    // Our index k <- iSAM index: omega_x = roll (5), omega_y = pitch (4),
    // omega_z = yaw (3), v = x y z (0 1 2).
    const FROM_ISAM: [usize; 6] = [5, 4, 3, 0, 1, 2];
    Matrix6::from_fn(|r, c| isam_order[(FROM_ISAM[r], FROM_ISAM[c])])
}

fn edge3(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (j, cj) = id_at(line, "a pose id")?;
    let [x, y, z, roll, pitch, yaw] = line.numbers::<6>("a number (x y z roll pitch yaw)")?;
    let delta = Se3::from_parts(So3::from_rpy(roll, pitch, yaw), Vector3::new(x, y, z));
    let information = if line.has_more() {
        let column = line.next_column();
        let upper = line.numbers::<21>("a square-root information entry (21 numbers)")?;
        line.finish()?;
        let information = edge3_information(&upper);
        check_information(line, column, &information)?;
        information
    } else {
        Matrix6::identity()
    };
    let (from, to, z, cf, ct) = if i <= j {
        (i, j, delta, ci, cj)
    } else {
        (j, i, delta.inverse(), cj, ci)
    };
    let (from, to) = (VarId::Pose(from), VarId::Pose(to));
    let kind = FactorKind::Between3 {
        from,
        to,
        z,
        information,
    };
    b.factor(
        line,
        kind,
        &[(from, ValueType::Pose3, cf), (to, ValueType::Pose3, ct)],
    );
    Ok(())
}

fn point3(b: &mut Builder<'_>, line: &mut Line<'_>) -> Result<(), ParseError> {
    let (i, ci) = id_at(line, "a pose id")?;
    let (p, cp) = id_at(line, "a point id")?;
    let [x, y, z] = line.numbers::<3>("a number (x y z)")?;
    let information = if line.has_more() {
        noise_information::<3, 6>(line, Noise::SqrtInformation)?
    } else {
        Matrix3::identity()
    };
    let (pose, landmark) = (VarId::Pose(i), VarId::Landmark(p));
    let kind = FactorKind::Position3 {
        pose,
        landmark,
        z: Vector3::new(x, y, z),
        information,
    };
    b.factor(
        line,
        kind,
        &[
            (pose, ValueType::Pose3, ci),
            (landmark, ValueType::Point3, cp),
        ],
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge3_information_follows_isam_reversal() {
        // Non-diagonal rotational block: r44..r66 = [1 2 3; 0 4 5; 0 0 6].
        let mut upper = [0.0; 21];
        upper[0] = 7.0; // r11
        upper[6] = 8.0; // r22
        upper[11] = 9.0; // r33
        upper[15..21].copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // iSAM's block over [yaw, pitch, roll]: [r66 r56 r46; 0 r55 r45; 0 0 r44].
        let isam = Matrix3::new(6.0, 5.0, 3.0, 0.0, 4.0, 2.0, 0.0, 0.0, 1.0);
        let rot_isam = isam.transpose() * isam;
        let info = edge3_information(&upper);
        // Ours is [roll, pitch, yaw] = iSAM indices [2, 1, 0].
        for (a, ia) in [2usize, 1, 0].into_iter().enumerate() {
            for (b, ib) in [2usize, 1, 0].into_iter().enumerate() {
                assert_eq!(info[(a, b)], rot_isam[(ia, ib)]);
            }
        }
        assert_eq!(
            (info[(3, 3)], info[(4, 4)], info[(5, 5)]),
            (49.0, 64.0, 81.0)
        );
        assert_eq!(info.fixed_view::<3, 3>(0, 3), Matrix3::zeros());
    }

    #[test]
    fn sqrt_information_is_r_transpose_r() {
        let info = information_from_sqrt::<2>(&[2.0, 1.0, 3.0]);
        assert_eq!(info, nalgebra::Matrix2::new(4.0, 2.0, 2.0, 10.0));
    }
}
