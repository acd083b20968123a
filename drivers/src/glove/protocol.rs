//! Byte layout of the glove's HID reports (see `docs/glove-protocol.md`, the normative text).
//!
//! Everything here is pure encoding and decoding of fixed-size byte arrays: the same code
//! parses live hidraw reads, recorded reports and simulated reports.

use thiserror::Error;

/// USB vendor id. 0x1209 is the pid.codes open-hardware vendor id.
pub const VENDOR_ID: u16 = 0x1209;
/// USB product id of the AVI-HT glove (placeholder, not registered).
pub const PRODUCT_ID: u16 = 0xA71E;

/// Every report, input or feature, is exactly this long, report id included.
pub const REPORT_LEN: usize = 64;
pub const INPUT_REPORT_ID: u8 = 0x01;
pub const INFO_FEATURE_ID: u8 = 0x02;
pub const CONFIG_FEATURE_ID: u8 = 0x03;
pub const PROTOCOL_VERSION: u8 = 1;

pub const SENSOR_COUNT: usize = 12;
pub const SENSORS_PER_REPORT: usize = 4;
pub const PARTS_PER_SAMPLE: usize = SENSOR_COUNT / SENSORS_PER_REPORT;
/// Bytes of one sensor's reading: ax, ay, az, gx, gy, gz as little-endian int16.
const SENSOR_BYTES: usize = 12;
const PAYLOAD_OFFSET: usize = 10;
const FAULT_OFFSET: usize = PAYLOAD_OFFSET + SENSORS_PER_REPORT * SENSOR_BYTES; // 58
const SATURATION_OFFSET: usize = FAULT_OFFSET + 1; // 59
const CRC_OFFSET: usize = REPORT_LEN - 2; // 62

pub const SUPPORTED_RATES_HZ: [u16; 2] = [100, 200];
pub const SUPPORTED_ACCEL_RANGES_G: [u16; 4] = [2, 4, 8, 16];
pub const SUPPORTED_GYRO_RANGES_DPS: [u16; 4] = [250, 500, 1000, 2000];

/// One sensor's raw reading in device units (LSB), in the sensor's own axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawSensor {
    pub accel: [i16; 3],
    pub gyro: [i16; 3],
}

/// One decoded input report: a third of a 12-sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReportPart {
    pub part: u8,
    pub sequence: u16,
    pub device_time_us: u32,
    pub sensors: [RawSensor; SENSORS_PER_REPORT],
    /// Bit k: sensor `part*4 + k` did not respond; its values are zero.
    pub fault_bits: u8,
    /// Bit k: accelerometer of sensor `part*4 + k` clipped; bit k+4: its gyroscope clipped.
    pub saturation_bits: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ReportError {
    #[error("report is {0} bytes, expected {REPORT_LEN}")]
    Truncated(usize),
    #[error("report id 0x{0:02x} is not the input report 0x{INPUT_REPORT_ID:02x}")]
    WrongReportId(u8),
    #[error("CRC mismatch: report says 0x{stored:04x}, bytes give 0x{computed:04x}")]
    BadCrc { stored: u16, computed: u16 },
    #[error("bad part header: part {part} of {count}, first sensor {first}, {sensors} sensors")]
    BadPartHeader { part: u8, count: u8, first: u8, sensors: u8 },
}

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ 0x1021 } else { crc << 1 };
        }
    }
    crc
}

fn seal(report: &mut [u8; REPORT_LEN]) {
    let crc = crc16(&report[..CRC_OFFSET]);
    report[CRC_OFFSET..].copy_from_slice(&crc.to_le_bytes());
}

fn check_crc(bytes: &[u8; REPORT_LEN]) -> Result<(), ReportError> {
    let stored = u16::from_le_bytes([bytes[CRC_OFFSET], bytes[CRC_OFFSET + 1]]);
    let computed = crc16(&bytes[..CRC_OFFSET]);
    if stored == computed { Ok(()) } else { Err(ReportError::BadCrc { stored, computed }) }
}

fn as_report(bytes: &[u8]) -> Result<&[u8; REPORT_LEN], ReportError> {
    bytes.try_into().map_err(|_| ReportError::Truncated(bytes.len()))
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn le_i16(b: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([b[at], b[at + 1]])
}

/// A 12-sensor sample as the device produces it, before it is split into reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceSample {
    pub sequence: u16,
    pub device_time_us: u32,
    pub sensors: [RawSensor; SENSOR_COUNT],
    /// Bit i: sensor i did not respond.
    pub fault_mask: u16,
    /// Bit i: sensor i's accelerometer clipped.
    pub accel_saturation_mask: u16,
    /// Bit i: sensor i's gyroscope clipped.
    pub gyro_saturation_mask: u16,
}

