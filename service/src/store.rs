//! The content-addressed file store: every log, model and recording is an
//! object `blobs/<aa>/<sha256>`, named by the SHA-256 of its bytes and
//! nothing else, so no part of an uploaded name ever reaches a file system
//! or a bucket. The objects live behind `object_store`: a local directory
//! by default (`DIR/blobs/…`, `LocalFileSystem`), or an S3-compatible
//! bucket (`--store s3://bucket/prefix`, cargo feature `s3`), which
//! servers and workers on several machines share.
//!
//! A file is written under the local `DIR/tmp/` first (random name),
//! synced, hashed, then put under its hash; only then does the catalog get
//! its row. A local put is staged and renamed by `object_store`, and then
//! synced here (file and directory): a crash leaves at worst a stray
//! temporary or staging file, which the next start removes, never a
//! half-written blob.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use object_store::path::Path as Key;
use object_store::{ObjectStore, ObjectStoreExt};
use sha2::{Digest, Sha256};

/// The store: objects behind `object_store`, and a local scratch directory.
#[derive(Debug, Clone)]
pub struct Store {
    /// Local scratch: uploads being received, recordings being written.
    tmp: PathBuf,
    objects: Arc<dyn ObjectStore>,
    /// The key prefix objects are under (empty for the local default).
    prefix: String,
    /// The local directory when the objects are files (synced after a put).
    local: Option<PathBuf>,
    /// The runtime whose threads drive `object_store`'s futures; callers
    /// are blocking threads (never async tasks).
    rt: tokio::runtime::Handle,
    shown: String,
}

/// Where the objects are: `--store` as given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A directory: `DIR` by default, `file:///abs/dir` or a plain path.
    Local(PathBuf),
    /// `s3://bucket/prefix` (credentials and endpoint from the usual
    /// `AWS_*` variables).
    S3 { bucket: String, prefix: String },
}

impl Location {
    /// Parses `--store`; `None` is the data directory.
    pub fn parse(spec: Option<&str>, data_dir: &Path) -> anyhow::Result<Location> {
        let Some(s) = spec else {
            return Ok(Location::Local(data_dir.to_path_buf()));
        };
        if let Some(rest) = s.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            if bucket.is_empty() {
                anyhow::bail!("--store {s}: no bucket: expected s3://BUCKET[/PREFIX]");
            }
            return Ok(Location::S3 {
                bucket: bucket.into(),
                prefix: prefix.trim_matches('/').into(),
            });
        }
        if let Some(path) = s.strip_prefix("file://") {
            if !path.starts_with('/') {
                anyhow::bail!("--store {s}: a file:// URL needs an absolute path (file:///dir)");
            }
            return Ok(Location::Local(PathBuf::from(path)));
        }
        if s.contains("://") {
            anyhow::bail!("--store {s}: expected a directory, file:///DIR or s3://BUCKET[/PREFIX]");
        }
        Ok(Location::Local(PathBuf::from(s)))
    }
}

/// A file being written to the store: bytes go in with [`Pending::write`],
/// then [`Store::commit`] puts it under its hash.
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
        // Committed or abandoned, the temporary file goes.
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

