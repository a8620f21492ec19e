//! Who is on the buses and which identifier each message uses.
//!
//! Identifiers follow the CiA 301 habit of "function code + node id" where a message exists once
//! per node (EMCY, feedback, heartbeat), and lower identifiers win arbitration: E-stop first, then
//! network management, the cyclic command (which doubles as SYNC), emergencies, feedback, object
//! pose, heartbeats, and the bulk model-flash transfer last. The full table is in
//! `docs/can-protocol.md`; `docs/asvm.dbc` is the wire contract.

/// E-stop (any node → all), highest priority.
pub const ESTOP: u16 = 0x000;
/// Network management / drive-state command (controller or host → drives or controller).
pub const NMT: u16 = 0x001;
/// Packed cyclic command and SYNC of the arm bus (controller → 7 arm drives).
pub const ARM_COMMAND: u16 = 0x010;
/// Packed cyclic command and SYNC of the base bus (controller → 3 base drives).
pub const BASE_COMMAND: u16 = 0x011;
/// EMCY: `EMCY_BASE + node id`.
pub const EMCY_BASE: u16 = 0x080;
/// Drive feedback: `FEEDBACK_BASE + node id`.
pub const FEEDBACK_BASE: u16 = 0x180;
/// Object pose (object tracker → controller), base bus.
pub const OBJECT_POSE: u16 = 0x200;
/// Heartbeat: `HEARTBEAT_BASE + node id`.
pub const HEARTBEAT_BASE: u16 = 0x700;
/// Model flash: status/ack (controller → host).
pub const FLASH_STATUS: u16 = 0x7C0;
/// Model flash: begin a transfer (host → controller).
pub const FLASH_BEGIN: u16 = 0x7C1;
/// Model flash: end of transfer, verify / activate / abort (host → controller).
pub const FLASH_END: u16 = 0x7C2;
/// Model flash: one data segment (host → controller).
pub const FLASH_DATA: u16 = 0x7C3;

/// Node id of the controller.
pub const CONTROLLER_NODE: u8 = 0x01;
/// Node id of the object tracker (it sends only [`OBJECT_POSE`]).
pub const TRACKER_NODE: u8 = 0x31;
/// Node id of the model-flash host tool.
pub const FLASH_HOST_NODE: u8 = 0x7E;
/// Node id of a stand-alone E-stop button / safety relay.
pub const SAFETY_NODE: u8 = 0x7F;

/// One of the two CAN FD buses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bus {
    /// The arm bus: the 7 KUKA LWR 4+ joints.
    Arm,
    /// The base bus: the omniRob's x, y and yaw axes, the object tracker and the flash host.
    Base,
}

/// Whether a joint moves in radians or metres (it decides the unit of every scaled value).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AxisKind {
    /// Positions in rad, velocities in rad/s, efforts in N·m.
    Revolute,
    /// Positions in m, velocities in m/s, efforts in N.
    Prismatic,
}

/// One of the ten joint drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Joint {
    /// Arm joint 1 (node 0x11).
    A1,
    /// Arm joint 2 (node 0x12).
    A2,
    /// Arm joint 3 (node 0x13).
    A3,
    /// Arm joint 4 (node 0x14).
    A4,
    /// Arm joint 5 (node 0x15).
    A5,
    /// Arm joint 6 (node 0x16).
    A6,
    /// Arm joint 7 (node 0x17).
    A7,
    /// Base x, prismatic, world frame (node 0x21).
    X,
    /// Base y, prismatic, world frame (node 0x22).
    Y,
    /// Base yaw, revolute (node 0x23).
    Yaw,
}

impl Joint {
    /// All ten joints, arm first.
    pub const ALL: [Joint; 10] =
        [Joint::A1, Joint::A2, Joint::A3, Joint::A4, Joint::A5, Joint::A6, Joint::A7, Joint::X, Joint::Y, Joint::Yaw];
    /// The arm joints in command-frame order.
    pub const ARM: [Joint; 7] = [Joint::A1, Joint::A2, Joint::A3, Joint::A4, Joint::A5, Joint::A6, Joint::A7];
    /// The base axes in command-frame order.
    pub const BASE: [Joint; 3] = [Joint::X, Joint::Y, Joint::Yaw];

