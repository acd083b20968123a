//! The articulated hand: model file, our default hand, forward kinematics, OpenXR's joints.

mod default_hand;
mod kinematics;
mod model;
mod openxr;

pub use default_hand::default_left_hand;
pub use kinematics::{HandSide, SkinningFrames};
pub use model::*;
pub use openxr::{
    METACARPAL_BASE_SHARE, XR_JOINT_COUNT, XR_JOINT_NAMES, XR_JOINT_RADII_MM, XrJointPose, XrSkeleton, XrSkeletonError,
};
pub mod parity;
