//! Built-in factors, and the constructors that turn a dataset's
//! [`diptych_core::FactorKind`] into a graph factor.

mod landmark;
mod pose;

pub use landmark::{
    Bearing2, Range2, Range3, RangeBearing2Residual, RelativePosition2, RelativePosition3,
};
pub use pose::{Between, PointPrior, PosePrior, PositionPrior2, PositionPrior3};

use crate::factor::{BinaryFactor, GraphFactor, UnaryFactor};
use crate::kernel::RobustKernel;
use diptych_core::FactorKind;
use diptych_geometry::{Se2, Se3};
use diptych_models::{Gaussian, NoiseError};

/// SE2 between factor.
pub type Between2Factor = BinaryFactor<Between<Se2>, 3, 3, 3>;
/// SE3 between factor.
pub type Between3Factor = BinaryFactor<Between<Se3>, 6, 6, 6>;
/// SE2 pose prior.
pub type Prior2Factor = UnaryFactor<PosePrior<Se2>, 3, 3>;
/// SE3 pose prior.
pub type Prior3Factor = UnaryFactor<PosePrior<Se3>, 6, 6>;

/// The graph factor of a dataset measurement, under `kernel` if given.
pub fn from_kind(
    kind: &FactorKind,
    kernel: Option<RobustKernel>,
) -> Result<Box<dyn GraphFactor>, NoiseError> {
    Ok(match *kind {
        FactorKind::Between2 {
            from,
            to,
            z,
            information,
        } => Box::new(
            BinaryFactor::new(
                from,
                to,
                Between::new(z),
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::Between3 {
            from,
            to,
            z,
            information,
        } => Box::new(
            BinaryFactor::new(
                from,
                to,
                Between::new(z),
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::Prior2 {
            var,
            z,
            information,
        } => Box::new(
            UnaryFactor::new(
                var,
                PosePrior::new(z),
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::Prior3 {
            var,
            z,
            information,
        } => Box::new(
            UnaryFactor::new(
                var,
                PosePrior::new(z),
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::Position2 {
            pose,
            landmark,
            z,
            information,
        } => Box::new(
            BinaryFactor::new(
                pose,
                landmark,
                RelativePosition2 { z },
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::Position3 {
            pose,
            landmark,
            z,
            information,
        } => Box::new(
            BinaryFactor::new(
                pose,
                landmark,
                RelativePosition3 { z },
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
        FactorKind::RangeBearing2 {
            pose,
            landmark,
            range,
            bearing,
            information,
        } => Box::new(
            BinaryFactor::new(
                pose,
                landmark,
                RangeBearing2Residual { range, bearing },
                Gaussian::from_information(information)?,
            )
            .with_optional_kernel(kernel),
        ),
    })
}
