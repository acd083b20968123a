//! Our own default hand, authored from anatomical proportions (sources in `docs/hand-model.md`).
//!
//! It is built from a handful of readable numbers (segment lengths, finger spread, thumb
//! direction) rather than typed-in tables, so a reader can check every value against the
//! anthropometry it came from.

use glam::DVec3;

use super::model::{HandModel, NONE, NUM_DOFS, NUM_LANDMARKS};

/// One long finger: where its MCP joint sits, which way it points at rest, and its phalanges.
struct FingerSpec {
    mcp: DVec3,
    /// Spread angle in the palm plane, radians, positive towards the thumb (+z).
    spread: f64,
    /// Proximal, middle, distal (to the tip) lengths, mm.
    phalanges: [f64; 3],
}

/// Adult hand of about 187 mm length (wrist crease to middle fingertip), the middle of the
/// adult range reported by Greiner (1991); ratios follow Buryanov & Kotiuk (2010).
fn long_fingers() -> [FingerSpec; 4] {
    [
        FingerSpec { mcp: DVec3::new(93.0, 0.0, 23.0), spread: 0.10, phalanges: [41.0, 24.0, 21.0] },
        FingerSpec { mcp: DVec3::new(95.0, 0.0, 4.0), spread: 0.0, phalanges: [44.0, 27.0, 22.0] },
        FingerSpec { mcp: DVec3::new(89.0, 0.0, -14.0), spread: -0.09, phalanges: [42.0, 26.0, 22.0] },
        FingerSpec { mcp: DVec3::new(81.0, -2.0, -30.0), spread: -0.18, phalanges: [33.0, 19.0, 19.0] },
    ]
}

const THUMB_CMC: DVec3 = DVec3::new(24.0, -10.0, 18.0);
/// Metacarpal, proximal, distal (to the tip), mm.
const THUMB_SEGMENTS: [f64; 3] = [44.0, 31.0, 27.0];

fn thumb_direction() -> DVec3 {
    DVec3::new(0.85, -0.30, 0.45).normalize()
}

/// Direction the thumb tip moves when it flexes: across the palm towards the little finger.
fn thumb_flexion_direction() -> DVec3 {
    let d = thumb_direction();
    let towards = DVec3::new(0.0, -0.55, -0.85);
    (towards - d * towards.dot(d)).normalize()
}

/// Joint limits in radians, [min, max], in DoF order.
const LIMITS: [[f64; 2]; NUM_DOFS] = [
    [-0.60, 0.90],
    [-0.50, 0.80],
    [-0.30, 1.10],
    [-0.35, 1.40],
    [-0.35, 0.35],
    [-0.40, 1.60],
    [-0.05, 1.90],
    [-0.10, 1.40],
    [-0.30, 0.30],
    [-0.40, 1.60],
    [-0.05, 1.95],
    [-0.10, 1.40],
    [-0.30, 0.30],
    [-0.40, 1.60],
    [-0.05, 1.95],
    [-0.10, 1.40],
    [-0.40, 0.40],
    [-0.40, 1.60],
    [-0.05, 1.95],
    [-0.10, 1.40],
    [-1.20, 1.20],
    [-0.60, 0.60],
];

