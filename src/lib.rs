//! AVI-HT: vision + IMU hand tracking.
//!
//! Layout: `hand` (model and kinematics), `glove` (sensor sites on the hand), `camera`
//! (camera model and rig), `sim` (the simulated capture rig), `features` (IMU window),
//! `crop` (perspective crops), `recording` (MCAP channels), `dataset` (training shards),
//! `render` (pictures for people).

pub mod bench;
pub mod calibrate;
pub mod camera;
pub mod contract;
pub mod crop;
pub mod daemon;
pub mod dataset;
pub mod eval;
pub mod features;
pub mod fusion;
pub mod glove;
pub mod hand;
pub mod inference;
pub mod inspect;
pub mod npz;
pub mod plot;
pub mod recording;
pub mod ring;
pub mod rng;
pub mod sim;
pub mod sources;
pub mod timing;
pub mod tracker;
pub mod viz;
