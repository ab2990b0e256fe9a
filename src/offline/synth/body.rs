//! Synthetic bodies: skeletons and the posing that makes their feet meet the planned plants
//! exactly.
//!
//! Each frame the pelvis follows the root path; the upper body swings procedurally; each
//! leg's ankle target comes from its plants (stance: fixed pivot with heel-to-toe roll;
//! swing: a smooth arc to the next plant), and analytic two-bone IK puts the ankle exactly
//! there. The pelvis is lowered wherever a target would be out of reach, so IK never
//! clamps and every stance pivot is exactly still.

use glam::{Mat3, Quat, Vec3};

use super::gait::{Gait, Plant};
use crate::anim::rotation::{Axis, yaw_quat};
use crate::anim::skeleton::{Channel, EndSite, Joint, Skeleton};

/// How a foot meets the ground.
#[derive(Debug, Clone, Copy)]
pub enum Foot {
    /// A human foot: heel strike, flat foot, roll over the toe joint.
    Plantigrade {
        /// Heel sole point in ankle space (the plant's reference point).
        heel: Vec3,
        /// Toe joint offset in ankle space (the pivot of the toe roll).
        toe_joint: Vec3,
        /// Pitch (toes up) at heel strike, radians.
        strike_pitch: f32,
        /// Heel-up pitch at toe-off, radians (positive number).
        off_pitch: f32,
        /// Fraction of stance spent rolling down onto the flat foot.
        heel_rock: f32,
        /// Fraction of stance at which the heel lifts.
        heel_off: f32,
    },
    /// A paw: one contact point below the ankle, the foot bone kept upright in stance.
    Digitigrade {
        /// Paw contact point in ankle space.
        paw: Vec3,
    },
}

/// One leg of a synthetic body.
#[derive(Debug, Clone)]
pub struct LegSpec {
    /// Leg name (matches what rig detection will call it).
    pub name: &'static str,
    /// Hip, knee, ankle joint indices.
    pub hip: usize,
    /// Knee joint.
    pub knee: usize,
    /// Ankle joint.
    pub ankle: usize,
    /// Toe joint.
    pub toe: Option<usize>,
    /// Where the plant reference point sits relative to the root (character space).
    pub nominal: Vec3,
    /// Gait phase offset (fraction of a stride).
    pub phase: f32,
    /// +1: the knee bends forward; −1: backward (a front leg's elbow).
    pub pole: f32,
    /// Foot model.
    pub foot: Foot,
}

/// Which procedural upper body to animate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// Human: arms swing, pelvis twists.
    Biped,
    /// Dog: tail sways.
    Quadruped,
}

/// A synthetic body.
#[derive(Debug, Clone)]
pub struct Body {
    /// The skeleton (metres; legs and arms hang straight down in the rest pose, facing +Z).
    pub skeleton: Skeleton,
    /// Legs.
    pub legs: Vec<LegSpec>,
    /// Standing pelvis height.
    pub pelvis_height: f32,
    /// Body plan.
    pub plan: Plan,
}

fn add(skel: &mut Skeleton, name: &str, parent: Option<usize>, offset: Vec3) -> usize {
    let channels = if parent.is_none() {
        vec![
            Channel::Position(Axis::X),
            Channel::Position(Axis::Y),
            Channel::Position(Axis::Z),
            Channel::Rotation(Axis::Z),
            Channel::Rotation(Axis::X),
            Channel::Rotation(Axis::Y),
        ]
    } else {
        vec![
            Channel::Rotation(Axis::Z),
            Channel::Rotation(Axis::X),
            Channel::Rotation(Axis::Y),
        ]
    };
    skel.joints.push(Joint {
        name: name.to_string(),
        parent,
        offset,
        channels,
    });
    skel.joints.len() - 1
}

fn end(skel: &mut Skeleton, parent: usize, offset: Vec3) {
    skel.end_sites.push(EndSite { parent, offset });
}

