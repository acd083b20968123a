//! The contract documents are the source of truth: these tests read their tables and check
//! the code against them, so a change to either side that is not made to the other fails.

use std::collections::BTreeMap;

use avi_ht_core::contract::{Dim, INPUTS, OUTPUTS};

fn doc(name: &str) -> String {
    std::fs::read_to_string(format!("{}/docs/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Rows of the Markdown tables in `section` (up to the next heading) whose first cell is a
/// `code` name: name -> the other cells.
fn table(text: &str, section: &str) -> BTreeMap<String, Vec<String>> {
    let start = text.find(section).unwrap_or_else(|| panic!("no section {section}"));
    let body = &text[start + section.len()..];
    let body = &body[..body.find("\n#").unwrap_or(body.len())];
    body.lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| {
            let cells: Vec<String> = l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect();
            (cells[0].trim_matches('`').to_string(), cells[1..].to_vec())
        })
        .collect()
}

fn shape_text(shape: &[Dim]) -> String {
    let dims: Vec<String> = shape
        .iter()
        .map(|d| match d {
            Dim::Fixed(n) => n.to_string(),
            Dim::Model(name) => name.to_string(),
        })
        .collect();
    format!("[{}]", dims.join(", "))
}

#[test]
fn model_contract_tensors_match_the_document() {
    let text = doc("model-contract.md");
    for (section, specs) in [("## Inputs", &INPUTS[..]), ("## Outputs", &OUTPUTS[..])] {
        let rows = table(&text, section);
        assert_eq!(rows.len(), specs.len(), "{section}: {:?}", rows.keys());
        for spec in specs {
            let row = rows.get(spec.name).unwrap_or_else(|| panic!("{} not documented in {section}", spec.name));
            assert_eq!(row[0], shape_text(spec.shape), "{} shape", spec.name);
            assert_eq!(row[1], spec.dtype, "{} dtype", spec.name);
        }
    }
    assert!(text.contains(&format!("Contract version: `{}`", avi_ht_core::contract::CONTRACT_VERSION)));
}

#[test]
fn shard_arrays_match_the_document() {
    let rows = table(&doc("dataset.md"), "## Arrays of a shard");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let glove = avi_ht_core::glove::GloveCalibration::default_for(&avi_ht_core::hand::default_left_hand());
    let config = avi_ht_sim::session::SessionConfig::new(3, 0, 0, 1.5);
    let summary = avi_ht_tools::dataset::export_session(
        config,
        &avi_ht_core::camera::CameraRig::default_rig(),
        &glove,
        10,
        avi_ht_tools::dataset::Split::Train,
        &dir,
    )
    .unwrap();
    let mut zip = zip::ZipArchive::new(std::fs::File::open(dir.join(&summary.file)).unwrap()).unwrap();
    let mut documented: Vec<String> = Vec::new();
    for (name, cells) in &rows {
        // "`activity`, `subject`, `session`" rows document several arrays at once.
        for n in name.split(", ").map(|n| n.trim_matches('`')) {
            documented.push(n.to_string());
            let mut f = zip.by_name(&format!("{n}.npy")).unwrap_or_else(|_| panic!("{n} documented but not written"));
            let mut header = vec![0u8; 128];
            std::io::Read::read_exact(&mut f, &mut header).unwrap();
            let header = String::from_utf8_lossy(&header);
            let dtype = match cells[1].as_str() {
                "uint8" => "|u1",
                "uint16" => "<u2",
                "uint32" => "<u4",
                "uint64" => "<u8",
                "float32" => "<f4",
                other => panic!("unknown dtype {other}"),
            };
            assert!(header.contains(&format!("'descr': '{dtype}'")), "{n}: {header}");
            let dims = cells[0].trim_matches(|c| c == '[' || c == ']').replace('N', &summary.frames.to_string());
            let expected = if dims.contains(',') { format!("({dims})") } else { format!("({dims},)") };
            assert!(header.contains(&format!("'shape': {expected}")), "{n}: {header} vs {expected}");
        }
    }
    assert_eq!(zip.len(), documented.len(), "every written array is documented");
}

#[test]
fn recording_channels_match_the_document() {
    use avi_ht_core::recording::topics;
    let text = doc("recording.md");
    let start = text.find("## Channels").unwrap();
    let rows: Vec<Vec<String>> = text[start..]
        .lines()
        .skip_while(|l| !l.starts_with("| `"))
        .take_while(|l| l.starts_with("| `"))
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().trim_matches('`').to_string()).collect())
        .collect();
    let expected = [
        (topics::GLOVE_HID.to_string(), topics::GLOVE_HID_ENCODING),
        (topics::GLOVE_INFO.to_string(), topics::GLOVE_INFO_ENCODING),
        (topics::glove_hid_of("<hand>"), topics::GLOVE_HID_ENCODING),
        (topics::glove_info_of("<hand>"), topics::GLOVE_INFO_ENCODING),
        (topics::camera_image("<name>"), topics::CAMERA_IMAGE_ENCODING),
        (topics::HEAD_POSE.to_string(), topics::HEAD_POSE_ENCODING),
        (topics::CALIBRATION.to_string(), topics::JSON),
        (topics::GROUND_TRUTH.to_string(), topics::JSON),
        (topics::tracker_pose("<hand>"), topics::POSE_ENCODING),
        (topics::DAEMON_STATUS.to_string(), topics::JSON),
    ];
    assert_eq!(rows.len(), expected.len());
    for (row, (topic, encoding)) in rows.iter().zip(&expected) {
        assert_eq!((&row[0], row[1].as_str()), (topic, *encoding));
    }
}