/// The canonical (left) default hand model at scale 1.
pub fn default_left_hand() -> HandModel {
    let mut axes = [[0.0; 3]; NUM_DOFS];
    let mut points = [[0.0; 3]; NUM_DOFS];
    let mut landmarks = [[0.0; 3]; NUM_LANDMARKS];
    let mut landmark_frame = [1u8; NUM_LANDMARKS];

    // Thumb: CMC (two DoFs), MCP, IP.
    let d = thumb_direction();
    let flex = thumb_flexion_direction();
    let flex_axis = d.cross(flex); // rotating d about it moves the tip towards `flex`
    let abduction_axis = flex_axis.cross(d).normalize();
    let mcp = THUMB_CMC + d * THUMB_SEGMENTS[0];
    let ip = mcp + d * THUMB_SEGMENTS[1];
    let tip = ip + d * THUMB_SEGMENTS[2];
    for (j, (axis, point)) in
        [(flex_axis, THUMB_CMC), (abduction_axis, THUMB_CMC), (flex_axis, mcp), (flex_axis, ip)].into_iter().enumerate()
    {
        axes[j] = axis.to_array();
        points[j] = point.to_array();
    }
    landmarks[0] = tip.to_array();
    landmark_frame[0] = 4;
    landmarks[6] = mcp.to_array();
    landmark_frame[6] = 3;
    landmarks[7] = ip.to_array();
    landmark_frame[7] = 4;

    // Long fingers: MCP_AA, MCP_FE, PIP, DIP.
    let back = DVec3::Y; // dorsal normal; the palm faces -y
    for (f, spec) in long_fingers().iter().enumerate() {
        let dir = DVec3::new(spec.spread.cos(), 0.0, spec.spread.sin());
        let flex_axis = back.cross(dir); // flexion curls the finger towards -y
        let abduction_axis = -back; // positive abduction moves the finger towards the thumb
        let pip = spec.mcp + dir * spec.phalanges[0];
        let dip = pip + dir * spec.phalanges[1];
        let tip = dip + dir * spec.phalanges[2];
        let j0 = 4 + 4 * f;
        let joints = [(abduction_axis, spec.mcp), (flex_axis, spec.mcp), (flex_axis, pip), (flex_axis, dip)];
        for (k, (axis, point)) in joints.into_iter().enumerate() {
            axes[j0 + k] = axis.to_array();
            points[j0 + k] = point.to_array();
        }
        let frame0 = 5 + 3 * f as u8;
        let l0 = 8 + 3 * f;
        landmarks[l0] = spec.mcp.to_array();
        landmarks[l0 + 1] = pip.to_array();
        landmarks[l0 + 2] = dip.to_array();
        landmarks[1 + f] = tip.to_array();
        landmark_frame[l0] = frame0;
        landmark_frame[l0 + 1] = frame0 + 1;
        landmark_frame[l0 + 2] = frame0 + 2;
        landmark_frame[1 + f] = frame0 + 2;
    }

    // Wrist DoFs about +y and +z through the origin.
    axes[20] = [0.0, 1.0, 0.0];
    axes[21] = [0.0, 0.0, 1.0];
    landmarks[5] = [0.0, 0.0, 0.0];
    landmarks[20] = [52.0, -4.0, 0.0];

    // Tree: WRIST_Y -> WRIST_Z -> first joint of each finger -> the rest of its chain.
    let mut parent = [NONE; NUM_DOFS];
    let mut frame = [NONE; NUM_DOFS];
    parent[21] = 20;
    frame[20] = 1;
    frame[21] = 1;
    for f in 0..5 {
        let j0 = 4 * f;
        parent[j0] = 21;
        for k in 1..4 {
            parent[j0 + k] = (j0 + k - 1) as u8;
        }
        let f0 = 2 + 3 * f as u8;
        frame[j0] = f0;
        frame[j0 + 1] = f0;
        frame[j0 + 2] = f0 + 1;
        frame[j0 + 3] = f0 + 2;
    }
    let (first_child, next_sibling) = child_links(&parent);

    HandModel {
        joint_rotation_axes: axes.to_vec(),
        joint_rest_positions: points.to_vec(),
        joint_frame_index: frame.to_vec(),
        joint_parent: parent.to_vec(),
        joint_first_child: first_child.to_vec(),
        joint_next_sibling: next_sibling.to_vec(),
        landmark_rest_positions: landmarks.to_vec(),
        landmark_rest_bone_weights: vec![[1.0, 0.0, 0.0]; NUM_LANDMARKS],
        landmark_rest_bone_indices: landmark_frame.iter().map(|&f| [f, 0, 0]).collect(),
        hand_scale: 1.0,
        joint_limits: LIMITS.to_vec(),
        mesh_vertices: None,
        mesh_triangles: None,
        dense_bone_weights: None,
    }
}

/// Derives first-child / next-sibling links from parent links (children in index order).
fn child_links(parent: &[u8; NUM_DOFS]) -> ([u8; NUM_DOFS], [u8; NUM_DOFS]) {
    let mut first_child = [NONE; NUM_DOFS];
    let mut next_sibling = [NONE; NUM_DOFS];
    let mut last_child = [NONE; NUM_DOFS];
    for j in 0..NUM_DOFS {
        let p = parent[j];
        if p == NONE {
            continue;
        }
        let p = p as usize;
        if first_child[p] == NONE {
            first_child[p] = j as u8;
        } else {
            next_sibling[last_child[p] as usize] = j as u8;
        }
        last_child[p] = j as u8;
    }
    (first_child, next_sibling)
}