/// A 1.7 m human: 0.44 m thigh, 0.43 m shin, ankle 8 cm above the sole, 19 cm foot.
pub fn biped() -> Body {
    let mut s = Skeleton::default();
    let hips = add(&mut s, "Hips", None, Vec3::new(0.0, 1.0, 0.0));
    let mut legs = Vec::new();
    for (side, x, phase) in [("Left", 1.0f32, 0.0f32), ("Right", -1.0, 0.5)] {
        let hip = add(
            &mut s,
            &format!("{side}UpLeg"),
            Some(hips),
            Vec3::new(0.09 * x, -0.05, 0.0),
        );
        let knee = add(
            &mut s,
            &format!("{side}Leg"),
            Some(hip),
            Vec3::new(0.0, -0.44, 0.0),
        );
        let ankle = add(
            &mut s,
            &format!("{side}Foot"),
            Some(knee),
            Vec3::new(0.0, -0.43, 0.0),
        );
        let toe_offset = Vec3::new(0.0, -0.06, 0.13);
        let toe = add(&mut s, &format!("{side}Toe"), Some(ankle), toe_offset);
        end(&mut s, toe, Vec3::new(0.0, 0.0, 0.06));
        legs.push(LegSpec {
            name: if x > 0.0 { "left" } else { "right" },
            hip,
            knee,
            ankle,
            toe: Some(toe),
            nominal: Vec3::new(0.1 * x, 0.0, -0.04),
            phase,
            pole: 1.0,
            foot: Foot::Plantigrade {
                heel: Vec3::new(0.0, -0.08, 0.0),
                toe_joint: toe_offset,
                strike_pitch: 0.0,
                off_pitch: 0.0,
                heel_rock: 0.0,
                heel_off: 0.0,
            },
        });
    }
    let spine = add(&mut s, "Spine", Some(hips), Vec3::new(0.0, 0.1, 0.0));
    let chest = add(&mut s, "Chest", Some(spine), Vec3::new(0.0, 0.15, 0.0));
    let neck = add(&mut s, "Neck", Some(chest), Vec3::new(0.0, 0.2, 0.0));
    let head = add(&mut s, "Head", Some(neck), Vec3::new(0.0, 0.1, 0.0));
    end(&mut s, head, Vec3::new(0.0, 0.15, 0.0));
    for (side, x) in [("Left", 1.0f32), ("Right", -1.0)] {
        let sh = add(
            &mut s,
            &format!("{side}Shoulder"),
            Some(chest),
            Vec3::new(0.04 * x, 0.17, 0.0),
        );
        let arm = add(
            &mut s,
            &format!("{side}Arm"),
            Some(sh),
            Vec3::new(0.12 * x, 0.0, 0.0),
        );
        let fore = add(
            &mut s,
            &format!("{side}ForeArm"),
            Some(arm),
            Vec3::new(0.28 * x, 0.0, 0.0),
        );
        let hand = add(
            &mut s,
            &format!("{side}Hand"),
            Some(fore),
            Vec3::new(0.25 * x, 0.0, 0.0),
        );
        end(&mut s, hand, Vec3::new(0.08 * x, 0.0, 0.0));
    }
    Body {
        skeleton: s,
        legs,
        pelvis_height: 0.98,
        plan: Plan::Biped,
    }
}

/// Sets the roll of a biped's feet for a gait (walk or run).
pub fn set_roll(body: &mut Body, strike_pitch: f32, off_pitch: f32, heel_rock: f32, heel_off: f32) {
    for leg in &mut body.legs {
        if let Foot::Plantigrade {
            strike_pitch: sp,
            off_pitch: op,
            heel_rock: hr,
            heel_off: ho,
            ..
        } = &mut leg.foot
        {
            *sp = strike_pitch;
            *op = off_pitch;
            *hr = heel_rock;
            *ho = heel_off;
        }
    }
}

