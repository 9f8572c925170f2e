//! ROS 2 bags (MCAP with CDR messages): `canopus run --bag`'s reader, through the stem pipeline
//! for raw clouds.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = canopus::ros2::bag::BagParams::default();
    let _ = canopus::ros2::bag::read_bag_bytes(std::path::Path::new("fuzz.mcap"), data, &p);
});