/// Splits one sample into its three input reports, in the order the device sends them.
pub fn encode_sample(sample: &DeviceSample) -> [[u8; REPORT_LEN]; PARTS_PER_SAMPLE] {
    let mut reports = [[0u8; REPORT_LEN]; PARTS_PER_SAMPLE];
    for (part, r) in reports.iter_mut().enumerate() {
        let first = part * SENSORS_PER_REPORT;
        r[0] = INPUT_REPORT_ID;
        r[1] = ((PARTS_PER_SAMPLE as u8) << 4) | part as u8;
        r[2..4].copy_from_slice(&sample.sequence.to_le_bytes());
        r[4..8].copy_from_slice(&sample.device_time_us.to_le_bytes());
        r[8] = first as u8;
        r[9] = SENSORS_PER_REPORT as u8;
        let mut fault = 0u8;
        let mut sat = 0u8;
        for k in 0..SENSORS_PER_REPORT {
            let s = &sample.sensors[first + k];
            let at = PAYLOAD_OFFSET + k * SENSOR_BYTES;
            for axis in 0..3 {
                r[at + 2 * axis..at + 2 * axis + 2].copy_from_slice(&s.accel[axis].to_le_bytes());
                r[at + 6 + 2 * axis..at + 8 + 2 * axis].copy_from_slice(&s.gyro[axis].to_le_bytes());
            }
            let bit = 1u16 << (first + k);
            fault |= u8::from(sample.fault_mask & bit != 0) << k;
            sat |= u8::from(sample.accel_saturation_mask & bit != 0) << k;
            sat |= u8::from(sample.gyro_saturation_mask & bit != 0) << (k + 4);
        }
        r[FAULT_OFFSET] = fault;
        r[SATURATION_OFFSET] = sat;
        seal(r);
    }
    reports
}

/// Decodes one input report. Never panics, whatever the bytes.
pub fn decode_report(bytes: &[u8]) -> Result<ReportPart, ReportError> {
    let b = as_report(bytes)?;
    if b[0] != INPUT_REPORT_ID {
        return Err(ReportError::WrongReportId(b[0]));
    }
    check_crc(b)?;
    let part = b[1] & 0x0F;
    let count = b[1] >> 4;
    let (first, sensors) = (b[8], b[9]);
    if count as usize != PARTS_PER_SAMPLE
        || part as usize >= PARTS_PER_SAMPLE
        || first as usize != part as usize * SENSORS_PER_REPORT
        || sensors as usize != SENSORS_PER_REPORT
    {
        return Err(ReportError::BadPartHeader { part, count, first, sensors });
    }
    let mut out = [RawSensor::default(); SENSORS_PER_REPORT];
    for (k, s) in out.iter_mut().enumerate() {
        let at = PAYLOAD_OFFSET + k * SENSOR_BYTES;
        for axis in 0..3 {
            s.accel[axis] = le_i16(b, at + 2 * axis);
            s.gyro[axis] = le_i16(b, at + 6 + 2 * axis);
        }
    }
    Ok(ReportPart {
        part,
        sequence: le_u16(b, 2),
        device_time_us: u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
        sensors: out,
        fault_bits: b[FAULT_OFFSET],
        saturation_bits: b[SATURATION_OFFSET],
    })
}

/// Left or right glove.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GloveSide {
    Left,
    Right,
}

