//! An in-process CAN bus for lock-step tests: several endpoints on one simulated bus.
//!
//! Every frame one endpoint transmits is delivered, in transmission order, to every other attached
//! endpoint (not back to the sender, like SocketCAN without `recv_own_msgs`). Each endpoint has a
//! fixed-capacity receive queue (`heapless::Deque`, `CAP` frames); when it is full the frame is
//! lost for that endpoint only, counted in its [`EndpointStats::rx_lost`], and its next
//! `receive` returns [`BusError::Overrun`] once. Nothing allocates and nothing reads a clock.
//!
//! Optional bus-time budget ([`SimBus::set_budget`]): every transmitted frame costs its
//! worst-case duration ([`busload`](asvm_firmware::can::busload)); once the frames of the current window (the
//! test calls [`SimBus::begin_window`] each cycle) would exceed the window, further transmits are
//! refused with [`BusError::NoBuffers`] — an overloaded layout shows up as ENOBUFS, as it would on
//! a real bus whose transmit queue backs up. [`SimBus::set_down`] makes every call fail with
//! [`BusError::NetworkDown`] (ENETDOWN).
//!
//! ```
//! use asvm_firmware::can::{CanBus, CanFrame};
//! use firmware_sim::SimBus;
//! let bus: SimBus<3, 16> = SimBus::new();
//! let mut controller = bus.attach().unwrap();
//! let mut drive_a = bus.attach().unwrap();
//! let mut drive_b = bus.attach().unwrap();
//! let f = CanFrame::new_fd(0x010, &[1, 2, 3]).unwrap();
//! controller.transmit(&f).unwrap();
//! assert_eq!(drive_a.receive().unwrap(), Some(f));
//! assert_eq!(drive_b.receive().unwrap(), Some(f));
//! assert_eq!(controller.receive().unwrap(), None);
//! ```
//!
//! The bus is single-threaded (`RefCell` inside): endpoints borrow it, so they cannot outlive it
//! or cross threads.

use core::cell::RefCell;

use heapless::Deque;

use asvm_firmware::can::busload::{frame_time_ns, BitRates, FrameFormat, Stuffing};
use asvm_firmware::can::frame::CanFrame;
use asvm_firmware::can::transport::{BusError, CanBus};

/// Counters of one endpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EndpointStats {
    /// Frames this endpoint put on the bus.
    pub tx_frames: u64,
    /// Transmits refused (bus-time budget exhausted or bus down).
    pub tx_refused: u64,
    /// Frames this endpoint received.
    pub rx_frames: u64,
    /// Frames lost because this endpoint's receive queue was full.
    pub rx_lost: u64,
}

/// A bus-time budget: bit rates and the length of one accounting window (one control cycle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Bit rates used to time frames.
    pub rates: BitRates,
    /// Window length in nanoseconds (e.g. 1_000_000 for a 1 ms cycle).
    pub window_ns: u64,
}

struct Inner<const NODES: usize, const CAP: usize> {
    attached: usize,
    rx: [Deque<CanFrame, CAP>; NODES],
    overrun: [bool; NODES],
    stats: [EndpointStats; NODES],
    down: bool,
    budget: Option<Budget>,
    window_used_ns: u64,
}

/// A simulated bus with up to `NODES` endpoints and `CAP` frames of receive queue per endpoint.
pub struct SimBus<const NODES: usize, const CAP: usize> {
    inner: RefCell<Inner<NODES, CAP>>,
}

impl<const NODES: usize, const CAP: usize> Default for SimBus<NODES, CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const NODES: usize, const CAP: usize> SimBus<NODES, CAP> {
    /// An empty bus with no endpoints attached, no budget, up.
    #[must_use]
    pub const fn new() -> Self {
        SimBus {
            inner: RefCell::new(Inner {
                attached: 0,
                rx: [const { Deque::new() }; NODES],
                overrun: [false; NODES],
                stats: [EndpointStats { tx_frames: 0, tx_refused: 0, rx_frames: 0, rx_lost: 0 }; NODES],
                down: false,
                budget: None,
                window_used_ns: 0,
            }),
        }
    }

