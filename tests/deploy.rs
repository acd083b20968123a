//! The files in deploy/ agree with the code: the unit keeps iceoryx2's shared memory visible,
//! the udev rules match the glove's USB identity, and the configs parse.

use std::path::{Path, PathBuf};

use avi_ht_drivers::glove::protocol::{PRODUCT_ID, VENDOR_ID};
use avi_htd::daemon::Config;

fn deploy(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy").join(name)
}

fn unit_settings() -> Vec<(String, String)> {
    std::fs::read_to_string(deploy("avi-htd.service"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('['))
        .filter_map(|l| l.split_once('=').map(|(k, v)| (k.trim().to_string(), v.trim().to_string())))
        .collect()
}

#[test]
fn the_unit_is_notify_with_a_watchdog_and_keeps_shared_memory_visible() {
    let s = unit_settings();
    let get = |k: &str| s.iter().find(|(key, _)| key == k).map(|(_, v)| v.as_str());
    assert_eq!(get("Type"), Some("notify"));
    assert!(get("WatchdogSec").is_some());
    assert_eq!(get("RemoveIPC"), Some("no"));
    for forbidden in ["PrivateTmp", "DynamicUser", "User", "PrivateIPC"] {
        assert!(get(forbidden).is_none(), "{forbidden}= hides or removes iceoryx2's shared memory");
    }
    assert!(get("ExecStart").unwrap().contains("avi-htd --config"));
}

#[test]
fn the_unit_passes_systemd_analyze_where_systemd_is_installed() {
    let Ok(out) = std::process::Command::new("systemd-analyze").arg("--version").output() else {
        eprintln!("systemd-analyze not installed: skipped");
        return;
    };
    assert!(out.status.success());
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("unit");
    std::fs::create_dir_all(&dir).unwrap();
    let unit = std::fs::read_to_string(deploy("avi-htd.service"))
        .unwrap()
        .replace("%h/.local/bin/avi-htd", env!("CARGO_BIN_EXE_avi-htd"));
    std::fs::write(dir.join("avi-htd.service"), unit).unwrap();
    let out =
        std::process::Command::new("systemd-analyze").arg("verify").arg(dir.join("avi-htd.service")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_udev_rules_match_the_glove_usb_identity() {
    let rules = std::fs::read_to_string(deploy("70-avi-ht.rules")).unwrap();
    let active: Vec<&str> = rules.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#')).collect();
    assert_eq!(active.len(), 2, "one rule for hidraw, one for the USB node");
    for rule in active {
        assert!(rule.contains(&format!("{{idVendor}}==\"{VENDOR_ID:04x}\"")), "{rule}");
        assert!(rule.contains(&format!("{{idProduct}}==\"{PRODUCT_ID:04x}\"")), "{rule}");
        // The seat's user only: no group, nothing for others (issue 25: plugdev could read the
        // IMU stream and turn streaming off).
        assert!(rule.contains("TAG+=\"uaccess\"") && rule.contains("MODE=\"0600\""), "{rule}");
        assert!(!rule.contains("GROUP="), "{rule}");
    }
}

#[test]
fn the_deploy_configs_parse() {
    for name in ["avi-htd.toml", "replay-demo.toml"] {
        let config = Config::load(&deploy(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(config.hands(), [avi_ht_client::Hand::Right], "{name}");
    }
}
