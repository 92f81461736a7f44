//! Step-stream datasets compiled into the crate, so that they load with no
//! file at hand: `victoria-park-raw` (Victoria Park, raw odometry and tree
//! detections) and `mrclam7-r1` (UTIAS MRCLAM dataset 7, robot 1). Sources
//! and citations are in the crate's `data/README.md`.

use crate::error::DatasetError;
use crate::mrclam::{MrclamText, parse_mrclam};
use crate::victoria::{VictoriaParkText, parse_victoria_park};
use diptych_core::stream::Stream;
use std::path::Path;

/// The embedded streams: `(name, description)`.
pub const EMBEDDED_STREAMS: [(&str, &str); 2] = [
    (
        "victoria-park-raw",
        "Victoria Park (ACFR): 7249 laser scans, 40 Hz Ackermann odometry, tree detections without association, GPS",
    ),
    (
        "mrclam7-r1",
        "UTIAS MRCLAM dataset 7, robot 1: velocity commands, barcode landmark sightings with known association, Vicon truth",
    ),
];

const VICTORIA_PARK: VictoriaParkText<'static> = VictoriaParkText {
    controls: include_str!("../data/victoria-park-raw/controls.csv"),
    scans: include_str!("../data/victoria-park-raw/scans.csv"),
    observations: include_str!("../data/victoria-park-raw/observations.csv"),
    gps: include_str!("../data/victoria-park-raw/gps.csv"),
};

const MRCLAM7_ROBOT1: MrclamText<'static> = MrclamText {
    barcodes: include_str!("../data/mrclam7/Barcodes.dat"),
    landmarks: include_str!("../data/mrclam7/Landmark_Groundtruth.dat"),
    odometry: include_str!("../data/mrclam7/Robot1_Odometry.dat"),
    measurements: include_str!("../data/mrclam7/Robot1_Measurement.dat"),
    groundtruth: include_str!("../data/mrclam7/Robot1_Groundtruth.dat"),
};

/// The embedded texts of Victoria Park.
pub fn victoria_park_text() -> VictoriaParkText<'static> {
    VICTORIA_PARK
}

/// The embedded texts of MRCLAM dataset 7, robot 1.
pub fn mrclam7_robot1_text() -> MrclamText<'static> {
    MRCLAM7_ROBOT1
}

/// An embedded stream by name (see [`EMBEDDED_STREAMS`]); `None` for an
/// unknown name. Errors name `<name>/<file>`.
pub fn embedded_stream(name: &str) -> Option<Result<Stream, DatasetError>> {
    match name {
        "victoria-park-raw" => Some(parse_victoria_park(&VICTORIA_PARK, Path::new(name))),
        "mrclam7-r1" => Some(parse_mrclam(&MRCLAM7_ROBOT1, Path::new(name), 1).map(|r| r.stream)),
        _ => None,
    }
}
