//! `avi-ht-watch`'s command line (clap): the same flags as the Python package's `avi-ht-watch`,
//! and a misspelt hand or an unknown flag is an error, not the left hand.
#![cfg(feature = "cli")]

use std::process::Command;

fn watch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_avi-ht-watch"))
}

#[test]
fn a_misspelt_hand_or_an_unknown_flag_is_refused() {
    for args in [&["rigth"][..], &["left", "--prefx", "x"], &["right", "--count", "many"], &[]] {
        let out = watch().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let help = watch().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(help.status.success());
    for flag in ["--prefix", "--count", "--idle-timeout", "--poll-hz"] {
        assert!(text.contains(flag), "--help lacks {flag}: {text}");
    }
}