/// A medium-sized dog in the MANN naming convention (front legs Shoulder → Arm → ForeArm →
/// Hand, hind legs UpLeg → Leg → Foot), paws under the wrists and hocks.
pub fn quadruped() -> Body {
    let mut s = Skeleton::default();
    let hips = add(&mut s, "Hips", None, Vec3::new(0.0, 0.46, 0.0));
    let spine = add(&mut s, "Spine", Some(hips), Vec3::new(0.0, 0.02, 0.15));
    let spine1 = add(&mut s, "Spine1", Some(spine), Vec3::new(0.0, 0.0, 0.2));
    let neck = add(&mut s, "Neck", Some(spine1), Vec3::new(0.0, 0.08, 0.12));
    let head = add(&mut s, "Head", Some(neck), Vec3::new(0.0, 0.1, 0.06));
    end(&mut s, head, Vec3::new(0.0, 0.0, 0.15));
    let mut legs = Vec::new();
    for (side, x) in [("Left", 1.0f32), ("Right", -1.0)] {
        let sh = add(
            &mut s,
            &format!("{side}Shoulder"),
            Some(spine1),
            Vec3::new(0.06 * x, -0.02, 0.05),
        );
        let arm = add(
            &mut s,
            &format!("{side}Arm"),
            Some(sh),
            Vec3::new(0.0, -0.06, 0.0),
        );
        let fore = add(
            &mut s,
            &format!("{side}ForeArm"),
            Some(arm),
            Vec3::new(0.0, -0.19, 0.0),
        );
        let hand = add(
            &mut s,
            &format!("{side}Hand"),
            Some(fore),
            Vec3::new(0.0, -0.19, 0.0),
        );
        let paw = Vec3::new(0.0, -0.07, 0.0);
        end(&mut s, hand, paw);
        legs.push(LegSpec {
            name: if x > 0.0 { "front_left" } else { "front_right" },
            hip: arm,
            knee: fore,
            ankle: hand,
            toe: None,
            nominal: Vec3::new(0.07 * x, 0.0, 0.40),
            phase: 0.0,
            pole: -1.0,
            foot: Foot::Digitigrade { paw },
        });
    }
    for (side, x) in [("Left", 1.0f32), ("Right", -1.0)] {
        let up = add(
            &mut s,
            &format!("{side}UpLeg"),
            Some(hips),
            Vec3::new(0.07 * x, -0.03, -0.1),
        );
        let leg = add(
            &mut s,
            &format!("{side}Leg"),
            Some(up),
            Vec3::new(0.0, -0.21, 0.0),
        );
        let foot = add(
            &mut s,
            &format!("{side}Foot"),
            Some(leg),
            Vec3::new(0.0, -0.21, 0.0),
        );
        let paw = Vec3::new(0.0, -0.09, 0.0);
        end(&mut s, foot, paw);
        legs.push(LegSpec {
            name: if x > 0.0 { "hind_left" } else { "hind_right" },
            hip: up,
            knee: leg,
            ankle: foot,
            toe: None,
            nominal: Vec3::new(0.07 * x, 0.0, -0.1),
            phase: 0.0,
            pole: 1.0,
            foot: Foot::Digitigrade { paw },
        });
    }
    let tail = add(&mut s, "Tail", Some(hips), Vec3::new(0.0, 0.03, -0.15));
    let tail1 = add(&mut s, "Tail1", Some(tail), Vec3::new(0.0, 0.0, -0.12));
    end(&mut s, tail1, Vec3::new(0.0, 0.0, -0.1));
    Body {
        skeleton: s,
        legs,
        pelvis_height: 0.46,
        plan: Plan::Quadruped,
    }
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn lerp_angle(a: f32, b: f32, u: f32) -> f32 {
    a + crate::anim::rotation::wrap_angle(b - a) * u
}

/// The foot's pitch (toes up) and its stance pivot at time `t` within a plant.
#[derive(Debug, Clone, Copy)]
pub struct FootPose {
    /// Ankle position.
    pub ankle: Vec3,
    /// Ankle (foot bone) world rotation.
    pub rotation: Quat,
    /// Toe joint local rotation.
    pub toe_local: Quat,
    /// Whether the foot is in contact.
    pub stance: bool,
}

fn foot_rotation(yaw: f32, pitch: f32) -> Quat {
    yaw_quat(yaw) * Quat::from_rotation_x(-pitch)
}

/// Phase of a plantigrade stance: which point pivots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StancePhase {
    /// Rolling down onto the heel.
    HeelRock,
    /// Foot flat.
    Flat,
    /// Rolling over the toe joint.
    ToeRock,
}

/// Stance pitch and phase of a plantigrade foot at `u` ∈ [0, 1] through its plant.
pub fn stance_pitch(foot: &Foot, u: f32) -> (f32, StancePhase) {
    match *foot {
        Foot::Plantigrade {
            strike_pitch,
            off_pitch,
            heel_rock,
            heel_off,
            ..
        } => {
            if u < heel_rock {
                (
                    strike_pitch * (1.0 - smoothstep(u / heel_rock)),
                    StancePhase::HeelRock,
                )
            } else if u <= heel_off {
                (0.0, StancePhase::Flat)
            } else {
                let v = ((u - heel_off) / (1.0 - heel_off)).clamp(0.0, 1.0);
                (-off_pitch * v * v, StancePhase::ToeRock)
            }
        }
        Foot::Digitigrade { .. } => (0.0, StancePhase::Flat),
    }
}

