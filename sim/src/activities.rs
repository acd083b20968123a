//! The manipulation activities: what is held, how it is grasped, how it is moved.
//!
//! Directions are in the world frame (x right, y up, z towards the seated subject's back);
//! a hand posture is given by where the fingers and the thumb point.

use glam::{DAffine3, DQuat, DVec3};

use super::scene::{ObjectModel, Shape, cuboid, cylinder, part, part_at};

/// Hand posture families. Each gives the 22 joint angles of the closed grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Grasp {
    /// Fingers wrapped around a cylinder or sphere of this radius (mm).
    Power { radius: f64 },
    /// Thumb and index fingertips together.
    Pinch,
    /// Thumb, index and middle around a thin tool (pen, spoon).
    Tripod,
    /// Thumb pad against the side of the curled index (key, card).
    Lateral,
    /// Fingers loosely curved, as over a keyboard or a cloth.
    Flat,
    /// Thumb in one loop, index and middle in the other.
    Scissors,
}

/// Where the held object sits in the hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seat {
    /// In the palm, axis across the palm (canonical z), centre this far below the palm.
    Palm { depth: f64 },
    /// Between the tips of the thumb and the index (and middle) at full closure.
    Fingertips,
    /// Under the palm, flat.
    UnderPalm,
    /// Against the palm with the object's axis along the palm normal (a lid grasped from above).
    PalmNormal { depth: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pivot {
    Wrist,
    Object,
}

/// Periodic motion during the manipulation phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Manipulation {
    pub pivot: Pivot,
    pub rotation_axis: DVec3,
    pub rotation_amplitude: f64,
    pub translation_amplitude: DVec3,
    pub frequency_hz: f64,
    /// Raise the hand by this much (mm) while manipulating (lifting a cup off the table).
    pub lift_mm: f64,
    /// Flexion oscillation per finger (thumb..pinky), radians.
    pub finger_amplitude: [f64; 5],
    pub finger_frequency_hz: f64,
    /// Phase of each finger's oscillation, in cycles (sequential taps when typing).
    pub finger_phase: [f64; 5],
}

