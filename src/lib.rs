//! diptych: a factor-graph smoother and a FastSLAM particle filter on the same
//! models and datasets.
//!
//! This facade re-exports the member crates; see `ARCHITECTURE.md` for how
//! they fit together.

pub use diptych_certify as certify;
pub use diptych_core as core;
pub use diptych_datasets as datasets;
pub use diptych_ekf as ekf;
pub use diptych_eval as eval;
pub use diptych_fastslam as fastslam;
pub use diptych_geometry as geometry;
pub use diptych_models as models;
pub use diptych_smoother as smoother;
