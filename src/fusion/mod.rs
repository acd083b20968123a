//! Fusing the vision model's output with the glove outside the network.

pub mod ekf;
pub mod tilt;