    /// Attach a new endpoint; `None` when `NODES` are already attached. An endpoint receives only
    /// frames transmitted after it was attached.
    pub fn attach(&self) -> Option<Endpoint<'_, NODES, CAP>> {
        let mut inner = self.inner.try_borrow_mut().ok()?;
        if inner.attached >= NODES {
            return None;
        }
        let index = inner.attached;
        inner.attached += 1;
        Some(Endpoint { bus: self, index })
    }

    /// Take the bus down (every call fails with [`BusError::NetworkDown`]) or bring it back up.
    pub fn set_down(&self, down: bool) {
        if let Ok(mut inner) = self.inner.try_borrow_mut() {
            inner.down = down;
        }
    }

    /// Set or remove the bus-time budget; the current window starts empty.
    pub fn set_budget(&self, budget: Option<Budget>) {
        if let Ok(mut inner) = self.inner.try_borrow_mut() {
            inner.budget = budget;
            inner.window_used_ns = 0;
        }
    }

    /// Start a new accounting window; returns the worst-case bus time (ns) used in the one that
    /// ended. Without a budget, time is still accounted at CAN FD 1/5 Mbit/s.
    pub fn begin_window(&self) -> u64 {
        match self.inner.try_borrow_mut() {
            Ok(mut inner) => core::mem::take(&mut inner.window_used_ns),
            Err(_) => 0,
        }
    }

    /// Worst-case bus time (ns) used so far in the current window.
    #[must_use]
    pub fn window_used_ns(&self) -> u64 {
        self.inner.try_borrow().map_or(0, |i| i.window_used_ns)
    }

    /// Counters of endpoint `index` (in attach order).
    #[must_use]
    pub fn stats(&self, index: usize) -> Option<EndpointStats> {
        self.inner.try_borrow().ok()?.stats.get(index).copied()
    }

    /// Number of frames waiting in endpoint `index`'s receive queue.
    #[must_use]
    pub fn pending(&self, index: usize) -> usize {
        self.inner.try_borrow().ok().and_then(|i| i.rx.get(index).map(Deque::len)).unwrap_or(0)
    }
}

/// One node's connection to a [`SimBus`].
pub struct Endpoint<'a, const NODES: usize, const CAP: usize> {
    bus: &'a SimBus<NODES, CAP>,
    index: usize,
}

impl<const NODES: usize, const CAP: usize> Endpoint<'_, NODES, CAP> {
    /// This endpoint's index (attach order), for [`SimBus::stats`].
    #[must_use]
    pub const fn index(&self) -> usize {
        self.index
    }

    /// This endpoint's counters.
    #[must_use]
    pub fn stats(&self) -> EndpointStats {
        self.bus.stats(self.index).unwrap_or_default()
    }
}

fn frame_cost_ns(frame: &CanFrame, rates: BitRates) -> u64 {
    let format = match (frame.is_fd(), frame.is_brs()) {
        (false, _) => FrameFormat::Classic,
        (true, false) => FrameFormat::Fd,
        (true, true) => FrameFormat::FdBrs,
    };
    frame_time_ns(format, frame.len(), rates, Stuffing::WorstCase)
}

impl<const NODES: usize, const CAP: usize> CanBus for Endpoint<'_, NODES, CAP> {
    fn transmit(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let mut guard = self.bus.inner.try_borrow_mut().map_err(|_| BusError::Busy)?;
        let inner = &mut *guard;
        let me = self.index;
        if inner.down {
            if let Some(s) = inner.stats.get_mut(me) {
                s.tx_refused += 1;
            }
            return Err(BusError::NetworkDown);
        }
        let rates = inner.budget.map_or(BitRates::FD_1M_5M, |b| b.rates);
        let cost = frame_cost_ns(frame, rates);
        if let Some(budget) = inner.budget {
            if inner.window_used_ns.saturating_add(cost) > budget.window_ns {
                if let Some(s) = inner.stats.get_mut(me) {
                    s.tx_refused += 1;
                }
                return Err(BusError::NoBuffers);
            }
        }
        inner.window_used_ns = inner.window_used_ns.saturating_add(cost);
        let attached = inner.attached;
        for (j, ((queue, overrun), stats)) in
            inner.rx.iter_mut().zip(inner.overrun.iter_mut()).zip(inner.stats.iter_mut()).enumerate()
        {
            if j == me || j >= attached {
                continue;
            }
            if queue.push_back(*frame).is_err() {
                stats.rx_lost += 1;
                *overrun = true;
            }
        }
        if let Some(s) = inner.stats.get_mut(me) {
            s.tx_frames += 1;
        }
        Ok(())
    }

    fn receive(&mut self) -> Result<Option<CanFrame>, BusError> {
        let mut guard = self.bus.inner.try_borrow_mut().map_err(|_| BusError::Busy)?;
        let inner = &mut *guard;
        if inner.down {
            return Err(BusError::NetworkDown);
        }
        let me = self.index;
        if let Some(flag) = inner.overrun.get_mut(me) {
            if *flag {
                *flag = false;
                return Err(BusError::Overrun);
            }
        }
        let frame = inner.rx.get_mut(me).and_then(Deque::pop_front);
        if frame.is_some() {
            if let Some(s) = inner.stats.get_mut(me) {
                s.rx_frames += 1;
            }
        }
        Ok(frame)
    }
}
