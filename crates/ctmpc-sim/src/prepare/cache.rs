//! The metric cache: a synthesised metric stored under a key that names everything it was
//! synthesised from, so that the same synthesis never runs twice.
//!
//! An entry is the file `{dir}/{key}.json`:
//! ```json
//! { "ctmpc_metric_cache": 1, "key": "…", "material": { … }, "metric": "<metric file>" }
//! ```
//! `material` is what the key hashes (the plant's name, identity, fingerprint and
//! dimensions, every synthesis setting, the search, the reference region of a
//! `beta = "max"` search, the format versions and the crate's version); `metric` is the
//! text `ctmpc synthesize` would write. The key is the 128-bit FNV-1a hash of `material`
//! as JSON; a hit also compares `material` itself, so a hash collision is a miss.
//!
//! An entry is written to a temporary file in the cache folder (named after the process
//! and a counter, so two writers never share one) and renamed into place: a reader sees
//! a complete entry or none, and of two runs that store the same key at once the last
//! rename wins with an equally complete file.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use ctmpc_metric::{
    plant_fingerprint, BetaSearch, BetaTarget, Metric, SynthesisSettings, UsableRegion,
    METRIC_FORMAT_VERSION,
};
use ctmpc_model::Plant;
use serde::{Deserialize, Serialize};

use super::metric::check_covers;

/// The layout of a cache entry; a change of it (or of the metric file's format version)
/// makes every old entry a miss.
pub const CACHE_FORMAT_VERSION: u32 = 1;

/// What a cache key names: everything the synthesised metric depends on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct KeyMaterial {
    cache_format: u32,
    metric_format: u32,
    /// The version of this crate (a new synthesis may give another metric).
    crate_version: String,
    plant: String,
    plant_identity: Option<String>,
    plant_fingerprint: String,
    /// `[N, M, P]`.
    dimensions: [usize; 3],
    settings: SynthesisSettings,
    search: BetaSearch,
    region: Option<UsableRegion>,
}

/// One cache entry as stored.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    ctmpc_metric_cache: u32,
    key: String,
    material: serde_json::Value,
    metric: String,
}

/// The cache entry of one synthesis ([`super::obtain_metric_with`]).
#[derive(Debug, Clone)]
pub(crate) struct MetricCache {
    dir: PathBuf,
    key: String,
    path: PathBuf,
    material: serde_json::Value,
}

impl MetricCache {
    /// The entry in `dir` for `plant` synthesised with `settings` and `search` (and the
    /// `region` of a `beta = "max"` search).
    pub(crate) fn new<Pl, const N: usize, const M: usize, const P: usize>(
        dir: &Path,
        plant: &Pl,
        settings: &SynthesisSettings,
        search: &BetaSearch,
        region: Option<&UsableRegion>,
    ) -> Self
    where
        Pl: Plant<N, M, P>,
    {
        let material = KeyMaterial {
            cache_format: CACHE_FORMAT_VERSION,
            metric_format: METRIC_FORMAT_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            plant: plant.name().to_string(),
            plant_identity: plant.identity().map(str::to_string),
            plant_fingerprint: plant_fingerprint(plant),
            dimensions: [N, M, P],
            settings: settings.clone(),
            // Only a failed synthesis runs the diagnosis, and failures are not stored.
            search: BetaSearch {
                diagnose_search: true,
                ..search.clone()
            },
            region: region.cloned(),
        };
        let material = serde_json::to_value(&material).unwrap_or(serde_json::Value::Null);
        let key = fnv128_hex(material.to_string().as_bytes());
        let path = dir.join(format!("{key}.json"));
        Self {
            dir: dir.to_path_buf(),
            key,
            path,
            material,
        }
    }

    /// The key (32 hexadecimal digits).
    pub(crate) fn key(&self) -> &str {
        &self.key
    }

