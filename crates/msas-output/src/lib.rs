//! Outputs written whole or not at all (CONTRACT §8): a command never replaces an existing
//! output unless the user said so (`--force`), and a command that is interrupted, fails or
//! panics leaves what was there before as it was.
//!
//! Both come from one rule: everything is written under a temporary name beside its target,
//! in the same folder and so on the same file system, and renamed onto the target only when
//! it is complete. A rename within a file system is atomic, so a reader sees the old file or
//! the new one, never a part of either. What an interruption leaves is a hidden
//! `.NAME.partial-…` beside the target, which no reader of the target looks at; a
//! [`StagedFile`] or [`StagedDir`] dropped without [`commit`](StagedFile::commit) removes its
//! own.
//!
//! ```
//! use msas_output::{Existing, StagedDir, StagedFile};
//! # let tmp = tempfile::tempdir()?;
//! let target = tmp.path().join("calibration.json");
//! let staged = StagedFile::new(&target, Existing::Refuse)?;
//! std::fs::write(staged.path(), "{}\n")?;
//! assert!(!target.exists(), "nothing at the target before the commit");
//! staged.commit()?;
//! assert_eq!(std::fs::read_to_string(&target)?, "{}\n");
//!
//! // A second run is refused, and the first run's file is untouched.
//! let refused = StagedFile::new(&target, Existing::Refuse).unwrap_err();
//! assert!(refused.to_string().contains("already exists"));
//!
//! // A folder of results: files land beside what the folder held only on commit.
//! let dir = tmp.path().join("results");
//! let staged = StagedDir::new(&dir, Existing::Refuse)?;
//! std::fs::write(staged.path().join("a.csv"), "x\n1\n")?;
//! staged.commit()?;
//! assert_eq!(std::fs::read_to_string(dir.join("a.csv"))?, "x\n1\n");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// What to do about an output that exists already.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Existing {
    /// Stop before any work, with [`Error::Exists`].
    #[default]
    Refuse,
    /// Replace it once the new output is complete (`--force`).
    Replace,
}

impl Existing {
    /// `Replace` when the user gave `--force`, else `Refuse`.
    pub fn from_force(force: bool) -> Self {
        if force {
            Existing::Replace
        } else {
            Existing::Refuse
        }
    }
}

/// Why an output cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The output exists and [`Existing::Refuse`] was asked.
    #[error("{} already exists: give another output, or --force to replace it", path.display())]
    Exists {
        /// The existing output.
        path: PathBuf,
    },
    /// A file was asked for where a folder is, or the other way round.
    #[error("{} is {what}", path.display())]
    Kind {
        /// The output.
        path: PathBuf,
        /// What is in the way ("a folder, not a file", …).
        what: &'static str,
    },
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
}

/// The result of this crate's operations.
pub type Result<T> = std::result::Result<T, Error>;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_owned(),
        source,
    }
}

/// Whether `path` holds an output: a file (or link) of that name, or a folder with anything
/// in it. An empty folder holds none.
pub fn occupied(path: &Path) -> Result<bool> {
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(io(path)(e)),
        Ok(meta) if meta.is_dir() => {
            let mut entries = std::fs::read_dir(path).map_err(io(path))?;
            Ok(entries.next().is_some())
        }
        Ok(_) => Ok(true),
    }
}

/// Fails with [`Error::Exists`] if `path` is [`occupied`] and `existing` refuses: the check a
/// command makes before any work, for every output it will write.
pub fn check(path: &Path, existing: Existing) -> Result<()> {
    if existing == Existing::Refuse && occupied(path)? {
        return Err(Error::Exists {
            path: path.to_owned(),
        });
    }
    Ok(())
}

