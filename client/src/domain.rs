//! The private iceoryx2 domain the daemon and its subscribers share (`docs/ipc.md`, "Who can
//! reach the poses"): one per user, which another local user can neither read, inject into,
//! nor deny.
//!
//! iceoryx2's default domain keeps its files in `/tmp/iceoryx2` (a user who creates that first
//! stops everyone else) and names its shared memory `/dev/shm/iox2_*` (predictable, so it can be
//! pre-created), with one world-writable management segment. Ours:
//! - **Directory**: `$AVI_HT_IPC_DIR`, else `$XDG_RUNTIME_DIR/avi-ht`, else `/tmp/avi-ht-<uid>`;
//!   created 0700, and refused unless it is a real directory owned by this user with no access
//!   for anyone else. iceoryx2's service and node files live under it.
//! - **Prefix**: every shared-memory name starts with `avht<token>_`, where the token is 64
//!   random bits kept in `<directory>/domain` (0600). Nobody else can read it, so nobody else
//!   can name our segments before they exist; once they exist they are 0600 (iceoryx2's own
//!   permissions), except the management segment, which iceoryx2 makes world-writable and
//!   [`restrict_management_segment`] makes 0600.
//! - **Timeout**: node and service creation wait at most `CREATION_TIMEOUT`.
//!
//! The Python client (`client/python/avi_ht_pose.py`) does the same, step for step.

use std::io::{Read, Write};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use iceoryx2::prelude::*;

/// Overrides where the domain lives (tests; a headset without a login session).
pub const DIR_ENV: &str = "AVI_HT_IPC_DIR";
/// The file that holds the domain's token, in the domain directory.
pub const TOKEN_FILE: &str = "domain";
/// The longest node or service creation waits for another process's half-made resources.
pub const CREATION_TIMEOUT: Duration = Duration::from_secs(1);
const TOKEN_HEX_LEN: usize = 16;

/// Why the private domain cannot be used.
#[derive(Debug, Clone, thiserror::Error)]
pub enum DomainError {
    #[error(
        "the IPC directory {path} is not private to this user: {problem} (remove it, or set {DIR_ENV} to a directory \
         only you can use)"
    )]
    NotPrivate { path: String, problem: String },
    #[error("the IPC directory {path}: {problem}")]
    Io { path: String, problem: String },
    #[error("iceoryx2 refused the domain's settings: {0}")]
    Config(String),
}

/// The domain's directory, token and iceoryx2 config.
#[derive(Debug, Clone)]
pub struct Domain {
    pub dir: PathBuf,
    /// The shared-memory name prefix (`avht<token>_`).
    pub prefix: String,
    pub config: iceoryx2::config::Config,
}

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Where the domain lives for this process (see the module documentation).
pub fn domain_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os(DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    if let Some(runtime) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        return PathBuf::from(runtime).join("avi-ht");
    }
    PathBuf::from(format!("/tmp/avi-ht-{}", euid()))
}

/// The process's domain, resolved once (every node of the process uses the same).
pub fn domain() -> Result<&'static Domain, DomainError> {
    static DOMAIN: OnceLock<Result<Domain, DomainError>> = OnceLock::new();
    DOMAIN.get_or_init(|| Domain::open(&domain_dir())).as_ref().map_err(Clone::clone)
}

fn io(path: &Path, e: impl std::fmt::Display) -> DomainError {
    DomainError::Io { path: path.display().to_string(), problem: e.to_string() }
}

/// Fails unless `path` (not followed if a link) is owned by this user and closed to others.
fn check_private(path: &Path, want_dir: bool) -> Result<(), DomainError> {
    let meta = std::fs::symlink_metadata(path).map_err(|e| io(path, e))?;
    let not_private = |problem: String| DomainError::NotPrivate { path: path.display().to_string(), problem };
    if want_dir && !meta.file_type().is_dir() {
        return Err(not_private("it is not a directory".into()));
    }
    if !want_dir && !meta.file_type().is_file() {
        return Err(not_private("it is not a regular file".into()));
    }
    if meta.uid() != euid() {
        return Err(not_private(format!("it belongs to uid {}, not {}", meta.uid(), euid())));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(not_private(format!("its mode is {mode:o}; others may use it")));
    }
    Ok(())
}

