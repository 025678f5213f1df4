//! SQLite's own recovery of a damaged database (its `recover` extension, built from
//! `vendor/sqlite-recover`): every row SQLite can still find on the file's pages, copied into
//! a new database that reads without error.
//!
//! The extension reads the source page by page (`sqlite_dbpage`) and follows each table's
//! b-tree as far as its pages hold; rows on pages that no intact interior page leads to any
//! more are put in a lost-and-found table, from which rows of the `messages` table (four
//! fields: the id as rowid, topic id, timestamp, payload) are put back. So a damaged page
//! costs the rows stored on it, and a damaged interior page none. The recovered copy is a
//! temporary file, removed when the [`Recovered`] database is dropped.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rusqlite::{ffi, Connection, OpenFlags};

/// The extension's handle (`sqlite3_recover`).
#[repr(C)]
struct RecoverHandle {
    _private: [u8; 0],
}

extern "C" {
    fn sqlite3_recover_init(
        db: *mut ffi::sqlite3,
        z_db: *const c_char,
        z_uri: *const c_char,
    ) -> *mut RecoverHandle;
    fn sqlite3_recover_config(p: *mut RecoverHandle, op: c_int, arg: *mut c_void) -> c_int;
    fn sqlite3_recover_run(p: *mut RecoverHandle) -> c_int;
    fn sqlite3_recover_errmsg(p: *mut RecoverHandle) -> *const c_char;
    fn sqlite3_recover_finish(p: *mut RecoverHandle) -> c_int;
}

/// `SQLITE_RECOVER_LOST_AND_FOUND` (sqlite3recover.h).
const RECOVER_LOST_AND_FOUND: c_int = 1;
/// Name of the lost-and-found table in the recovered copy.
const LOST_AND_FOUND: &CStr = c"manipulens_lost_and_found";

/// A recovered copy of a damaged database (see the module docs).
#[derive(Debug)]
pub struct Recovered {
    /// The copy, open read-only.
    pub conn: Connection,
    path: PathBuf,
}

impl Drop for Recovered {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl std::ops::Deref for Recovered {
    type Target = Connection;
    fn deref(&self) -> &Connection {
        &self.conn
    }
}

fn temp_path() -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "manipulens-recovered-{}-{n}.db3",
        std::process::id()
    ))
}

/// Recovers the database at `path` into a temporary copy (see the module docs); the error
/// says why SQLite could not.
pub fn recover(path: &Path) -> Result<Recovered, String> {
    let out = temp_path();
    let r = recover_into(path, &out);
    if let Err(e) = r {
        let _ = std::fs::remove_file(&out);
        return Err(e);
    }
    // The guard removes the copy from here on, whatever happens next.
    let guard = |conn| Recovered {
        conn,
        path: out.clone(),
    };
    let conn = Connection::open(&out).map_err(|e| e.to_string())?;
    restore_lost_messages(&conn).map_err(|e| format!("lost-and-found rows: {e}"))?;
    drop(conn);
    let conn = Connection::open_with_flags(
        &out,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| e.to_string())?;
    Ok(guard(conn))
}

fn recover_into(path: &Path, out: &Path) -> Result<(), String> {
    // A connection of its own: the extension registers its tables on it.
    let src = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| e.to_string())?;
    let uri = CString::new(out.to_string_lossy().into_owned()).map_err(|e| e.to_string())?;
    // SAFETY: `src` outlives the handle (finished below); the strings are NUL-terminated and
    // outlive the calls that read them; the lost-and-found name is copied by the extension.
    unsafe {
        let p = sqlite3_recover_init(src.handle(), c"main".as_ptr(), uri.as_ptr());
        if p.is_null() {
            return Err("out of memory starting the recovery".into());
        }
        sqlite3_recover_config(
            p,
            RECOVER_LOST_AND_FOUND,
            LOST_AND_FOUND.as_ptr() as *mut c_void,
        );
        sqlite3_recover_run(p);
        let msg = sqlite3_recover_errmsg(p);
        let what = (!msg.is_null()).then(|| CStr::from_ptr(msg).to_string_lossy().into_owned());
        let rc = sqlite3_recover_finish(p);
        if rc != ffi::SQLITE_OK {
            return Err(what.unwrap_or_else(|| format!("recovery failed (code {rc})")));
        }
    }
    Ok(())
}

/// Puts rows of the `messages` table that the recovery found only on orphaned pages (a
/// damaged interior page led to them) back into it, when it has rosbag2's four columns.
fn restore_lost_messages(conn: &Connection) -> rusqlite::Result<()> {
    let lost = LOST_AND_FOUND.to_string_lossy();
    let has_lost: bool = conn.query_row(
        "SELECT count(*) > 0 FROM sqlite_master WHERE type = 'table' AND name = ?1",
        [&*lost],
        |r| r.get(0),
    )?;
    let columns: Vec<String> = conn
        .prepare("SELECT name FROM pragma_table_info('messages') ORDER BY cid")?
        .query_map([], |r| r.get(0))?
        .collect::<Result<_, _>>()?;
    if !has_lost || columns != ["id", "topic_id", "timestamp", "data"] {
        return Ok(());
    }
    // The id is the rowid (its column is stored as NULL); every other field must have the
    // type rosbag2 writes, or the row is not one of ours.
    conn.execute_batch(&format!(
        "INSERT OR IGNORE INTO messages (id, topic_id, timestamp, data) \
         SELECT id, c1, c2, c3 FROM {lost} WHERE nfield = 4 AND id IS NOT NULL \
         AND c0 IS NULL AND typeof(c1) = 'integer' AND typeof(c2) = 'integer' \
         AND typeof(c3) = 'blob'"
    ))
}

/// The ids missing from the `messages` table of a recovered copy, as inclusive ranges: rosbag2
/// numbers its rows 1, 2, 3 … as it writes them, so a gap is the rows the damage cost (rows
/// lost after the last one left are not seen).
pub fn missing_ids(conn: &Connection) -> rusqlite::Result<Vec<(i64, i64)>> {
    let mut stmt = conn.prepare("SELECT id FROM messages ORDER BY id")?;
    let mut rows = stmt.query([])?;
    let mut out = Vec::new();
    let mut last = 0i64;
    while let Some(r) = rows.next()? {
        let id: i64 = r.get(0)?;
        if id > last.saturating_add(1) {
            out.push((last + 1, id - 1));
        }
        last = last.max(id);
    }
    Ok(out)
}
