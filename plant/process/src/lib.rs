//! The plant process (`plant`): the loop that ticks the simulated UR10 on absolute deadlines
//! ([`rt`]) over a link ([`link`]: iceoryx2, or the byte link to an MCU of [`serial`]) and its
//! statistics thread ([`stats`]); `plant --rtde` runs the UR emulator (`rbfst-ur-emulator`).

pub mod link;
pub mod rt;
pub mod serial;
pub mod stats;
