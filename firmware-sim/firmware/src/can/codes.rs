//! Fault codes, the error register, and the NMT states and commands (CiA 301-like).
//!
//! A fault travels in two forms: the compact [`FaultCode`] byte in every feedback frame (so the
//! controller sees it every cycle) and the 16-bit CiA 301 / CiA 402 emergency error code in the
//! EMCY frame sent on every fault transition. The table in `docs/can-protocol.md` gives the
//! reaction to each code.

/// A fault, as the compact byte (`Fault` signal of feedback frames) and as its 16-bit EMCY error
/// code (`ErrorCode` signal of EMCY frames).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum FaultCode {
    /// No fault (EMCY 0x0000: "error reset or no error").
    None,
    /// Generic error (0x1000).
    Generic,
    /// Continuous over-current (0x2310).
    OverCurrent,
    /// DC-link over-voltage (0x3210).
    OverVoltage,
    /// DC-link under-voltage (0x3220).
    UnderVoltage,
    /// Excess device temperature (0x4210).
    OverTemperature,
    /// Internal software error (0x6100).
    InternalSoftware,
    /// Position sensor fault (0x7305).
    EncoderFault,
    /// Network down, ENETDOWN from the socket (0x8100, communication generic).
    NetworkDown,
    /// Transmit queue full / frames lost, ENOBUFS from the socket (0x8110, CAN overrun).
    TxOverrun,
    /// A heartbeat consumer timed out (0x8130).
    HeartbeatLost,
    /// The CAN controller recovered from bus-off (0x8140).
    BusOffRecovered,
    /// A frame addressed to this node had a bad length or contents (0x8210).
    ProtocolError,
    /// Drive command watchdog: no advancing command for 5 ms (0x8250, RPDO timeout).
    CommandTimeout,
    /// Velocity above the drive's limit (0x8400, velocity speed controller).
    VelocityLimit,
    /// Following error (0x8611).
    FollowingError,
    /// Position limit reached (0x8612, reference limit).
    PositionLimit,
    /// E-stop received (0x9000, external error).
    EStop,
    /// Controller: a joint's feedback missing or stale for 3 cycles (0xFF01).
    FeedbackStale,
    /// Controller: control cycle overran its deadline (0xFF02).
    CycleOverrun,
    /// Controller: object pose stale or invalid while moving (0xFF03).
    ObjectPoseLost,
    /// Controller: the model produced a non-finite or out-of-range command (0xFF04).
    ModelFault,
}

impl FaultCode {
    /// Every fault code, in compact-byte order.
    pub const ALL: [FaultCode; 22] = [
        FaultCode::None,
        FaultCode::Generic,
        FaultCode::OverCurrent,
        FaultCode::OverVoltage,
        FaultCode::UnderVoltage,
        FaultCode::OverTemperature,
        FaultCode::InternalSoftware,
        FaultCode::EncoderFault,
        FaultCode::NetworkDown,
        FaultCode::TxOverrun,
        FaultCode::HeartbeatLost,
        FaultCode::BusOffRecovered,
        FaultCode::ProtocolError,
        FaultCode::CommandTimeout,
        FaultCode::VelocityLimit,
        FaultCode::FollowingError,
        FaultCode::PositionLimit,
        FaultCode::EStop,
        FaultCode::FeedbackStale,
        FaultCode::CycleOverrun,
        FaultCode::ObjectPoseLost,
        FaultCode::ModelFault,
    ];

    /// The compact byte carried in feedback frames.
    #[must_use]
    pub const fn compact(self) -> u8 {
        self as u8
    }

    /// The fault with this compact byte.
    #[must_use]
    pub const fn from_compact(b: u8) -> Option<FaultCode> {
        if (b as usize) < Self::ALL.len() {
            Some(Self::ALL[b as usize])
        } else {
            None
        }
    }

    /// The 16-bit EMCY error code.
    #[must_use]
    pub const fn emcy_code(self) -> u16 {
        match self {
            FaultCode::None => 0x0000,
            FaultCode::Generic => 0x1000,
            FaultCode::OverCurrent => 0x2310,
            FaultCode::OverVoltage => 0x3210,
            FaultCode::UnderVoltage => 0x3220,
            FaultCode::OverTemperature => 0x4210,
            FaultCode::InternalSoftware => 0x6100,
            FaultCode::EncoderFault => 0x7305,
            FaultCode::NetworkDown => 0x8100,
            FaultCode::TxOverrun => 0x8110,
            FaultCode::HeartbeatLost => 0x8130,
            FaultCode::BusOffRecovered => 0x8140,
            FaultCode::ProtocolError => 0x8210,
            FaultCode::CommandTimeout => 0x8250,
            FaultCode::VelocityLimit => 0x8400,
            FaultCode::FollowingError => 0x8611,
            FaultCode::PositionLimit => 0x8612,
            FaultCode::EStop => 0x9000,
            FaultCode::FeedbackStale => 0xFF01,
            FaultCode::CycleOverrun => 0xFF02,
            FaultCode::ObjectPoseLost => 0xFF03,
            FaultCode::ModelFault => 0xFF04,
        }
    }

    /// The fault with this EMCY error code.
    #[must_use]
    pub fn from_emcy_code(code: u16) -> Option<FaultCode> {
        Self::ALL.iter().copied().find(|f| f.emcy_code() == code)
    }