/// Where the foot is at time `t`, given its plants (which must cover `t`).
pub fn foot_pose(leg: &LegSpec, plants: &[Plant], gait: &Gait, t: f32) -> FootPose {
    let i = plants.partition_point(|p| p.strike <= t);
    // In plant i-1, or in the swing from plant i-1 to plant i.
    let k = i.saturating_sub(1);
    let p = plants[k];
    if t <= p.off || i == plants.len() {
        return stance_pose(leg, &p, t);
    }
    let next = plants[i];
    let off = stance_pose(leg, &p, p.off);
    let strike = stance_pose(leg, &next, next.strike);
    let s = ((t - p.off) / (next.strike - p.off)).clamp(0.0, 1.0);
    let e = smoothstep(s);
    let lift = gait.clearance * (std::f32::consts::PI * s).sin();
    let ankle = off.ankle.lerp(strike.ankle, e) + Vec3::Y * lift;
    let (pitch0, pitch1) = match leg.foot {
        Foot::Plantigrade {
            strike_pitch,
            off_pitch,
            ..
        } => (-off_pitch, strike_pitch),
        Foot::Digitigrade { .. } => (0.0, 0.0),
    };
    let yaw = lerp_angle(p.yaw, next.yaw, e);
    let rotation = foot_rotation(yaw, pitch0 + (pitch1 - pitch0) * e);
    let toe_local = off.toe_local.slerp(Quat::IDENTITY, (2.0 * s).min(1.0));
    FootPose {
        ankle,
        rotation,
        toe_local,
        stance: false,
    }
}

fn stance_pose(leg: &LegSpec, p: &Plant, t: f32) -> FootPose {
    let u = ((t - p.strike) / (p.off - p.strike)).clamp(0.0, 1.0);
    match leg.foot {
        Foot::Plantigrade {
            heel, toe_joint, ..
        } => {
            let (pitch, phase) = stance_pitch(&leg.foot, u);
            let rotation = foot_rotation(p.yaw, pitch);
            let flat = yaw_quat(p.yaw);
            let ankle = match phase {
                StancePhase::HeelRock | StancePhase::Flat => p.position - rotation * heel,
                StancePhase::ToeRock => {
                    let toe_world = p.position + flat * (toe_joint - heel);
                    toe_world - rotation * toe_joint
                }
            };
            FootPose {
                ankle,
                rotation,
                toe_local: rotation.inverse() * flat,
                stance: true,
            }
        }
        Foot::Digitigrade { paw } => {
            let rotation = yaw_quat(p.yaw);
            let rolled =
                p.position + p.slip * (t.clamp(p.strike, p.off) - 0.5 * (p.strike + p.off));
            FootPose {
                ankle: rolled - rotation * paw,
                rotation,
                toe_local: Quat::IDENTITY,
                stance: true,
            }
        }
    }
}

/// World rotation of a bone whose rest direction is local −Y, pointing along `dir`, with its
/// local +Z as close to `forward` as the direction allows.
fn bone_rotation(dir: Vec3, forward: Vec3) -> Quat {
    let y = -dir.normalize();
    let mut z = forward - y * forward.dot(y);
    if z.length_squared() < 1e-10 {
        z = y.any_orthonormal_vector();
    }
    let z = z.normalize();
    let x = y.cross(z);
    Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize()
}

/// Analytic two-bone IK: hip at `hip`, target `target`, bone lengths `a` and `b`, bending
/// toward `pole`. Returns the knee position and whether the target was reached.
pub fn two_bone_knee(hip: Vec3, target: Vec3, a: f32, b: f32, pole: Vec3) -> (Vec3, Vec3, bool) {
    let d_vec = target - hip;
    let d_raw = d_vec.length();
    let reach = (a + b) * 0.99999;
    let d = d_raw.clamp((a - b).abs() + 1e-6, reach);
    let u = if d_raw > 1e-9 {
        d_vec / d_raw
    } else {
        -Vec3::Y
    };
    let x = (a * a - b * b + d * d) / (2.0 * d);
    let y = (a * a - x * x).max(0.0).sqrt();
    let mut w = pole - u * pole.dot(u);
    if w.length_squared() < 1e-10 {
        w = u.any_orthonormal_vector();
    }
    let w = w.normalize();
    let knee = hip + u * x + w * y;
    let reached_target = hip + u * d;
    (knee, reached_target, (d - d_raw).abs() < 1e-6)
}

/// One posed frame: root translation and local rotations of every joint.
#[derive(Debug, Clone)]
pub struct Posed {
    /// Root joint translation.
    pub root: Vec3,
    /// Local rotation per joint.
    pub local: Vec<Quat>,
    /// Per leg: (hip world position, ankle target, reached, in stance).
    pub legs: Vec<(Vec3, Vec3, bool, bool)>,
}

