//! What the plant's loop needs of its link to the controller: publish a state, wait for the
//! torque answering it, take a late one. [`PlantEndpoint`] (iceoryx2) and
//! [`crate::serial::SerialLink`] (the byte link to an MCU) implement it; the loop is
//! generic over it (monomorphised: no dynamic dispatch on the hot path).

use rbfst_controller::NJ;
use rbfst_ipc::transport::{PlantEndpoint, PublishError, ReceiveError, StateStamp};
use rbfst_wire::samples::TorqueSample;
use std::time::Duration;

/// The plant's side of a link to a controller.
pub trait PlantLink {
    /// Why a publish failed (the loop counts it; it does not inspect it).
    type PublishError;
    /// Why a receive failed.
    type ReceiveError;

    /// Sends the state of tick `tick` (q rad, qd rad/s, `state_flags`); the stamp identifies
    /// the answer. Real-time safe in every implementation: never waits.
    fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; NJ], qd: &[f64; NJ], flags: u32) -> Result<StateStamp, Self::PublishError>;

    /// Waits at most `timeout` for a torque answering a state with `seq >= min_seq`; the
    /// newest such. Real-time safe: the wait is the loop's one blocking call.
    fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, Self::ReceiveError>;

    /// The newest torque received and not handed out yet, if any. Real-time safe: never waits.
    fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, Self::ReceiveError>;

    /// The link itself says the controller is gone (a byte link's end of file); iceoryx2 never
    /// does (its controller's liveness is a pidfd watch). Real-time safe.
    fn peer_gone(&self) -> bool {
        false
    }

    /// After the end-of-run state `seq` was sent: lets the controller take it before the link
    /// closes (a byte link waits for its answer). Not real-time relevant.
    fn end_of_run(&mut self, _seq: u64) {}
}

impl PlantLink for PlantEndpoint {
    type PublishError = PublishError;
    type ReceiveError = ReceiveError;

    #[inline]
    fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; NJ], qd: &[f64; NJ], flags: u32) -> Result<StateStamp, PublishError> {
        PlantEndpoint::publish_state(self, tick, period_ns, q, qd, flags)
    }

    #[inline]
    fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, ReceiveError> {
        PlantEndpoint::wait_torque(self, min_seq, timeout)
    }

    #[inline]
    fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, ReceiveError> {
        PlantEndpoint::try_recv_latest_torque(self)
    }
}
