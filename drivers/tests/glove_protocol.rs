use avi_ht_drivers::glove::protocol::*;
use avi_ht_drivers::glove::{GloveSample, Reassembler};

/// Small deterministic generator so the byte fuzzing below is reproducible without a dependency.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn sample(seq: u16, t: u32, rng: &mut Lcg) -> DeviceSample {
    let mut sensors = [RawSensor::default(); SENSOR_COUNT];
    for s in sensors.iter_mut() {
        for a in 0..3 {
            s.accel[a] = rng.next() as i16;
            s.gyro[a] = rng.next() as i16;
        }
    }
    DeviceSample {
        sequence: seq,
        device_time_us: t,
        sensors,
        fault_mask: (rng.next() & 0x0FFF) as u16,
        accel_saturation_mask: (rng.next() & 0x0FFF) as u16,
        gyro_saturation_mask: (rng.next() & 0x0FFF) as u16,
    }
}

fn stream(n: usize, rng: &mut Lcg) -> (Vec<DeviceSample>, Vec<[u8; REPORT_LEN]>) {
    let mut samples = Vec::new();
    let mut reports = Vec::new();
    for i in 0..n {
        let s = sample(65530u16.wrapping_add(i as u16), (u32::MAX - 20_000).wrapping_add(5000 * i as u32), rng);
        reports.extend(encode_sample(&s));
        samples.push(s);
    }
    (samples, reports)
}

fn feed(r: &mut Reassembler, reports: &[Vec<u8>]) -> Vec<GloveSample> {
    reports.iter().enumerate().filter_map(|(i, b)| r.push(b, i as u64 * 1000)).collect()
}

#[test]
fn crc_matches_the_documented_check_value() {
    // CRC-16/CCITT-FALSE of "123456789" is 0x29B1 (the catalogue check value).
    assert_eq!(crc16(b"123456789"), 0x29B1);
}

#[test]
fn reports_are_64_bytes_and_match_the_documented_layout() {
    let mut rng = Lcg(1);
    let s = sample(0x1234, 0xDEADBEEF, &mut rng);
    let reports = encode_sample(&s);
    for (part, r) in reports.iter().enumerate() {
        assert_eq!(r.len(), 64);
        assert_eq!(r[0], 0x01);
        assert_eq!(r[1], 0x30 | part as u8);
        assert_eq!(&r[2..4], &[0x34, 0x12]);
        assert_eq!(&r[4..8], &[0xEF, 0xBE, 0xAD, 0xDE]);
        assert_eq!(r[8] as usize, part * 4);
        assert_eq!(r[9], 4);
        // First sensor of the part: ax at bytes 10..12, gz at 20..22.
        let first = &s.sensors[part * 4];
        assert_eq!(i16::from_le_bytes([r[10], r[11]]), first.accel[0]);
        assert_eq!(i16::from_le_bytes([r[20], r[21]]), first.gyro[2]);
        assert_eq!(u16::from_le_bytes([r[62], r[63]]), crc16(&r[..62]));
    }
}

#[test]
fn in_order_stream_round_trips_across_sequence_and_clock_wrap() {
    let mut rng = Lcg(2);
    let (samples, reports) = stream(10, &mut rng);
    let reports: Vec<Vec<u8>> = reports.iter().map(|r| r.to_vec()).collect();
    let mut r = Reassembler::new();
    let out = feed(&mut r, &reports);
    assert_eq!(out.len(), 10);
    for (i, (o, s)) in out.iter().zip(&samples).enumerate() {
        assert_eq!(&o.sample, s);
        assert_eq!(o.sequence_unwrapped, 65530 + i as u64);
        assert_eq!(o.device_time_us_unwrapped, (u32::MAX - 20_000) as u64 + 5000 * i as u64);
    }
    let st = r.stats();
    assert_eq!((st.samples, st.gap_events, st.duplicates, st.corrupt, st.incomplete), (10, 0, 0, 0, 0));
    // feed() stamps report i at i*1000 ns: a sample's first and last reports are 2000 ns apart.
    for (i, o) in out.iter().enumerate() {
        assert_eq!(o.first_receive_ns, 3000 * i as u64);
        assert_eq!(o.host_receive_ns, 3000 * i as u64 + 2000);
    }
}

#[test]
fn parts_reordered_within_a_sample_still_assemble() {
    let mut rng = Lcg(3);
    let (samples, reports) = stream(6, &mut rng);
    let mut shuffled: Vec<Vec<u8>> = Vec::new();
    for chunk in reports.chunks(3) {
        shuffled.extend([chunk[2].to_vec(), chunk[0].to_vec(), chunk[1].to_vec()]);
    }
    let mut r = Reassembler::new();
    let out = feed(&mut r, &shuffled);
    assert_eq!(out.iter().map(|o| o.sample).collect::<Vec<_>>(), samples);
}

#[test]
fn a_lost_sample_is_counted_as_a_gap_and_a_lost_part_as_incomplete() {
    let mut rng = Lcg(4);
    let (_, reports) = stream(8, &mut rng);
    let mut kept: Vec<Vec<u8>> = reports.iter().map(|r| r.to_vec()).collect();
    kept.drain(9..12); // all of sample 3
    kept.remove(3); // one part of sample 1
    let mut r = Reassembler::new();
    let out = feed(&mut r, &kept);
    assert_eq!(out.len(), 6);
    let st = r.stats();
    assert_eq!(st.incomplete, 1);
    assert_eq!(st.gap_events, 2);
    assert_eq!(st.missing_samples, 2);
}

