//! The systemd notification protocol (sd_notify), spoken directly: one datagram per message to
//! the socket in $NOTIFY_SOCKET. Without that variable (not started by systemd) it does nothing.

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

pub struct Notify {
    socket: Option<(UnixDatagram, String)>,
    /// Half the watchdog period systemd asked for ($WATCHDOG_USEC), if any.
    watchdog_every: Option<Duration>,
    last_watchdog: Instant,
}

impl Notify {
    pub fn from_env() -> Self {
        let socket = std::env::var("NOTIFY_SOCKET").ok().and_then(|path| {
            // An abstract socket is named with a leading '@'.
            let path = if let Some(rest) = path.strip_prefix('@') { format!("\0{rest}") } else { path };
            UnixDatagram::unbound().ok().map(|s| (s, path))
        });
        let watchdog_every = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .map(|us| Duration::from_micros(us / 2));
        Notify { socket, watchdog_every, last_watchdog: Instant::now() }
    }

    fn send(&self, message: &str) {
        if let Some((socket, path)) = &self.socket {
            let sent = if let Some(name) = path.strip_prefix('\0') {
                use std::os::linux::net::SocketAddrExt;
                std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
                    .and_then(|addr| socket.send_to_addr(message.as_bytes(), &addr))
            } else {
                socket.send_to(message.as_bytes(), path)
            };
            if let Err(e) = sent {
                tracing::warn!("sd_notify {message:?} failed: {e}");
            }
        }
    }

    pub fn ready(&self) {
        self.send("READY=1");
    }

    pub fn status(&self, text: &str) {
        self.send(&format!("STATUS={text}"));
    }

    pub fn stopping(&self) {
        self.send("STOPPING=1");
    }

    /// Call from the fusion loop: pets the watchdog at half its period. Cheap when not due.
    pub fn watchdog(&mut self) {
        if let Some(every) = self.watchdog_every
            && self.last_watchdog.elapsed() >= every
        {
            self.last_watchdog = Instant::now();
            self.send("WATCHDOG=1");
        }
    }
}
