//! How long a "wait for the torque, at most T" really waits when no torque comes: the case of
//! a late controller, where the plant must give up at T and still make its next deadline.
//!
//! Two waits on a silent event service, each `--iterations` times with timeout `--timeout-us`:
//!
//! - `iceoryx2 timed_wait`: stock `Listener::timed_wait` (a `recvfrom` under SO_RCVTIMEO, which
//!   the kernel rounds up to whole jiffies) — what `PlantEndpoint::wait_torque` did before;
//! - `rbfst wait_torque`: `PlantEndpoint::wait_torque` as it is (ppoll on the listener's socket
//!   with the time left, then try_wait to consume the notifications).
//!
//! Prints the overshoot (actual wait − timeout) percentiles in µs. With SCHED_FIFO when the
//! process may have it (run as root), as the plant does.
//!
//! ```text
//! cargo run --release -p rbfst-ipc --example wait_timeout -- --timeout-us 800 --iterations 500
//! ```

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rbfst_ipc::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_ipc::transport::{EndpointConfig, PlantEndpoint, RtIpc, ServiceNames};

fn arg(name: &str, default: u64) -> u64 {
    let args: Vec<String> = std::env::args().collect();
    match args.iter().position(|a| a == name) {
        Some(i) => args.get(i + 1).and_then(|v| v.parse().ok()).unwrap_or_else(|| {
            eprintln!("wait_timeout: {name} needs a non-negative integer");
            std::process::exit(2)
        }),
        None => default,
    }
}

fn show(label: &str, h: &hdrhistogram::Histogram<u64>) {
    let p = Percentiles::from_ns(h);
    println!("{label:<24} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", p.p50, p.p99, p.p999, p.max);
}

fn main() {
    let timeout = Duration::from_micros(arg("--timeout-us", 800));
    let n = arg("--iterations", 500);
    rbfst_ipc::transport::init_iceoryx_logging(LogLevel::Error);
    let grant = rt::setup_realtime("wait_timeout", &RtOptions { cpu: None, fifo_priority: Some(85), mlockall: true, cpu_dma_latency: true });
    eprintln!("wait_timeout: {grant:?}");
    let prefix = format!("rbfst_wait_timeout_{}", std::process::id());

    // Stock iceoryx2: a listener nobody notifies.
    let node = NodeBuilder::new().config(rbfst_ipc::ipc_files::ipc_config().expect("iceoryx2 home")).signal_handling_mode(SignalHandlingMode::Disabled).create::<RtIpc>().expect("node");
    let event = node.service_builder(&ServiceName::new(&format!("{prefix}/raw/event")).unwrap()).event().open_or_create().expect("event service");
    let listener = event.listener_builder().create().expect("listener");
    let mut raw = ns_histogram();
    for _ in 0..n {
        let t0 = Instant::now();
        listener.timed_wait(|_| {}, timeout).expect("timed_wait");
        raw.saturating_record(t0.elapsed().saturating_sub(timeout).as_nanos().max(1) as u64);
    }

    // rbfst's plant endpoint, no controller: every wait times out.
    let names = ServiceNames::new(&prefix).expect("names");
    let mut plant = PlantEndpoint::create(&names, &EndpointConfig::default()).expect("plant endpoint");
    let mut ours = ns_histogram();
    for _ in 0..n {
        let t0 = Instant::now();
        let got = plant.wait_torque(u64::MAX, timeout).expect("wait_torque");
        assert!(got.is_none(), "no controller runs: nothing can arrive");
        ours.saturating_record(t0.elapsed().saturating_sub(timeout).as_nanos().max(1) as u64);
    }

    println!("overshoot past a {} µs timeout, {n} waits each [µs]", timeout.as_micros());
    println!("{:<24} {:>9} {:>9} {:>9} {:>9}", "", "p50", "p99", "p99.9", "max");
    show("iceoryx2 timed_wait", &raw);
    show("rbfst wait_torque", &ours);
}
