//! `avi-htd`, the AVI-HT headset daemon (`docs/daemon.md`).
//!
//! Data flows one way through these modules: `sources` (device threads and the replay, into
//! rings) -> `daemon::fusion` (pairing, stale frames) -> `tracker` (mode, crops, `inference`,
//! `fusion`'s EKF) -> `daemon::publish` (iceoryx2). `frame` is the camera frame that sources
//! write and the tracker reads. `daemon` wires them; nothing below it imports it. The shared
//! vocabulary (hand model, calibration, crops, IMU features, recordings, rings, the clock) is
//! `avi_ht_core`. `fuzzing` holds one entry point per parser of outside bytes (`fuzz/`).
//! `record` is `--record`'s writer: the device threads and the fusion loop hand it copies.

pub mod daemon;
pub mod frame;
pub mod fusion;
pub mod fuzzing;
pub mod inference;
pub mod record;
pub mod sources;
pub mod tracker;
