//! The simulated capture rig: subjects manipulating objects in front of a head-mounted camera
//! pair, the glove's IMUs and their HID reports, the cameras' images, and ground truth.

pub mod activities;
pub mod motion;
pub mod scene;
pub mod subject;
pub mod capture;
pub mod hand_geometry;
pub mod raytrace;
pub mod clock;
pub mod imu;
pub mod session;
pub mod export;
