//! The `messages` table of a rosbag2 database read in batches, past damaged pages.
//!
//! An intact database is read in time order through its `timestamp_idx` index (the SDK
//! reader) or in id order (realsense-ros bags), in batches with a keyset condition, so the
//! statement borrows nothing across calls. When SQLite reports a damaged page (or a row
//! whose columns do not read back), reading goes on in id order, which walks the table's own
//! b-tree: rows the time pass has read already are skipped by their `(timestamp, id)`, and the
//! damaged part is stepped over with point queries on the rowid — the first readable id after
//! the last good row is found by an exponential then binary search over `id > x` seeks, each
//! of which descends the b-tree afresh, so a damaged leaf costs its own rows only (a damaged
//! interior page the rows below it). The rows skipped are reported as a [`RowItem::Damaged`].
//!
//! SQLite's own recovery (`sqlite3_recover_*`, the `.recover` command and its
//! `sqlite_dbdata` table) lives in `ext/recover/` of the SQLite sources and is built into the
//! `sqlite3` shell only: the amalgamation bundled by `libsqlite3-sys` 0.41 (SQLite 3.55.0)
//! has neither, and its `sqlite_dbpage` table is left out of that build
//! (`SQLITE_ENABLE_DBPAGE_VTAB` is not set). So the b-tree is read only by SQLite's own
//! cursor, as above; rows on a page no cursor can reach any more are lost.
//!
//! A truncated database ([`Damage`]) is read in id order with every row checked and ends at
//! its first damaged row with the truncation error, as it did before damage was read past.

use std::path::Path;

use rusqlite::{Connection, ErrorCode};

use super::rosbag2::{read_id_row, sql_err, Damage, IdRow, BATCH, BATCH_BYTES, MAX_MESSAGE_BYTES};
use super::SourceError;

/// What a batch holds.
#[derive(Debug)]
pub enum RowItem {
    /// A row.
    Row(IdRow),
    /// Rows with ids `first..=last` could not be read.
    Damaged {
        /// First id not read.
        first: i64,
        /// Last id not read (`i64::MAX` when the table's end was not reached).
        last: i64,
        /// SQLite's words.
        what: String,
    },
    /// The error that ends a truncated database, after the rows before it.
    End(SourceError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Order {
    /// `(timestamp, id)` of the last row read in time order.
    Time(i64, i64),
    /// The last id read in id order; rows at or before the `(timestamp, id)` the time pass
    /// reached are skipped.
    Id(i64, Option<(i64, i64)>),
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
            order: Order::Id(i64::MIN, None),
            newest,
            truncated: damage.is_some(),
            exhausted: false,
        }
    }

    /// Whether the walk went on in id order after damage.
    pub fn met_damage(&self) -> bool {
        matches!(self.order, Order::Id(_, Some(_)))
    }

    /// `(timestamp, id)` of the last row read in time order, for progress.
    pub fn time_position(&self) -> Option<i64> {
        match self.order {
            Order::Time(t, _) => Some(t),
            Order::Id(_, Some((t, _))) => Some(t),
            Order::Id(..) => None,
        }
    }

    /// The next rows (empty at the end).
    pub fn next_batch(
        &mut self,
        conn: &Connection,
        path: &Path,
    ) -> Result<Vec<RowItem>, SourceError> {
        let mut out = Vec::new();
        while out.is_empty() && !self.exhausted {
            match self.order {
                Order::Time(t, id) => self.time_batch(conn, path, t, id, &mut out)?,
                Order::Id(last, after) => self.id_batch(conn, path, last, after, &mut out)?,
            }
        }
        Ok(out)
    }

    fn time_batch(
        &mut self,
        conn: &Connection,
        path: &Path,
        t: i64,
        id: i64,
        out: &mut Vec<RowItem>,
    ) -> Result<(), SourceError> {
        let sql = format!(
            "SELECT id, timestamp, topic_id, CASE WHEN length(data) <= {MAX_MESSAGE_BYTES} \
             THEN data END FROM messages WHERE topic_id IN ({}) AND \
             (timestamp > ?1 OR (timestamp = ?1 AND id > ?2)) ORDER BY timestamp, id LIMIT {BATCH}",
            self.wanted
        );
        let r = (|| -> Result<bool, SourceError> {
            let mut stmt = conn.prepare_cached(&sql).map_err(|e| sql_err(path, e))?;
            let mut rows = stmt
                .query(rusqlite::params![t, id])
                .map_err(|e| sql_err(path, e))?;
            let (mut n, mut bytes) = (0, 0);
            while let Some(row) = rows.next().map_err(|e| sql_err(path, e))? {
                let get = |e| sql_err(path, e);
                let r = IdRow {
                    id: row.get(0).map_err(get)?,
                    timestamp: row.get(1).map_err(get)?,
                    topic_id: row.get(2).map_err(get)?,
                    data: row.get(3).map_err(get)?,
                };
                self.order = Order::Time(r.timestamp, r.id);
                bytes += r.data.as_ref().map_or(0, Vec::len);
                out.push(RowItem::Row(r));
                n += 1;
                if bytes >= BATCH_BYTES {
                    // The keyset position resumes after this row on the next batch.
                    return Ok(false);
                }
            }
            Ok(n < BATCH)
        })();
        match r {
            Ok(end) => self.exhausted = end,
            Err(e) if is_damage(&e) => {
                // Go on in id order from the start, skipping what the time pass read.
                let Order::Time(t, id) = self.order else {
                    unreachable!("time order")
                };
                tracing::debug!("{}: time-ordered read stopped: {e}", path.display());
                self.order = Order::Id(i64::MIN, Some((t, id)));
            }
            Err(e) => return Err(e),
        }
        Ok(())
    }

