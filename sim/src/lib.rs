//! The simulated capture rig: subjects manipulating objects in front of a head-mounted camera
//! pair, the glove's IMUs and their HID reports, the cameras' images, and ground truth.

pub mod activities;
pub mod bimanual;
pub mod capture;
pub mod clock;
pub mod distractors;
pub mod export;
pub mod hand_geometry;
pub mod head_tracker;
pub mod imu;
pub mod motion;
pub mod raytrace;
pub mod scene;
pub mod session;
pub mod subject;