/// A name beside `target` that nothing else uses: `.NAME.KIND-PID-N`.
fn beside(target: &Path, kind: &str) -> Result<PathBuf> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = target.file_name().ok_or_else(|| Error::Kind {
        path: target.to_owned(),
        what: "not a name a file or folder can have (it ends in .. or /)",
    })?;
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let hidden = format!(
        ".{}.{kind}-{}-{n}",
        name.to_string_lossy(),
        std::process::id()
    );
    Ok(target.with_file_name(hidden))
}

/// The folder `path` lives in (created if missing), `.` for a bare name.
fn ensure_parent(path: &Path) -> Result<()> {
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(parent) => std::fs::create_dir_all(parent).map_err(io(parent)),
        None => Ok(()),
    }
}

/// `.` and `..` and paths ending in them name a folder through another name: resolve them,
/// so that the temporary name goes beside the real folder.
fn resolved(target: &Path) -> Result<PathBuf> {
    if target.file_name().is_some() {
        return Ok(target.to_owned());
    }
    std::fs::canonicalize(target).map_err(io(target))
}

/// One file, written under a temporary name beside its target and renamed onto it by
/// [`commit`](Self::commit). Dropped uncommitted, it removes what was written.
#[derive(Debug)]
pub struct StagedFile {
    target: PathBuf,
    temp: PathBuf,
    committed: bool,
}

impl StagedFile {
    /// Checks `target` against `existing` (before any work: refused at once) and picks the
    /// temporary name beside it; the caller writes the file at [`path`](Self::path).
    pub fn new(target: &Path, existing: Existing) -> Result<Self> {
        if target.is_dir() {
            return Err(Error::Kind {
                path: target.to_owned(),
                what: "a folder: give a file name",
            });
        }
        check(target, existing)?;
        ensure_parent(target)?;
        Ok(StagedFile {
            target: target.to_owned(),
            temp: beside(target, "partial")?,
            committed: false,
        })
    }

    /// Where to write the file until it is complete.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The file's final name.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Writes `bytes` as the whole file.
    pub fn write(&self, bytes: impl AsRef<[u8]>) -> Result<()> {
        std::fs::write(&self.temp, bytes).map_err(io(&self.target))
    }

    /// Puts the file on the disk and gives it its name, replacing what had it.
    pub fn commit(mut self) -> Result<()> {
        let file = std::fs::File::open(&self.temp).map_err(io(&self.target))?;
        file.sync_all().map_err(io(&self.target))?;
        std::fs::rename(&self.temp, &self.target).map_err(io(&self.target))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// A folder of results, written into a temporary folder beside its target and moved into it
/// by [`commit`](Self::commit): each file replaces the file of its name, files of the target
/// that this run did not write stay, and folders marked with
/// [`replace_whole`](Self::replace_whole) (a recording's partition of a table) replace theirs
/// as a whole, so that no part of an earlier export is mixed with the new ones. Dropped
/// uncommitted, it removes the temporary folder and the target is as it was.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    temp: PathBuf,
    whole: Vec<PathBuf>,
    committed: bool,
}

impl StagedDir {
    /// Checks `target` against `existing` (a folder with anything in it is an existing
    /// output) and creates the temporary folder beside it.
    pub fn new(target: &Path, existing: Existing) -> Result<Self> {
        if target.exists() && !target.is_dir() {
            return Err(Error::Kind {
                path: target.to_owned(),
                what: "a file, not a folder: give a folder",
            });
        }
        check(target, existing)?;
        let target = resolved(target)?;
        ensure_parent(&target)?;
        let temp = beside(&target, "partial")?;
        std::fs::create_dir(&temp).map_err(io(&temp))?;
        Ok(StagedDir {
            target,
            temp,
            whole: Vec::new(),
            committed: false,
        })
    }

    /// Where to write the folder's files until it is complete.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The folder's final name.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Where a file written at `temp_path` (inside [`path`](Self::path)) will be once
    /// committed; other paths are returned as they are.
    pub fn final_path(&self, temp_path: &Path) -> PathBuf {
        match temp_path.strip_prefix(&self.temp) {
            Ok(rel) => self.target.join(rel),
            Err(_) => temp_path.to_owned(),
        }
    }

