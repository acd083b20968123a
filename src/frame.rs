//! A camera frame as the daemon holds it: what a camera source writes into its ring and the
//! tracker reads (so neither depends on the other).

/// One camera frame in a ring slot.
#[derive(Debug)]
pub struct CameraFrame {
    pub sequence: u32,
    /// Host CLOCK_MONOTONIC at the middle of the exposure, ns.
    pub exposure_mid_ns: u64,
    /// Host CLOCK_MONOTONIC when the frame entered the daemon, ns.
    pub receive_ns: u64,
    pub width: u32,
    pub height: u32,
    /// The exposure time came from the device's own (monotonic) timestamp.
    pub device_timestamp: bool,
    /// width * height bytes, row-major (allocated once for the camera's size).
    pub pixels: Box<[u8]>,
}

impl CameraFrame {
    pub fn with_capacity(width: u32, height: u32) -> Self {
        CameraFrame {
            sequence: 0,
            exposure_mid_ns: 0,
            receive_ns: 0,
            width,
            height,
            device_timestamp: false,
            pixels: vec![0; width as usize * height as usize].into_boxed_slice(),
        }
    }
}
