//! The articulated hand: model file, our default hand, forward kinematics.

mod default_hand;
mod kinematics;
mod model;

pub use default_hand::default_left_hand;
pub use kinematics::{HandSide, SkinningFrames};
pub use model::*;
pub mod parity;