    /// Marks the folder `relative` (to the output folder) as one that replaces its namesake
    /// in the target as a whole on commit.
    pub fn replace_whole(&mut self, relative: impl AsRef<Path>) {
        self.whole.push(relative.as_ref().to_owned());
    }

    /// Moves everything written into the target folder (created if missing).
    pub fn commit(mut self) -> Result<()> {
        std::fs::create_dir_all(&self.target).map_err(io(&self.target))?;
        self.merge(&self.temp.clone(), &self.target.clone(), Path::new(""))?;
        std::fs::remove_dir_all(&self.temp).map_err(io(&self.temp))?;
        self.committed = true;
        Ok(())
    }

    fn merge(&self, from_dir: &Path, to_dir: &Path, relative: &Path) -> Result<()> {
        let mut entries = Vec::new();
        for entry in std::fs::read_dir(from_dir).map_err(io(from_dir))? {
            entries.push(entry.map_err(io(from_dir))?);
        }
        entries.sort_by_key(std::fs::DirEntry::file_name);
        for entry in entries {
            let name = entry.file_name();
            let rel = relative.join(&name);
            let from = entry.path();
            let to = to_dir.join(&name);
            let is_dir = entry.file_type().map_err(io(&from))?.is_dir();
            if is_dir && self.whole.contains(&rel) {
                swap_dir(&from, &to)?;
            } else if is_dir {
                if to.exists() && !to.is_dir() {
                    std::fs::remove_file(&to).map_err(io(&to))?;
                }
                std::fs::create_dir_all(&to).map_err(io(&to))?;
                self.merge(&from, &to, &rel)?;
            } else {
                if to.is_dir() {
                    return Err(Error::Kind {
                        path: to,
                        what: "a folder where this run writes a file: move it away",
                    });
                }
                std::fs::rename(&from, &to).map_err(io(&to))?;
            }
        }
        Ok(())
    }
}

/// Puts the folder `from` in the place of `to`: the old one moved aside first and removed
/// after, so that `to` is at every moment the old folder or the new one.
fn swap_dir(from: &Path, to: &Path) -> Result<()> {
    if !to.exists() {
        return std::fs::rename(from, to).map_err(io(to));
    }
    let aside = beside(to, "old")?;
    std::fs::rename(to, &aside).map_err(io(to))?;
    if let Err(e) = std::fs::rename(from, to) {
        let _ = std::fs::rename(&aside, to);
        return Err(io(to)(e));
    }
    std::fs::remove_dir_all(&aside).map_err(io(&aside))
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(path: &Path) -> String {
        std::fs::read_to_string(path).unwrap()
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn an_existing_file_is_refused_before_anything_is_written_and_kept() {
        let tmp = tempfile::tempdir().unwrap();
        let notes = tmp.path().join("notes.txt");
        std::fs::write(&notes, "field notes\n").unwrap();
        let error = StagedFile::new(&notes, Existing::Refuse).unwrap_err();
        assert!(matches!(error, Error::Exists { .. }), "{error}");
        assert_eq!(read(&notes), "field notes\n");
        assert_eq!(names(tmp.path()), ["notes.txt"]);
    }

    #[test]
    fn a_file_dropped_uncommitted_leaves_the_old_one_and_no_temporary() {
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("calibration.json");
        std::fs::write(&target, "old").unwrap();
        {
            let staged = StagedFile::new(&target, Existing::Replace).unwrap();
            staged.write("half of the ne").unwrap();
            // Dropped: the command failed or panicked.
        }
        assert_eq!(read(&target), "old");
        assert_eq!(names(tmp.path()), ["calibration.json"]);
    }

    #[test]
    fn replace_puts_the_new_file_in_place_on_commit_only() {
        let tmp = tempfile::tempdir().unwrap();
        let target = tmp.path().join("sub/calibration.json");
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::write(&target, "old").unwrap();
        let staged = StagedFile::new(&target, Existing::Replace).unwrap();
        staged.write("new").unwrap();
        assert_eq!(read(&target), "old");
        staged.commit().unwrap();
        assert_eq!(read(&target), "new");
        assert_eq!(names(target.parent().unwrap()), ["calibration.json"]);
    }

    #[test]
    fn a_folder_with_anything_in_it_is_an_output_and_an_empty_one_is_not() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("results");
        std::fs::create_dir(&dir).unwrap();
        assert!(!occupied(&dir).unwrap());
        StagedDir::new(&dir, Existing::Refuse).unwrap();
        std::fs::write(dir.join("mine.txt"), "x").unwrap();
        let error = StagedDir::new(&dir, Existing::Refuse).unwrap_err();
        assert!(error.to_string().contains("already exists"), "{error}");
        let file = tmp.path().join("plain");
        std::fs::write(&file, "x").unwrap();
        assert!(matches!(
            StagedDir::new(&file, Existing::Replace),
            Err(Error::Kind { .. })
        ));
        assert!(matches!(
            StagedFile::new(&dir, Existing::Replace),
            Err(Error::Kind { .. })
        ));
    }

    #[test]
    fn a_forced_folder_keeps_other_files_and_replaces_marked_partitions_whole() {
        let tmp = tempfile::tempdir().unwrap();
        let dataset = tmp.path().join("dataset");
        let old_part = dataset.join("magnetic/recording=day1");
        std::fs::create_dir_all(&old_part).unwrap();
        std::fs::write(old_part.join("part-0.parquet"), "old 0").unwrap();
        std::fs::write(old_part.join("part-1.parquet"), "old 1").unwrap();
        let other = dataset.join("magnetic/recording=day2");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::write(other.join("part-0.parquet"), "day 2").unwrap();
        std::fs::write(dataset.join("README.txt"), "mine").unwrap();

        let mut staged = StagedDir::new(&dataset, Existing::Replace).unwrap();
        let new_part = staged.path().join("magnetic/recording=day1");
        std::fs::create_dir_all(&new_part).unwrap();
        std::fs::write(new_part.join("part-0.parquet"), "new 0").unwrap();
        staged.replace_whole("magnetic/recording=day1");
        assert_eq!(
            staged.final_path(&new_part.join("part-0.parquet")),
            old_part.join("part-0.parquet")
        );
        assert_eq!(read(&old_part.join("part-1.parquet")), "old 1");
        staged.commit().unwrap();

        assert_eq!(names(&old_part), ["part-0.parquet"], "no old part mixed in");
        assert_eq!(read(&old_part.join("part-0.parquet")), "new 0");
        assert_eq!(read(&other.join("part-0.parquet")), "day 2");
        assert_eq!(read(&dataset.join("README.txt")), "mine");
        assert_eq!(names(tmp.path()), ["dataset"], "no temporary left");
    }

    #[test]
    fn a_folder_dropped_uncommitted_leaves_the_target_as_it_was() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("results");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("track.csv"), "old").unwrap();
        {
            let staged = StagedDir::new(&dir, Existing::Replace).unwrap();
            std::fs::write(staged.path().join("track.csv"), "cut o").unwrap();
        }
        assert_eq!(read(&dir.join("track.csv")), "old");
        assert_eq!(names(tmp.path()), ["results"]);
    }

    #[test]
    fn the_current_folder_is_staged_beside_its_real_name() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("here");
        std::fs::create_dir(&dir).unwrap();
        let dot = dir.join(".");
        let staged = StagedDir::new(&dot, Existing::Refuse).unwrap();
        assert_eq!(
            staged.path().parent(),
            Some(tmp.path().canonicalize().unwrap().as_path())
        );
        std::fs::write(staged.path().join("a"), "1").unwrap();
        staged.commit().unwrap();
        assert_eq!(read(&dir.join("a")), "1");
    }
}
