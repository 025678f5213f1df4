//! The `messages` table of a rosbag2 database read in batches, past damaged pages.
//!
//! An intact database is read in time order through its `timestamp_idx` index (the SDK
//! reader) or in id order (realsense-ros bags), in batches with a keyset condition, so the
//! statement borrows nothing across calls. When SQLite reports a damaged page (or a row whose
//! columns do not read back), the database is handed to SQLite's own recovery
//! ([`super::sqlite_recover`]), and reading goes on from the same keyset position in the
//! recovered copy, which holds every row SQLite could still find on the file's pages. The
//! rows it could not find show as gaps in rosbag2's row ids 1, 2, 3 …; each gap is reported
//! as a [`RowItem::Damaged`] where reading passes it, so that the frames it held are logged
//! as lost at their place.
//!
//! A truncated database ([`Damage`]) is read in id order with every row checked and ends at
//! its first damaged row with the truncation error, as it did before damage was read past.

use std::collections::VecDeque;
use std::path::Path;

use rusqlite::{Connection, ErrorCode};

use super::rosbag2::{read_id_row, sql_err, Damage, IdRow, BATCH, BATCH_BYTES, MAX_MESSAGE_BYTES};
use super::sqlite_recover::{self, Recovered};
use super::SourceError;

/// What a batch holds.
#[derive(Debug)]
pub enum RowItem {
    /// A row.
    Row(IdRow),
    /// Rows with ids `first..=last` could not be read (`first > last`: damage that cost no
    /// row, e.g. of an index, which the recovery rebuilt).
    Damaged {
        /// First id not read.
        first: i64,
        /// Last id not read (`i64::MAX` when the rest of the table is lost).
        last: i64,
        /// What was wrong.
        what: String,
    },
    /// The error that ends a truncated database, after the rows before it.
    End(SourceError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Order {
    /// `(timestamp, id)` of the last row read in time order.
    Time(i64, i64),
    /// The last id read in id order.
    Id(i64),
}

/// A walk over the `messages` table (see the module docs).
#[derive(Debug)]
pub struct RowCursor {
    /// Topic ids (comma-separated) whose payloads are read.
    wanted: String,
    order: Order,
    /// `AND id < …`: the newest row of a database cut mid-page is left out.
    newest: String,
    /// A truncated database: the first damaged row ends it.
    truncated: bool,
    exhausted: bool,
    /// The recovered copy, read from once damage was met.
    recovered: Option<Recovered>,
    /// The recovered copy's gaps not yet passed, ascending.
    gaps: VecDeque<(i64, i64)>,
    /// Reading from the recovered copy (kept apart from `recovered`, which is taken out of
    /// `self` while a batch is read).
    gaps_known: bool,
}

/// Whether an error says the database (or a row of it) is damaged, rather than that it
/// cannot be read at all.
fn is_damage(e: &SourceError) -> bool {
    match e {
        SourceError::Sqlite { source, .. } => match source {
            rusqlite::Error::SqliteFailure(f, _) => matches!(
                f.code,
                ErrorCode::DatabaseCorrupt | ErrorCode::NotADatabase | ErrorCode::TooBig
            ),
            rusqlite::Error::InvalidColumnType(..)
            | rusqlite::Error::FromSqlConversionFailure(..)
            | rusqlite::Error::IntegralValueOutOfRange(..) => true,
            _ => false,
        },
        // A row that reads back with missing columns or a decreasing id.
        SourceError::Message { .. } => true,
        _ => false,
    }
}

/// Rows of a recovered copy with the types rosbag2 writes; the recovery may return others
/// from a damaged cell, which count as lost ([`sqlite_recover::missing_ids`] leaves them out).
const TYPED: &str = " AND typeof(topic_id) = 'integer' AND typeof(timestamp) = 'integer' \
                     AND typeof(data) = 'blob'";

impl RowCursor {
    /// A walk in time order (in id order on a truncated database) reading the payloads of
    /// the `wanted` topic ids.
    pub fn new(conn: &Connection, wanted: &str, damage: Option<&Damage>) -> Self {
        let mut c = Self::by_id(conn, wanted, damage);
        if damage.is_none() {
            c.order = Order::Time(i64::MIN, i64::MIN);
        }
        c
    }

    /// A walk in id (insertion) order.
    pub fn by_id(conn: &Connection, wanted: &str, damage: Option<&Damage>) -> Self {
        let newest = match damage {
            Some(d) if d.mid_page => conn
                .query_row("SELECT max(id) FROM messages", [], |r| {
                    r.get::<_, Option<i64>>(0)
                })
                .ok()
                .flatten()
                .map(|m| format!(" AND id < {m}"))
                .unwrap_or_default(),
            _ => String::new(),
        };
        RowCursor {
            wanted: if wanted.is_empty() {
                "NULL".into()
            } else {
                wanted.to_string()
            },
            order: Order::Id(i64::MIN),
            newest,
            truncated: damage.is_some(),
            exhausted: false,
            recovered: None,
            gaps: VecDeque::new(),
            gaps_known: false,
        }
    }

    /// Whether damage was met and the rest is read from SQLite's recovered copy.
    pub fn met_damage(&self) -> bool {
        self.recovered.is_some()
    }

    /// The next rows (empty at the end).
    pub fn next_batch(
        &mut self,
        conn: &Connection,
        path: &Path,
    ) -> Result<Vec<RowItem>, SourceError> {
        let mut out = Vec::new();
        while out.is_empty() && !self.exhausted {
            // Out of `self` for the batch, which borrows it mutably.
            let recovered = self.recovered.take();
            let db = recovered.as_ref().map_or(conn, |r| &r.conn);
            let r = self.batch(db, path, &mut out);
            self.recovered = recovered;
            match r {
                Ok(end) => self.exhausted = end,
                Err(e) if self.truncated => {
                    self.exhausted = true;
                    out.push(RowItem::End(e));
                }
                Err(e) if is_damage(&e) && self.recovered.is_none() => {
                    self.recover(path, &e, &mut out);
                }
                Err(e) if is_damage(&e) => {
                    // The recovered copy is SQLite's own, written anew: it should not fail.
                    self.exhausted = true;
                    out.push(RowItem::Damaged {
                        first: self.last_id().saturating_add(1),
                        last: i64::MAX,
                        what: format!(
                            "{} (in the copy SQLite's recovery made)",
                            crate::error_chain(&e)
                        ),
                    });
                }
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    }

    fn last_id(&self) -> i64 {
        match self.order {
            Order::Time(_, id) | Order::Id(id) => id.max(0),
        }
    }

    /// Damage `e` was met: reading goes on in SQLite's recovered copy, from where it stopped.
    fn recover(&mut self, path: &Path, e: &SourceError, out: &mut Vec<RowItem>) {
        let what = crate::error_chain(e);
        let started = std::time::Instant::now();
        let rec = sqlite_recover::recover(path).and_then(|r| {
            let gaps = sqlite_recover::missing_ids(&r.conn).map_err(|e| e.to_string())?;
            Ok((r, gaps))
        });
        match rec {
            Ok((r, gaps)) => {
                tracing::info!(
                    "{}: {what}: read on in SQLite's recovery of the file ({} ms; {} ranges \
                     of row ids missing)",
                    path.display(),
                    started.elapsed().as_millis(),
                    gaps.len()
                );
                self.gaps = gaps.into();
                self.gaps_known = true;
                self.recovered = Some(r);
                let (first, last) = self.gaps.pop_front().unwrap_or((1, 0));
                out.push(RowItem::Damaged {
                    first,
                    last,
                    what: format!("{what} (read past with SQLite's recovery)"),
                });
            }
            Err(why) => {
                self.exhausted = true;
                out.push(RowItem::Damaged {
                    first: self.last_id().saturating_add(1),
                    last: i64::MAX,
                    what: format!("{what}; SQLite's recovery failed too: {why}"),
                });
            }
        }
    }

    /// Queues `r`, after the gaps of the recovered copy that lie before it.
    fn push_row(&mut self, r: IdRow, out: &mut Vec<RowItem>) {
        while self.gaps.front().is_some_and(|&(_, last)| last < r.id) {
            if let Some((first, last)) = self.gaps.pop_front() {
                out.push(RowItem::Damaged {
                    first,
                    last,
                    what: "rows on damaged pages, which SQLite's recovery did not find".into(),
                });
            }
        }
        out.push(RowItem::Row(r));
    }

    /// The conditions a recovered copy's rows must meet.
    fn typed(&self) -> &'static str {
        if self.gaps_known {
            TYPED
        } else {
            ""
        }
    }

    /// One batch in the walk's order (in id order every row checked, [`read_id_row`]);
    /// `Ok(true)` at the end.
    fn batch(
        &mut self,
        conn: &Connection,
        path: &Path,
        out: &mut Vec<RowItem>,
    ) -> Result<bool, SourceError> {
        let (sql, params) = match self.order {
            Order::Time(t, id) => (
                format!(
                    "SELECT id, timestamp, topic_id, CASE WHEN length(data) <= \
                     {MAX_MESSAGE_BYTES} THEN data END FROM messages WHERE topic_id IN ({}) \
                     AND (timestamp > ?1 OR (timestamp = ?1 AND id > ?2)){} \
                     ORDER BY timestamp, id LIMIT {BATCH}",
                    self.wanted,
                    self.typed()
                ),
                vec![t, id],
            ),
            Order::Id(last) => (
                format!(
                    "SELECT id, timestamp, topic_id, CASE WHEN topic_id IN ({}) AND \
                     length(data) <= {MAX_MESSAGE_BYTES} THEN data END, data IS NULL \
                     FROM messages WHERE id > ?1{}{} ORDER BY id LIMIT {BATCH}",
                    self.wanted,
                    self.newest,
                    self.typed()
                ),
                vec![last],
            ),
        };
        let mut stmt = conn.prepare_cached(&sql).map_err(|e| sql_err(path, e))?;
        let mut rows = stmt
            .query(rusqlite::params_from_iter(params))
            .map_err(|e| sql_err(path, e))?;
        let (mut n, mut bytes) = (0, 0);
        while let Some(row) = rows.next().map_err(|e| sql_err(path, e))? {
            let get = |e| sql_err(path, e);
            let r = match self.order {
                Order::Time(..) => IdRow {
                    id: row.get(0).map_err(get)?,
                    timestamp: row.get(1).map_err(get)?,
                    topic_id: row.get(2).map_err(get)?,
                    data: row.get(3).map_err(get)?,
                },
                Order::Id(last) => read_id_row(path, row, last)?,
            };
            self.order = match self.order {
                Order::Time(..) => Order::Time(r.timestamp, r.id),
                Order::Id(_) => Order::Id(r.id),
            };
            bytes += r.data.as_ref().map_or(0, Vec::len);
            self.push_row(r, out);
            n += 1;
            if bytes >= BATCH_BYTES {
                // The keyset position resumes after this row on the next batch.
                return Ok(false);
            }
        }
        Ok(n < BATCH)
    }
}
