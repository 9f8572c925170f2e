//! The stem pipeline ([`crate::lidar`]) as the simulator's stem detector.

use super::run::{ScanInput, StemDetector};
use crate::lidar::{StemParams, StemStages};
use crate::map::StemMap;

/// Detects the stems of a robot-frame scan with the stem pipeline, the sensor at the scan's
/// mast height.
pub struct LidarStems {
    params: StemParams,
}

impl LidarStems {
    /// A detector with checked `params`.
    pub fn new(params: &StemParams) -> crate::Result<LidarStems> {
        crate::lidar::validate(params)?;
        Ok(LidarStems { params: params.clone() })
    }

    /// The stems of `cloud` seen from `sensor_z_m` above the robot frame's origin; a failed
    /// run gives no stems (the localizer then reports too few).
    pub fn stems_of(&self, cloud: &crate::io::cloud::Cloud, sensor_z_m: f64) -> (StemMap, Option<StemStages>) {
        let mut p = self.params.clone();
        p.sensor = Some([0.0, 0.0, sensor_z_m]);
        match crate::lidar::run(cloud, &p) {
            Ok(s) => (s.stems.clone(), Some(s)),
            Err(_) => (StemMap::default(), None),
        }
    }
}

impl StemDetector for LidarStems {
    fn name(&self) -> String {
        "lidar".into()
    }
    fn detect(&self, input: &ScanInput) -> StemMap {
        self.detect_stages(input).0
    }
    fn detect_stages(&self, input: &ScanInput) -> (StemMap, Option<StemStages>) {
        match input.cloud {
            Some(cloud) => self.stems_of(cloud, input.sensor_z_m),
            None => (StemMap::default(), None),
        }
    }
}
