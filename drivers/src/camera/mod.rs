//! Cameras: V4L2 capture devices delivering 8-bit grey frames.

pub mod v4l2;
