//! ROS 2 without ROS: bags in MCAP (rosbag2's default format) read and written with the
//! `mcap` crate, and the messages in plain CDR.
//!
//! - [`bag::read_bag`]: a bag's clouds, odometry, transforms and ground truth -> a [`crate::run::Run`]
//!   with its odometry, for the run pipeline ([`crate::run::pipeline`]).
//! - [`bag_out::write_run_bag`]: the pipeline's fixes, filtered poses and markers as a bag
//!   `ros2 bag info`, Foxglove and the `mcap` CLI read.
//! - [`msgs`], [`cdr`]: the message layouts and their encoding.

pub mod bag;
pub mod bag_out;
pub mod cdr;
pub mod msgs;