    /// The error-register bits (CiA 301 object 1001h) this fault sets; empty for `None`.
    #[must_use]
    pub const fn error_register(self) -> ErrorRegister {
        let class = match self.emcy_code() & 0xF000 {
            0x0000 => return ErrorRegister::EMPTY,
            0x2000 => ErrorRegister::CURRENT,
            0x3000 => ErrorRegister::VOLTAGE,
            0x4000 => ErrorRegister::TEMPERATURE,
            0x8000 if self.emcy_code() < 0x8400 => ErrorRegister::COMMUNICATION,
            0x8000 => ErrorRegister::DEVICE_PROFILE,
            0xF000 => ErrorRegister::MANUFACTURER,
            _ => 0,
        };
        ErrorRegister(ErrorRegister::GENERIC | class)
    }
}

/// The CiA 301 error register (object 1001h): which classes of error are present. Bit 6 is
/// reserved and must be zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ErrorRegister(u8);

impl ErrorRegister {
    /// No error.
    pub const EMPTY: ErrorRegister = ErrorRegister(0);
    /// Bit 0: generic error (set whenever any error is present).
    pub const GENERIC: u8 = 1 << 0;
    /// Bit 1: current.
    pub const CURRENT: u8 = 1 << 1;
    /// Bit 2: voltage.
    pub const VOLTAGE: u8 = 1 << 2;
    /// Bit 3: temperature.
    pub const TEMPERATURE: u8 = 1 << 3;
    /// Bit 4: communication error (overrun, error state, timeouts).
    pub const COMMUNICATION: u8 = 1 << 4;
    /// Bit 5: device profile specific (CiA 402 motion faults).
    pub const DEVICE_PROFILE: u8 = 1 << 5;
    /// Bit 7: manufacturer specific.
    pub const MANUFACTURER: u8 = 1 << 7;
    const RESERVED: u8 = 1 << 6;

    /// The register with these bits; `None` if the reserved bit 6 is set.
    #[must_use]
    pub const fn from_bits(bits: u8) -> Option<Self> {
        if bits & Self::RESERVED != 0 {
            None
        } else {
            Some(ErrorRegister(bits))
        }
    }

    /// The raw bits.
    #[must_use]
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// The union of two registers.
    #[must_use]
    pub const fn union(self, other: ErrorRegister) -> ErrorRegister {
        ErrorRegister(self.0 | other.0)
    }
}

/// NMT state reported in heartbeats (CiA 301 values).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// 0x00: boot-up (sent once after reset).
    BootUp,
    /// 0x04: stopped (only NMT, E-stop and heartbeat handled).
    Stopped,
    /// 0x05: operational (cyclic commands followed, watchdog armed).
    Operational,
    /// 0x7F: pre-operational (configuration, flash; cyclic commands ignored).
    PreOperational,
}

impl NmtState {
    /// Wire value.
    #[must_use]
    pub const fn to_u8(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }
    /// From the wire value.
    #[must_use]
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            0x00 => Some(NmtState::BootUp),
            0x04 => Some(NmtState::Stopped),
            0x05 => Some(NmtState::Operational),
            0x7F => Some(NmtState::PreOperational),
            _ => None,
        }
    }
}

/// NMT / drive-state command (CiA 301 NMT command specifiers, plus two drive commands).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// 0x01: start remote node → Operational ("enable": the drive then follows the controlword of
    /// the cyclic command).
    Start,
    /// 0x02: stop remote node → Stopped (an enabled drive quick-stops first).
    Stop,
    /// 0x80: enter Pre-operational (an enabled drive quick-stops first).
    EnterPreOperational,
    /// 0x81: reset node (application reset; faults cleared only if their cause is gone).
    ResetNode,
    /// 0x82: reset communication (sequence tracking and heartbeats restart).
    ResetCommunication,
    /// 0x90: fault reset (CiA 402 controlword bit 7 rising edge): Fault → Switch-on disabled if
    /// the cause is gone; on the controller, clears a latched FAULT.
    FaultReset,
    /// 0x91: quick stop now (CiA 402 quick stop, independent of the cyclic command).
    QuickStop,
}

impl NmtCommand {
    /// Wire value.
    #[must_use]
    pub const fn to_u8(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
            NmtCommand::FaultReset => 0x90,
            NmtCommand::QuickStop => 0x91,
        }
    }
    /// From the wire value.
    #[must_use]
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            0x01 => Some(NmtCommand::Start),
            0x02 => Some(NmtCommand::Stop),
            0x80 => Some(NmtCommand::EnterPreOperational),
            0x81 => Some(NmtCommand::ResetNode),
            0x82 => Some(NmtCommand::ResetCommunication),
            0x90 => Some(NmtCommand::FaultReset),
            0x91 => Some(NmtCommand::QuickStop),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_codes_are_bijective() {
        for (i, f) in FaultCode::ALL.iter().enumerate() {
            assert_eq!(f.compact() as usize, i);
            assert_eq!(FaultCode::from_compact(f.compact()), Some(*f));
            assert_eq!(FaultCode::from_emcy_code(f.emcy_code()), Some(*f));
        }
        assert_eq!(FaultCode::from_compact(22), None);
        assert_eq!(FaultCode::from_emcy_code(0x1234), None);
        assert_eq!(FaultCode::CommandTimeout.error_register().bits(), 0x11);
        assert_eq!(FaultCode::FollowingError.error_register().bits(), 0x21);
        assert_eq!(FaultCode::FeedbackStale.error_register().bits(), 0x81);
        assert_eq!(FaultCode::EStop.error_register().bits(), 0x01);
        assert_eq!(FaultCode::None.error_register().bits(), 0x00);
    }
}