fn io_err(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Whether `sha` is a content address (64 hex digits), so that it cannot
/// name anything else.
fn is_address(sha: &str) -> bool {
    sha.len() == 64 && sha.bytes().all(|b| b.is_ascii_hexdigit())
}

impl Store {
    /// Opens (creating) the store at `location` with its scratch under
    /// `data_dir/tmp`, and removes what an earlier process left
    /// half-written there (and, locally, `object_store`'s staging files).
    /// `rt` drives the object store's futures.
    pub fn open(
        data_dir: &Path,
        location: &Location,
        rt: tokio::runtime::Handle,
    ) -> anyhow::Result<Store> {
        let tmp = data_dir.join("tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .map_err(|e| anyhow::anyhow!("emptying {}: {e}", tmp.display()))?;
        }
        std::fs::create_dir_all(&tmp)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", tmp.display()))?;
        let (objects, prefix, local, shown): (Arc<dyn ObjectStore>, _, _, _) = match location {
            Location::Local(dir) => {
                let blobs = dir.join("blobs");
                std::fs::create_dir_all(&blobs)
                    .map_err(|e| anyhow::anyhow!("creating {}: {e}", blobs.display()))?;
                remove_staging(&blobs);
                let fs = object_store::local::LocalFileSystem::new_with_prefix(dir)
                    .map_err(|e| anyhow::anyhow!("the store in {}: {e}", dir.display()))?;
                (
                    Arc::new(fs),
                    String::new(),
                    Some(dir.clone()),
                    dir.display().to_string(),
                )
            }
            Location::S3 { bucket, prefix } => (
                s3(bucket)?,
                prefix.clone(),
                None,
                format!("s3://{bucket}/{prefix}"),
            ),
        };
        Ok(Store {
            tmp,
            objects,
            prefix,
            local,
            rt,
            shown,
        })
    }

    /// Where the objects are, for messages.
    pub fn describe(&self) -> &str {
        &self.shown
    }

    fn key(&self, sha: &str) -> Key {
        let k = format!("blobs/{}/{sha}", &sha[..2]);
        if self.prefix.is_empty() {
            Key::from(k)
        } else {
            Key::from(format!("{}/{k}", self.prefix))
        }
    }

    /// A new temporary file to write into.
    pub fn pending(&self) -> std::io::Result<Pending> {
        let path = self.tmp.join(random_hex(16));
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

    /// The local file of blob `sha` when the store is a directory (it need
    /// not exist); `None` for a bucket or for anything but a content address.
    pub fn path_of(&self, sha: &str) -> Option<PathBuf> {
        if !is_address(sha) {
            return None;
        }
        Some(self.local.as_ref()?.join("blobs").join(&sha[..2]).join(sha))
    }

    /// Syncs `p` and puts it under its hash; returns the hash. A blob
    /// already stored (the same bytes) is kept.
    pub fn commit(&self, mut p: Pending) -> std::io::Result<String> {
        p.file.flush()?;
        p.file.sync_all()?;
        let sha = hex::encode(std::mem::take(&mut p.hasher).finalize());
        let bytes = std::fs::read(&p.path)?;
        self.put_as(&sha, bytes)?;
        Ok(sha)
    }

    /// Puts `bytes` under `sha` unless it is there already; a local file
    /// is synced with its directory before this returns.
    fn put_as(&self, sha: &str, bytes: Vec<u8>) -> std::io::Result<()> {
        let key = self.key(sha);
        let objects = self.objects.clone();
        self.rt
            .block_on(async move {
                match objects.head(&key).await {
                    Ok(_) => Ok(()),
                    Err(object_store::Error::NotFound { .. }) => {
                        objects.put(&key, bytes.into()).await.map(|_| ())
                    }
                    Err(e) => Err(e),
                }
            })
            .map_err(|e| io_err(format!("storing {sha} in {}: {e}", self.shown)))?;
        if let Some(path) = self.path_of(sha) {
            // The file, its directory `blobs/aa` (the new name) and
            // `blobs/` (the directory `aa` itself when the put made it).
            std::fs::File::open(&path)?.sync_all()?;
            let aa = path.parent().expect("blobs/aa");
            std::fs::File::open(aa)?.sync_all()?;
            std::fs::File::open(aa.parent().expect("blobs"))?.sync_all()?;
        }
        Ok(())
    }

    /// Stores `bytes`; returns their hash.
    pub fn put(&self, bytes: &[u8]) -> std::io::Result<String> {
        let sha = sha256_hex(bytes);
        self.put_as(&sha, bytes.to_vec())?;
        Ok(sha)
    }

    /// Stores the file at `path` (moved in); returns its hash.
    pub fn put_file(&self, path: &Path) -> std::io::Result<String> {
        let bytes = std::fs::read(path)?;
        let sha = sha256_hex(&bytes);
        self.put_as(&sha, bytes)?;
        let _ = std::fs::remove_file(path);
        Ok(sha)
    }

    /// A fresh path under `tmp/` for a file another library writes (an
    /// .rrd), to be moved in with [`Store::put_file`].
    pub fn tmp_path(&self, ext: &str) -> PathBuf {
        self.tmp.join(format!("{}.{ext}", random_hex(16)))
    }

    /// The bytes of blob `sha`, hashed again on the way: bytes that no
    /// longer hash to their address (a disk or a copy went bad) are an
    /// error, never returned, so nothing corrupt is served or analysed.
    pub fn read(&self, sha: &str) -> std::io::Result<Vec<u8>> {
        let bytes = self.read_unchecked(sha)?;
        let got = sha256_hex(&bytes);
        if got != sha {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "stored file {sha} is corrupt: its {} bytes hash to {got}; it is not served (restore it from a backup of the store)",
                    bytes.len()
                ),
            ));
        }
        Ok(bytes)
    }

    fn read_unchecked(&self, sha: &str) -> std::io::Result<Vec<u8>> {
        if !is_address(sha) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a content address",
            ));
        }
        let key = self.key(sha);
        let objects = self.objects.clone();
        self.rt
            .block_on(async move { objects.get(&key).await?.bytes().await })
            .map(|b| b.to_vec())
            .map_err(|e| match e {
                object_store::Error::NotFound { .. } => std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("{sha} is not in {}", self.shown),
                ),
                e => io_err(format!("reading {sha} from {}: {e}", self.shown)),
            })
    }
}

