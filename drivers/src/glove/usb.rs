//! USB hotplug for the glove (`rusb`): arrival and removal events with the device's USB
//! identity, so the HID reconnect happens on arrival instead of at the next back-off tick, and
//! the log names which physical device came and went.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use rusb::{Device, Hotplug, HotplugBuilder, UsbContext};

use super::protocol::{PRODUCT_ID, VENDOR_ID};

/// Where a USB device sits and what it says it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsbIdentity {
    pub bus: u8,
    pub address: u8,
    pub port_numbers: Vec<u8>,
    pub vendor_id: u16,
    pub product_id: u16,
    pub device_version: String,
}

impl std::fmt::Display for UsbIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:04x}:{:04x} v{} on bus {} address {} port {:?}",
            self.vendor_id, self.product_id, self.device_version, self.bus, self.address, self.port_numbers
        )
    }
}

/// Whether these ids are the AVI-HT glove's.
pub fn is_glove(vendor_id: u16, product_id: u16) -> bool {
    vendor_id == VENDOR_ID && product_id == PRODUCT_ID
}

fn identity<T: UsbContext>(device: &Device<T>) -> Option<UsbIdentity> {
    let d = device.device_descriptor().ok()?;
    let v = d.device_version();
    Some(UsbIdentity {
        bus: device.bus_number(),
        address: device.address(),
        port_numbers: device.port_numbers().unwrap_or_default(),
        vendor_id: d.vendor_id(),
        product_id: d.product_id(),
        device_version: format!("{}.{}.{}", v.major(), v.minor(), v.sub_minor()),
    })
}

pub use crate::link::HotplugCounters;

struct Handler {
    counters: Arc<HotplugCounters>,
    on_event: Box<dyn FnMut(bool, Option<UsbIdentity>) + Send>,
}

impl<T: UsbContext> Hotplug<T> for Handler {
    fn device_arrived(&mut self, device: Device<T>) {
        self.counters.arrivals.fetch_add(1, Ordering::Release);
        (self.on_event)(true, identity(&device));
    }

    fn device_left(&mut self, device: Device<T>) {
        self.counters.removals.fetch_add(1, Ordering::Release);
        (self.on_event)(false, identity(&device));
    }
}

#[derive(Debug, thiserror::Error)]
pub enum HotplugError {
    #[error("libusb: {0}")]
    Usb(#[from] rusb::Error),
    #[error("libusb cannot start ({0}): no USB subsystem here (no /dev/bus/usb?)")]
    Init(rusb::Error),
    #[error("this libusb has no hotplug support (built without udev)")]
    Unsupported,
}

/// Watches for the glove until `keep_running` returns false. Blocks: run it on its own thread.
/// `on_event(arrived, identity)` is called for every arrival and removal of a glove.
pub fn watch(
    counters: Arc<HotplugCounters>,
    on_event: impl FnMut(bool, Option<UsbIdentity>) + Send + 'static,
    mut keep_running: impl FnMut() -> bool,
) -> Result<(), HotplugError> {
    // The context first: `has_hotplug` initialises libusb's global context and panics where
    // libusb cannot start (a machine or container without a USB subsystem); `Context::new`
    // returns that as an error instead.
    let context = rusb::Context::new().map_err(HotplugError::Init)?;
    if !rusb::has_hotplug() {
        return Err(HotplugError::Unsupported);
    }
    let _registration: rusb::Registration<rusb::Context> = HotplugBuilder::new()
        .vendor_id(VENDOR_ID)
        .product_id(PRODUCT_ID)
        .enumerate(true)
        .register(&context, Box::new(Handler { counters, on_event: Box::new(on_event) }))?;
    while keep_running() {
        context.handle_events(Some(Duration::from_millis(200)))?;
    }
    Ok(())
}
