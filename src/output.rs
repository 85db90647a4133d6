//! Output files written all-or-nothing: each goes to a hidden temporary file
//! in its target's directory and is renamed into place only once every
//! output of the run has been written, so an interrupted or failing run never
//! leaves a truncated file, nor a new file beside stale ones from an earlier
//! run. (A rename within one directory is atomic on POSIX file systems.)

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The most a run that streams its records to its outputs (`simulate`,
/// `tactile`) may keep in memory beside them, for its summary and plots.
pub const MAX_KEPT_BYTES: u64 = 4 << 30;

/// Checks that `kept` bytes are within [`MAX_KEPT_BYTES`], or names `field`:
/// "`{what}` keep N GiB `{purpose}` (the limit is 4 GiB); `{advice}`".
pub fn check_kept_bytes(field: &str, kept: u64, what: &str, purpose: &str, advice: &str) -> Result<()> {
    if kept > MAX_KEPT_BYTES {
        return Err(Error::invalid(
            field,
            format!(
                "{what} keep {:.1} GiB {purpose} (the limit is {} GiB); {advice}",
                kept as f64 / (1u64 << 30) as f64,
                MAX_KEPT_BYTES >> 30
            ),
        ));
    }
    Ok(())
}

/// A set of output files in one directory, committed together.
#[derive(Debug)]
pub struct Staged {
    dir: PathBuf,
    /// (temporary, final) pairs, in the order they were asked for.
    files: Vec<(PathBuf, PathBuf)>,
    /// Working files that never become outputs, removed at the end.
    scratch: Vec<PathBuf>,
    committed: bool,
}

fn output_error(path: &Path, message: impl Into<String>) -> Error {
    Error::Output { path: path.to_path_buf(), message: message.into() }
}

impl Staged {
    /// Creates `dir` if needed; an existing non-directory there is an error.
    pub fn new(dir: &Path) -> Result<Staged> {
        if dir.exists() && !dir.is_dir() {
            return Err(output_error(dir, "exists and is not a directory (--out names a directory)"));
        }
        std::fs::create_dir_all(dir).map_err(|e| output_error(dir, e.to_string()))?;
        Ok(Staged { dir: dir.to_path_buf(), files: Vec::new(), scratch: Vec::new(), committed: false })
    }

    /// The temporary path to write output `name` to (it keeps the
    /// extension, so format-by-extension writers such as the PNG plots work).
    /// A target that is an existing directory is an error now, before
    /// anything is written.
    pub fn path(&mut self, name: &str) -> Result<PathBuf> {
        let target = self.dir.join(name);
        if target.is_dir() {
            return Err(output_error(&target, "is a directory; cannot write the output file there"));
        }
        let p = Path::new(name);
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("output");
        let tmp = match p.extension().and_then(|e| e.to_str()) {
            Some(ext) => format!(".{stem}.partial-{}.{ext}", std::process::id()),
            None => format!(".{stem}.partial-{}", std::process::id()),
        };
        let tmp = self.dir.join(tmp);
        self.files.push((tmp.clone(), target));
        Ok(tmp)
    }

    /// Writes output `name` (to its temporary file).
    pub fn write(&mut self, name: &str, bytes: impl AsRef<[u8]>) -> Result<()> {
        let tmp = self.path(name)?;
        std::fs::write(&tmp, bytes).map_err(|e| output_error(&self.dir.join(name), e.to_string()))
    }

    /// A buffered writer for output `name` (to its temporary file), for
    /// records streamed as they are produced.
    pub fn writer(&mut self, name: &str) -> Result<Writer> {
        let tmp = self.path(name)?;
        let target = self.dir.join(name);
        let file = std::fs::File::create(&tmp).map_err(|e| output_error(&target, e.to_string()))?;
        Ok(Writer { out: std::io::BufWriter::new(file), target })
    }

    /// A hidden working file in the output directory (parts of a streamed
    /// output, assembled later), removed when the set is committed or dropped.
    pub fn scratch(&mut self, name: &str) -> PathBuf {
        let p = self.dir.join(format!(".{name}.scratch-{}", std::process::id()));
        self.scratch.push(p.clone());
        p
    }

    /// Moves every output into place.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        for (tmp, target) in &self.files {
            if !tmp.exists() {
                return Err(output_error(target, "was not written"));
            }
        }
        for (tmp, target) in &self.files {
            std::fs::rename(tmp, target).map_err(|e| output_error(target, e.to_string()))?;
        }
        self.committed = true;
        for p in &self.scratch {
            let _ = std::fs::remove_file(p);
        }
        Ok(self.files.iter().map(|(_, t)| t.clone()).collect())
    }
}

/// A streamed output of a [`Staged`] set; its errors name the final file.
#[derive(Debug)]
pub struct Writer {
    out: std::io::BufWriter<std::fs::File>,
    target: PathBuf,
}

impl Writer {
    /// Appends `text`.
    pub fn write(&mut self, text: &str) -> Result<()> {
        use std::io::Write;
        self.out.write_all(text.as_bytes()).map_err(|e| output_error(&self.target, e.to_string()))
    }

    /// Appends the contents of the file at `part`.
    pub fn copy_from(&mut self, part: &Path) -> Result<()> {
        let mut f = std::fs::File::open(part).map_err(|e| output_error(&self.target, e.to_string()))?;
        std::io::copy(&mut f, &mut self.out).map_err(|e| output_error(&self.target, e.to_string()))?;
        Ok(())
    }

    /// Flushes everything to the temporary file (before [`Staged::commit`]).
    pub fn finish(mut self) -> Result<()> {
        use std::io::Write;
        self.out.flush().map_err(|e| output_error(&self.target, e.to_string()))?;
        self.out.get_ref().sync_all().map_err(|e| output_error(&self.target, e.to_string()))
    }
}

impl Drop for Staged {
    /// A run that failed (or panicked) leaves no temporary files behind.
    fn drop(&mut self) {
        if !self.committed {
            for (tmp, _) in &self.files {
                let _ = std::fs::remove_file(tmp);
            }
        }
        for p in &self.scratch {
            let _ = std::fs::remove_file(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_lands_until_commit_and_a_failure_leaves_the_old_files() {
        let dir = std::env::temp_dir().join(format!("activesense-staged-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("b.png")).unwrap(); // a directory where a file should go
        std::fs::write(dir.join("a.csv"), "old").unwrap();
        let mut s = Staged::new(&dir).unwrap();
        s.write("a.csv", "new").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "old");
        let e = s.path("b.png").unwrap_err().to_string();
        assert!(e.contains("b.png") && e.contains("is a directory"), "{e}");
        drop(s);
        // The failed run changed nothing and left no temporary file.
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2);
        let mut s = Staged::new(&dir).unwrap();
        s.write("a.csv", "new").unwrap();
        s.write("c.txt", "c").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "new");
        let e = Staged::new(&dir.join("a.csv")).unwrap_err().to_string();
        assert!(e.contains("a.csv") && e.contains("not a directory"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