#[test]
fn with_most_reports_lost_the_samples_that_never_completed_are_counted_missing() {
    // 100 samples, two of every three reports lost: no sample completes, yet 100 are missing
    // (an issue-25 finding: 90% report loss said `glove_missing_samples = 0`).
    let mut rng = Lcg(6);
    let (_, reports) = stream(100, &mut rng);
    let kept: Vec<Vec<u8>> = reports.iter().step_by(3).map(|r| r.to_vec()).collect();
    let mut r = Reassembler::new();
    let out = feed(&mut r, &kept);
    assert!(out.is_empty());
    let st = r.stats();
    // The last few may still be pending (not yet abandoned): at most PENDING_SLOTS of them.
    assert!((96..=100).contains(&st.missing_samples), "{st:?}");
    assert_eq!(st.samples, 0);
}

#[test]
fn duplicates_truncations_and_corruption_are_counted_not_emitted() {
    let mut rng = Lcg(5);
    let (_, reports) = stream(3, &mut rng);
    let mut bad = reports[1];
    bad[30] ^= 0x40;
    let input: Vec<Vec<u8>> = vec![
        reports[0].to_vec(),
        reports[0].to_vec(),       // duplicate part
        reports[1][..40].to_vec(), // truncated
        bad.to_vec(),              // CRC failure
        reports[1].to_vec(),
        reports[2].to_vec(), // completes sample 0
        reports[2].to_vec(), // duplicate of an emitted sample
    ];
    let mut r = Reassembler::new();
    let out = feed(&mut r, &input);
    assert_eq!(out.len(), 1);
    let st = r.stats();
    assert_eq!((st.duplicates, st.truncated, st.corrupt), (2, 1, 1));
}

#[test]
fn random_and_mangled_bytes_never_panic_and_every_report_is_accounted_for() {
    let mut rng = Lcg(6);
    let (_, reports) = stream(400, &mut rng);
    let mut input: Vec<Vec<u8>> = Vec::new();
    for r in &reports {
        match rng.below(10) {
            0 => input.push(r[..rng.below(64) as usize].to_vec()),
            1 => {
                let mut m = r.to_vec();
                let i = rng.below(64) as usize;
                m[i] = rng.next() as u8;
                input.push(m);
            }
            2 => input.push((0..rng.below(130)).map(|_| rng.next() as u8).collect()),
            3 => {} // dropped
            4 => {
                input.push(r.to_vec());
                input.push(r.to_vec());
            }
            _ => input.push(r.to_vec()),
        }
        if rng.below(20) == 0 && input.len() > 2 {
            let n = input.len();
            input.swap(n - 1, n - 2 - rng.below(2.min(n as u64 - 2)) as usize);
        }
    }
    let mut r = Reassembler::new();
    let out = feed(&mut r, &input);
    let st = r.stats();
    assert_eq!(st.reports, input.len() as u64);
    assert_eq!(st.samples, out.len() as u64);
    assert!(out.windows(2).all(|w| w[1].sequence_unwrapped > w[0].sequence_unwrapped));
    assert!(st.corrupt + st.truncated > 0 && st.duplicates > 0 && st.gap_events > 0);
    for _ in 0..20_000 {
        let len = rng.below(80) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        let _ = decode_report(&bytes);
        let _ = DeviceInfo::decode(&bytes);
        let _ = DeviceConfig::decode(&bytes);
    }
}

#[test]
fn feature_reports_round_trip_and_reject_bad_values() {
    let info = DeviceInfo {
        protocol_version: PROTOCOL_VERSION,
        firmware_version: 0x0102,
        serial: "AVIHT-L-000042".into(),
        sensor_count: 12,
        side: GloveSide::Left,
        sample_rate_hz: 200,
        accel_range_g: 16,
        gyro_range_dps: 2000,
        device_time_us: 123_456,
    };
    let bytes = info.encode();
    assert_eq!(DeviceInfo::decode(&bytes).unwrap(), info);
    assert!((info.accel_mps2_per_lsb() - 16.0 * STANDARD_GRAVITY / 32768.0).abs() < 1e-12);

    let mut wrong_rate = info.clone();
    wrong_rate.sample_rate_hz = 333;
    assert_eq!(
        DeviceInfo::decode(&wrong_rate.encode()),
        Err(FeatureError::InvalidField { field: "sample_rate_hz", value: 333 })
    );
    let mut flipped = bytes;
    flipped[5] ^= 1;
    assert!(matches!(DeviceInfo::decode(&flipped), Err(FeatureError::BadCrc { .. })));
    assert!(matches!(DeviceInfo::decode(&bytes[..10]), Err(FeatureError::Truncated(10))));

    let cfg = DeviceConfig { streaming: true, sample_rate_hz: 100, accel_range_g: 8, gyro_range_dps: 1000 };
    assert_eq!(DeviceConfig::decode(&cfg.encode()).unwrap(), cfg);
    let bad = DeviceConfig { gyro_range_dps: 3000, ..cfg };
    assert!(bad.validate().is_err());
    assert!(matches!(DeviceConfig::decode(&info.encode()), Err(FeatureError::WrongReportId { .. })));
}
