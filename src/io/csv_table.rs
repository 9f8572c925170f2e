//! Reading CSV tables by column name: required columns must exist, extra columns are ignored,
//! and every bad cell is reported with the file, the line and the column.

use std::path::Path;

use crate::error::{Error, Result};

/// A CSV file opened with its header, giving typed access to named columns.
pub struct CsvTable {
    path: std::path::PathBuf,
    headers: Vec<String>,
    rows: Vec<csv::StringRecord>,
}

impl CsvTable {
    /// Reads the whole file at `path` (header required; whitespace around cells trimmed).
    pub fn read(path: &Path) -> Result<CsvTable> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        CsvTable::from_reader(path, std::io::BufReader::new(file))
    }

    /// Reads a table from any reader (bytes of a file dropped on the web page); `path` names
    /// it in errors.
    pub fn from_reader(path: &Path, r: impl std::io::Read) -> Result<CsvTable> {
        let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).flexible(false).from_reader(r);
        let headers = rdr
            .headers()
            .map_err(|e| Error::format(path, format!("CSV header: {e}")))?
            .iter()
            .map(|h| h.trim_start_matches('\u{feff}').to_ascii_lowercase())
            .collect();
        let rows = rdr
            .records()
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| Error::format(path, format!("CSV: {e}")))?;
        Ok(CsvTable { path: path.to_path_buf(), headers, rows })
    }
    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// True when there are no data rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// Index of the first of `names` present in the header, if any.
    pub fn find(&self, names: &[&str]) -> Option<usize> {
        names.iter().find_map(|n| self.headers.iter().position(|h| h == n))
    }
    /// Index of a required column, or an error listing the header found.
    pub fn require(&self, names: &[&str]) -> Result<usize> {
        self.find(names).ok_or_else(|| {
            Error::format(
                &self.path,
                format!("missing column '{}' (header is: {})", names.join("' or '"), self.headers.join(",")),
            )
        })
    }
    /// The finite number in row `row`, column `col`, or an error naming line and column.
    pub fn number(&self, row: usize, col: usize) -> Result<f64> {
        let cell = self.rows[row].get(col).unwrap_or("");
        let v: f64 = cell.parse().map_err(|_| {
            Error::format(
                &self.path,
                format!("line {}: column '{}' is '{cell}', expected a number", row + 2, self.headers[col]),
            )
        })?;
        if !v.is_finite() {
            return Err(Error::format(
                &self.path,
                format!("line {}: column '{}' is not finite ({cell})", row + 2, self.headers[col]),
            ));
        }
        Ok(v)
    }
    /// The number in an optional column, or `default` when the column is absent or empty.
    pub fn number_or(&self, row: usize, col: Option<usize>, default: f64) -> Result<f64> {
        match col {
            Some(c) if !self.rows[row].get(c).unwrap_or("").is_empty() => self.number(row, c),
            _ => Ok(default),
        }
    }
    /// The raw text of a cell.
    pub fn text(&self, row: usize, col: usize) -> &str {
        self.rows[row].get(col).unwrap_or("")
    }
}
