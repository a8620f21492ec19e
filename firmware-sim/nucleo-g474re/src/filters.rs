//! The FDCAN acceptance filters: exactly the identifiers the protocol sends to the controller on
//! each bus (`docs/can-protocol.md` §2), built from `asvm_firmware::can::ids`; the rest is
//! rejected in hardware (global filter: reject non-matching and remote frames).
//!
//! Both buses: `EStop`, `Nmt`; per drive of the bus: its `Emcy`, `Feedback` and `Heartbeat`.
//! Base bus also: `ObjectPose` and the three flash requests. The controller's own messages
//! (commands, its EMCY and heartbeat, `FlashStatus`) and everything else never reach the CPU.
//! Contiguous identifiers share one range filter (the G4's FDCAN has 28 standard filters); the
//! flash requests go to RX FIFO 1, everything else to FIFO 0 (the driver drains FIFO 0 first).

use asvm_firmware::can::ids::{
    Bus, Joint, EMCY_BASE, ESTOP, FEEDBACK_BASE, FLASH_BEGIN, FLASH_DATA, FLASH_END, HEARTBEAT_BASE, NMT, OBJECT_POSE,
};
use heapless::Vec;

use crate::hold::is_flash_request;

/// Standard-identifier filter elements of the STM32G4's FDCAN.
pub const MAX_FILTERS: usize = 28;

/// Which receive FIFO a filter stores into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fifo {
    /// RX FIFO 0.
    Fifo0,
    /// RX FIFO 1.
    Fifo1,
}

/// One range filter: identifiers `first..=last` into `fifo`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IdRange {
    /// First identifier.
    pub first: u16,
    /// Last identifier (inclusive).
    pub last: u16,
    /// Destination FIFO.
    pub fifo: Fifo,
}

/// The identifiers the controller receives on `bus`, ascending.
#[must_use]
pub fn receive_ids(bus: Bus) -> Vec<u16, 32> {
    let mut ids: Vec<u16, 32> = Vec::new();
    let mut add = |id: u16| {
        // 32 > the 2 + 3 × 7 + 4 identifiers of the busier bus.
        let _ = ids.push(id);
    };
    add(ESTOP);
    add(NMT);
    for j in Joint::ALL.into_iter().filter(|j| j.bus() == bus) {
        let node = u16::from(j.node_id());
        add(EMCY_BASE + node);
        add(FEEDBACK_BASE + node);
        add(HEARTBEAT_BASE + node);
    }
    if bus == Bus::Base {
        add(OBJECT_POSE);
        add(FLASH_BEGIN);
        add(FLASH_END);
        add(FLASH_DATA);
    }
    ids.sort_unstable();
    ids
}

/// The filters of `bus`: [`receive_ids`] as ranges of consecutive identifiers (a range never
/// mixes FIFOs).
#[must_use]
pub fn filters(bus: Bus) -> Vec<IdRange, MAX_FILTERS> {
    let fifo = |id: u16| if is_flash_request(id) { Fifo::Fifo1 } else { Fifo::Fifo0 };
    let mut out: Vec<IdRange, MAX_FILTERS> = Vec::new();
    for id in receive_ids(bus) {
        match out.last_mut() {
            Some(r) if r.last + 1 == id && r.fifo == fifo(id) => r.last = id,
            // At most 2 + 3 × 7 + 4 identifiers, far fewer ranges: always room.
            _ => {
                let _ = out.push(IdRange { first: id, last: id, fifo: fifo(id) });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use asvm_firmware::can::codes::{ErrorRegister, NmtCommand, NmtState};
    use asvm_firmware::can::ids::{ARM_COMMAND, BASE_COMMAND, CONTROLLER_NODE, FLASH_STATUS};
    use asvm_firmware::can::{encode, Message, Node};

    fn accepts(bus: Bus, id: u16) -> Option<Fifo> {
        filters(bus).iter().find(|r| (r.first..=r.last).contains(&id)).map(|r| r.fifo)
    }

    #[test]
    fn the_filters_pass_exactly_the_receive_set() {
        for bus in [Bus::Arm, Bus::Base] {
            let ids = receive_ids(bus);
            assert!(filters(bus).len() <= 8, "{:?}", filters(bus));
            for id in 0..=0x7FF {
                assert_eq!(accepts(bus, id).is_some(), ids.contains(&id), "{bus:?} id {id:#x}");
            }
        }
        assert_eq!(filters(Bus::Arm).len(), 4);
        assert_eq!(receive_ids(Bus::Arm).len(), 2 + 3 * 7);
        assert_eq!(receive_ids(Bus::Base).len(), 2 + 3 * 3 + 4);
    }

    #[test]
    fn what_the_node_acts_on_passes_on_its_bus_and_only_there() {
        let hb = |j: Joint| {
            encode(&Message::Heartbeat(asvm_firmware::can::msg::heartbeat::HeartbeatRepr {
                node: Node::Drive(j),
                state: NmtState::Operational,
                counter: 1,
                error_register: ErrorRegister::EMPTY,
            }))
        };
        let nmt = encode(&Message::Nmt(asvm_firmware::can::msg::nmt::NmtRepr {
            command: NmtCommand::FaultReset,
            target: None,
        }));
        for j in Joint::ALL {
            let own = j.bus();
            let other = if own == Bus::Arm { Bus::Base } else { Bus::Arm };
            let f = hb(j);
            assert_eq!(accepts(own, f.id()), Some(Fifo::Fifo0), "{j:?} heartbeat");
            assert_eq!(accepts(other, f.id()), None, "{j:?} heartbeat on the other bus");
            let fb = FEEDBACK_BASE + u16::from(j.node_id());
            assert!(accepts(own, fb).is_some() && accepts(other, fb).is_none(), "{j:?} feedback");
        }
        for bus in [Bus::Arm, Bus::Base] {
            assert_eq!(accepts(bus, nmt.id()), Some(Fifo::Fifo0));
            assert_eq!(accepts(bus, ESTOP), Some(Fifo::Fifo0));
            // The controller's own frames.
            for id in
                [ARM_COMMAND, BASE_COMMAND, EMCY_BASE + u16::from(CONTROLLER_NODE), HEARTBEAT_BASE + 1, FLASH_STATUS]
            {
                assert_eq!(accepts(bus, id), None, "{bus:?} {id:#x}");
            }
        }
        for id in [FLASH_BEGIN, FLASH_DATA, FLASH_END] {
            assert_eq!((accepts(Bus::Base, id), accepts(Bus::Arm, id)), (Some(Fifo::Fifo1), None));
        }
        assert_eq!((accepts(Bus::Base, OBJECT_POSE), accepts(Bus::Arm, OBJECT_POSE)), (Some(Fifo::Fifo0), None));
    }
}