/// Contents of the device-information feature report (id 0x02, read with GET_REPORT).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    pub protocol_version: u8,
    pub firmware_version: u16,
    /// ASCII, at most 16 bytes.
    pub serial: String,
    pub sensor_count: u8,
    pub side: GloveSide,
    pub sample_rate_hz: u16,
    pub accel_range_g: u16,
    pub gyro_range_dps: u16,
    /// Device clock when the report was assembled, for coarse clock alignment.
    pub device_time_us: u32,
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FeatureError {
    #[error("feature report is {0} bytes, expected {REPORT_LEN}")]
    Truncated(usize),
    #[error("feature report id 0x{found:02x}, expected 0x{expected:02x}")]
    WrongReportId { found: u8, expected: u8 },
    #[error("feature report CRC mismatch: report says 0x{stored:04x}, bytes give 0x{computed:04x}")]
    BadCrc { stored: u16, computed: u16 },
    #[error("unsupported protocol version {0} (this build speaks {PROTOCOL_VERSION})")]
    UnsupportedVersion(u8),
    #[error("field `{field}` has invalid value {value}")]
    InvalidField { field: &'static str, value: u32 },
}

fn check_feature(bytes: &[u8], id: u8) -> Result<&[u8; REPORT_LEN], FeatureError> {
    let b: &[u8; REPORT_LEN] = bytes.try_into().map_err(|_| FeatureError::Truncated(bytes.len()))?;
    if b[0] != id {
        return Err(FeatureError::WrongReportId { found: b[0], expected: id });
    }
    match check_crc(b) {
        Err(ReportError::BadCrc { stored, computed }) => Err(FeatureError::BadCrc { stored, computed }),
        _ => Ok(b),
    }
}

fn check_member(field: &'static str, value: u16, allowed: &[u16]) -> Result<(), FeatureError> {
    if allowed.contains(&value) { Ok(()) } else { Err(FeatureError::InvalidField { field, value: value as u32 }) }
}

impl DeviceInfo {
    pub fn encode(&self) -> [u8; REPORT_LEN] {
        let mut r = [0u8; REPORT_LEN];
        r[0] = INFO_FEATURE_ID;
        r[1] = self.protocol_version;
        r[2..4].copy_from_slice(&self.firmware_version.to_le_bytes());
        let serial = self.serial.as_bytes();
        let n = serial.len().min(16);
        r[4..4 + n].copy_from_slice(&serial[..n]);
        r[20] = self.sensor_count;
        r[21] = match self.side {
            GloveSide::Left => 0,
            GloveSide::Right => 1,
        };
        r[22..24].copy_from_slice(&self.sample_rate_hz.to_le_bytes());
        r[24..26].copy_from_slice(&self.accel_range_g.to_le_bytes());
        r[26..28].copy_from_slice(&self.gyro_range_dps.to_le_bytes());
        r[28..32].copy_from_slice(&self.device_time_us.to_le_bytes());
        seal(&mut r);
        r
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, FeatureError> {
        let b = check_feature(bytes, INFO_FEATURE_ID)?;
        if b[1] != PROTOCOL_VERSION {
            return Err(FeatureError::UnsupportedVersion(b[1]));
        }
        let serial_bytes = &b[4..20];
        let end = serial_bytes.iter().position(|&c| c == 0).unwrap_or(16);
        if !serial_bytes[..end].iter().all(|c| c.is_ascii_graphic()) {
            return Err(FeatureError::InvalidField { field: "serial", value: 0 });
        }
        let serial = String::from_utf8_lossy(&serial_bytes[..end]).into_owned();
        if b[20] as usize != SENSOR_COUNT {
            return Err(FeatureError::InvalidField { field: "sensor_count", value: b[20] as u32 });
        }
        let side = match b[21] {
            0 => GloveSide::Left,
            1 => GloveSide::Right,
            v => return Err(FeatureError::InvalidField { field: "side", value: v as u32 }),
        };
        let info = DeviceInfo {
            protocol_version: b[1],
            firmware_version: le_u16(b, 2),
            serial,
            sensor_count: b[20],
            side,
            sample_rate_hz: le_u16(b, 22),
            accel_range_g: le_u16(b, 24),
            gyro_range_dps: le_u16(b, 26),
            device_time_us: u32::from_le_bytes([b[28], b[29], b[30], b[31]]),
        };
        check_member("sample_rate_hz", info.sample_rate_hz, &SUPPORTED_RATES_HZ)?;
        check_member("accel_range_g", info.accel_range_g, &SUPPORTED_ACCEL_RANGES_G)?;
        check_member("gyro_range_dps", info.gyro_range_dps, &SUPPORTED_GYRO_RANGES_DPS)?;
        Ok(info)
    }

    /// Accelerometer scale: metres per second squared per LSB.
    pub fn accel_mps2_per_lsb(&self) -> f64 {
        self.accel_range_g as f64 * STANDARD_GRAVITY / 32768.0
    }

    /// Gyroscope scale: radians per second per LSB.
    pub fn gyro_radps_per_lsb(&self) -> f64 {
        (self.gyro_range_dps as f64).to_radians() / 32768.0
    }
}

/// Standard gravity, m/s^2, the unit the accelerometer's full-scale range is given in.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Contents of the configuration feature report (id 0x03, written with SET_REPORT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceConfig {
    pub streaming: bool,
    pub sample_rate_hz: u16,
    pub accel_range_g: u16,
    pub gyro_range_dps: u16,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        DeviceConfig { streaming: true, sample_rate_hz: 200, accel_range_g: 16, gyro_range_dps: 2000 }
    }
}

impl DeviceConfig {
    pub fn encode(&self) -> [u8; REPORT_LEN] {
        let mut r = [0u8; REPORT_LEN];
        r[0] = CONFIG_FEATURE_ID;
        r[1] = u8::from(self.streaming);
        r[2..4].copy_from_slice(&self.sample_rate_hz.to_le_bytes());
        r[4..6].copy_from_slice(&self.accel_range_g.to_le_bytes());
        r[6..8].copy_from_slice(&self.gyro_range_dps.to_le_bytes());
        seal(&mut r);
        r
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, FeatureError> {
        let b = check_feature(bytes, CONFIG_FEATURE_ID)?;
        let streaming = match b[1] {
            0 => false,
            1 => true,
            v => return Err(FeatureError::InvalidField { field: "streaming", value: v as u32 }),
        };
        let cfg = DeviceConfig {
            streaming,
            sample_rate_hz: le_u16(b, 2),
            accel_range_g: le_u16(b, 4),
            gyro_range_dps: le_u16(b, 6),
        };
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), FeatureError> {
        check_member("sample_rate_hz", self.sample_rate_hz, &SUPPORTED_RATES_HZ)?;
        check_member("accel_range_g", self.accel_range_g, &SUPPORTED_ACCEL_RANGES_G)?;
        check_member("gyro_range_dps", self.gyro_range_dps, &SUPPORTED_GYRO_RANGES_DPS)
    }
}
