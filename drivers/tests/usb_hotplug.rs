//! The hotplug watcher runs on a machine without the glove (there are no USB devices here):
//! it registers for the glove's ids, sees nothing arrive, and stops when told.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use avi_ht_drivers::glove::usb::{HotplugCounters, HotplugError, is_glove, watch};

#[test]
fn the_watcher_registers_sees_no_glove_and_stops_when_told() {
    let counters = Arc::new(HotplugCounters::default());
    let mut polls = 0;
    let result = watch(
        counters.clone(),
        |_, _| panic!("no glove here"),
        || {
            polls += 1;
            polls <= 3
        },
    );
    match result {
        Ok(()) => assert_eq!(polls, 4, "polled until told to stop"),
        // A libusb built without udev has no hotplug, and a machine without a USB subsystem has
        // no libusb: an error (never a panic), and the daemon retries the glove on its timer.
        Err(HotplugError::Unsupported) => eprintln!("this libusb has no hotplug support"),
        Err(e @ HotplugError::Init(_)) if !std::path::Path::new("/dev/bus/usb").exists() => {
            assert!(e.to_string().contains("libusb cannot start"), "{e}");
            eprintln!("{e}");
        }
        Err(e) => panic!("{e}"),
    }
    assert_eq!(counters.arrivals.load(Ordering::Relaxed), 0);
    assert!(is_glove(0x1209, 0xa71e) && !is_glove(0x1209, 0xa71f) && !is_glove(0x046d, 0xa71e));
}
