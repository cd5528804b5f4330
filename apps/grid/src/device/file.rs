//! Device lists read from a file (`--devices`): TOML `[[devices]]` tables or a JSON
//! list, every value checked.

use super::*;

/// The shape of a devices file: `[[devices]]` tables in TOML, `{"devices": [...]}` or a
/// bare list in JSON.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DevicesFile {
    devices: Vec<Device>,
}

/// Reads a devices file: TOML (`.toml`) or JSON (anything else), each device in the
/// [`Device`] format (`kind` = `"IbEr"` or `"Svg"`, `bus_number`, `q_max_mvar`,
/// `p_max_mw`; unknown fields are errors):
///
/// ```toml
/// [[devices]]
/// kind = "IbEr"
/// bus_number = 18
/// q_max_mvar = 2.0
/// p_max_mw = 1.5
/// ```
///
/// or `[{"kind": "Svg", "bus_number": 33, "q_max_mvar": 2.0, "p_max_mw": 0.0}]`.
/// Checks what needs no network (at least one device, at most [`MAX_DEVICES`], bounds
/// finite and non-negative, an SVG without active power); [`DeviceSet::for_network`]
/// then checks the buses. Every error names the file.
pub fn load_devices(path: &std::path::Path) -> Result<Vec<Device>, DeviceError> {
    let file = path.display().to_string();
    let fail = |message: String| DeviceError::File {
        file: file.clone(),
        message,
    };
    let text = crate::input::read_text(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let is_toml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    parse_devices(&text, &file, is_toml)
}

/// Parses the text of a devices file (see [`load_devices`]); `file` names it in errors.
pub fn parse_devices(text: &str, file: &str, is_toml: bool) -> Result<Vec<Device>, DeviceError> {
    let fail = |message: String| DeviceError::File {
        file: file.to_string(),
        message,
    };
    let devices = if is_toml {
        toml::from_str::<DevicesFile>(text)
            .map_err(|e| fail(format!("not a TOML devices file ([[devices]] tables): {e}")))?
            .devices
    } else {
        // Parse as a value first so that the error of the matching shape is reported.
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| fail(format!("not JSON: {e}")))?;
        let shaped = match value {
            serde_json::Value::Array(_) => serde_json::from_value::<Vec<Device>>(value),
            _ => serde_json::from_value::<DevicesFile>(value).map(|f| f.devices),
        };
        shaped.map_err(|e| {
            fail(format!(
                "not a list of devices ({{\"kind\", \"bus_number\", \"q_max_mvar\", \"p_max_mw\"}}): {e}"
            ))
        })?
    };
    if devices.is_empty() {
        return Err(fail("lists no device".into()));
    }
    if devices.len() > MAX_DEVICES {
        return Err(fail(format!(
            "lists {} devices, at most {MAX_DEVICES} are accepted",
            devices.len()
        )));
    }
    for (k, d) in devices.iter().enumerate() {
        d.check(k).map_err(|e| fail(e.to_string()))?;
    }
    Ok(devices)
}
