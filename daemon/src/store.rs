//! The mission, scene and plan store: content-addressed files on disk, written atomically.
//!
//! Layout under the store directory: `missions/`, `scenes/` and `plans/`, each holding per
//! object `<id>.meta.json` (its [`Meta`]) and `<id>.<ext>` (its bytes). Ids are the first
//! 128 bits of the SHA-256 of the canonical bytes, in hex ([`content_id`]); a mission's
//! canonical bytes are its JSON with sorted keys and no white space, a scene's are the
//! uploaded bytes, a plan's id is the digest of what was asked (mission, scene, options).
//!
//! Every file is written to a temporary file in the same directory, fsynced, renamed into
//! place and the directory fsynced. The metadata is written first and the bytes last: an
//! object exists once its bytes are in place, and only then is it acknowledged. On open,
//! temporary files and metadata without bytes (a write cut short) are removed, so after a
//! `kill -9` at any moment the store holds every acknowledged object and no partial one.
//! Deletion removes the bytes first.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// What kind of object a store entry is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// A mission document (flightd/mission@1 or a Horus shot), canonical JSON.
    Mission,
    /// A scene mesh (PLY or OBJ).
    Scene,
    /// A plan report (the JSON `flightd plan --json` prints).
    Plan,
    /// The flight path of a plan (`flightd plan --path-out`), under the plan's id.
    Path,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 4] = [Kind::Mission, Kind::Scene, Kind::Plan, Kind::Path];

    fn dir(self) -> &'static str {
        match self {
            Kind::Mission => "missions",
            Kind::Scene => "scenes",
            Kind::Plan => "plans",
            Kind::Path => "paths",
        }
    }

    /// Singular name, for messages.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Mission => "mission",
            Kind::Scene => "scene",
            Kind::Plan => "plan",
            Kind::Path => "flight path",
        }
    }
}

/// What the store knows of an object besides its bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Content id (32 hex digits).
    pub id: String,
    /// Object kind.
    pub kind: Kind,
    /// Human name: the mission's `name`, the scene's upload name, the plan's mission name.
    pub name: String,
    /// Format of the bytes: `flightd-mission`, `horus-shot`, `ply`, `obj`, `plan-report`.
    pub format: String,
    /// Size of the bytes, bytes.
    pub bytes: u64,
    /// When it was stored, Unix time, ms.
    pub created_unix_ms: u64,
    /// Kind-specific facts (a mission's `shot` / `scan` kind and scene, a plan's mission,
    /// scene, options and verdict).
    #[serde(default)]
    pub details: BTreeMap<String, serde_json::Value>,
}

/// Quotas of the store.
#[derive(Clone, Copy, Debug)]
pub struct Quotas {
    /// Total bytes of every object's bytes.
    pub max_bytes: u64,
    /// Objects per kind, in [`Kind::ALL`] order.
    pub max_count: [usize; 4],
}

/// What [`Store::open`] found and cleaned.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Recovery {
    /// Temporary files of interrupted writes removed.
    pub temporary_files_removed: usize,
    /// Objects whose write was cut short (metadata without bytes, or bytes of the wrong
    /// size), removed.
    pub partial_objects_removed: usize,
    /// Files that are no object of the store (bytes without metadata, unreadable
    /// metadata), removed.
    pub stray_files_removed: usize,
}

/// Usage of the store.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Usage {
    /// Total bytes stored.
    pub bytes: u64,
    /// Quota of bytes.
    pub max_bytes: u64,
    /// Missions stored.
    pub missions: usize,
    /// Scenes stored.
    pub scenes: usize,
    /// Plans stored.
    pub plans: usize,
    /// Flight paths stored.
    pub paths: usize,
}

/// Why the store refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A quota would be exceeded.
    #[error(
        "store quota: {what} would exceed the limit of {limit} (delete {kind}s or raise the limit in the config)"
    )]
    Quota {
        /// What would overflow (`"bytes"`, `"missions"`, …).
        what: &'static str,
        /// The limit.
        limit: u64,
        /// The kind to delete.
        kind: &'static str,
    },
    /// No such object.
    #[error("no {kind} with id {id:?}")]
    NotFound {
        /// Object kind.
        kind: &'static str,
        /// The id asked for.
        id: String,
    },
    /// A file operation failed.
    #[error("store {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The content id of canonical bytes: the first 128 bits of SHA-256, 32 hex digits.
