//! One process per data directory. A server, a `--worker` and the token
//! command each take an exclusive lock on `DIR/fmscope.lock` before they
//! touch anything under `DIR`: a server's start empties `DIR/tmp` and
//! queues again the jobs its catalog shows running, which is recovery only
//! when no other process is using the same directory. A second process on
//! a locked directory refuses and names the holder's pid.
//!
//! The lock is the operating system's (`flock` on Unix, through
//! `std::fs::File::try_lock`), held by the open file: the kernel drops it
//! when the process ends in any way, `kill -9` and power loss included, so
//! a stale `fmscope.lock` left behind never blocks the next start. The
//! file's text (the holder's pid and what it runs) is only for the message.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The lock file's name under a data directory.
pub const LOCK_FILE: &str = "fmscope.lock";

/// An exclusive hold on a data directory, for as long as it lives.
#[derive(Debug)]
pub struct DataDirLock {
    path: PathBuf,
    _file: File,
}

impl DataDirLock {
    /// Takes the lock on `data_dir` (created if missing) for `what` (the
    /// process's role, e.g. `fmscope serve`), or says who holds it.
    pub fn acquire(data_dir: &Path, what: &str) -> anyhow::Result<DataDirLock> {
        std::fs::create_dir_all(data_dir).map_err(|e| {
            anyhow::anyhow!("creating the data directory {}: {e}", data_dir.display())
        })?;
        let path = data_dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("opening {}: {e}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let who = if holder.is_empty() {
                    "another process (it wrote no pid yet)".to_string()
                } else {
                    format!("another process: {holder}")
                };
                anyhow::bail!(
                    "the data directory {} is in use by {who}; one process per data directory: stop it, or give this one another --data-dir",
                    data_dir.display()
                );
            }
            Err(TryLockError::Error(e)) => {
                anyhow::bail!("locking {}: {e}", path.display());
            }
        }
        let note = format!("pid {} ({what})\n", std::process::id());
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(note.as_bytes()))
            .and_then(|()| file.flush())
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        Ok(DataDirLock { path, _file: file })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_a_second_hold_on_a_locked_dir_is_refused_with_the_pid() {
        let dir = tempfile::tempdir().unwrap();
        let first = DataDirLock::acquire(dir.path(), "fmscope serve").unwrap();
        // A second open file description of the same file: flock locks
        // belong to it, so this is what a second process meets.
        let err = DataDirLock::acquire(dir.path(), "fmscope serve")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!("pid {} (fmscope serve)", std::process::id()))
                && err.contains(&dir.path().display().to_string()),
            "{err}"
        );
        drop(first);
        // Released with its holder: the next one takes it.
        let again = DataDirLock::acquire(dir.path(), "fmscope serve token create").unwrap();
        let text = std::fs::read_to_string(again.path()).unwrap();
        assert_eq!(
            text,
            format!("pid {} (fmscope serve token create)\n", std::process::id())
        );
    }
}
