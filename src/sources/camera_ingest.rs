//! Camera frames into the per-camera ring: the frame is copied once, from the driver's buffer
//! (or the recording) into a pre-allocated slot, with its exposure time on the host clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use avi_ht_core::clock::shifted_ns;
use avi_ht_core::recording::ImageHeader;
use avi_ht_core::ring::Producer;

use crate::frame::CameraFrame;

#[derive(Debug, Default)]
pub struct CameraStatus {
    pub connected: AtomicBool,
    pub frames: AtomicU64,
    /// Frames refused by a full ring (the fusion thread fell behind): dropped, never queued.
    pub dropped_frames: AtomicU64,
    /// Frames of the wrong size or a malformed recording message.
    pub malformed_frames: AtomicU64,
    /// Device timestamps rejected as non-monotonic (the receive time was used instead).
    pub rejected_timestamps: AtomicU64,
}

/// Metadata of a frame as a driver delivers it.
#[derive(Debug, Clone, Copy)]
pub struct FrameMeta {
    pub sequence: u32,
    /// The device's exposure-middle time on the host monotonic clock, if it gives one.
    pub device_exposure_mid_ns: Option<u64>,
    pub receive_ns: u64,
    pub width: u32,
    pub height: u32,
    pub stride: u32,
}

pub struct CameraIngest {
    width: u32,
    height: u32,
    /// Receive time minus exposure middle when there is no usable device timestamp: read-out
    /// plus half the exposure (from the rig calibration).
    nominal_delay_ns: u64,
    half_exposure_ns: u64,
    last_device_ns: Option<u64>,
    producer: Producer<CameraFrame>,
    lossless: bool,
    pub status: Arc<CameraStatus>,
}

impl CameraIngest {
    pub fn new(
        width: u32,
        height: u32,
        nominal_delay_ns: u64,
        producer: Producer<CameraFrame>,
        lossless: bool,
    ) -> Self {
        CameraIngest {
            width,
            height,
            nominal_delay_ns,
            half_exposure_ns: 0,
            last_device_ns: None,
            producer,
            lossless,
            status: Arc::new(CameraStatus::default()),
        }
    }

    /// Half the exposure time, to move a start-of-exposure stamp to mid-exposure.
    pub fn set_exposure_us(&mut self, exposure_us: u32) {
        self.half_exposure_ns = exposure_us as u64 * 500;
    }

    pub fn half_exposure_ns(&self) -> u64 {
        self.half_exposure_ns
    }

    /// The exposure time to trust: the device's only while it increases and is not in the
    /// future of the receive time; otherwise the receive time minus the nominal delay.
    pub fn exposure_time(&mut self, device_ns: Option<u64>, receive_ns: u64) -> (u64, bool) {
        if let Some(t) = device_ns {
            let monotonic = self.last_device_ns.is_none_or(|last| t > last) && t <= receive_ns;
            if monotonic {
                self.last_device_ns = Some(t);
                return (t, true);
            }
            self.status.rejected_timestamps.fetch_add(1, Ordering::Relaxed);
        }
        (receive_ns.saturating_sub(self.nominal_delay_ns), false)
    }

