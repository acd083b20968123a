//! The `avi-ht` tool's library: what its subcommands do, usable from tests.
//!
//! `dataset` (training shards), `detector_dataset` (the hand detector's shards), `npz` (their file format), `eval` (accuracy through the
//! daemon), `bench` (the latency harness), `ekf_offline` (the EKF baseline over shards),
//! `calibrate` (gyro biases from a still glove), `inspect` (a recording's health), `viz` and
//! `plot` (pictures for people).

pub mod bench;
pub mod calibrate;
pub mod dataset;
pub mod detector_dataset;
pub mod ekf_offline;
pub mod eval;
pub mod foxglove;
pub mod inspect;
pub mod npz;
pub mod plot;
pub mod progress;
pub mod viz;
