//! The folder an analysis writes its results into.

use std::path::{Path, PathBuf};

use msas_output::{Existing, StagedDir};

use super::report::{Figure, Report};
use crate::error::{Error, Result};

/// An output folder that remembers the files written into it (and the figures, for
/// `report.html`). The files are written into a temporary folder beside it and moved into it
/// by [`finish`](Self::finish): an analysis that fails half-way leaves the folder as it was.
#[derive(Debug)]
pub(crate) struct OutputDir {
    staged: StagedDir,
    dir: PathBuf,
    written: Vec<PathBuf>,
    figures: Vec<Figure>,
}

impl OutputDir {
    /// Opens the folder `dir`: refused if it holds anything and `existing` refuses.
    pub(crate) fn create(dir: &Path, existing: Existing) -> Result<Self> {
        let staged = StagedDir::new(dir, existing)?;
        Ok(OutputDir {
            dir: staged.path().to_owned(),
            staged,
            written: Vec::new(),
            figures: Vec::new(),
        })
    }

    /// Writes `text` into the file `name` of the folder.
    pub(crate) fn write(&mut self, name: &str, text: &str) -> Result<()> {
        self.write_bytes(name, text.as_bytes())
    }

    /// Writes `bytes` into the file `name` of the folder.
    pub(crate) fn write_bytes(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let path = self.dir.join(name);
        std::fs::write(&path, bytes).map_err(|e| Error::io(self.staged.final_path(&path), e))?;
        self.written.push(path);
        Ok(())
    }

    /// The path at which the caller writes the file `name` of the folder itself (counted as
    /// written).
    pub(crate) fn file(&mut self, name: &str) -> PathBuf {
        let path = self.dir.join(name);
        self.written.push(path.clone());
        path
    }

    /// Writes a figure (SVG) and keeps it for the report, with its caption.
    pub(crate) fn figure(&mut self, name: &str, svg: &str, caption: &str) -> Result<()> {
        self.write(name, svg)?;
        self.figures.push(Figure {
            file: name.to_owned(),
            svg: svg.to_owned(),
            caption: caption.to_owned(),
        });
        Ok(())
    }

    /// Writes a table of the data behind the figures, Hive-partitioned as `msas-analyze
    /// export` writes recordings: `DIR/name/recording=NAME/part-0.EXT`, NAME the recording's
    /// file name without `.mcap`. `rows` appends the rows.
    pub(crate) fn table(
        &mut self,
        name: &str,
        recording: &Path,
        format: msas_table::Format,
        columns: &[msas_table::Column],
        rows: impl FnOnce(&mut msas_table::TableWriter) -> msas_table::Result<()>,
    ) -> Result<()> {
        let partition = recording_name(recording)?;
        let table_error = |e: msas_table::Error| Error::Data(e.to_string());
        let mut writer =
            msas_table::TableWriter::create(&self.dir, name, &partition, 0, format, columns)
                .map_err(table_error)?;
        self.staged
            .replace_whole(Path::new(name).join(format!("recording={partition}")));
        rows(&mut writer).map_err(table_error)?;
        let summary = writer.finish().map_err(table_error)?;
        self.written.push(summary.path);
        Ok(())
    }

    /// Writes `report.html`: the settings, the summary table, the warnings, every figure
    /// written so far and links to every other file.
    pub(crate) fn report(
        &mut self,
        title: &str,
        settings: Vec<(String, String)>,
        table: String,
        warnings: &[String],
    ) -> Result<()> {
        let files = (self.written.iter())
            .filter(|p| p.extension().is_none_or(|e| e != "svg"))
            .filter_map(|p| p.strip_prefix(&self.dir).ok())
            .map(|p| p.to_string_lossy().replace('\\', "/"))
            .collect();
        let report = Report {
            title: title.to_owned(),
            settings,
            table,
            warnings: warnings.to_vec(),
            figures: std::mem::take(&mut self.figures),
            files,
        };
        self.write("report.html", &report.to_html())
    }

    /// Moves the files into the output folder; returns them, in the order written.
    pub(crate) fn finish(self) -> Result<Vec<PathBuf>> {
        let written = (self.written.iter())
            .map(|p| self.staged.final_path(p))
            .collect();
        self.staged.commit()?;
        Ok(written)
    }
}

/// Each recording's [`recording_name`], in order; two recordings that would share a partition
/// are an error naming both.
pub fn partition_names(paths: &[PathBuf]) -> Result<Vec<String>> {
    let mut seen: std::collections::HashMap<String, &Path> = std::collections::HashMap::new();
    paths
        .iter()
        .map(|path| {
            let name = recording_name(path)?;
            if let Some(other) = seen.insert(name.clone(), path) {
                return Err(Error::Input(format!(
                    "{} and {} would both be recording={name}: rename one",
                    other.display(),
                    path.display()
                )));
            }
            Ok(name)
        })
        .collect()
}

/// The name a recording goes by in a dataset (its partition) and in a report: its file name
/// without `.mcap`, checked to be a plain name.
pub fn recording_name(path: &Path) -> Result<String> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Error::Input(format!("{}: not a file name", path.display())))?;
    let name = name.strip_suffix(".mcap").unwrap_or(&name).to_owned();
    msas_table::check_name(&name).map_err(|e| Error::Input(e.to_string()))?;
    Ok(name)
}
