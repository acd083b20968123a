//! The glove over Linux hidraw (`hidapi`, pure-Rust backend): finds the AVI-HT glove by its USB
//! ids (and serial, if configured; and its side, when two gloves share the host), reads and
//! writes feature reports, reads input reports.

use std::time::Duration;

use hidapi::{HidApi, HidDevice, HidError};

use super::handedness::open_glove_of_side;
use super::protocol::{GloveSide, PRODUCT_ID, VENDOR_ID};
use crate::link::{GloveConnector, GloveLink, LinkError};

pub struct HidGloveConnector {
    serial: String,
    side: Option<GloveSide>,
    api: Option<HidApi>,
}

impl HidGloveConnector {
    /// `serial`: only this glove; empty: the first one found.
    pub fn new(serial: &str) -> Self {
        HidGloveConnector { serial: serial.to_string(), side: None, api: None }
    }

    /// The glove whose device information says `side` (`glove::handedness`): with two gloves
    /// plugged in, each hand's connector finds its own.
    pub fn for_side(serial: &str, side: GloveSide) -> Self {
        HidGloveConnector { serial: serial.to_string(), side: Some(side), api: None }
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
    /// Every glove with our USB ids (and the serial, if configured), enumerating afresh.
    fn candidates(&mut self) -> Result<(&HidApi, Vec<hidapi::DeviceInfo>), LinkError> {
        if self.api.is_none() {
            self.api = Some(HidApi::new().map_err(|e| LinkError::NotFound(format!("hidapi: {e}")))?);
        }
        let api = self.api.as_mut().expect("just set");
        api.refresh_devices().map_err(|e| LinkError::NotFound(format!("hidapi enumerate: {e}")))?;
        let found: Vec<hidapi::DeviceInfo> = api
            .device_list()
            .filter(|d| {
                d.vendor_id() == VENDOR_ID
                    && d.product_id() == PRODUCT_ID
                    && (self.serial.is_empty() || d.serial_number() == Some(self.serial.as_str()))
            })
            .cloned()
            .collect();
        if found.is_empty() {
            let which = if self.serial.is_empty() { String::new() } else { format!(" with serial {}", self.serial) };
            return Err(LinkError::NotFound(format!("no glove {VENDOR_ID:04x}:{PRODUCT_ID:04x}{which}")));
        }
        Ok((api, found))
    }

    /// The first glove found; NotFound when none is plugged in.
    fn find(&mut self) -> Result<(&HidApi, hidapi::DeviceInfo), LinkError> {
        let (api, mut found) = self.candidates()?;
        Ok((api, found.swap_remove(0)))
    }

    /// The glove's hidraw path (`avi-htd --check` checks its permissions). Without a side it is
    /// not opened; with one each candidate is opened and its device information read, as a
    /// connect would (nothing is written: a glove in use is not disturbed).
    pub fn locate(&mut self) -> Result<String, LinkError> {
        if let Some(side) = self.side {
            return self.open_of_side(side).map(|(path, _)| path);
        }
        self.find().map(|(_, info)| info.path().to_string_lossy().into_owned())
    }

    /// The glove of `side` among the candidates, opened, with its path.
    fn open_of_side(&mut self, side: GloveSide) -> Result<(String, Box<dyn GloveLink>), LinkError> {
        let (api, found) = self.candidates()?;
        // Opened one at a time: a glove of the other side is closed before the next opens.
        let opened = found.into_iter().map(|info| {
            let path = info.path().to_string_lossy().into_owned();
            let link = info
                .open_device(api)
                .map(|device| Box::new(HidGlove { device, path: path.clone() }) as Box<dyn GloveLink>)
                .map_err(|e| classify(&e, &path));
            (path, link)
        });
        open_glove_of_side(side, opened)
    }
}

impl GloveConnector for HidGloveConnector {
    fn connect(&mut self) -> Result<Box<dyn GloveLink>, LinkError> {
        if let Some(side) = self.side {
            return self.open_of_side(side).map(|(_, link)| link);
        }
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
