//! Inter-process communication and real-time setup of the rbfst processes: the iceoryx2
//! transport (allocation-free service type, endpoints), each user's iceoryx2 home, the
//! controller-death watch, and SCHED_FIFO / affinity / deadline-sleep helpers.
pub mod ipc_files;
pub mod peer;
pub mod rt;
pub mod transport;
