//! AVI-HT's shared vocabulary: what the daemon, the simulator and the tools all speak.
//!
//! `hand` (model and kinematics), `glove` (sensor sites and calibration), `camera` (camera
//! model and rig), `crop` (perspective crops), `detection` (the hand detector's input and
//! output), `features` (the IMU window), `contract` (the model's tensors), `recording` (MCAP channels), `ring` (the lock-free rings), `clock` (host
//! time, injectable), `timing` (device clock to host clock), `json` (loading calibration
//! files), `rng` (the deterministic random numbers of the simulator and tests).
//! Each module's contract is a document in `docs/`.

pub mod camera;
pub mod clock;
pub mod contract;
pub mod crop;
pub mod detection;
pub mod features;
pub mod glove;
pub mod hand;
pub mod json;
pub mod recording;
pub mod ring;
pub mod rng;
pub mod timing;