impl Manipulation {
    fn still() -> Self {
        Manipulation {
            pivot: Pivot::Wrist,
            rotation_axis: DVec3::Y,
            rotation_amplitude: 0.0,
            translation_amplitude: DVec3::ZERO,
            frequency_hz: 1.0,
            lift_mm: 0.0,
            finger_amplitude: [0.0; 5],
            finger_frequency_hz: 1.0,
            finger_phase: [0.0; 5],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Activity {
    pub name: &'static str,
    pub grasp: Grasp,
    pub held: Option<(ObjectModel, Seat)>,
    /// Objects that stay on the table, placed relative to the grasp point (world axes).
    pub fixtures: Vec<(DVec3, DQuat, ObjectModel)>,
    /// Where the fingers and the thumb point at the grasp (world directions, need not be unit).
    pub fingers_dir: DVec3,
    pub thumb_dir: DVec3,
    pub manipulation: Manipulation,
    /// Mean length of one reach-grasp-manipulate-release cycle, s.
    pub cycle_s: f64,
}

fn obj(name: &'static str, parts: Vec<super::scene::Part>) -> ObjectModel {
    ObjectModel { name, parts }
}

fn along_z(offset: f64) -> DAffine3 {
    DAffine3::from_translation(DVec3::new(0.0, 0.0, offset))
}

fn tool(
    name: &'static str,
    handle_radius: f64,
    handle_length: f64,
    head: Shape,
    head_offset: f64,
    albedo: f64,
) -> ObjectModel {
    obj(name, vec![part(cylinder(handle_radius, handle_length), albedo), part_at(head, 0.85, along_z(head_offset))])
}

/// All activities, in a fixed order (their index is the activity id in recordings and shards).
pub fn activities() -> Vec<Activity> {
    let down = DVec3::NEG_Y;
    let forward = DVec3::NEG_Z;
    let left = DVec3::NEG_X;
    let up = DVec3::Y;
    let m = Manipulation::still;
    let grasp_pose = |name, grasp, held, fingers_dir, thumb_dir, manipulation, cycle_s| Activity {
        name,
        grasp,
        held,
        fixtures: vec![],
        fingers_dir,
        thumb_dir,
        manipulation,
        cycle_s,
    };
    let list = vec![
        grasp_pose(
            "cutting_with_knife",
            Grasp::Power { radius: 13.0 },
            Some((tool("knife", 13.0, 110.0, cuboid(3.0, 28.0, 120.0), 110.0, 0.55), Seat::Palm { depth: 14.0 })),
            forward + left * 0.6 + down * 0.5,
            left + forward * 0.3,
            Manipulation { translation_amplitude: DVec3::new(0.0, 12.0, 45.0), frequency_hz: 1.2, ..m() },
            9.0,
        ),
        grasp_pose(
            "cutting_with_scissors",
            Grasp::Scissors,
            Some((tool("scissors", 9.0, 60.0, cuboid(6.0, 18.0, 110.0), 80.0, 0.5), Seat::Fingertips)),
            forward + left * 0.3,
            up + forward * 0.5,
            Manipulation {
                translation_amplitude: DVec3::new(0.0, 0.0, 20.0),
                frequency_hz: 0.4,
                finger_amplitude: [0.35, 0.3, 0.3, 0.1, 0.05],
                finger_frequency_hz: 1.4,
                ..m()
            },
            10.0,
        ),
        grasp_pose(
            "using_screwdriver",
            Grasp::Power { radius: 15.0 },
            Some((tool("screwdriver", 15.0, 100.0, cylinder(3.5, 90.0), 95.0, 0.45), Seat::Palm { depth: 15.0 })),
            forward + left * 0.8,
            down + forward * 0.2,
            Manipulation {
                pivot: Pivot::Object,
                rotation_axis: DVec3::Y,
                rotation_amplitude: 0.9,
                frequency_hz: 0.7,
                ..m()
            },
            10.0,
        ),
        grasp_pose(
            "pouring_from_bottle",
            Grasp::Power { radius: 34.0 },
            Some((obj("bottle", vec![part(cylinder(34.0, 220.0), 0.7)]), Seat::Palm { depth: 35.0 })),
            forward + left * 0.9,
            up,
            Manipulation {
                pivot: Pivot::Object,
                rotation_axis: forward,
                rotation_amplitude: 0.9,
                frequency_hz: 0.22,
                lift_mm: 90.0,
                ..m()
            },
            11.0,
        ),
        Activity {
            fixtures: vec![(
                DVec3::new(-30.0, -45.0, 10.0),
                DQuat::IDENTITY,
                obj("keyboard", vec![part(cuboid(320.0, 22.0, 120.0), 0.35)]),
            )],
            ..grasp_pose(
                "typing_on_keyboard",
                Grasp::Flat,
                None,
                forward + down * 0.5 + left * 0.1,
                left + up * 0.3,
                Manipulation {
                    translation_amplitude: DVec3::new(25.0, 0.0, 8.0),
                    frequency_hz: 0.3,
                    finger_amplitude: [0.1, 0.35, 0.35, 0.3, 0.25],
                    finger_frequency_hz: 3.0,
                    finger_phase: [0.0, 0.1, 0.45, 0.7, 0.25],
                    ..m()
                },
                10.0,
            )
        },
        Activity {
            fixtures: vec![(
                DVec3::new(0.0, -70.0, 0.0),
                DQuat::IDENTITY,
                obj("paper", vec![part(cuboid(210.0, 2.0, 297.0), 0.9)]),
            )],
            ..grasp_pose(
                "writing_with_pen",
                Grasp::Tripod,
                Some((obj("pen", vec![part(cylinder(5.0, 140.0), 0.3)]), Seat::Fingertips)),
                forward + down * 0.8 + left * 0.5,
                left + up * 0.4,
                Manipulation {
                    translation_amplitude: DVec3::new(18.0, 3.0, 10.0),
                    frequency_hz: 1.1,
                    finger_amplitude: [0.08, 0.1, 0.08, 0.0, 0.0],
                    finger_frequency_hz: 2.2,
                    ..m()
                },
                9.0,
            )
        },
        Activity {
            fixtures: vec![(
                DVec3::new(0.0, -75.0, 0.0),
                DQuat::IDENTITY,
                obj("jar", vec![part(cylinder(44.0, 120.0), 0.6)]),
            )],
            ..grasp_pose(
                "opening_jar",
                Grasp::Power { radius: 45.0 },
                Some((obj("jar_lid", vec![part(cylinder(46.0, 28.0), 0.8)]), Seat::PalmNormal { depth: 26.0 })),
                forward + down * 1.2,
                left + forward * 0.2,
                Manipulation {
                    pivot: Pivot::Object,
                    rotation_axis: DVec3::Y,
                    rotation_amplitude: 0.7,
                    frequency_hz: 0.6,
                    ..m()
                },
                10.0,
            )
        },
        grasp_pose(
            "drinking_from_cup",
            Grasp::Power { radius: 40.0 },
            Some((obj("cup", vec![part(cylinder(40.0, 100.0), 0.75)]), Seat::Palm { depth: 41.0 })),
            forward + left * 0.8,
            up,
            Manipulation {
                pivot: Pivot::Object,
                rotation_axis: left,
                rotation_amplitude: 0.6,
                frequency_hz: 0.2,
                lift_mm: 140.0,
                translation_amplitude: DVec3::new(0.0, 0.0, 60.0),
                ..m()
            },
            11.0,
        ),
        grasp_pose(
            "scrolling_on_phone",
            Grasp::Power { radius: 30.0 },
            Some((obj("phone", vec![part(cuboid(150.0, 9.0, 72.0), 0.25)]), Seat::Palm { depth: 18.0 })),
            left + up * 0.6,
            forward + up * 0.3,
            Manipulation {
                translation_amplitude: DVec3::new(5.0, 5.0, 5.0),
                frequency_hz: 0.3,
                finger_amplitude: [0.3, 0.0, 0.0, 0.0, 0.0],
                finger_frequency_hz: 1.8,
                lift_mm: 80.0,
                ..m()
            },
            10.0,
        ),
        grasp_pose(
            "hammering_nail",
            Grasp::Power { radius: 15.0 },
            Some((tool("hammer", 15.0, 250.0, cuboid(30.0, 30.0, 110.0), 125.0, 0.5), Seat::Palm { depth: 15.0 })),
            forward * 0.3 + left,
            up + forward * 0.5,
            Manipulation {
                rotation_axis: DVec3::X,
                rotation_amplitude: 0.55,
                frequency_hz: 1.4,
                translation_amplitude: DVec3::new(0.0, 30.0, 0.0),
                ..m()
            },
            9.0,
        ),
        Activity {
            fixtures: vec![(
                DVec3::new(0.0, -90.0, 0.0),
                DQuat::IDENTITY,
                obj("bowl", vec![part(cylinder(75.0, 60.0), 0.7)]),
            )],
            ..grasp_pose(
                "stirring_with_spoon",
                Grasp::Tripod,
                Some((obj("spoon", vec![part(cylinder(4.0, 160.0), 0.8)]), Seat::Fingertips)),
                forward + down * 1.5 + left * 0.3,
                left + up * 0.3,
                Manipulation { translation_amplitude: DVec3::new(35.0, 0.0, 35.0), frequency_hz: 0.9, ..m() },
                10.0,
            )
        },
        grasp_pose(
            "turning_key",
            Grasp::Lateral,
            Some((obj("key", vec![part(cuboid(24.0, 3.0, 55.0), 0.9)]), Seat::Fingertips)),
            forward + left * 0.4,
            up + left * 0.2,
            Manipulation {
                pivot: Pivot::Object,
                rotation_axis: forward,
                rotation_amplitude: 0.8,
                frequency_hz: 0.5,
                ..m()
            },
            8.0,
        ),
        grasp_pose(
            "squeezing_ball",
            Grasp::Power { radius: 34.0 },
            Some((obj("ball", vec![part(Shape::Sphere { radius: 34.0 }, 0.65)]), Seat::Palm { depth: 30.0 })),
            forward + left * 0.7 + down * 0.3,
            up + left * 0.3,
            Manipulation {
                finger_amplitude: [0.15, 0.22, 0.22, 0.22, 0.2],
                finger_frequency_hz: 1.0,
                translation_amplitude: DVec3::new(0.0, 10.0, 0.0),
                frequency_hz: 0.5,
                lift_mm: 60.0,
                ..m()
            },
            9.0,
        ),
        Activity {
            fixtures: vec![(
                DVec3::new(60.0, -40.0, 20.0),
                DQuat::IDENTITY,
                obj("book", vec![part(cuboid(220.0, 30.0, 160.0), 0.55)]),
            )],
            ..grasp_pose(
                "turning_book_page",
                Grasp::Pinch,
                Some((obj("page_corner", vec![part(cuboid(40.0, 1.0, 40.0), 0.95)]), Seat::Fingertips)),
                forward + down,
                left + up * 0.2,
                Manipulation {
                    pivot: Pivot::Object,
                    rotation_axis: forward,
                    rotation_amplitude: 1.1,
                    frequency_hz: 0.3,
                    translation_amplitude: DVec3::new(60.0, 20.0, 0.0),
                    ..m()
                },
                8.0,
            )
        },
        grasp_pose(
            "wiping_with_cloth",
            Grasp::Flat,
            Some((obj("cloth", vec![part(cuboid(130.0, 14.0, 110.0), 0.85)]), Seat::UnderPalm)),
            forward + down * 1.2,
            left,
            Manipulation { translation_amplitude: DVec3::new(80.0, 0.0, 60.0), frequency_hz: 0.7, ..m() },
            10.0,
        ),
        Activity {
            fixtures: vec![(
                DVec3::new(0.0, -120.0, 0.0),
                DQuat::IDENTITY,
                obj("bottle", vec![part(cylinder(33.0, 200.0), 0.7)]),
            )],
            ..grasp_pose(
                "twisting_bottle_cap",
                Grasp::Tripod,
                Some((obj("cap", vec![part(cylinder(15.0, 16.0), 0.9)]), Seat::Fingertips)),
                forward + down * 1.6,
                left + forward * 0.3,
                Manipulation {
                    pivot: Pivot::Object,
                    rotation_axis: DVec3::Y,
                    rotation_amplitude: 0.8,
                    frequency_hz: 0.9,
                    ..m()
                },
                8.0,
            )
        },
        grasp_pose(
            "dealing_cards",
            Grasp::Lateral,
            Some((obj("card", vec![part(cuboid(63.0, 1.0, 88.0), 0.95)]), Seat::Fingertips)),
            forward + left * 0.3 + down * 0.3,
            up + left * 0.4,
            Manipulation {
                rotation_axis: DVec3::Y,
                rotation_amplitude: 0.5,
                translation_amplitude: DVec3::new(90.0, 0.0, 30.0),
                frequency_hz: 0.6,
                ..m()
            },
            8.0,
        ),
        grasp_pose(
            "peeling_fruit",
            Grasp::Power { radius: 38.0 },
            Some((obj("fruit", vec![part(Shape::Sphere { radius: 38.0 }, 0.6)]), Seat::Palm { depth: 34.0 })),
            forward + left * 0.6,
            up + left * 0.2,
            Manipulation {
                pivot: Pivot::Object,
                rotation_axis: DVec3::Y,
                rotation_amplitude: 0.5,
                frequency_hz: 0.35,
                finger_amplitude: [0.3, 0.05, 0.0, 0.0, 0.0],
                finger_frequency_hz: 1.2,
                lift_mm: 70.0,
                ..m()
            },
            10.0,
        ),
    ];
    list
}

pub fn activity_names() -> Vec<&'static str> {
    activities().iter().map(|a| a.name).collect()
}

pub fn find_activity(name: &str) -> Option<(usize, Activity)> {
    activities().into_iter().enumerate().find(|(_, a)| a.name == name)
}

/// Recordings and shards name a bimanual activity by this plus its index in
/// `bimanual_activities()`; a one-handed activity's id is its index in `activities()`.
pub const BIMANUAL_ID_BASE: u32 = 100;

/// One hand's part in a bimanual activity.
#[derive(Debug, Clone, PartialEq)]
pub struct Role {
    /// What this hand does, scripted for a right hand as every activity is (a left hand
    /// performs the mirror image).
    pub activity: Activity,
    /// Where this hand's grasp point lies from the subject's work point (`Subject::work_point`),
    /// world axes, mm. The work point is the right hand's; the left hand works to its left.
    pub offset_mm: DVec3,
}

/// Two hands at one task: usually one holds, the other acts on what it holds. Each hand's
/// motion is its own role's cycle (reach, grasp, manipulate, release), so the two are
/// independent performances placed together: the held object is not attached to what the
/// other hand works on (a lid does not follow the jar). Hands reach over and under each other.
#[derive(Debug, Clone, PartialEq)]
pub struct BimanualActivity {
    pub name: &'static str,
    pub left: Role,
    pub right: Role,
}

impl BimanualActivity {
    pub fn role(&self, side: avi_ht_core::hand::HandSide) -> &Role {
        match side {
            avi_ht_core::hand::HandSide::Left => &self.left,
            avi_ht_core::hand::HandSide::Right => &self.right,
        }
    }
}

/// The bimanual activities, in a fixed order (`BIMANUAL_ID_BASE` + index is the id). The
/// acting hand is the right one; its role is the one-handed activity of the same task, its
/// fixture moved into the holding hand where that hand now holds it.
pub fn bimanual_activities() -> Vec<BimanualActivity> {
    let one = |name: &str| find_activity(name).expect("a one-handed activity of the bimanual list").1;
    let forward = DVec3::NEG_Z;
    let left = DVec3::NEG_X;
    let up = DVec3::Y;
    let down = DVec3::NEG_Y;
    let still = Manipulation::still;
    // The holding hand: an object held upright in a power grasp from the side, kept nearly
    // still (a slow sway) while the other hand works on it.
    // The object's centre sits `above` mm up its axis from the palm, so the hand holds its
    // lower part and the top is free for the other hand.
    let upright = |name, radius: f64, length: f64, above: f64, albedo| {
        obj(name, vec![part_at(cylinder(radius, length), albedo, along_z(above))])
    };
    let holding = |name, radius: f64, object: ObjectModel, cycle_s| Activity {
        name,
        grasp: Grasp::Power { radius },
        held: Some((object, Seat::Palm { depth: radius + 1.0 })),
        fixtures: vec![],
        fingers_dir: forward + left * 0.9,
        thumb_dir: up,
        manipulation: Manipulation {
            rotation_axis: forward,
            rotation_amplitude: 0.06,
            translation_amplitude: DVec3::new(4.0, 3.0, 4.0),
            frequency_hz: 0.25,
            ..still()
        },
        cycle_s,
    };
    let without_fixtures = |a: Activity| Activity { fixtures: vec![], ..a };
    vec![
        BimanualActivity {
            name: "bimanual_opening_jar",
            left: Role {
                // A tall jar held near its bottom, its top just under the lid: the lid hand's
                // fingertips reach about 80 mm down the side.
                activity: holding("holding_jar", 44.0, upright("jar", 44.0, 180.0, 75.0, 0.6), 14.0),
                offset_mm: DVec3::new(0.0, -180.0, 0.0),
            },
            right: Role { activity: without_fixtures(one("opening_jar")), offset_mm: DVec3::ZERO },
        },
        BimanualActivity {
            name: "bimanual_twisting_bottle_cap",
            left: Role {
                activity: holding("holding_bottle", 33.0, upright("bottle", 33.0, 200.0, 60.0, 0.7), 13.0),
                offset_mm: DVec3::new(0.0, -170.0, 0.0),
            },
            right: Role { activity: without_fixtures(one("twisting_bottle_cap")), offset_mm: DVec3::ZERO },
        },
        BimanualActivity {
            name: "bimanual_cutting_food",
            // The left hand flat on the food, steadying it, to the left of the knife.
            left: Role {
                activity: Activity {
                    name: "steadying_food",
                    grasp: Grasp::Flat,
                    held: None,
                    fixtures: vec![(
                        DVec3::new(-80.0, -45.0, 0.0),
                        DQuat::IDENTITY,
                        obj("loaf", vec![part(cuboid(200.0, 55.0, 90.0), 0.8)]),
                    )],
                    fingers_dir: forward + down * 0.6 + left * 0.3,
                    thumb_dir: left,
                    manipulation: Manipulation {
                        translation_amplitude: DVec3::new(6.0, 2.0, 4.0),
                        frequency_hz: 0.3,
                        ..still()
                    },
                    cycle_s: 12.0,
                },
                offset_mm: DVec3::new(-160.0, -10.0, 0.0),
            },
            right: Role { activity: one("cutting_with_knife"), offset_mm: DVec3::ZERO },
        },
        BimanualActivity {
            name: "bimanual_peeling_fruit",
            // The left hand turns the fruit; the right pares it with short strokes of a knife.
            // The fruit hand further out and lower: the knife hand works between it and the eyes.
            left: Role { activity: one("peeling_fruit"), offset_mm: DVec3::new(-70.0, -20.0, -90.0) },
            right: Role {
                activity: Activity {
                    name: "paring_with_knife",
                    grasp: Grasp::Power { radius: 10.0 },
                    held: Some((
                        tool("paring_knife", 10.0, 90.0, cuboid(2.0, 18.0, 70.0), 80.0, 0.55),
                        Seat::Palm { depth: 11.0 },
                    )),
                    manipulation: Manipulation {
                        translation_amplitude: DVec3::new(8.0, 12.0, 18.0),
                        frequency_hz: 0.9,
                        ..still()
                    },
                    ..one("cutting_with_knife")
                },
                offset_mm: DVec3::ZERO,
            },
        },
        BimanualActivity {
            name: "bimanual_dealing_cards",
            left: Role {
                activity: holding("holding_deck", 24.0, obj("deck", vec![part(cuboid(63.0, 18.0, 88.0), 0.9)]), 12.0),
                // Further out than the dealing hand, which reaches over it to take a card.
                offset_mm: DVec3::new(-110.0, -10.0, -90.0),
            },
            right: Role { activity: one("dealing_cards"), offset_mm: DVec3::ZERO },
        },
        BimanualActivity {
            name: "bimanual_typing",
            // Both hands on one keyboard (the right hand's fixture), 180 mm apart.
            left: Role {
                activity: without_fixtures(one("typing_on_keyboard")),
                offset_mm: DVec3::new(-180.0, 0.0, 0.0),
            },
            right: Role { activity: one("typing_on_keyboard"), offset_mm: DVec3::ZERO },
        },
    ]
}

pub fn bimanual_activity_names() -> Vec<&'static str> {
    bimanual_activities().iter().map(|a| a.name).collect()
}

pub fn find_bimanual_activity(name: &str) -> Option<(usize, BimanualActivity)> {
    bimanual_activities().into_iter().enumerate().find(|(_, a)| a.name == name)
}