/// Reads the token, or makes one: written to a temporary file and linked into place, so that
/// of two processes starting at once one token wins and neither reads half a file.
fn token(dir: &Path) -> Result<String, DomainError> {
    let path = dir.join(TOKEN_FILE);
    if !path.exists() {
        let mut bytes = [0u8; TOKEN_HEX_LEN / 2];
        std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut bytes)).map_err(|e| io(&path, e))?;
        let fresh: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let temporary = dir.join(format!(".{TOKEN_FILE}.{}", std::process::id()));
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&temporary)
            .map_err(|e| io(&temporary, e))?;
        file.write_all(fresh.as_bytes()).map_err(|e| io(&temporary, e))?;
        drop(file);
        let linked = std::fs::hard_link(&temporary, &path);
        std::fs::remove_file(&temporary).ok();
        match linked {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(io(&path, e)),
        }
    }
    check_private(&path, false)?;
    let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
    let text = text.trim();
    if text.len() != TOKEN_HEX_LEN || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(io(&path, format!("holds {text:?}, not {TOKEN_HEX_LEN} hex digits")));
    }
    Ok(text.to_string())
}

impl Domain {
    /// Opens (or sets up) the domain in `dir`.
    pub fn open(dir: &Path) -> Result<Domain, DomainError> {
        match std::fs::DirBuilder::new().mode(0o700).create(dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(io(dir, e)),
        }
        check_private(dir, true)?;
        let token = token(dir)?;
        let prefix = format!("avht{token}_");
        let mut config = iceoryx2::config::Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| DomainError::Config(format!("{e:?}")))?;
        let root = format!("{}/iceoryx2/", dir.display());
        let root = iceoryx2::prelude::Path::new(root.as_bytes()).map_err(|e| DomainError::Config(format!("{e:?}")))?;
        config.global.set_root_path(&root);
        config.global.creation_timeout = CREATION_TIMEOUT;
        Ok(Domain { dir: dir.to_path_buf(), prefix, config })
    }
}

/// Makes the domain's management segments (`/dev/shm/<prefix>*global_mgmt`, world-writable as
/// iceoryx2 creates them) readable and writable by this user only. Run after creating a node.
/// A segment of ours that cannot be restricted is an error; one of another user's would mean
/// the token leaked, and is an error too.
pub fn restrict_management_segment(domain: &Domain) -> Result<(), DomainError> {
    let shm = Path::new("/dev/shm");
    let entries = std::fs::read_dir(shm).map_err(|e| io(shm, e))?;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(&domain.prefix) && name.ends_with("global_mgmt")) {
            continue;
        }
        let path = entry.path();
        let meta = std::fs::symlink_metadata(&path).map_err(|e| io(&path, e))?;
        if meta.uid() != euid() {
            return Err(DomainError::NotPrivate {
                path: path.display().to_string(),
                problem: format!("it belongs to uid {}: another user knows this domain's token", meta.uid()),
            });
        }
        if meta.permissions().mode() & 0o077 != 0 {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).map_err(|e| io(&path, e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_is_private_and_its_token_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d");
        let first = Domain::open(&path).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        let token_mode = std::fs::metadata(path.join(TOKEN_FILE)).unwrap().permissions().mode() & 0o777;
        assert_eq!(token_mode, 0o600);
        assert!(first.prefix.starts_with("avht") && first.prefix.len() == 4 + TOKEN_HEX_LEN + 1, "{}", first.prefix);
        assert_eq!(Domain::open(&path).unwrap().prefix, first.prefix, "the same token on the next open");
        let other = Domain::open(&dir.path().join("e")).unwrap();
        assert_ne!(other.prefix, first.prefix, "each domain its own token");
    }

    #[test]
    fn a_directory_others_may_use_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let open = dir.path().join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = Domain::open(&open).unwrap_err().to_string();
        assert!(e.contains("not private") && e.contains("777"), "{e}");
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(dir.path(), &link).unwrap();
        let e = Domain::open(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        let bad_token = dir.path().join("bad-token");
        Domain::open(&bad_token).unwrap();
        std::fs::write(bad_token.join(TOKEN_FILE), "guessable").unwrap();
        let e = Domain::open(&bad_token).unwrap_err().to_string();
        assert!(e.contains("hex digits"), "{e}");
    }
}
