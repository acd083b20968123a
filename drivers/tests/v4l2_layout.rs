//! The V4L2 structs and ioctl numbers in `camera::v4l2` are the kernel's: compile a C program
//! against this machine's `linux/videodev2.h` that prints sizes, offsets, ioctl numbers and flag
//! values, and compare with the Rust side. Then the pure parts of the driver: timestamps,
//! capability and format checks.

use std::mem::{offset_of, size_of};
use std::process::Command;

use avi_ht_drivers::camera::v4l2::*;

/// (C expression, Rust value).
fn rust_values() -> Vec<(&'static str, u64)> {
    vec![
        ("sizeof(struct v4l2_capability)", size_of::<Capability>() as u64),
        ("offsetof(struct v4l2_capability, capabilities)", offset_of!(Capability, capabilities) as u64),
        ("offsetof(struct v4l2_capability, device_caps)", offset_of!(Capability, device_caps) as u64),
        ("sizeof(struct v4l2_pix_format)", size_of::<PixFormat>() as u64),
        ("offsetof(struct v4l2_pix_format, pixelformat)", offset_of!(PixFormat, pixelformat) as u64),
        ("offsetof(struct v4l2_pix_format, bytesperline)", offset_of!(PixFormat, bytesperline) as u64),
        ("offsetof(struct v4l2_pix_format, sizeimage)", offset_of!(PixFormat, sizeimage) as u64),
        ("sizeof(struct v4l2_format)", size_of::<Format>() as u64),
        ("offsetof(struct v4l2_format, fmt)", offset_of!(Format, fmt) as u64),
        ("sizeof(struct v4l2_requestbuffers)", size_of::<RequestBuffers>() as u64),
        ("sizeof(struct v4l2_buffer)", size_of::<Buffer>() as u64),
        ("offsetof(struct v4l2_buffer, flags)", offset_of!(Buffer, flags) as u64),
        ("offsetof(struct v4l2_buffer, timestamp)", offset_of!(Buffer, timestamp) as u64),
        ("offsetof(struct v4l2_buffer, sequence)", offset_of!(Buffer, sequence) as u64),
        ("offsetof(struct v4l2_buffer, memory)", offset_of!(Buffer, memory) as u64),
        ("offsetof(struct v4l2_buffer, m)", offset_of!(Buffer, m) as u64),
        ("offsetof(struct v4l2_buffer, length)", offset_of!(Buffer, length) as u64),
        ("offsetof(struct v4l2_buffer, request_fd)", offset_of!(Buffer, request_fd) as u64),
        ("sizeof(struct v4l2_streamparm)", size_of::<StreamParm>() as u64),
        ("offsetof(struct v4l2_streamparm, parm)", offset_of!(StreamParm, parm) as u64),
        ("sizeof(struct v4l2_captureparm)", size_of::<CaptureParm>() as u64),
        ("offsetof(struct v4l2_captureparm, timeperframe)", offset_of!(CaptureParm, timeperframe) as u64),
        ("VIDIOC_QUERYCAP", VIDIOC_QUERYCAP as u64),
        ("VIDIOC_S_FMT", VIDIOC_S_FMT as u64),
        ("VIDIOC_REQBUFS", VIDIOC_REQBUFS as u64),
        ("VIDIOC_QUERYBUF", VIDIOC_QUERYBUF as u64),
        ("VIDIOC_QBUF", VIDIOC_QBUF as u64),
        ("VIDIOC_DQBUF", VIDIOC_DQBUF as u64),
        ("VIDIOC_STREAMON", VIDIOC_STREAMON as u64),
        ("VIDIOC_STREAMOFF", VIDIOC_STREAMOFF as u64),
        ("VIDIOC_S_PARM", VIDIOC_S_PARM as u64),
        ("V4L2_BUF_TYPE_VIDEO_CAPTURE", BUF_TYPE_VIDEO_CAPTURE as u64),
        ("V4L2_MEMORY_MMAP", MEMORY_MMAP as u64),
        ("V4L2_FIELD_NONE", FIELD_NONE as u64),
        ("V4L2_CAP_VIDEO_CAPTURE", CAP_VIDEO_CAPTURE as u64),
        ("V4L2_CAP_STREAMING", CAP_STREAMING as u64),
        ("V4L2_CAP_DEVICE_CAPS", CAP_DEVICE_CAPS as u64),
        ("V4L2_BUF_FLAG_TIMESTAMP_MASK", BUF_FLAG_TIMESTAMP_MASK as u64),
        ("V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC", BUF_FLAG_TIMESTAMP_MONOTONIC as u64),
        ("V4L2_BUF_FLAG_TSTAMP_SRC_MASK", BUF_FLAG_TSTAMP_SRC_MASK as u64),
        ("V4L2_BUF_FLAG_TSTAMP_SRC_SOE", BUF_FLAG_TSTAMP_SRC_SOE as u64),
        ("V4L2_BUF_FLAG_ERROR", BUF_FLAG_ERROR as u64),
        ("V4L2_PIX_FMT_GREY", PIX_FMT_GREY as u64),
    ]
}