    /// The entry's file.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// The cache folder.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// The cached metric: `Ok(None)` when there is no entry, `Err(reason)` when there is
    /// one that must not be used (unreadable, another layout or key, a metric that fails
    /// the checks of a metric file, another plant, or a `beta` other than the fixed one).
    pub(crate) fn load<Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        plant: &Pl,
        beta: f64,
        target: BetaTarget,
    ) -> Result<Option<Metric<N, M>>, String>
    where
        Pl: Plant<N, M, P>,
    {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("cannot read it: {e}")),
        };
        let entry: Entry =
            serde_json::from_str(&text).map_err(|e| format!("not a cache entry: {e}"))?;
        if entry.ctmpc_metric_cache != CACHE_FORMAT_VERSION {
            return Err(format!(
                "cache format {} (this version writes {CACHE_FORMAT_VERSION})",
                entry.ctmpc_metric_cache
            ));
        }
        if entry.key != self.key || entry.material != self.material {
            return Err(
                "its key material differs from this synthesis' (a hash collision or an edited entry)"
                    .into(),
            );
        }
        let metric = Metric::<N, M>::from_json(&entry.metric).map_err(|e| e.to_string())?;
        check_covers(&metric, plant, &self.path, true).map_err(|e| e.to_string())?;
        if target == BetaTarget::Fixed && metric.beta != beta {
            return Err(format!(
                "its beta = {} is not the requested {beta}",
                metric.beta
            ));
        }
        Ok(Some(metric))
    }

    /// Store `metric` under this key: written to a temporary file in the cache folder
    /// and renamed into place.
    ///
    /// # Errors
    /// A message saying what failed (the caller warns; the run goes on).
    pub(crate) fn store<const N: usize, const M: usize>(
        &self,
        metric: &Metric<N, M>,
    ) -> Result<(), String> {
        let entry = Entry {
            ctmpc_metric_cache: CACHE_FORMAT_VERSION,
            key: self.key.clone(),
            material: self.material.clone(),
            metric: metric.to_json().map_err(|e| e.to_string())?,
        };
        let text = serde_json::to_string(&entry).map_err(|e| e.to_string())?;
        write_renamed(&self.path, text.as_bytes()).map_err(|e| {
            format!(
                "cannot write `{}`: {e}; check that the cache folder is writable, or run with --no-cache",
                self.path.display()
            )
        })
    }
}

/// Write `bytes` to a temporary file beside `path` (unique to this process and call) and
/// rename it into place.
fn write_renamed(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let part = dir.join(format!(
        ".{name}.{}.{}.part",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let written = std::fs::File::create(&part).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    let renamed = written.and_then(|()| std::fs::rename(&part, path));
    if renamed.is_err() {
        let _ = std::fs::remove_file(&part);
    }
    renamed
}

/// The 128-bit FNV-1a hash of `bytes` as 32 hexadecimal digits.
fn fnv128_hex(bytes: &[u8]) -> String {
    const OFFSET: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    const PRIME: u128 = 0x0000_0000_0100_0000_0000_0000_0000_013b;
    let h = bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u128::from(b)).wrapping_mul(PRIME));
    format!("{h:032x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv128_of_known_strings() {
        // The published FNV-1a 128-bit test vectors.
        assert_eq!(fnv128_hex(b""), "6c62272e07bb014262b821756295c58d");
        assert_eq!(fnv128_hex(b"a"), "d228cb696f1a8caf78912b704e4a8964");
    }

    #[test]
    fn renamed_writes_leave_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("ctmpc-cache-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("k.json");
        std::thread::scope(|s| {
            for i in 0..4 {
                let path = &path;
                s.spawn(move || write_renamed(path, format!("{{\"i\": {i}}}").as_bytes()));
            }
        });
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            text.starts_with("{\"i\": ") && text.ends_with('}'),
            "{text}"
        );
        let left: Vec<_> = std::fs::read_dir(&dir)
            .map(|r| r.flatten().map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert_eq!(left.len(), 1, "{left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
