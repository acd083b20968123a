//! Two gloves on one host: which is which. Both have the same USB ids; each says its side in
//! its device-information feature report (`docs/glove-protocol.md`). A connector for one hand
//! opens the candidates in turn and keeps the first glove of its side, closing the others (a
//! glove opened and closed again is not disturbed: nothing is written to it).

use super::protocol::{DeviceInfo, GloveSide, INFO_FEATURE_ID, REPORT_LEN};
use crate::link::{GloveLink, LinkError};

pub fn side_name(side: GloveSide) -> &'static str {
    match side {
        GloveSide::Left => "left",
        GloveSide::Right => "right",
    }
}

/// The first candidate (`(path, opened)`) whose device information says `side`, with its path.
/// None of that side: `NotFound` naming what each candidate was (another side, unreadable, not openable);
/// every candidate refused for permission: that `Permission` error, so that the udev hint
/// reaches the user.
pub fn open_glove_of_side(
    side: GloveSide,
    candidates: impl IntoIterator<Item = (String, Result<Box<dyn GloveLink>, LinkError>)>,
) -> Result<(String, Box<dyn GloveLink>), LinkError> {
    let mut seen = Vec::new();
    let mut permission = None;
    let mut others = 0;
    for (path, opened) in candidates {
        let mut link = match opened {
            Ok(link) => link,
            Err(e @ LinkError::Permission(_)) => {
                seen.push(format!("{path}: permission denied"));
                permission.get_or_insert(e);
                others += 1;
                continue;
            }
            Err(e) => {
                seen.push(format!("{path}: {e}"));
                others += 1;
                continue;
            }
        };
        let mut info = [0u8; REPORT_LEN];
        info[0] = INFO_FEATURE_ID;
        let decoded = link
            .get_feature_report(&mut info)
            .and_then(|n| DeviceInfo::decode(&info[..n]).map_err(|e| LinkError::Unusable(e.to_string())));
        match decoded {
            Ok(d) if d.side == side => return Ok((path, link)),
            Ok(d) => seen.push(format!("{path}: a {} glove (serial {})", side_name(d.side), d.serial)),
            Err(e) => {
                seen.push(format!("{path}: {e}"));
                others += 1;
            }
        }
    }
    if let Some(e) = permission.filter(|_| others == seen.len()) {
        return Err(e);
    }
    let found = if seen.is_empty() { "no glove is plugged in".to_string() } else { seen.join("; ") };
    Err(LinkError::NotFound(format!("no {} glove ({found})", side_name(side))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::glove::protocol::DeviceInfo;
    use std::time::Duration;

    struct Glove(Option<DeviceInfo>);

    impl GloveLink for Glove {
        fn get_feature_report(&mut self, buf: &mut [u8]) -> Result<usize, LinkError> {
            assert_eq!(buf[0], INFO_FEATURE_ID);
            let Some(info) = &self.0 else { return Err(LinkError::Lost("EPIPE".into())) };
            let bytes = info.encode();
            buf[..bytes.len()].copy_from_slice(&bytes);
            Ok(bytes.len())
        }
        fn send_feature_report(&mut self, _: &[u8]) -> Result<(), LinkError> {
            panic!("choosing a glove writes nothing to it")
        }
        fn read_report(&mut self, _: &mut [u8], _: Duration) -> Result<usize, LinkError> {
            panic!("choosing a glove reads no input report")
        }
    }

    fn info(side: GloveSide, serial: &str) -> DeviceInfo {
        DeviceInfo {
            protocol_version: crate::glove::protocol::PROTOCOL_VERSION,
            firmware_version: 0x0102,
            serial: serial.into(),
            sensor_count: 12,
            side,
            sample_rate_hz: 200,
            accel_range_g: 16,
            gyro_range_dps: 2000,
            device_time_us: 0,
        }
    }

    fn glove(side: GloveSide, serial: &str) -> Result<Box<dyn GloveLink>, LinkError> {
        Ok(Box::new(Glove(Some(info(side, serial)))))
    }

    /// Which glove a link is, by asking it again (and its path).
    fn serial_of((path, mut link): (String, Box<dyn GloveLink>)) -> String {
        let mut buf = [0u8; REPORT_LEN];
        buf[0] = INFO_FEATURE_ID;
        let n = link.get_feature_report(&mut buf).unwrap();
        let serial = DeviceInfo::decode(&buf[..n]).unwrap().serial;
        assert_eq!(path.ends_with('4'), serial.starts_with('L'), "{path} is not {serial}'s");
        serial
    }

    #[test]
    fn each_hand_gets_the_glove_of_its_side_whatever_the_order() {
        let bus = || {
            vec![
                ("/dev/hidraw3".to_string(), glove(GloveSide::Right, "R-1")),
                ("/dev/hidraw4".to_string(), glove(GloveSide::Left, "L-1")),
            ]
        };
        assert_eq!(serial_of(open_glove_of_side(GloveSide::Left, bus()).unwrap()), "L-1");
        assert_eq!(serial_of(open_glove_of_side(GloveSide::Right, bus()).unwrap()), "R-1");
        let reversed: Vec<_> = bus().into_iter().rev().collect();
        assert_eq!(serial_of(open_glove_of_side(GloveSide::Right, reversed).unwrap()), "R-1");
    }

    #[test]
    fn no_glove_of_the_side_is_not_found_naming_what_is_there() {
        let candidates = vec![
            ("/dev/hidraw3".to_string(), glove(GloveSide::Right, "R-1")),
            ("/dev/hidraw5".to_string(), Ok(Box::new(Glove(None)) as Box<dyn GloveLink>)),
            ("/dev/hidraw6".to_string(), Err(LinkError::Lost("/dev/hidraw6: busy".into()))),
        ];
        let Err(LinkError::NotFound(text)) = open_glove_of_side(GloveSide::Left, candidates) else {
            panic!("not NotFound")
        };
        assert!(text.starts_with("no left glove ("), "{text}");
        assert!(text.contains("/dev/hidraw3: a right glove (serial R-1)"), "{text}");
        assert!(text.contains("/dev/hidraw5: device lost: EPIPE"), "{text}");
        assert!(text.contains("/dev/hidraw6: device lost"), "{text}");
        let Err(LinkError::NotFound(text)) = open_glove_of_side(GloveSide::Right, Vec::new()) else { panic!() };
        assert_eq!(text, "no right glove (no glove is plugged in)");
    }

    #[test]
    fn gloves_this_user_may_not_open_say_permission_denied() {
        let denied = || Err(LinkError::Permission("/dev/hidraw3".into()));
        let all_denied = vec![("/dev/hidraw3".to_string(), denied()), ("/dev/hidraw4".to_string(), denied())];
        assert!(matches!(open_glove_of_side(GloveSide::Left, all_denied), Err(LinkError::Permission(_))));
        // One denied, the other the wrong side: the wrong side is the news.
        let mixed =
            vec![("/dev/hidraw3".to_string(), denied()), ("/dev/hidraw4".to_string(), glove(GloveSide::Right, "R"))];
        let Err(LinkError::NotFound(text)) = open_glove_of_side(GloveSide::Left, mixed) else { panic!() };
        assert!(text.contains("/dev/hidraw3: permission denied") && text.contains("a right glove"), "{text}");
    }
}
