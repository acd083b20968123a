//! Device drivers of AVI-HT. For now: the glove's byte-level protocol, shared by live
//! hardware, recorded replays and the simulator.

pub mod glove;
