//! Time: mapping device clocks onto the host's CLOCK_MONOTONIC.

mod clock_map;

pub use clock_map::ClockMapper;
