//! A V4L2 capture camera: 8-bit grey (GREY) at the rig's size and rate, memory-mapped streaming.
//! Spoken through the kernel's ioctls directly (the structs below mirror `linux/videodev2.h`;
//! `drivers/tests/v4l2_layout.rs` compiles the header and checks every size and offset).
//!
//! Timestamps: a buffer's timestamp is used only when the driver flags it CLOCK_MONOTONIC; its
//! source (start of exposure or end of frame) is passed on, and the daemon checks monotonicity.

use std::ffi::CString;
use std::time::Duration;

use crate::link::{CameraConnector, CameraLink, FrameInfo, LinkError};

// ---- the kernel ABI (x86_64 / aarch64 Linux) -------------------------------------------------

const IOC_WRITE: u32 = 1;
const IOC_READ: u32 = 2;

/// `_IOC(dir, 'V', nr, size)`.
pub const fn ioc(dir: u32, nr: u32, size: usize) -> libc::c_ulong {
    ((dir << 30) | ((size as u32) << 16) | ((b'V' as u32) << 8) | nr) as libc::c_ulong
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Capability {
    pub driver: [u8; 16],
    pub card: [u8; 32],
    pub bus_info: [u8; 32],
    pub version: u32,
    pub capabilities: u32,
    pub device_caps: u32,
    pub reserved: [u32; 3],
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PixFormat {
    pub width: u32,
    pub height: u32,
    pub pixelformat: u32,
    pub field: u32,
    pub bytesperline: u32,
    pub sizeimage: u32,
    pub colorspace: u32,
    pub priv_: u32,
    pub flags: u32,
    pub ycbcr_enc: u32,
    pub quantization: u32,
    pub xfer_func: u32,
}

/// `struct v4l2_format`: the union is 200 bytes, 8-aligned (it holds pointers).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Format {
    pub type_: u32,
    pub fmt: FormatUnion,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub union FormatUnion {
    pub pix: PixFormat,
    pub raw_data: [u8; 200],
    _align: [u64; 25],
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct RequestBuffers {
    pub count: u32,
    pub type_: u32,
    pub memory: u32,
    pub capabilities: u32,
    pub flags: u8,
    pub reserved: [u8; 3],
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Timecode {
    pub type_: u32,
    pub flags: u32,
    pub frames: u8,
    pub seconds: u8,
    pub minutes: u8,
    pub hours: u8,
    pub userbits: [u8; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub union BufferM {
    pub offset: u32,
    pub userptr: libc::c_ulong,
    pub fd: i32,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct Buffer {
    pub index: u32,
    pub type_: u32,
    pub bytesused: u32,
    pub flags: u32,
    pub field: u32,
    pub timestamp: libc::timeval,
    pub timecode: Timecode,
    pub sequence: u32,
    pub memory: u32,
    pub m: BufferM,
    pub length: u32,
    pub reserved2: u32,
    pub request_fd: i32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Fract {
    pub numerator: u32,
    pub denominator: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct CaptureParm {
    pub capability: u32,
    pub capturemode: u32,
    pub timeperframe: Fract,
    pub extendedmode: u32,
    pub readbuffers: u32,
    pub reserved: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub struct StreamParm {
    pub type_: u32,
    pub parm: StreamParmUnion,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub union StreamParmUnion {
    pub capture: CaptureParm,
    pub raw_data: [u8; 200],
}

pub const VIDIOC_QUERYCAP: libc::c_ulong = ioc(IOC_READ, 0, std::mem::size_of::<Capability>());
pub const VIDIOC_S_FMT: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 5, std::mem::size_of::<Format>());
pub const VIDIOC_REQBUFS: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 8, std::mem::size_of::<RequestBuffers>());
pub const VIDIOC_QUERYBUF: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 9, std::mem::size_of::<Buffer>());
pub const VIDIOC_QBUF: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 15, std::mem::size_of::<Buffer>());
pub const VIDIOC_DQBUF: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 17, std::mem::size_of::<Buffer>());
pub const VIDIOC_STREAMON: libc::c_ulong = ioc(IOC_WRITE, 18, std::mem::size_of::<i32>());
pub const VIDIOC_STREAMOFF: libc::c_ulong = ioc(IOC_WRITE, 19, std::mem::size_of::<i32>());
pub const VIDIOC_S_PARM: libc::c_ulong = ioc(IOC_READ | IOC_WRITE, 22, std::mem::size_of::<StreamParm>());

pub const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
pub const MEMORY_MMAP: u32 = 1;
pub const FIELD_NONE: u32 = 1;
pub const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
pub const CAP_STREAMING: u32 = 0x0400_0000;
pub const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
pub const BUF_FLAG_TIMESTAMP_MASK: u32 = 0x0000_e000;
pub const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
pub const BUF_FLAG_TSTAMP_SRC_MASK: u32 = 0x0007_0000;
pub const BUF_FLAG_TSTAMP_SRC_SOE: u32 = 0x0001_0000;
pub const BUF_FLAG_ERROR: u32 = 0x0000_0040;
pub const PIX_FMT_GREY: u32 = u32::from_le_bytes(*b"GREY");

/// Buffers queued to the driver: enough to ride out one late fusion-thread wake-up.
const BUFFERS: u32 = 4;

/// The frame's timestamp if it is usable: (ns, is start of exposure) when the driver flags
/// it CLOCK_MONOTONIC, else None.
pub fn buffer_timestamp(flags: u32, timestamp: libc::timeval) -> Option<(u64, bool)> {
    if flags & BUF_FLAG_TIMESTAMP_MASK != BUF_FLAG_TIMESTAMP_MONOTONIC || timestamp.tv_sec < 0 {
        return None;
    }
    let ns = timestamp.tv_sec as u64 * 1_000_000_000 + timestamp.tv_usec.max(0) as u64 * 1000;
    Some((ns, flags & BUF_FLAG_TSTAMP_SRC_MASK == BUF_FLAG_TSTAMP_SRC_SOE))
}

/// Checks what QUERYCAP says: a streaming capture device.
pub fn check_capability(cap: &Capability) -> Result<(), String> {
    let caps = if cap.capabilities & CAP_DEVICE_CAPS != 0 { cap.device_caps } else { cap.capabilities };
    if caps & CAP_VIDEO_CAPTURE == 0 {
        return Err("not a video capture device".into());
    }
    if caps & CAP_STREAMING == 0 {
        return Err("no streaming I/O".into());
    }
    Ok(())
}

/// Checks what S_FMT settled on: exactly the size asked for, in GREY.
pub fn check_format(pix: &PixFormat, width: u32, height: u32) -> Result<(), String> {
    if pix.pixelformat != PIX_FMT_GREY {
        let f = pix.pixelformat.to_le_bytes();
        return Err(format!("the driver offers pixel format {:?}, not GREY", String::from_utf8_lossy(&f)));
    }
    if pix.width != width || pix.height != height {
        return Err(format!(
            "the driver offers {}x{}, the rig calibration says {width}x{height}",
            pix.width, pix.height
        ));
    }
    if pix.bytesperline < width {
        return Err(format!("bytes per line {} < width {width}", pix.bytesperline));
    }
    Ok(())
}

// ---- the device --------------------------------------------------------------------------------

pub struct V4l2Connector {
    path: String,
    width: u32,
    height: u32,
    frame_rate_hz: f64,
}

impl V4l2Connector {
    pub fn new(path: &str, width: u32, height: u32, frame_rate_hz: f64) -> Self {
        V4l2Connector { path: path.to_string(), width, height, frame_rate_hz }
    }
}

impl CameraConnector for V4l2Connector {
    fn connect(&mut self) -> Result<Box<dyn CameraLink>, LinkError> {
        Ok(Box::new(V4l2Camera::open(&self.path, self.width, self.height, self.frame_rate_hz)?))
    }

    fn describe(&self) -> String {
        self.path.clone()
    }
}

struct Mapping {
    ptr: *mut libc::c_void,
    len: usize,
}

pub struct V4l2Camera {
    fd: libc::c_int,
    path: String,
    maps: Vec<Mapping>,
    stride: u32,
    width: u32,
    height: u32,
}

// SAFETY: the fd and the mappings belong to this value alone; it is used from one thread at a time.
unsafe impl Send for V4l2Camera {}

fn errno_error(path: &str, what: &str) -> LinkError {
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::ENOENT) | Some(libc::ENODEV) | Some(libc::ENXIO) => LinkError::NotFound(format!("{path}: {e}")),
        Some(libc::EACCES) | Some(libc::EPERM) => LinkError::Permission(path.to_string()),
        _ => LinkError::Lost(format!("{path}: {what}: {e}")),
    }
}

/// ioctl retried on EINTR.
fn xioctl<T>(fd: libc::c_int, request: libc::c_ulong, arg: &mut T) -> libc::c_int {
    loop {
        // SAFETY: `arg` is a live, correctly sized struct for `request` (sizes encoded in it).
        let r = unsafe { libc::ioctl(fd, request as _, arg as *mut T) };
        if r == -1 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
            continue;
        }
        return r;
    }
}

impl V4l2Camera {
    pub fn open(path: &str, width: u32, height: u32, frame_rate_hz: f64) -> Result<Self, LinkError> {
        let c_path = CString::new(path).map_err(|_| LinkError::Unusable(format!("bad device path {path:?}")))?;
        // SAFETY: a valid C string; the fd is owned by the returned value (closed in Drop).
        let fd = unsafe { libc::open(c_path.as_ptr(), libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC) };
        if fd < 0 {
            return Err(errno_error(path, "open"));
        }
        let mut camera = V4l2Camera { fd, path: path.to_string(), maps: Vec::new(), stride: width, width, height };
        camera.setup(frame_rate_hz)?;
        Ok(camera)
    }

    fn setup(&mut self, frame_rate_hz: f64) -> Result<(), LinkError> {
        let (fd, path) = (self.fd, self.path.clone());
        // SAFETY (all zeroed structs below): plain C structs for which all-zero is valid.
        let mut cap: Capability = unsafe { std::mem::zeroed() };
        if xioctl(fd, VIDIOC_QUERYCAP, &mut cap) < 0 {
            return Err(errno_error(&path, "VIDIOC_QUERYCAP"));
        }
        check_capability(&cap).map_err(|e| LinkError::Unusable(format!("{path}: {e}")))?;
        let mut format: Format = unsafe { std::mem::zeroed() };
        format.type_ = BUF_TYPE_VIDEO_CAPTURE;
        format.fmt.pix = PixFormat {
            width: self.width,
            height: self.height,
            pixelformat: PIX_FMT_GREY,
            field: FIELD_NONE,
            ..unsafe { std::mem::zeroed() }
        };
        if xioctl(fd, VIDIOC_S_FMT, &mut format) < 0 {
            return Err(errno_error(&path, "VIDIOC_S_FMT"));
        }
        // SAFETY: S_FMT with a capture type fills the pix member.
        let pix = unsafe { format.fmt.pix };
        check_format(&pix, self.width, self.height).map_err(|e| LinkError::Unusable(format!("{path}: {e}")))?;
        self.stride = pix.bytesperline;
        let mut parm: StreamParm = unsafe { std::mem::zeroed() };
        parm.type_ = BUF_TYPE_VIDEO_CAPTURE;
        parm.parm.capture.timeperframe =
            Fract { numerator: 1000, denominator: (frame_rate_hz * 1000.0).round() as u32 };
        // Not every driver can set the rate; the frame times tell the truth either way.
        let _ = xioctl(fd, VIDIOC_S_PARM, &mut parm);
        let mut req = RequestBuffers {
            count: BUFFERS,
            type_: BUF_TYPE_VIDEO_CAPTURE,
            memory: MEMORY_MMAP,
            capabilities: 0,
            flags: 0,
            reserved: [0; 3],
        };
        if xioctl(fd, VIDIOC_REQBUFS, &mut req) < 0 {
            return Err(errno_error(&path, "VIDIOC_REQBUFS"));
        }
        if req.count < 2 {
            return Err(LinkError::Unusable(format!("{path}: the driver gave {} buffers", req.count)));
        }
        for index in 0..req.count {
            let mut buf = empty_buffer(index);
            if xioctl(fd, VIDIOC_QUERYBUF, &mut buf) < 0 {
                return Err(errno_error(&path, "VIDIOC_QUERYBUF"));
            }
            // SAFETY: mapping the driver's buffer at the offset it gave; unmapped in Drop.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    buf.length as usize,
                    libc::PROT_READ,
                    libc::MAP_SHARED,
                    fd,
                    buf.m.offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(errno_error(&path, "mmap"));
            }
            self.maps.push(Mapping { ptr, len: buf.length as usize });
            if xioctl(fd, VIDIOC_QBUF, &mut buf) < 0 {
                return Err(errno_error(&path, "VIDIOC_QBUF"));
            }
        }
        let mut kind = BUF_TYPE_VIDEO_CAPTURE as i32;
        if xioctl(fd, VIDIOC_STREAMON, &mut kind) < 0 {
            return Err(errno_error(&path, "VIDIOC_STREAMON"));
        }
        Ok(())
    }
}

fn empty_buffer(index: u32) -> Buffer {
    // SAFETY: all-zero is a valid v4l2_buffer.
    let mut buf: Buffer = unsafe { std::mem::zeroed() };
    buf.index = index;
    buf.type_ = BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = MEMORY_MMAP;
    buf
}

impl CameraLink for V4l2Camera {
    fn next_frame(&mut self, timeout: Duration, f: &mut dyn FnMut(&FrameInfo, &[u8])) -> Result<bool, LinkError> {
        let mut pfd = libc::pollfd { fd: self.fd, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, timeout.as_millis().min(i32::MAX as u128) as i32) };
        if r < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                return Ok(false);
            }
            return Err(errno_error(&self.path, "poll"));
        }
        if r == 0 {
            return Ok(false);
        }
        if pfd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 && pfd.revents & libc::POLLIN == 0 {
            return Err(LinkError::Lost(format!("{}: device error or unplugged", self.path)));
        }
        let mut buf = empty_buffer(0);
        if xioctl(self.fd, VIDIOC_DQBUF, &mut buf) < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::EAGAIN) {
                return Ok(false);
            }
            return Err(errno_error(&self.path, "VIDIOC_DQBUF"));
        }
        let delivered = (|| {
            let map = self.maps.get(buf.index as usize)?;
            if buf.flags & BUF_FLAG_ERROR != 0 {
                return None; // a corrupted frame: requeue it, do not deliver
            }
            let used = (buf.bytesused as usize).min(map.len);
            // SAFETY: the buffer is dequeued (ours until QBUF) and mapped for `map.len` bytes.
            let pixels = unsafe { std::slice::from_raw_parts(map.ptr as *const u8, used) };
            let stamp = buffer_timestamp(buf.flags, buf.timestamp);
            let info = FrameInfo {
                sequence: buf.sequence,
                monotonic_timestamp_ns: stamp.map(|s| s.0),
                timestamp_is_start_of_exposure: stamp.is_some_and(|s| s.1),
                width: self.width,
                height: self.height,
                stride: self.stride,
            };
            f(&info, pixels);
            Some(())
        })();
        let _ = delivered;
        if xioctl(self.fd, VIDIOC_QBUF, &mut buf) < 0 {
            return Err(errno_error(&self.path, "VIDIOC_QBUF"));
        }
        Ok(true)
    }
}

impl Drop for V4l2Camera {
    fn drop(&mut self) {
        let mut kind = BUF_TYPE_VIDEO_CAPTURE as i32;
        let _ = xioctl(self.fd, VIDIOC_STREAMOFF, &mut kind);
        for m in &self.maps {
            // SAFETY: unmapping what `setup` mapped, once.
            unsafe { libc::munmap(m.ptr, m.len) };
        }
        // SAFETY: our fd, closed once.
        unsafe { libc::close(self.fd) };
    }
}