    /// Index 0..10 in [`Joint::ALL`].
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The joint at index 0..10 of [`Joint::ALL`].
    #[must_use]
    pub const fn from_index(i: usize) -> Option<Joint> {
        if i < Self::ALL.len() {
            Some(Self::ALL[i])
        } else {
            None
        }
    }

    /// Position of this joint inside its bus's command frame (0..7 on the arm, 0..3 on the base).
    #[must_use]
    pub const fn slot(self) -> usize {
        match self.bus() {
            Bus::Arm => self as usize,
            Bus::Base => self as usize - 7,
        }
    }

    /// The bus the drive is on.
    #[must_use]
    pub const fn bus(self) -> Bus {
        if (self as usize) < 7 {
            Bus::Arm
        } else {
            Bus::Base
        }
    }

    /// Revolute or prismatic.
    #[must_use]
    pub const fn kind(self) -> AxisKind {
        match self {
            Joint::X | Joint::Y => AxisKind::Prismatic,
            _ => AxisKind::Revolute,
        }
    }

    /// CAN node id: 0x11..=0x17 for the arm, 0x21..=0x23 for the base.
    #[must_use]
    pub const fn node_id(self) -> u8 {
        match self.bus() {
            Bus::Arm => 0x11 + self as u8,
            Bus::Base => 0x21 + (self as u8 - 7),
        }
    }

    /// The joint with this node id.
    #[must_use]
    pub const fn from_node_id(node: u8) -> Option<Joint> {
        match node {
            0x11..=0x17 => Self::from_index((node - 0x11) as usize),
            0x21..=0x23 => Self::from_index((node - 0x21) as usize + 7),
            _ => None,
        }
    }

    /// Short name used in DBC message and signal names: `A1`..`A7`, `X`, `Y`, `Yaw`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        ["A1", "A2", "A3", "A4", "A5", "A6", "A7", "X", "Y", "Yaw"][self as usize]
    }
}

/// A node that has its own EMCY and heartbeat identifiers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// The controller (node 0x01).
    Controller,
    /// A joint drive.
    Drive(Joint),
}

impl Node {
    /// All eleven nodes: controller first, then the joints.
    pub const ALL: [Node; 11] = [
        Node::Controller,
        Node::Drive(Joint::A1),
        Node::Drive(Joint::A2),
        Node::Drive(Joint::A3),
        Node::Drive(Joint::A4),
        Node::Drive(Joint::A5),
        Node::Drive(Joint::A6),
        Node::Drive(Joint::A7),
        Node::Drive(Joint::X),
        Node::Drive(Joint::Y),
        Node::Drive(Joint::Yaw),
    ];

    /// CAN node id.
    #[must_use]
    pub const fn node_id(self) -> u8 {
        match self {
            Node::Controller => CONTROLLER_NODE,
            Node::Drive(j) => j.node_id(),
        }
    }

    /// The node with this node id.
    #[must_use]
    pub const fn from_node_id(node: u8) -> Option<Node> {
        if node == CONTROLLER_NODE {
            return Some(Node::Controller);
        }
        match Joint::from_node_id(node) {
            Some(j) => Some(Node::Drive(j)),
            None => None,
        }
    }

    /// Short name used in DBC message names: `Controller`, `A1`, .., `Yaw`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Node::Controller => "Controller",
            Node::Drive(j) => j.name(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids_round_trip() {
        for j in Joint::ALL {
            assert_eq!(Joint::from_node_id(j.node_id()), Some(j));
            assert_eq!(Joint::from_index(j.index()), Some(j));
        }
        for n in Node::ALL {
            assert_eq!(Node::from_node_id(n.node_id()), Some(n));
        }
        assert_eq!(Joint::A7.slot(), 6);
        assert_eq!(Joint::Yaw.slot(), 2);
        assert_eq!(Joint::from_node_id(0x18), None);
    }
}
