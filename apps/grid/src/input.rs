//! Reading a user's input file (case, devices, profile, scenario, configuration) with a
//! bound on its size, so that `--case /dev/zero` or a runaway pipe is an error instead of
//! a process that reads until memory runs out.

use std::io::Read as _;
use std::path::Path;

/// Largest input file read, bytes (256 MiB: the embedded 401-day profile is 1.2 MB, the
/// largest feeder file 40 kB).
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

/// The bytes of `path`, or an error when it cannot be read or holds more than
/// [`MAX_INPUT_BYTES`]. Pipes and process substitutions (`<(…)`) are read like files.
pub fn read_bounded(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("more than {MAX_INPUT_BYTES} bytes (256 MiB), the most an input file may hold"),
        ));
    }
    Ok(bytes)
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read_bounded(path)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_device_is_cut_off_and_a_small_file_read_whole() {
        if Path::new("/dev/zero").exists() {
            let e = read_bounded(Path::new("/dev/zero")).unwrap_err();
            assert!(e.to_string().contains("more than 268435456 bytes"), "{e}");
        }
        let dir = std::env::temp_dir().join(format!("grid-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.txt");
        std::fs::write(&f, "héllo\n").unwrap();
        assert_eq!(read_text(&f).unwrap(), "héllo\n");
        std::fs::write(&f, [0x66, 0xff, 0x66]).unwrap();
        assert!(read_text(&f)
            .unwrap_err()
            .to_string()
            .contains("not UTF-8 text (byte 1)"));
        assert!(read_bounded(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
