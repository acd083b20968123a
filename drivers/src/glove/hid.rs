//! The glove over Linux hidraw (`hidapi`, pure-Rust backend): finds the AVI-HT glove by its USB
//! ids (and serial, if configured), reads and writes feature reports, reads input reports.

use std::time::Duration;

use hidapi::{HidApi, HidDevice, HidError};

use super::protocol::{PRODUCT_ID, VENDOR_ID};
use crate::link::{GloveConnector, GloveLink, LinkError};

pub struct HidGloveConnector {
    serial: String,
    api: Option<HidApi>,
}

impl HidGloveConnector {
    /// `serial`: only this glove; empty: the first one found.
    pub fn new(serial: &str) -> Self {
        HidGloveConnector { serial: serial.to_string(), api: None }
    }
}

fn classify(e: &HidError, what: &str) -> LinkError {
    let text = e.to_string();
    if text.contains("Permission denied") || text.contains("EACCES") {
        LinkError::Permission(what.to_string())
    } else {
        LinkError::Lost(format!("{what}: {text}"))
    }
}

impl HidGloveConnector {
    /// The glove's device info, enumerating afresh; NotFound when it is not plugged in.
    fn find(&mut self) -> Result<(&HidApi, hidapi::DeviceInfo), LinkError> {
        if self.api.is_none() {
            self.api = Some(HidApi::new().map_err(|e| LinkError::NotFound(format!("hidapi: {e}")))?);
        }
        let api = self.api.as_mut().expect("just set");
        api.refresh_devices().map_err(|e| LinkError::NotFound(format!("hidapi enumerate: {e}")))?;
        let found = api.device_list().find(|d| {
            d.vendor_id() == VENDOR_ID
                && d.product_id() == PRODUCT_ID
                && (self.serial.is_empty() || d.serial_number() == Some(self.serial.as_str()))
        });
        let Some(info) = found.cloned() else {
            let which = if self.serial.is_empty() { String::new() } else { format!(" with serial {}", self.serial) };
            return Err(LinkError::NotFound(format!("no glove {VENDOR_ID:04x}:{PRODUCT_ID:04x}{which}")));
        };
        Ok((api, info))
    }

    /// The glove's hidraw path, without opening it (`avi-htd --check` checks its permissions).
    pub fn locate(&mut self) -> Result<String, LinkError> {
        self.find().map(|(_, info)| info.path().to_string_lossy().into_owned())
    }
}

impl GloveConnector for HidGloveConnector {
    fn connect(&mut self) -> Result<Box<dyn GloveLink>, LinkError> {
        let (api, info) = self.find()?;
        let path = info.path().to_string_lossy().into_owned();
        let device = info.open_device(api).map_err(|e| classify(&e, &path))?;
        Ok(Box::new(HidGlove { device, path }))
    }
}

struct HidGlove {
    device: HidDevice,
    path: String,
}

impl GloveLink for HidGlove {
    fn get_feature_report(&mut self, buf: &mut [u8]) -> Result<usize, LinkError> {
        self.device.get_feature_report(buf).map_err(|e| classify(&e, &self.path))
    }

    fn send_feature_report(&mut self, data: &[u8]) -> Result<(), LinkError> {
        self.device.send_feature_report(data).map_err(|e| classify(&e, &self.path))
    }

    fn read_report(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        // 0 is a timeout; an unplug is an error like any other (hidapi cannot tell them apart).
        self.device
            .read_timeout(buf, timeout.as_millis().min(i32::MAX as u128) as i32)
            .map_err(|e| classify(&e, &self.path))
    }
}
