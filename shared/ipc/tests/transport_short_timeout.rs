//! Regression: a wait with less than 1 µs left used to reach the socket as a zero
//! SO_RCVTIMEO, which blocks forever (iceoryx2 0.10 truncates the timeout to whole µs).
//! The wait must come back (here: within a generous 30 s hang detector, not a timing bound).

use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames};
use std::time::Duration;

#[test]
fn sub_microsecond_timeouts_return() {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let names = ServiceNames::new(&format!("short_timeout_{}", std::process::id())).unwrap();
        let mut plant = PlantEndpoint::create(&names, &EndpointConfig::default()).unwrap();
        let mut ctrl = ControllerEndpoint::create(&names, &EndpointConfig::default()).unwrap();
        for ns in [1u64, 10, 500, 999, 1000, 1500] {
            assert!(ctrl.wait_state(Duration::from_nanos(ns)).unwrap().is_none());
            assert!(plant.wait_torque(0, Duration::from_nanos(ns)).unwrap().is_none());
        }
        tx.send(()).unwrap();
    });
    rx.recv_timeout(Duration::from_secs(30)).expect("a wait with a sub-microsecond timeout hung");
}
