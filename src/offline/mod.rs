//! The offline half: import, analysis and data generation. Code here may allocate and take
//! its time; nothing here runs inside a game frame.

pub mod bake;
pub mod bvh;
pub mod features;
pub mod gltf;
pub mod import;
pub mod in_place;
pub mod mirror;
pub mod rig_detect;
pub mod root_motion;
pub mod strides;
pub mod synth;
pub mod units;

pub use import::{ImportOptions, ImportedClip, import_bvh, import_file};

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// Checks that `path` can take an output: a regular file or a new path (a device, a pipe or
/// a directory is never replaced), so a long job can say so before it starts.
pub fn check_output_path(path: &Path) -> Result<()> {
    if let Ok(meta) = std::fs::metadata(path)
        && !meta.is_file()
    {
        return Err(Error::InvalidArgument(format!(
            "{} exists and is not a regular file: not written",
            path.display()
        )));
    }
    Ok(())
}

/// Refuses to write `out` when it is one of `inputs` (the same file, however named; a
/// glTF file named by one of its animations, `FILE.glb#Animation`, too) or cannot take an
/// output ([`check_output_path`]).
pub fn refuse_overwriting_input(out: &Path, inputs: &[&Path]) -> Result<()> {
    check_output_path(out)?;
    let Ok(o) = std::fs::canonicalize(out) else {
        return Ok(());
    };
    for i in inputs {
        let (file, _) = import::split_animation(i);
        if std::fs::canonicalize(file).is_ok_and(|c| c == o) {
            return Err(Error::InvalidArgument(format!(
                "{} is an input: it would be overwritten (choose another output)",
                out.display()
            )));
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` so that a crash never leaves a half-written file: the data goes
/// to a temporary file in the same directory, is synced, and is renamed into place. `path`
/// must be a regular file or not exist (a device, pipe or directory is an error, never
/// replaced); temp files a killed earlier write of the same file left are removed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically_with(path, |f| f.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// [`write_atomically`] with the contents streamed by `write` into the temporary file (an
/// error from it removes the file and leaves `path` as it was).
pub fn write_atomically_with<T>(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> Result<T>,
) -> Result<T> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    check_output_path(path)?;
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let name = path
        .file_name()
        .ok_or_else(|| Error::InvalidArgument(format!("{} is not a file path", path.display())))?;
    // Temp files an earlier run left behind (killed mid-write) for this same file go.
    let prefix = format!(".{}.tmp-", name.to_string_lossy());
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            let stale = e.file_name().to_string_lossy().starts_with(&prefix)
                && e.file_type().is_ok_and(|t| t.is_file());
            if stale {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let tmp = dir.join(format!("{prefix}{}", std::process::id()));
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
    let result = write(&mut f).and_then(|value| {
        f.sync_all()
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|e| Error::io(path, e))?;
        Ok(value)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_regular_files_only_and_clean_up_stale_temp_files() {
        let dir = std::env::temp_dir().join(format!("footfall-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("out.bin");
        // A killed earlier write left its temp file behind.
        let stale = dir.join(".out.bin.tmp-4242");
        std::fs::write(&stale, b"half").unwrap();
        write_atomically(&out, b"new").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new");
        assert!(!stale.exists());
        // A directory in the way is an error and is left alone.
        let sub = dir.join("sub");
        std::fs::create_dir_all(&sub).unwrap();
        let e = write_atomically(&sub, b"x").unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        assert!(sub.is_dir());
        // An input is never overwritten, however it is named.
        let e = refuse_overwriting_input(&dir.join("./out.bin"), &[&out])
            .unwrap_err()
            .to_string();
        assert!(e.contains("is an input"), "{e}");
        assert!(refuse_overwriting_input(&dir.join("other.bin"), &[&out]).is_ok());
        // Nor a glTF file named by one of its animations.
        let glb = dir.join("robot.glb");
        std::fs::write(&glb, b"glTF").unwrap();
        let spec = dir.join("robot.glb#Running");
        let e = refuse_overwriting_input(&glb, &[&spec])
            .unwrap_err()
            .to_string();
        assert!(e.contains("is an input"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
