//! RTDE protocol (Universal Robots Real-Time Data Exchange, protocol version 2).