    /// One frame from a driver. Allocation-free.
    pub fn push_frame(&mut self, meta: FrameMeta, pixels: &[u8]) -> bool {
        let (w, h, stride) = (meta.width as usize, meta.height as usize, meta.stride as usize);
        if meta.width != self.width || meta.height != self.height || stride < w || pixels.len() < stride * h {
            self.status.malformed_frames.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        let (exposure, from_device) = self.exposure_time(meta.device_exposure_mid_ns, meta.receive_ns);
        self.status.frames.fetch_add(1, Ordering::Relaxed);
        let fill = |slot: &mut CameraFrame| {
            slot.sequence = meta.sequence;
            slot.exposure_mid_ns = exposure;
            slot.receive_ns = meta.receive_ns;
            slot.width = meta.width;
            slot.height = meta.height;
            slot.device_timestamp = from_device;
            for (row, dst) in slot.pixels.chunks_exact_mut(w).enumerate() {
                dst.copy_from_slice(&pixels[row * stride..row * stride + w]);
            }
        };
        loop {
            if self.producer.try_push_with(fill) {
                return true;
            }
            if !self.lossless || self.producer.consumer_gone() {
                self.status.dropped_frames.fetch_add(1, Ordering::Relaxed);
                return false;
            }
            std::thread::yield_now();
        }
    }

    /// One recorded frame message (`avi-ht.gray-image.v1`); recorded times are moved onto the
    /// replay's clock by `shift_ns`.
    pub fn push_message(&mut self, bytes: &[u8], receive_ns: u64, shift_ns: i64) -> bool {
        let Ok((header, pixels)) = ImageHeader::decode(bytes) else {
            self.status.malformed_frames.fetch_add(1, Ordering::Relaxed);
            return false;
        };
        let device = (header.flags & 1 != 0).then(|| shifted_ns(header.exposure_mid_ns, shift_ns));
        let meta = FrameMeta {
            sequence: header.sequence,
            device_exposure_mid_ns: device,
            receive_ns,
            width: header.width,
            height: header.height,
            stride: header.stride,
        };
        self.push_frame(meta, pixels)
    }

    pub fn close(&self) {
        self.producer.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avi_ht_core::ring::{Consumer, ring};

    fn ingest(slots: usize) -> (CameraIngest, Consumer<CameraFrame>) {
        let (tx, rx) = ring(slots, || CameraFrame::with_capacity(4, 2));
        // 7 ms from mid-exposure to arrival when the device's stamp is unusable.
        (CameraIngest::new(4, 2, 7_000_000, tx, false), rx)
    }

    fn meta(device: Option<u64>, receive_ns: u64) -> FrameMeta {
        FrameMeta { sequence: 0, device_exposure_mid_ns: device, receive_ns, width: 4, height: 2, stride: 4 }
    }

    #[test]
    fn device_timestamps_are_used_only_while_monotonic_and_not_in_the_future() {
        let (mut c, _rx) = ingest(4);
        assert_eq!(c.exposure_time(Some(100_000_000), 108_000_000), (100_000_000, true));
        assert_eq!(c.exposure_time(Some(116_000_000), 124_000_000), (116_000_000, true));
        // Went backwards (driver reset its clock): the arrival time minus the delay.
        assert_eq!(c.exposure_time(Some(90_000_000), 141_000_000), (134_000_000, false));
        // After the arrival: impossible, not trusted.
        assert_eq!(c.exposure_time(Some(200_000_000), 158_000_000), (151_000_000, false));
        // No stamp at all.
        assert_eq!(c.exposure_time(None, 175_000_000), (168_000_000, false));
        // A good stamp after bad ones is used again.
        assert_eq!(c.exposure_time(Some(183_000_000), 191_000_000), (183_000_000, true));
        assert_eq!(c.status.rejected_timestamps.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn strided_rows_are_packed_and_wrong_sizes_counted() {
        let (mut c, rx) = ingest(4);
        // Stride 6: two bytes of padding per row that must not reach the slot.
        let pixels = [1, 2, 3, 4, 0xEE, 0xEE, 5, 6, 7, 8, 0xEE, 0xEE];
        assert!(c.push_frame(FrameMeta { stride: 6, ..meta(None, 10_000_000) }, &pixels));
        let f = rx.front().unwrap();
        assert_eq!(&f.pixels[..], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!((f.exposure_mid_ns, f.receive_ns, f.device_timestamp), (3_000_000, 10_000_000, false));
        // Another size, a stride shorter than a row, too few bytes: refused and counted.
        assert!(!c.push_frame(FrameMeta { width: 5, ..meta(None, 1) }, &[0; 10]));
        assert!(!c.push_frame(FrameMeta { stride: 3, ..meta(None, 1) }, &[0; 8]));
        assert!(!c.push_frame(meta(None, 1), &[0; 7]));
        assert_eq!(c.status.malformed_frames.load(Ordering::Relaxed), 3);
        assert_eq!(c.status.frames.load(Ordering::Relaxed), 1);
        // A recorded message that is not an image.
        assert!(!c.push_message(b"not an image", 1, 0));
        assert_eq!(c.status.malformed_frames.load(Ordering::Relaxed), 4);
    }

    #[test]
    fn a_full_ring_refuses_the_newest_frame_and_counts_it() {
        let (mut c, rx) = ingest(2);
        for k in 0..5u64 {
            c.push_frame(FrameMeta { sequence: k as u32, ..meta(None, 10_000_000 * (k + 1)) }, &[0; 8]);
        }
        // Live: the driver never waits; the two oldest are queued, the rest refused.
        assert_eq!(c.status.dropped_frames.load(Ordering::Relaxed), 3);
        assert_eq!(rx.front().unwrap().sequence, 0);
        assert_eq!(rx.len(), 2);
    }
}
