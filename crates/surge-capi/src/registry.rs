//! The live simulations by id, and the calling thread's last error message.
//!
//! A [`crate::SurgeSimulation`] handed to C is an id into this table, never a pointer, so a
//! destroyed or made-up handle is found missing instead of dereferenced. Ids count up from 1 and
//! are never reused (0 is never a live handle).

use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{CStr, CString};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use crate::{Error, Simulation};

type Table = HashMap<u64, Arc<Mutex<Simulation>>>;

fn table() -> MutexGuard<'static, Table> {
    static TABLE: OnceLock<Mutex<Table>> = OnceLock::new();
    // A panic while the table was locked (caught at the boundary) leaves it consistent: every
    // change to it is a single insert or remove.
    TABLE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Registers a new simulation and returns its id.
pub(crate) fn insert(sim: Simulation) -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    let id = NEXT.fetch_add(1, Ordering::Relaxed);
    table().insert(id, Arc::new(Mutex::new(sim)));
    id
}

/// Runs `f` on simulation `id`, holding its lock (not the table's).
pub(crate) fn with<R>(
    id: u64,
    f: impl FnOnce(&mut Simulation) -> Result<R, Error>,
) -> Result<R, Error> {
    let sim = table().get(&id).cloned().ok_or(Error::Handle(id))?;
    let mut sim = sim
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    f(&mut sim)
}

/// Removes simulation `id`; it is dropped once no other thread's call holds it.
pub(crate) fn remove(id: u64) -> Result<(), Error> {
    let sim = table().remove(&id).ok_or(Error::Handle(id))?;
    drop(sim);
    Ok(())
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Records `message` as this thread's last error (interior NUL bytes become spaces).
pub(crate) fn set_error(message: &str) {
    let message = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = message);
}

/// Clears this thread's last error.
pub(crate) fn clear_error() {
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::default());
}

/// This thread's last error message; the pointer stays valid until this thread's next call.
pub(crate) fn last_error() -> *const std::ffi::c_char {
    LAST_ERROR.with(|e| {
        let message = e.borrow();
        let text: &CStr = message.as_c_str();
        text.as_ptr()
    })
}
