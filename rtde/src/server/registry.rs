//! Ownership of input variables across the sessions of one controller.

use super::*;

/// Ownership of input variables across the sessions of one controller.
/// Cloning shares the same registry.
#[derive(Debug, Clone, Default)]
pub struct InputRegistry {
    pub(super) inner: Arc<Mutex<RegistryInner>>,
}

#[derive(Debug, Default)]
pub(super) struct RegistryInner {
    pub(super) owners: HashMap<String, u64>,
    pub(super) next_session: u64,
}

impl InputRegistry {
    /// An empty registry.
    pub fn new() -> InputRegistry {
        InputRegistry::default()
    }

    pub(super) fn lock(&self) -> MutexGuard<'_, RegistryInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(super) fn new_session(&self) -> u64 {
        let mut g = self.lock();
        g.next_session += 1;
        g.next_session
    }

    /// For each name, whether another session than `session` owns it. If
    /// none is and `claim` is set, all are claimed for `session`.
    pub(super) fn check_and_claim(&self, session: u64, names: &[String], claim: bool) -> Vec<bool> {
        let mut g = self.lock();
        let in_use: Vec<bool> = names.iter().map(|n| g.owners.get(n).is_some_and(|&o| o != session)).collect();
        if claim && !in_use.contains(&true) {
            for n in names {
                g.owners.insert(n.clone(), session);
            }
        }
        in_use
    }

    pub(super) fn release(&self, session: u64) {
        self.lock().owners.retain(|_, o| *o != session);
    }

    /// Names currently owned by some session, sorted.
    pub fn claimed(&self) -> Vec<String> {
        let mut v: Vec<String> = self.lock().owners.keys().cloned().collect();
        v.sort();
        v
    }

    /// Whether `name` is owned by a session.
    pub fn is_claimed(&self, name: &str) -> bool {
        self.lock().owners.contains_key(name)
    }
}
