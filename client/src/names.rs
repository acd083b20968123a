//! Named indices into the pose's arrays, so that engine code says `landmark::INDEX_TIP` instead
//! of `1`: the 21 landmarks and 22 DoFs of `docs/hand-model.md`, OpenXR's 26 joints
//! (`docs/openxr.md`). The daemon checks every name and index against the hand model's own tables
//! (`src/daemon/publish.rs`); the C header and the Python package carry the same names.

/// Defines `pub const NAME: usize = index;` for each name in order, and `NAMES`, the names as text.
macro_rules! indices {
    ($count:expr; $($name:ident),* $(,)?) => {
        indices!(@consts 0usize; $($name),*);
        /// The names, index order.
        pub const NAMES: [&str; $count] = [$(stringify!($name)),*];
    };
    (@consts $i:expr; $name:ident $(, $rest:ident)*) => {
        pub const $name: usize = $i;
        indices!(@consts $i + 1usize; $($rest),*);
    };
    (@consts $i:expr;) => {};
}

/// The 21 landmarks of `HandPose::landmarks_mm` and `landmark_sigma_mm`.
pub mod landmark {
    indices!(crate::NUM_LANDMARKS;
        THUMB_TIP, INDEX_TIP, MIDDLE_TIP, RING_TIP, PINKY_TIP, WRIST, THUMB_INTERMEDIATE, THUMB_DISTAL,
        INDEX_PROXIMAL, INDEX_INTERMEDIATE, INDEX_DISTAL, MIDDLE_PROXIMAL, MIDDLE_INTERMEDIATE, MIDDLE_DISTAL,
        RING_PROXIMAL, RING_INTERMEDIATE, RING_DISTAL, PINKY_PROXIMAL, PINKY_INTERMEDIATE, PINKY_DISTAL,
        PALM_CENTER,
    );
}

/// The 22 degrees of freedom of `HandPose::joint_angles_rad`.
pub mod dof {
    indices!(crate::NUM_DOFS;
        THUMB_CMC_FE, THUMB_CMC_AA, THUMB_MCP_FE, THUMB_IP_FE, INDEX_MCP_AA, INDEX_MCP_FE, INDEX_PIP_FE,
        INDEX_DIP_FE, MIDDLE_MCP_AA, MIDDLE_MCP_FE, MIDDLE_PIP_FE, MIDDLE_DIP_FE, RING_MCP_AA, RING_MCP_FE,
        RING_PIP_FE, RING_DIP_FE, PINKY_MCP_AA, PINKY_MCP_FE, PINKY_PIP_FE, PINKY_DIP_FE, WRIST_Y, WRIST_Z,
    );
}

/// OpenXR's 26 joints (`XrHandJointEXT`, the same values) of `HandPose::xr_joint_*`.
pub mod xr_joint {
    indices!(crate::NUM_XR_JOINTS;
        PALM, WRIST, THUMB_METACARPAL, THUMB_PROXIMAL, THUMB_DISTAL, THUMB_TIP, INDEX_METACARPAL,
        INDEX_PROXIMAL, INDEX_INTERMEDIATE, INDEX_DISTAL, INDEX_TIP, MIDDLE_METACARPAL, MIDDLE_PROXIMAL,
        MIDDLE_INTERMEDIATE, MIDDLE_DISTAL, MIDDLE_TIP, RING_METACARPAL, RING_PROXIMAL, RING_INTERMEDIATE,
        RING_DISTAL, RING_TIP, LITTLE_METACARPAL, LITTLE_PROXIMAL, LITTLE_INTERMEDIATE, LITTLE_DISTAL,
        LITTLE_TIP,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_constant_is_its_index_in_names() {
        assert_eq!(landmark::NAMES[landmark::WRIST], "WRIST");
        assert_eq!(landmark::PALM_CENTER, 20);
        assert_eq!(dof::NAMES[dof::WRIST_Z], "WRIST_Z");
        assert_eq!(dof::WRIST_Z, 21);
        assert_eq!(xr_joint::LITTLE_TIP, 25);
        assert_eq!(xr_joint::NAMES[xr_joint::INDEX_TIP], "INDEX_TIP");
    }
}
