//! Skeletons: joint names, parents, rest offsets and the channels that animate them.

use glam::Vec3;

use super::rotation::{Axis, RotationOrder};

/// One animated degree of freedom of a joint, as in a BVH `CHANNELS` line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Translation along an axis (file units; metres once imported).
    Position(Axis),
    /// Rotation about an axis, in degrees in the file.
    Rotation(Axis),
}

impl Channel {
    /// The BVH spelling, e.g. `Zrotation`.
    pub fn bvh_name(self) -> &'static str {
        match self {
            Channel::Position(Axis::X) => "Xposition",
            Channel::Position(Axis::Y) => "Yposition",
            Channel::Position(Axis::Z) => "Zposition",
            Channel::Rotation(Axis::X) => "Xrotation",
            Channel::Rotation(Axis::Y) => "Yrotation",
            Channel::Rotation(Axis::Z) => "Zrotation",
        }
    }

    /// Parses a BVH channel name (case-insensitive).
    pub fn from_bvh_name(s: &str) -> Option<Channel> {
        let lower = s.to_ascii_lowercase();
        let (axis, rest) = lower.split_at_checked(1)?;
        let axis = match axis {
            "x" => Axis::X,
            "y" => Axis::Y,
            "z" => Axis::Z,
            _ => return None,
        };
        match rest {
            "position" => Some(Channel::Position(axis)),
            "rotation" => Some(Channel::Rotation(axis)),
            _ => None,
        }
    }
}

/// A joint of a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name as in the source file.
    pub name: String,
    /// Parent joint index; always smaller than this joint's index. `None` for a root.
    pub parent: Option<usize>,
    /// Rest translation relative to the parent, in metres.
    pub offset: Vec3,
    /// Animated channels in file order.
    pub channels: Vec<Channel>,
}

impl Joint {
    /// The order of this joint's rotation channels, when it has exactly three distinct ones.
    pub fn rotation_order(&self) -> Option<RotationOrder> {
        let axes: Vec<Axis> = self
            .channels
            .iter()
            .filter_map(|c| match c {
                Channel::Rotation(a) => Some(*a),
                Channel::Position(_) => None,
            })
            .collect();
        match axes.as_slice() {
            [a, b, c] => RotationOrder::new([*a, *b, *c]),
            _ => None,
        }
    }

    /// Whether any channel translates this joint.
    pub fn has_position_channels(&self) -> bool {
        self.channels
            .iter()
            .any(|c| matches!(c, Channel::Position(_)))
    }
}

/// A leaf marker (`End Site` in BVH): a point fixed to its parent joint, not animated.
#[derive(Debug, Clone, PartialEq)]
pub struct EndSite {
    /// The joint it is attached to.
    pub parent: usize,
    /// Offset in the parent's space, in metres.
    pub offset: Vec3,
}

/// A skeleton: joints in topological order (parents first) and their end sites.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    /// Joints, parents before children.
    pub joints: Vec<Joint>,
    /// End sites, in file order.
    pub end_sites: Vec<EndSite>,
}

impl Skeleton {
    /// Number of joints (end sites are not joints).
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// Index of the joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Parent of joint `j`.
    pub fn parent(&self, j: usize) -> Option<usize> {
        self.joints[j].parent
    }

    /// Children of joint `j`, in index order.
    pub fn children(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        self.joints
            .iter()
            .enumerate()
            .filter(move |(_, joint)| joint.parent == Some(j))
            .map(|(i, _)| i)
    }

    /// End sites attached to joint `j`.
    pub fn end_sites_of(&self, j: usize) -> impl Iterator<Item = &EndSite> + '_ {
        self.end_sites.iter().filter(move |e| e.parent == j)
    }

    /// Whether `ancestor` is `j` or one of its ancestors.
    pub fn is_ancestor(&self, ancestor: usize, mut j: usize) -> bool {
        loop {
            if j == ancestor {
                return true;
            }
            match self.joints[j].parent {
                Some(p) => j = p,
                None => return false,
            }
        }
    }

    /// Total number of channels (values per frame in a BVH file).
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Multiplies every offset by `s` (unit conversion).
    pub fn scale(&mut self, s: f32) {
        for j in &mut self.joints {
            j.offset *= s;
        }
        for e in &mut self.end_sites {
            e.offset *= s;
        }
    }

    /// Checks the invariants every other part relies on: parents before children, at least
    /// one joint.
    pub fn validate(&self) -> Result<(), String> {
        if self.joints.is_empty() {
            return Err("skeleton has no joints".into());
        }
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent
                && p >= i
            {
                return Err(format!(
                    "joint {i} ({}) has parent {p}, which does not come before it",
                    j.name
                ));
            }
        }
        for e in &self.end_sites {
            if e.parent >= self.joints.len() {
                return Err(format!("end site attached to missing joint {}", e.parent));
            }
        }
        Ok(())
    }
}