    fn id_sql(&self, after: bool) -> String {
        let skip = if after {
            " AND (+timestamp > ?2 OR (+timestamp = ?2 AND id > ?3))"
        } else {
            ""
        };
        format!(
            "SELECT id, timestamp, topic_id, CASE WHEN topic_id IN ({}) AND \
             length(data) <= {MAX_MESSAGE_BYTES} THEN data END, data IS NULL FROM messages \
             WHERE id > ?1{}{skip} ORDER BY id LIMIT {BATCH}",
            self.wanted, self.newest
        )
    }

    fn id_batch(
        &mut self,
        conn: &Connection,
        path: &Path,
        last: i64,
        after: Option<(i64, i64)>,
        out: &mut Vec<RowItem>,
    ) -> Result<(), SourceError> {
        let sql = self.id_sql(after.is_some());
        let mut last_id = last;
        let r = (|| -> Result<bool, SourceError> {
            let mut stmt = conn.prepare_cached(&sql).map_err(|e| sql_err(path, e))?;
            let mut rows = match after {
                Some((t, id)) => stmt.query(rusqlite::params![last, t, id]),
                None => stmt.query([last]),
            }
            .map_err(|e| sql_err(path, e))?;
            let (mut n, mut bytes) = (0, 0);
            while let Some(row) = rows.next().map_err(|e| sql_err(path, e))? {
                let r = read_id_row(path, row, last_id)?;
                last_id = r.id;
                bytes += r.data.as_ref().map_or(0, Vec::len);
                out.push(RowItem::Row(r));
                n += 1;
                if bytes >= BATCH_BYTES {
                    return Ok(false);
                }
            }
            Ok(n < BATCH)
        })();
        self.order = Order::Id(last_id, after);
        match r {
            Ok(end) => self.exhausted = end,
            Err(e) if self.truncated => {
                self.exhausted = true;
                out.push(RowItem::End(e));
            }
            Err(e) if is_damage(&e) => {
                let what = crate::error_chain(&e);
                let (first, last) = match step_over(conn, last_id) {
                    // Only this row's columns or payload are damaged.
                    Step::Row(r) => (r, r),
                    Step::Resume(next) => (last_id.saturating_add(1), next - 1),
                    Step::End => {
                        self.exhausted = true;
                        (last_id.saturating_add(1), i64::MAX)
                    }
                };
                out.push(RowItem::Damaged { first, last, what });
                self.order = Order::Id(last.max(last_id), after);
            }
            Err(e) => return Err(e),
        }
        Ok(())
    }
}

/// Where reading goes on after a failure past row `after`.
enum Step {
    /// SQLite seeks to row `r` but cannot read it: that row alone is damaged.
    Row(i64),
    /// Seeks fail up to the rows from this id on: the rows between are on damaged pages.
    Resume(i64),
    /// No row can be reached after the damage.
    End,
}

/// Steps over the damage after row `after` (see the module docs).
fn step_over(conn: &Connection, after: i64) -> Step {
    let probe = |x: i64| -> Result<Option<i64>, ()> {
        let mut stmt = conn
            .prepare_cached("SELECT id FROM messages WHERE id > ?1 ORDER BY id LIMIT 1")
            .map_err(|_| ())?;
        let mut rows = stmt.query([x]).map_err(|_| ())?;
        match rows.next() {
            Ok(Some(r)) => r.get(0).map(Some).map_err(|_| ()),
            Ok(None) => Ok(None),
            Err(_) => Err(()),
        }
    };
    match probe(after) {
        Ok(Some(r)) => return Step::Row(r),
        Ok(None) => return Step::End,
        Err(()) => {}
    }
    // Exponential steps until a seek passes, then halve the interval down to the boundary.
    let (mut bad, mut step) = (after, 1i64);
    let (mut good, mut found) = loop {
        let x = after.saturating_add(step);
        match probe(x) {
            Ok(r) => break (x, r),
            Err(()) if x == i64::MAX => return Step::End,
            Err(()) => {
                bad = x;
                step = step.saturating_mul(2);
            }
        }
    };
    while good - bad > 1 {
        let mid = bad + (good - bad) / 2;
        match probe(mid) {
            Ok(r) => {
                good = mid;
                found = r;
            }
            Err(()) => bad = mid,
        }
    }
    found.map_or(Step::End, Step::Resume)
}
