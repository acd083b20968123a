//! The IMU feature window of `docs/imu-features.md`: per-sensor orientation filters give
//! gravity directions; with the wrist-relative gyro they make the 14 x 23 x 3 model input.
//! One implementation, used by the dataset export and the daemon. `head` adds the headset's
//! gravity direction from the head tracker.

pub mod head;
mod imu_sample;
mod orientation;
mod stream;
mod window;

pub use head::{HeadPoseTrack, ReceivedHeadPose, model_gravity};
pub use imu_sample::{ImuSample, ImuScales};
pub use orientation::OrientationFilter;
pub use stream::ImuStream;
pub use window::{FEATURES, GRAVITY_FEATURES, GyroSample, ImuFeatureBuilder, ImuWindow, WINDOW_LEN, WindowError};