#[test]
fn structs_ioctls_and_flags_match_the_kernel_header() {
    let values = rust_values();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let mut c =
        String::from("#include <stdio.h>\n#include <stddef.h>\n#include <linux/videodev2.h>\nint main(void) {\n");
    for (expr, _) in &values {
        c.push_str(&format!("printf(\"%llu\\n\", (unsigned long long)({expr}));\n"));
    }
    c.push_str("return 0; }\n");
    std::fs::write(dir.join("v4l2.c"), c).unwrap();
    let exe = dir.join("v4l2");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args(["-std=gnu11", "-Wall", "-Werror"])
        .arg(dir.join("v4l2.c"))
        .arg("-o")
        .arg(&exe)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}`: {e}"));
    assert!(status.success(), "linux/videodev2.h did not compile (linux-libc-dev installed?)");
    let out = String::from_utf8(Command::new(&exe).output().unwrap().stdout).unwrap();
    let kernel: Vec<u64> = out.lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(kernel.len(), values.len());
    for ((expr, ours), theirs) in values.iter().zip(kernel) {
        assert_eq!(*ours, theirs, "{expr}");
    }
}

fn tv(sec: i64, usec: i64) -> libc::timeval {
    libc::timeval { tv_sec: sec as libc::time_t, tv_usec: usec as libc::suseconds_t }
}

#[test]
fn only_monotonic_buffer_timestamps_are_used_and_their_source_is_kept() {
    let mono = BUF_FLAG_TIMESTAMP_MONOTONIC;
    assert_eq!(buffer_timestamp(mono | BUF_FLAG_TSTAMP_SRC_SOE, tv(12, 345_678)), Some((12_345_678_000, true)));
    // End-of-frame source (EOF = 0).
    assert_eq!(buffer_timestamp(mono, tv(1, 0)), Some((1_000_000_000, false)));
    // Unknown clock (0) and copied timestamps (0x4000) are not monotonic host time.
    assert_eq!(buffer_timestamp(BUF_FLAG_TSTAMP_SRC_SOE, tv(12, 0)), None);
    assert_eq!(buffer_timestamp(0x4000, tv(12, 0)), None);
    assert_eq!(buffer_timestamp(mono, tv(-1, 0)), None);
}

fn capability(capabilities: u32, device_caps: u32) -> Capability {
    Capability {
        driver: [0; 16],
        card: [0; 32],
        bus_info: [0; 32],
        version: 0,
        capabilities,
        device_caps,
        reserved: [0; 3],
    }
}

#[test]
fn capabilities_must_offer_streaming_capture() {
    assert!(check_capability(&capability(CAP_VIDEO_CAPTURE | CAP_STREAMING, 0)).is_ok());
    // With DEVICE_CAPS set, the device's own caps decide (a node of a multi-function driver).
    let node = capability(CAP_DEVICE_CAPS | CAP_VIDEO_CAPTURE | CAP_STREAMING, CAP_VIDEO_CAPTURE);
    assert_eq!(check_capability(&node).unwrap_err(), "no streaming I/O");
    assert_eq!(check_capability(&capability(CAP_STREAMING, 0)).unwrap_err(), "not a video capture device");
}

fn pix(width: u32, height: u32, pixelformat: u32, bytesperline: u32) -> PixFormat {
    PixFormat {
        width,
        height,
        pixelformat,
        field: FIELD_NONE,
        bytesperline,
        sizeimage: bytesperline * height,
        colorspace: 0,
        priv_: 0,
        flags: 0,
        ycbcr_enc: 0,
        quantization: 0,
        xfer_func: 0,
    }
}

#[test]
fn the_format_must_be_the_rigs_size_in_grey() {
    assert!(check_format(&pix(640, 512, PIX_FMT_GREY, 640), 640, 512).is_ok());
    assert!(check_format(&pix(640, 512, PIX_FMT_GREY, 704), 640, 512).is_ok(), "padded rows are fine");
    let yuyv = u32::from_le_bytes(*b"YUYV");
    assert!(check_format(&pix(640, 512, yuyv, 1280), 640, 512).unwrap_err().contains("\"YUYV\", not GREY"));
    assert!(check_format(&pix(640, 480, PIX_FMT_GREY, 640), 640, 512).unwrap_err().contains("640x480"));
    assert!(check_format(&pix(640, 512, PIX_FMT_GREY, 600), 640, 512).unwrap_err().contains("bytes per line"));
}
