//! The content-addressed file store: every log, model and recording lives
//! under `DIR/blobs/<aa>/<sha256>`, named by the SHA-256 of its bytes and
//! nothing else, so no part of an uploaded name ever reaches the file
//! system. A file is written under `DIR/tmp/` first (random name), synced,
//! then renamed into place: a crash leaves at worst a stray temporary file,
//! which the next start removes, never a half-written blob.

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// The store under one data directory.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
}

/// A file being written to the store: bytes go in with [`Pending::write`],
/// then [`Store::commit`] moves it into place under its hash.
pub struct Pending {
    pub path: PathBuf,
    file: std::fs::File,
    hasher: Sha256,
    pub bytes: u64,
}

impl Pending {
    pub fn write(&mut self, chunk: &[u8]) -> std::io::Result<()> {
        self.hasher.update(chunk);
        self.bytes += chunk.len() as u64;
        self.file.write_all(chunk)
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        // Committed files were renamed away; anything left is abandoned.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A random hex string of `n` bytes from the operating system.
pub fn random_hex(n: usize) -> String {
    let mut b = vec![0u8; n];
    getrandom::fill(&mut b).expect("the operating system's random source");
    hex::encode(b)
}

/// SHA-256 of bytes, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

impl Store {
    /// Opens (creating) the store under `dir`, and removes what an earlier
    /// process left half-written in `tmp/`.
    pub fn open(dir: &Path) -> std::io::Result<Store> {
        let root = dir.to_path_buf();
        std::fs::create_dir_all(root.join("blobs"))?;
        let tmp = root.join("tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)?;
        }
        std::fs::create_dir_all(&tmp)?;
        Ok(Store { root })
    }

    /// A new temporary file to write into.
    pub fn pending(&self) -> std::io::Result<Pending> {
        let path = self.root.join("tmp").join(random_hex(16));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        Ok(Pending {
            path,
            file,
            hasher: Sha256::new(),
            bytes: 0,
        })
    }

    /// Where the blob of `sha` lives (it need not exist). `sha` is checked
    /// to be 64 hex digits, so it cannot name anything else.
    pub fn path_of(&self, sha: &str) -> Option<PathBuf> {
        if sha.len() != 64 || !sha.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        Some(self.root.join("blobs").join(&sha[..2]).join(sha))
    }

    /// Syncs `p` and moves it into place under its hash; returns the hash.
    /// A blob already stored (the same bytes) is kept and `p` dropped.
    pub fn commit(&self, mut p: Pending) -> std::io::Result<String> {
        p.file.flush()?;
        p.file.sync_all()?;
        let sha = hex::encode(std::mem::take(&mut p.hasher).finalize());
        let dest = self.path_of(&sha).expect("a SHA-256 in hex");
        let dir = dest.parent().expect("blobs/aa");
        std::fs::create_dir_all(dir)?;
        if !dest.exists() {
            std::fs::rename(&p.path, &dest)?;
            std::fs::File::open(dir)?.sync_all()?;
        }
        Ok(sha)
    }

    /// Stores `bytes`; returns their hash.
    pub fn put(&self, bytes: &[u8]) -> std::io::Result<String> {
        let mut p = self.pending()?;
        p.write(bytes)?;
        self.commit(p)
    }

    /// Stores the file at `path` (moved in); returns its hash.
    pub fn put_file(&self, path: &Path) -> std::io::Result<String> {
        let bytes = std::fs::read(path)?;
        let sha = self.put(&bytes)?;
        let _ = std::fs::remove_file(path);
        Ok(sha)
    }

    /// A fresh path under `tmp/` for a file another library writes (an
    /// .rrd), to be moved in with [`Store::put_file`].
    pub fn tmp_path(&self, ext: &str) -> PathBuf {
        self.root
            .join("tmp")
            .join(format!("{}.{ext}", random_hex(16)))
    }

    pub fn read(&self, sha: &str) -> std::io::Result<Vec<u8>> {
        match self.path_of(sha) {
            Some(p) => std::fs::read(p),
            None => Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a content address",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inv_store_names_files_by_content_and_keeps_one_copy() {
        let d = tempfile::tempdir().unwrap();
        let s = Store::open(d.path()).unwrap();
        let a = s.put(b"hello").unwrap();
        assert_eq!(
            a,
            // SHA-256("hello"), as `printf hello | sha256sum` prints it.
            "2cf24dba5fb0a30e26e83b2ac5b9e29e1b161e5c1fa7425e73043362938b9824"
        );
        assert_eq!(s.put(b"hello").unwrap(), a);
        assert_eq!(s.read(&a).unwrap(), b"hello");
        assert!(s.path_of("../../etc/passwd").is_none());
        // An abandoned write leaves nothing behind.
        let mut p = s.pending().unwrap();
        p.write(b"half").unwrap();
        drop(p);
        assert_eq!(std::fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
        // What a killed process left in tmp/ is removed on the next open.
        std::fs::write(d.path().join("tmp").join("stray"), b"x").unwrap();
        let _ = Store::open(d.path()).unwrap();
        assert_eq!(std::fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
    }
}
