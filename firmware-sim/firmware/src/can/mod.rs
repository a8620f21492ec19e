//! The CAN protocol between the controller and the joint drives.
//!
//! Two CAN FD buses (1 Mbit/s nominal, 5 Mbit/s data, BRS): the arm bus (7 KUKA LWR 4+ joints)
//! and the base bus (omniRob x, y, yaw; plus the object tracker and the model-flash host). Per
//! 1 ms cycle and bus the controller sends ONE packed command frame that doubles as SYNC, and each
//! drive answers with one 12-byte feedback frame. CiA 301/402 semantics are kept in packed form:
//! the drive state machine in the statusword, controlword bits, quick stop, fault reset, EMCY,
//! heartbeat, NMT. `docs/asvm.dbc` is the wire contract, `docs/can-protocol.md` the written spec,
//! `docs/can-golden.json` the golden frames that the Rust tests and the Python harness both check.
//!
//! - [`frame`]: [`CanFrame`], the standard-id CAN / CAN FD frame ([`embedded_can::Frame`]),
//!   and its `candump -L` log line ([`Candump`]).
//! - [`ids`]: identifiers, node ids, [`Joint`], [`Node`], [`Bus`].
//! - [`msg`]: one module per message, each a byte view plus a validated `Repr`.
//! - [`message`]: [`Message`], [`decode`], [`encode`].
//! - [`units`], [`cia402`], [`codes`]: scaled values, controlword/statusword/states, fault codes.
//! - [`busload`]: worst-case frame times and the per-bus load of a layout.
//! - [`transport`]: the [`CanBus`] trait. Its implementations live outside the firmware: the
//!   in-process bus and the fault injector in `firmware-sim`, SocketCAN in `asvm-linux`, a
//!   board's FDCAN in its board crate.
//!
//! Everything here is `no_std`, allocation-free, free of `unsafe`, and never panics on any input:
//! a malformed frame is a [`DecodeError`].

pub mod busload;
mod bytes;
pub mod cia402;
pub mod codes;
pub mod error;
pub mod frame;
pub mod ids;
pub mod message;
pub mod msg;
pub mod transport;
pub mod units;

pub use bytes::Field;
pub use error::{DecodeError, LengthError};
pub use frame::{CanFrame, Candump};
pub use ids::{AxisKind, Bus, Joint, Node};
pub use message::{decode, decode_frame, encode, Message};
pub use msg::MessageRepr;
pub use transport::{BusError, CanBus};