/// Procedural inputs of one frame.
#[derive(Debug, Clone, Copy)]
pub struct Drive {
    /// Root position on the ground.
    pub root: Vec3,
    /// Heading.
    pub heading: f32,
    /// Speed, m/s.
    pub speed: f32,
    /// Gait phase.
    pub phase: f32,
    /// Pelvis height.
    pub pelvis_height: f32,
}

impl Body {
    /// Poses the body for one frame.
    pub fn pose(&self, drive: Drive, feet: &[FootPose]) -> Posed {
        let skel = &self.skeleton;
        let n = skel.joint_count();
        let mut local = vec![Quat::IDENTITY; n];
        let tau = std::f32::consts::TAU;
        let swing = (tau * drive.phase).sin();
        let amount = drive.speed.abs().min(2.5) / 2.5;
        // Pelvis: heading, a twist with the stride, a forward lean with speed.
        let twist = 0.08 * amount * swing;
        let lean = 0.12 * amount;
        let sway_dir = yaw_quat(drive.heading) * Vec3::X;
        let sway = match self.plan {
            Plan::Biped => 0.02 * (tau * drive.phase).cos(),
            Plan::Quadruped => 0.0,
        };
        let root = drive.root + sway_dir * sway + Vec3::Y * drive.pelvis_height;
        local[0] = yaw_quat(drive.heading + twist) * Quat::from_rotation_x(lean);
        match self.plan {
            Plan::Biped => {
                let set = |local: &mut Vec<Quat>, name: &str, q: Quat| {
                    if let Some(j) = skel.find(name) {
                        local[j] = q;
                    }
                };
                set(&mut local, "Spine", Quat::from_rotation_y(-0.5 * twist));
                set(
                    &mut local,
                    "Chest",
                    Quat::from_rotation_y(-0.5 * twist) * Quat::from_rotation_x(-0.5 * lean),
                );
                set(&mut local, "Neck", Quat::from_rotation_x(-0.5 * lean));
                let arm_swing = 0.5 * amount * swing;
                let elbow = 0.3 + 0.9 * amount;
                set(
                    &mut local,
                    "LeftArm",
                    Quat::from_rotation_x(arm_swing) * Quat::from_rotation_z(-1.35),
                );
                set(
                    &mut local,
                    "RightArm",
                    Quat::from_rotation_x(-arm_swing) * Quat::from_rotation_z(1.35),
                );
                set(&mut local, "LeftForeArm", Quat::from_rotation_y(-elbow));
                set(&mut local, "RightForeArm", Quat::from_rotation_y(elbow));
            }
            Plan::Quadruped => {
                if let Some(j) = skel.find("Tail") {
                    local[j] = Quat::from_rotation_y(0.2 * swing) * Quat::from_rotation_x(-0.3);
                }
                local[0] = yaw_quat(drive.heading);
            }
        }
        // Forward pass: world transforms; legs solved by IK when their hip is reached.
        let mut world_rot = vec![Quat::IDENTITY; n];
        let mut world_pos = vec![Vec3::ZERO; n];
        let mut leg_info = vec![(Vec3::ZERO, Vec3::ZERO, true, false); self.legs.len()];
        let forward = yaw_quat(drive.heading) * Vec3::Z;
        for j in 0..n {
            let joint = &skel.joints[j];
            match joint.parent {
                None => {
                    world_rot[j] = local[j];
                    world_pos[j] = root;
                }
                Some(p) => {
                    world_pos[j] = world_pos[p] + world_rot[p] * joint.offset;
                    if let Some(li) = self.legs.iter().position(|l| l.hip == j) {
                        let leg = &self.legs[li];
                        let foot = feet[li];
                        let a = skel.joints[leg.knee].offset.length();
                        let b = skel.joints[leg.ankle].offset.length();
                        let hip = world_pos[j];
                        let (knee, _reached_at, reached) =
                            two_bone_knee(hip, foot.ankle, a, b, forward * leg.pole);
                        let ankle = knee + (foot.ankle - knee).normalize() * b;
                        let hip_rot = bone_rotation(knee - hip, forward);
                        let knee_rot = bone_rotation(ankle - knee, forward);
                        local[j] = world_rot[p].inverse() * hip_rot;
                        local[leg.knee] = hip_rot.inverse() * knee_rot;
                        local[leg.ankle] = knee_rot.inverse() * foot.rotation;
                        if let Some(t) = leg.toe {
                            local[t] = foot.toe_local;
                        }
                        leg_info[li] = (hip, foot.ankle, reached, foot.stance);
                    }
                    world_rot[j] = world_rot[p] * local[j];
                }
            }
        }
        Posed {
            root,
            local,
            legs: leg_info,
        }
    }
}
