//! The camera preview for a live view (`publish.camera_preview_hz`; `docs/foxglove.md`, "Live
//! view"): the frames the tracker just used, at most this often, on one iceoryx2 service per
//! camera (`avi_ht_client::open_preview_service`). The daemon opens no network socket and links
//! no viewer: `avi-ht viewer`, another process, subscribes and serves Foxglove.
//!
//! It runs on the fusion thread after a frame's poses are out, so it adds nothing to their
//! latency (a frame already queued behind waits for it). Its cost there is one copy of each
//! previewed frame into a sample loaned from shared memory (allocated once, at start; 0.3 MB
//! per frame at 640 x 512).

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

use avi_ht_client::{CameraPreviewHeader, PREVIEW_LAYOUT_VERSION, ServiceError, create_node, open_preview_service};

use crate::frame::CameraFrame;

pub struct CameraPreview {
    cameras: Vec<CameraPort>,
    period_ns: u64,
    /// Previews that could not be loaned or sent (a viewer holding every sample): counted,
    /// never fatal.
    pub errors: u64,
    pub sent: u64,
    // Declared last: ports must drop before their node.
    _node: Node<ipc::Service>,
}

struct CameraPort {
    publisher: Publisher<ipc::Service, [u8], CameraPreviewHeader>,
    /// The exposure time of the last frame previewed; none yet: the next one goes.
    last_ns: Option<u64>,
    sequence: u64,
    len: usize,
}

impl CameraPreview {
    /// One preview service per camera of `sizes` (width, height), at most `rate_hz` frames a
    /// second each (above 0: the config refuses 0 and below, which means off).
    pub fn new(prefix: &str, sizes: &[(u32, u32)], rate_hz: f64) -> Result<CameraPreview, ServiceError> {
        let node = create_node("avi-htd-preview")?;
        let mut cameras = Vec::with_capacity(sizes.len());
        for (index, &(w, h)) in sizes.iter().enumerate() {
            let service = open_preview_service(&node, prefix, index)?;
            let len = w as usize * h as usize;
            let name = avi_ht_client::preview_service_name(prefix, index);
            let publisher = service
                .publisher_builder()
                .initial_max_slice_len(len)
                // Every frame of a camera is the same size: the samples are allocated once.
                .allocation_strategy(AllocationStrategy::Static)
                .create()
                .map_err(|e| match e {
                    iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                        ServiceError::PublisherTaken { name: name.clone() }
                    }
                    e => ServiceError::Port { name: name.clone(), port: "publisher", reason: format!("{e:?}") },
                })?;
            cameras.push(CameraPort { publisher, last_ns: None, sequence: 0, len });
        }
        Ok(CameraPreview { cameras, period_ns: (1e9 / rate_hz) as u64, errors: 0, sent: 0, _node: node })
    }

    /// Offers camera `index`'s frame: sent when the camera's last preview is a period older
    /// (by exposure time, so a fast replay previews as a live run would). Allocation-free.
    pub fn offer(&mut self, index: usize, frame: &CameraFrame) {
        let Some(port) = self.cameras.get_mut(index) else { return };
        if port.last_ns.is_some_and(|last| frame.exposure_mid_ns < last.saturating_add(self.period_ns)) {
            return;
        }
        let n = frame.width as usize * frame.height as usize;
        if n != port.len || frame.pixels.len() < n {
            self.errors += 1;
            return;
        }
        port.last_ns = Some(frame.exposure_mid_ns);
        let header = CameraPreviewHeader {
            layout_version: PREVIEW_LAYOUT_VERSION,
            camera_index: index as u32,
            width: frame.width,
            height: frame.height,
            capture_time_ns: frame.exposure_mid_ns,
            sequence: port.sequence,
        };
        let sent = port.publisher.loan_slice_uninit(n).map_err(|_| ()).and_then(|mut sample| {
            *sample.user_header_mut() = header;
            sample.write_from_slice(&frame.pixels[..n]).send().map_err(|_| ())
        });
        match sent {
            Ok(_) => {
                port.sequence += 1;
                self.sent += 1;
            }
            Err(()) => self.errors += 1,
        }
    }
}
