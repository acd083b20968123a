//! Device drivers of AVI-HT: the glove's byte-level protocol (shared by live hardware, recorded
//! replays and the simulator), the hardware boundary traits (`link`), and their implementations
//! for real devices: the glove over HID (`hidapi`), hotplug over USB (`rusb`), cameras over V4L2.

pub mod camera;
pub mod glove;
pub mod link;