pub fn content_id(canonical: &[u8]) -> String {
    let digest = Sha256::digest(canonical);
    digest[..16].iter().map(|b| format!("{b:02x}")).collect()
}

/// Whether `s` is shaped like a content id (32 lowercase hex digits): anything else is
/// never looked up on disk.
pub fn is_id(s: &str) -> bool {
    s.len() == 32
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// The canonical bytes of a JSON document: keys sorted, no white space.
pub fn canonical_json(value: &serde_json::Value) -> Vec<u8> {
    // serde_json's map is ordered by key (no `preserve_order` feature), so serialising a
    // parsed value sorts every object's keys.
    serde_json::to_vec(value).expect("a JSON value serialises")
}

/// The store. Its index is in memory behind a mutex held only for map operations; file
/// writes happen outside it.
pub struct Store {
    dir: PathBuf,
    quotas: Quotas,
    index: Mutex<BTreeMap<(Kind, String), Meta>>,
}

const META_EXT: &str = ".meta.json";
const TMP_PREFIX: &str = ".tmp-";

fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn data_ext(meta: &Meta) -> &'static str {
    match meta.format.as_str() {
        "ply" => "ply",
        "obj" => "obj",
        _ => "json",
    }
}

/// Writes `bytes` to `path` atomically: temporary file, fsync, rename, fsync of the
/// directory.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = path.parent().expect("store files live in a directory");
    let mut rnd = [0u8; 8];
    getrandom::fill(&mut rnd).map_err(|e| StoreError::Io {
        path: dir.into(),
        source: std::io::Error::other(e.to_string()),
    })?;
    let tmp = dir.join(format!(
        "{TMP_PREFIX}{}",
        rnd.iter().map(|b| format!("{b:02x}")).collect::<String>()
    ));
    let result = (|| {
        let mut f = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io(path))?;
        sync_dir(dir)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

impl Store {
    /// Opens (creating when absent) the store in `dir`, cleaning what interrupted writes
    /// left behind.
    pub fn open(dir: &Path, quotas: Quotas) -> Result<(Store, Recovery), StoreError> {
        let mut recovery = Recovery::default();
        let mut index = BTreeMap::new();
        fs::create_dir_all(dir).map_err(io(dir))?;
        for kind in Kind::ALL {
            let kdir = dir.join(kind.dir());
            fs::create_dir_all(&kdir).map_err(io(&kdir))?;
            let mut metas = Vec::new();
            let mut datas = BTreeMap::new();
            for entry in fs::read_dir(&kdir).map_err(io(&kdir))? {
                let entry = entry.map_err(io(&kdir))?;
                let name = entry.file_name().to_string_lossy().into_owned();
                let path = entry.path();
                if name.starts_with(TMP_PREFIX) {
                    fs::remove_file(&path).map_err(io(&path))?;
                    recovery.temporary_files_removed += 1;
                } else if let Some(id) = name.strip_suffix(META_EXT) {
                    metas.push((id.to_string(), path));
                } else {
                    let id = name.split('.').next().unwrap_or("").to_string();
                    datas.insert(id, path);
                }
            }
            for (id, meta_path) in metas {
                let meta: Option<Meta> = fs::read(&meta_path)
                    .ok()
                    .and_then(|b| serde_json::from_slice(&b).ok())
                    .filter(|m: &Meta| m.id == id && m.kind == kind && is_id(&id));
                let Some(meta) = meta else {
                    fs::remove_file(&meta_path).map_err(io(&meta_path))?;
                    if let Some(p) = datas.remove(&id) {
                        fs::remove_file(&p).map_err(io(&p))?;
                    }
                    recovery.stray_files_removed += 1;
                    continue;
                };
                let data_path = kdir.join(format!("{id}.{}", data_ext(&meta)));
                let complete = datas.remove(&id).is_some_and(|p| {
                    p == data_path && fs::metadata(&p).is_ok_and(|m| m.len() == meta.bytes)
                });
                if complete {
                    index.insert((kind, id), meta);
                } else {
                    let _ = fs::remove_file(&data_path);
                    fs::remove_file(&meta_path).map_err(io(&meta_path))?;
                    recovery.partial_objects_removed += 1;
                }
            }
            for (_, p) in datas {
                fs::remove_file(&p).map_err(io(&p))?;
                recovery.stray_files_removed += 1;
            }
            sync_dir(&kdir)?;
        }
        Ok((
            Store {
                dir: dir.to_path_buf(),
                quotas,
                index: Mutex::new(index),
            },
            recovery,
        ))
    }

    fn index(&self) -> std::sync::MutexGuard<'_, BTreeMap<(Kind, String), Meta>> {
        // The index is only ever mutated by whole-entry inserts and removes, so a panic
        // while it was held cannot leave it half-changed.
        self.index.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The file holding an object's bytes.
    pub fn data_path(&self, meta: &Meta) -> PathBuf {
        self.dir
            .join(meta.kind.dir())
            .join(format!("{}.{}", meta.id, data_ext(meta)))
    }

    fn meta_path(&self, kind: Kind, id: &str) -> PathBuf {
        self.dir.join(kind.dir()).join(format!("{id}{META_EXT}"))
    }

    /// Stores `bytes` under `meta` (its `id`, `kind`, `name`, `format`, `details`; `bytes`
    /// and `created_unix_ms` are filled in). Returns the stored metadata and whether it is
    /// new: an object already stored under the id is kept as it is.
    pub fn put(&self, mut meta: Meta, bytes: &[u8]) -> Result<(Meta, bool), StoreError> {
        if let Some(existing) = self.get(meta.kind, &meta.id) {
            return Ok((existing, false));
        }
        meta.bytes = bytes.len() as u64;
        meta.created_unix_ms = now_unix_ms();
        self.check_quota(meta.kind, meta.bytes)?;
        let meta_bytes = serde_json::to_vec_pretty(&meta).expect("metadata serialises");
        write_atomic(&self.meta_path(meta.kind, &meta.id), &meta_bytes)?;
        write_atomic(&self.data_path(&meta), bytes)?;
        self.index()
            .insert((meta.kind, meta.id.clone()), meta.clone());
        Ok((meta, true))
    }

    /// Replaces the bytes and metadata of an object (plans are re-planned under the same
    /// id); atomic as [`Store::put`].
    pub fn replace(&self, mut meta: Meta, bytes: &[u8]) -> Result<Meta, StoreError> {
        let old = self.get(meta.kind, &meta.id).map_or(0, |m| m.bytes);
        meta.bytes = bytes.len() as u64;
        meta.created_unix_ms = now_unix_ms();
        if old == 0 {
            self.check_quota(meta.kind, meta.bytes)?;
        } else if meta.bytes > old {
            self.check_bytes(meta.bytes - old)?;
        }
        // Bytes of the new size under the old metadata would read as partial; remove the
        // old object first so that a kill in between loses only the replaced plan.
        if old > 0 {
            self.delete(meta.kind, &meta.id)?;
        }
        let meta_bytes = serde_json::to_vec_pretty(&meta).expect("metadata serialises");
        write_atomic(&self.meta_path(meta.kind, &meta.id), &meta_bytes)?;
        write_atomic(&self.data_path(&meta), bytes)?;
        self.index()
            .insert((meta.kind, meta.id.clone()), meta.clone());
        Ok(meta)
    }

    fn check_bytes(&self, extra: u64) -> Result<(), StoreError> {
        let used: u64 = self.index().values().map(|m| m.bytes).sum();
        if used + extra > self.quotas.max_bytes {
            return Err(StoreError::Quota {
                what: "bytes",
                limit: self.quotas.max_bytes,
                kind: "object",
            });
        }
        Ok(())
    }

    fn check_quota(&self, kind: Kind, bytes: u64) -> Result<(), StoreError> {
        let index = self.index();
        let count = index.keys().filter(|(k, _)| *k == kind).count();
        let max = self.quotas.max_count[kind as usize];
        if count + 1 > max {
            return Err(StoreError::Quota {
                what: kind.dir(),
                limit: max as u64,
                kind: kind.name(),
            });
        }
        let used: u64 = index.values().map(|m| m.bytes).sum();
        if used + bytes > self.quotas.max_bytes {
            return Err(StoreError::Quota {
                what: "bytes",
                limit: self.quotas.max_bytes,
                kind: kind.name(),
            });
        }
        Ok(())
    }

    /// The metadata of an object.
    pub fn get(&self, kind: Kind, id: &str) -> Option<Meta> {
        self.index().get(&(kind, id.to_string())).cloned()
    }

    /// The metadata of an object, or [`StoreError::NotFound`].
    pub fn find(&self, kind: Kind, id: &str) -> Result<Meta, StoreError> {
        self.get(kind, id).ok_or_else(|| StoreError::NotFound {
            kind: kind.name(),
            id: id.chars().take(64).collect(),
        })
    }

    /// The bytes of an object.
    pub fn read(&self, kind: Kind, id: &str) -> Result<(Meta, Vec<u8>), StoreError> {
        let meta = self.find(kind, id)?;
        let path = self.data_path(&meta);
        let bytes = fs::read(&path).map_err(io(&path))?;
        Ok((meta, bytes))
    }

    /// Every object of a kind, newest first.
    pub fn list(&self, kind: Kind) -> Vec<Meta> {
        let mut v: Vec<Meta> = self
            .index()
            .iter()
            .filter(|((k, _), _)| *k == kind)
            .map(|(_, m)| m.clone())
            .collect();
        v.sort_by(|a, b| {
            b.created_unix_ms
                .cmp(&a.created_unix_ms)
                .then(a.id.cmp(&b.id))
        });
        v
    }

    /// Removes an object: its bytes first (from then on it does not exist), then its
    /// metadata.
    pub fn delete(&self, kind: Kind, id: &str) -> Result<Meta, StoreError> {
        let meta = self.find(kind, id)?;
        let data = self.data_path(&meta);
        fs::remove_file(&data).map_err(io(&data))?;
        let mp = self.meta_path(kind, id);
        fs::remove_file(&mp).map_err(io(&mp))?;
        sync_dir(&self.dir.join(kind.dir()))?;
        self.index().remove(&(kind, id.to_string()));
        Ok(meta)
    }

    /// How much is stored.
    pub fn usage(&self) -> Usage {
        let index = self.index();
        let count = |k: Kind| index.keys().filter(|(kk, _)| *kk == k).count();
        Usage {
            bytes: index.values().map(|m| m.bytes).sum(),
            max_bytes: self.quotas.max_bytes,
            missions: count(Kind::Mission),
            scenes: count(Kind::Scene),
            plans: count(Kind::Plan),
            paths: count(Kind::Path),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quotas() -> Quotas {
        Quotas {
            max_bytes: 1 << 20,
            max_count: [3, 2, 10, 10],
        }
    }

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("flightd-store-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn mission(text: &str) -> (Meta, Vec<u8>) {
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let bytes = canonical_json(&v);
        let meta = Meta {
            id: content_id(&bytes),
            kind: Kind::Mission,
            name: v["name"].as_str().unwrap_or("").into(),
            format: "flightd-mission".into(),
            bytes: 0,
            created_unix_ms: 0,
            details: BTreeMap::new(),
        };
        (meta, bytes)
    }

    #[test]
    fn canonical_ids_ignore_key_order_and_white_space() {
        let (a, _) = mission(r#"{"name": "x", "kind": "shot"}"#);
        let (b, _) = mission("{\"kind\":\"shot\",\n \"name\":\"x\"}");
        let (c, _) = mission(r#"{"name": "y", "kind": "shot"}"#);
        assert_eq!(a.id, b.id);
        assert_ne!(a.id, c.id);
        assert!(is_id(&a.id));
        // SHA-256("") starts e3b0c442 98fc1c14 9afbf4c8 996fb924.
        assert_eq!(content_id(b""), "e3b0c44298fc1c149afbf4c8996fb924");
    }

    #[test]
    fn put_get_list_delete_survive_reopen() {
        let dir = tmpdir("roundtrip");
        let (store, rec) = Store::open(&dir, quotas()).unwrap();
        assert_eq!(rec, Recovery::default());
        let (m, bytes) = mission(r#"{"name": "one"}"#);
        let (stored, new) = store.put(m.clone(), &bytes).unwrap();
        assert!(new);
        assert_eq!(stored.bytes, bytes.len() as u64);
        let (_, again) = store.put(m.clone(), &bytes).unwrap();
        assert!(!again, "the same content is stored once");
        drop(store);
        let (store, rec) = Store::open(&dir, quotas()).unwrap();
        assert_eq!(rec, Recovery::default());
        assert_eq!(store.read(Kind::Mission, &m.id).unwrap().1, bytes);
        assert_eq!(store.list(Kind::Mission).len(), 1);
        store.delete(Kind::Mission, &m.id).unwrap();
        assert!(matches!(
            store.read(Kind::Mission, &m.id),
            Err(StoreError::NotFound { .. })
        ));
        drop(store);
        let (store, _) = Store::open(&dir, quotas()).unwrap();
        assert_eq!(store.usage().missions, 0);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn interrupted_writes_are_cleaned_on_open() {
        let dir = tmpdir("recovery");
        let (store, _) = Store::open(&dir, quotas()).unwrap();
        let (kept, kept_bytes) = mission(r#"{"name": "kept"}"#);
        store.put(kept.clone(), &kept_bytes).unwrap();
        drop(store);
        let mdir = dir.join("missions");
        // A write cut before its rename, one cut between metadata and bytes, one whose
        // bytes are short, and a stray data file.
        fs::write(mdir.join(".tmp-0011223344556677"), b"{\"na").unwrap();
        let (cut, _) = mission(r#"{"name": "cut"}"#);
        let mut cut_meta = cut.clone();
        cut_meta.bytes = 20;
        fs::write(
            mdir.join(format!("{}{META_EXT}", cut.id)),
            serde_json::to_vec(&cut_meta).unwrap(),
        )
        .unwrap();
        let (short, _) = mission(r#"{"name": "short"}"#);
        let mut short_meta = short.clone();
        short_meta.bytes = 100;
        fs::write(
            mdir.join(format!("{}{META_EXT}", short.id)),
            serde_json::to_vec(&short_meta).unwrap(),
        )
        .unwrap();
        fs::write(mdir.join(format!("{}.json", short.id)), b"{}").unwrap();
        fs::write(mdir.join("0123456789abcdef0123456789abcdef.json"), b"{}").unwrap();
        let (store, rec) = Store::open(&dir, quotas()).unwrap();
        assert_eq!(
            rec,
            Recovery {
                temporary_files_removed: 1,
                partial_objects_removed: 2,
                stray_files_removed: 1,
            }
        );
        assert_eq!(store.list(Kind::Mission).len(), 1);
        assert_eq!(store.read(Kind::Mission, &kept.id).unwrap().1, kept_bytes);
        assert_eq!(
            fs::read_dir(&mdir).unwrap().count(),
            2,
            "only kept's two files"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn quotas_refuse_with_what_to_do() {
        let dir = tmpdir("quota");
        let (store, _) = Store::open(&dir, quotas()).unwrap();
        for i in 0..3 {
            let (m, b) = mission(&format!(r#"{{"name": "m{i}"}}"#));
            store.put(m, &b).unwrap();
        }
        let (m, b) = mission(r#"{"name": "fourth"}"#);
        let e = store.put(m, &b).unwrap_err().to_string();
        assert!(e.contains("missions") && e.contains("limit of 3"), "{e}");
        let mut big = Meta {
            kind: Kind::Scene,
            format: "ply".into(),
            ..mission("{}").0
        };
        let bytes = vec![0u8; (1 << 20) + 1];
        big.id = content_id(&bytes);
        let e = store.put(big, &bytes).unwrap_err().to_string();
        assert!(e.contains("bytes"), "{e}");
        assert_eq!(store.usage().scenes, 0);
        fs::remove_dir_all(&dir).unwrap();
    }
}
