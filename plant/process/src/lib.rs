//! The plant process (`plant`): the iceoryx2 loop that ticks the simulated UR10 on absolute
//! deadlines ([`rt`]) and its statistics thread ([`stats`]); `plant --rtde` runs the UR
//! emulator (`rbfst-ur-emulator`) instead.

pub mod rt;
pub mod stats;
