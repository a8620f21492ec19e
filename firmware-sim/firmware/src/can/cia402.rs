//! CiA 402 drive semantics in packed form: the controlword nibble of the cyclic command, the
//! statusword of the feedback, and the drive state machine's states.
//!
//! The cyclic command carries bits 0..=3 of the CiA 402 controlword for each joint (switch on,
//! enable voltage, quick stop — active low — and enable operation). Fault reset, the
//! controlword's bit 7, is the NMT `FaultReset` command instead, so a reset is always an explicit,
//! separate act. The feedback carries the full 16-bit statusword; its state bits must decode to
//! one of the eight CiA 402 states or the frame is refused.

/// The four controlword bits of one joint in the cyclic command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ControlWord(u8);

impl ControlWord {
    /// Bit 0: switch on.
    pub const SWITCH_ON: u8 = 1 << 0;
    /// Bit 1: enable voltage.
    pub const ENABLE_VOLTAGE: u8 = 1 << 1;
    /// Bit 2: quick stop, active low (0 = quick stop requested).
    pub const QUICK_STOP: u8 = 1 << 2;
    /// Bit 3: enable operation.
    pub const ENABLE_OPERATION: u8 = 1 << 3;

    /// The controlword with these bits; `None` above 0xF.
    #[must_use]
    pub const fn from_bits(bits: u8) -> Option<Self> {
        if bits > 0x0F {
            None
        } else {
            Some(ControlWord(bits))
        }
    }

    /// The raw nibble.
    #[must_use]
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// The command these bits mean (CiA 402 table of device control commands; bits 0..=3 only).
    #[must_use]
    pub const fn command(self) -> DriveCommand {
        let b = self.0;
        if b & Self::ENABLE_VOLTAGE == 0 {
            DriveCommand::DisableVoltage
        } else if b & Self::QUICK_STOP == 0 {
            DriveCommand::QuickStop
        } else if b & Self::SWITCH_ON == 0 {
            DriveCommand::Shutdown
        } else if b & Self::ENABLE_OPERATION == 0 {
            DriveCommand::SwitchOn
        } else {
            DriveCommand::EnableOperation
        }
    }
}

/// A CiA 402 device control command, as the controlword nibble encodes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DriveCommand {
    /// `xx0x`: disable voltage (→ Switch-on disabled; from Operation enabled the motor coasts).
    DisableVoltage,
    /// `x01x`: quick stop (Operation enabled → Quick stop active: ramp to zero and hold).
    QuickStop,
    /// `x110`: shutdown (→ Ready to switch on).
    Shutdown,
    /// `0111`: switch on, also "disable operation" (→ Switched on).
    SwitchOn,
    /// `1111`: enable operation (→ Operation enabled: follow the velocity command).
    EnableOperation,
}

impl DriveCommand {
    /// The canonical controlword nibble for this command.
    #[must_use]
    pub const fn controlword(self) -> ControlWord {
        ControlWord(match self {
            DriveCommand::DisableVoltage => 0x0,
            DriveCommand::QuickStop => 0x2,
            DriveCommand::Shutdown => 0x6,
            DriveCommand::SwitchOn => 0x7,
            DriveCommand::EnableOperation => 0xF,
        })
    }
}

/// The CiA 402 drive states.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DriveState {
    /// Not ready to switch on (self-test; statusword `x0xx 0000`).
    NotReadyToSwitchOn,
    /// Switch on disabled (`x1xx 0000`): after boot and after a fault reset.
    SwitchOnDisabled,
    /// Ready to switch on (`x01x 0001`).
    ReadyToSwitchOn,
    /// Switched on (`x01x 0011`): power stage ready, no torque.
    SwitchedOn,
    /// Operation enabled (`x01x 0111`): following the velocity command.
    OperationEnabled,
    /// Quick stop active (`x00x 0111`): ramping to zero / holding zero.
    QuickStopActive,
    /// Fault reaction active (`x0xx 1111`): quick-stop ramp after a fault.
    FaultReactionActive,
    /// Fault (`x0xx 1000`): latched until NMT fault reset.
    Fault,
}

impl DriveState {
    /// The state bits (0, 1, 2, 3, 5, 6) of the statusword for this state.
    #[must_use]
    pub const fn bits(self) -> u16 {
        match self {
            DriveState::NotReadyToSwitchOn => 0x0000,
            DriveState::SwitchOnDisabled => 0x0040,
            DriveState::ReadyToSwitchOn => 0x0021,
            DriveState::SwitchedOn => 0x0023,
            DriveState::OperationEnabled => 0x0027,
            DriveState::QuickStopActive => 0x0007,
            DriveState::FaultReactionActive => 0x000F,
            DriveState::Fault => 0x0008,
        }
    }