/// How old a staging file must be to be taken for a killed process's: a
/// store directory may be shared by several processes of one machine, and
/// a live put's staging file lives for milliseconds.
const STALE_STAGING: std::time::Duration = std::time::Duration::from_secs(600);

/// Removes `object_store`'s staging files (`<name>#<n>`) a killed process
/// left in `blobs/<aa>/` ([`STALE_STAGING`] old): never content addresses,
/// so never read, but not to be left lying.
fn remove_staging(blobs: &Path) {
    let Ok(dirs) = std::fs::read_dir(blobs) else {
        return;
    };
    for d in dirs.flatten() {
        let Ok(files) = std::fs::read_dir(d.path()) else {
            continue;
        };
        for f in files.flatten() {
            let stale = f
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age >= STALE_STAGING);
            if stale && f.file_name().to_string_lossy().contains('#') {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
}

#[cfg(feature = "s3")]
fn s3(bucket: &str) -> anyhow::Result<Arc<dyn ObjectStore>> {
    let s = object_store::aws::AmazonS3Builder::from_env()
        .with_bucket_name(bucket)
        .build()
        .map_err(|e| anyhow::anyhow!("--store s3://{bucket}: {e}"))?;
    Ok(Arc::new(s))
}

#[cfg(not(feature = "s3"))]
fn s3(bucket: &str) -> anyhow::Result<Arc<dyn ObjectStore>> {
    anyhow::bail!(
        "--store s3://{bucket}: this fmscope was built without S3 support: build it with `--features fmscope-cli/s3`"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rt() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap()
    }

    /// A blob whose bytes changed on the disk is refused with its address,
    /// not returned; the intact one beside it still reads.
    #[test]
    fn inv_a_corrupt_blob_is_refused_never_served() {
        let rt = rt();
        let d = tempfile::tempdir().unwrap();
        let loc = Location::parse(None, d.path()).unwrap();
        let s = Store::open(d.path(), &loc, rt.handle().clone()).unwrap();
        let good = s.put(b"a run that stays whole").unwrap();
        let bad = s.put(b"a run whose disk goes bad").unwrap();
        std::fs::write(s.path_of(&bad).unwrap(), b"a run whose disk goes BAD").unwrap();
        let e = s.read(&bad).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        let msg = e.to_string();
        assert!(msg.contains(&bad) && msg.contains("corrupt"), "{msg}");
        assert_eq!(s.read(&good).unwrap(), b"a run that stays whole");
    }

    #[test]
    fn inv_store_names_files_by_content_and_keeps_one_copy() {
        let rt = rt();
        let d = tempfile::tempdir().unwrap();
        let loc = Location::parse(None, d.path()).unwrap();
        let s = Store::open(d.path(), &loc, rt.handle().clone()).unwrap();
        let a = s.put(b"hello").unwrap();
        assert_eq!(
            a,
            // SHA-256("hello"), as `printf hello | sha256sum` prints it.
            "2cf24dba5fb0a30e26e83b2ac5b9e29e1b161e5c1fa7425e73043362938b9824"
        );
        assert_eq!(s.put(b"hello").unwrap(), a);
        assert_eq!(s.read(&a).unwrap(), b"hello");
        // The same layout as before object_store: DIR/blobs/aa/<sha>.
        assert_eq!(
            std::fs::read(d.path().join("blobs/2c").join(&a)).unwrap(),
            b"hello"
        );
        assert!(s.path_of("../../etc/passwd").is_none());
        assert!(s.read("../../etc/passwd").is_err());
        let missing = "0".repeat(64);
        assert_eq!(
            s.read(&missing).unwrap_err().kind(),
            std::io::ErrorKind::NotFound
        );
        // An abandoned write leaves nothing behind.
        let mut p = s.pending().unwrap();
        p.write(b"half").unwrap();
        drop(p);
        assert_eq!(std::fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
        // A committed one is in place and its temporary file gone.
        let mut p = s.pending().unwrap();
        p.write(b"whole").unwrap();
        let w = s.commit(p).unwrap();
        assert_eq!(s.read(&w).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
        // What a killed process left in tmp/ (and a staging file in
        // blobs/) is removed on the next open; the blobs stay.
        std::fs::write(d.path().join("tmp").join("stray"), b"x").unwrap();
        let staged = d.path().join("blobs/2c").join(format!("{a}#1"));
        std::fs::write(&staged, b"x").unwrap();
        let fresh = d.path().join("blobs/2c").join(format!("{a}#2"));
        std::fs::write(&fresh, b"x").unwrap();
        std::fs::File::options()
            .write(true)
            .open(&staged)
            .unwrap()
            .set_modified(std::time::SystemTime::now() - 2 * STALE_STAGING)
            .unwrap();
        let s = Store::open(d.path(), &loc, rt.handle().clone()).unwrap();
        assert_eq!(std::fs::read_dir(d.path().join("tmp")).unwrap().count(), 0);
        // The stale staging file went; a fresh one may be another live
        // process's put and stays.
        assert!(!staged.exists() && fresh.exists());
        assert_eq!(
            std::fs::read_dir(d.path().join("blobs/2c"))
                .unwrap()
                .count(),
            2
        );
        assert_eq!(s.read(&a).unwrap(), b"hello");
    }

    #[test]
    fn inv_store_location_is_parsed_or_refused_by_name() {
        let d = Path::new("/data");
        assert_eq!(
            Location::parse(None, d).unwrap(),
            Location::Local("/data".into())
        );
        assert_eq!(
            Location::parse(Some("file:///srv/blobs"), d).unwrap(),
            Location::Local("/srv/blobs".into())
        );
        assert_eq!(
            Location::parse(Some("s3://lab/fms/runs/"), d).unwrap(),
            Location::S3 {
                bucket: "lab".into(),
                prefix: "fms/runs".into()
            }
        );
        let e = Location::parse(Some("gs://x"), d).unwrap_err().to_string();
        assert!(e.contains("gs://x") && e.contains("s3://"), "{e}");
        let e = Location::parse(Some("s3:///p"), d).unwrap_err().to_string();
        assert!(e.contains("no bucket"), "{e}");
    }
}