#[test]
fn daemon_config_keys_and_defaults_match_the_document() {
    use avi_htd::daemon::Config;
    let rows = table(&doc("daemon.md"), "## Config (TOML)");
    let config = Config::from_toml("hand = \"left\"", "defaults", std::path::Path::new("")).unwrap();
    // Every key the code has (unset options are not serialised), with its default as TOML.
    let value = toml::Value::try_from(&config).unwrap();
    let mut keys = BTreeMap::new();
    for (k, v) in value.as_table().unwrap() {
        match v.as_table() {
            Some(section) => {
                for (k2, v2) in section {
                    keys.insert(format!("{k}.{k2}"), v2.to_string());
                }
            }
            None => {
                keys.insert(k.clone(), v.to_string());
            }
        }
    }
    for (key, default) in &keys {
        let row = rows.get(key).unwrap_or_else(|| panic!("docs/daemon.md does not list `{key}`"));
        let documented = row[0].trim_matches('`');
        if key == "hand" {
            assert_eq!(documented, "(required)");
        } else {
            assert_eq!(documented, default, "default of `{key}`");
        }
    }
    // Every documented key is one the parser accepts (it rejects unknown keys); the ones without
    // a default are options.
    for (key, row) in &rows {
        if keys.contains_key(key) {
            continue;
        }
        assert_eq!(row[0], "(none)", "`{key}` is documented with a default but the code has no such key");
        let (section, name) = key.split_once('.').unwrap();
        let text = format!("hand = \"left\"\n[{section}]\n{name} = \"x\"\n");
        Config::from_toml(&text, "doc", std::path::Path::new("")).unwrap_or_else(|e| panic!("`{key}`: {e}"));
    }
}

#[test]
fn eval_frames_csv_columns_match_the_document() {
    let text = doc("daemon.md");
    let section = "## Per-frame table";
    let start = text.find(section).expect("docs/daemon.md has no per-frame table section");
    let body = &text[start + section.len()..];
    let body = &body[..body.find("\n#").unwrap_or(body.len())];
    // In the document's order: the CSV's columns are positional.
    let documented: Vec<&str> = body
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| l.trim_start_matches("| `").split('`').next().unwrap())
        .collect();
    let written: Vec<&str> = avi_ht_tools::eval::frames::HEADER.split(',').collect();
    assert_eq!(documented, written);
}