    /// Decode the state from a statusword (CiA 402 masks 0x4F / 0x6F); `None` for a pattern that
    /// is no state.
    #[must_use]
    pub const fn from_statusword(sw: u16) -> Option<DriveState> {
        match sw & 0x4F {
            0x00 => return Some(DriveState::NotReadyToSwitchOn),
            0x40 => return Some(DriveState::SwitchOnDisabled),
            0x0F => return Some(DriveState::FaultReactionActive),
            0x08 => return Some(DriveState::Fault),
            _ => {}
        }
        match sw & 0x6F {
            0x21 => Some(DriveState::ReadyToSwitchOn),
            0x23 => Some(DriveState::SwitchedOn),
            0x27 => Some(DriveState::OperationEnabled),
            0x07 => Some(DriveState::QuickStopActive),
            _ => None,
        }
    }
}

/// The CiA 402 statusword of a drive; its state bits always decode to a [`DriveState`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StatusWord(u16);

impl StatusWord {
    /// Bit 4: voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Bit 7: warning.
    pub const WARNING: u16 = 1 << 7;
    /// Bit 9: remote (the drive follows CAN commands).
    pub const REMOTE: u16 = 1 << 9;
    /// Bit 10: target reached (velocity mode: at the commanded velocity, or stopped after a quick
    /// stop).
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Bit 11: internal limit active (velocity or position limit clamping the command).
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
    /// Bit 14 (manufacturer specific): E-stop latched.
    pub const ESTOP_LATCHED: u16 = 1 << 14;
    /// Bit 15 (manufacturer specific): the command watchdog has tripped (latched with the fault).
    pub const WATCHDOG_TRIPPED: u16 = 1 << 15;
    const STATE_MASK: u16 = 0x006F;

    /// The statusword with these bits; `None` if the state bits are no CiA 402 state.
    #[must_use]
    pub const fn from_bits(bits: u16) -> Option<Self> {
        match DriveState::from_statusword(bits) {
            Some(_) => Some(StatusWord(bits)),
            None => None,
        }
    }

    /// A statusword for `state` with the extra flag bits `flags` (state bits in `flags` are
    /// ignored).
    #[must_use]
    pub const fn new(state: DriveState, flags: u16) -> Self {
        StatusWord(state.bits() | (flags & !Self::STATE_MASK))
    }

    /// The raw 16 bits.
    #[must_use]
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// The drive state.
    #[must_use]
    pub const fn state(self) -> DriveState {
        match DriveState::from_statusword(self.0) {
            Some(s) => s,
            None => DriveState::NotReadyToSwitchOn, // unreachable: checked on construction
        }
    }

    /// True if `flag` (one of the bit constants) is set.
    #[must_use]
    pub const fn has(self, flag: u16) -> bool {
        self.0 & flag != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_round_trip_through_statusword() {
        let all = [
            DriveState::NotReadyToSwitchOn,
            DriveState::SwitchOnDisabled,
            DriveState::ReadyToSwitchOn,
            DriveState::SwitchedOn,
            DriveState::OperationEnabled,
            DriveState::QuickStopActive,
            DriveState::FaultReactionActive,
            DriveState::Fault,
        ];
        for s in all {
            for flags in [0u16, 0x0010, 0x0690, 0xC000] {
                assert_eq!(StatusWord::new(s, flags).state(), s);
            }
        }
        // Bit 5 set with bits 0..3 = 0111 and bit 6 = 0 is Operation enabled; bit 6 with 0001 is none.
        assert!(StatusWord::from_bits(0x0041).is_none());
        assert!(StatusWord::from_bits(0x0001).is_none());
    }

    #[test]
    fn controlword_commands() {
        for c in [
            DriveCommand::DisableVoltage,
            DriveCommand::QuickStop,
            DriveCommand::Shutdown,
            DriveCommand::SwitchOn,
            DriveCommand::EnableOperation,
        ] {
            assert_eq!(c.controlword().command(), c);
        }
        assert_eq!(ControlWord::from_bits(0xB).unwrap().command(), DriveCommand::QuickStop);
        assert!(ControlWord::from_bits(0x10).is_none());
    }
}
