//! What a process keeps of its last preparation: the result of a costly pure function with
//! the inputs it was computed from, reused when the next call's inputs are the same values.
//! A sweep worker prepares point after point; points that vary only controller, sensing,
//! process, timing or plant-mismatch keys give the same robot and path spec, so the path's
//! planning and, for a `[robot]` arm, the workpiece's placement search are done once per
//! worker instead of once per run (docs/sweep.md). Any difference in the inputs computes
//! again, so nothing stale is reused (a NaN never equals itself: it computes again too); a
//! failure is not kept.

use std::sync::{Mutex, PoisonError};

/// The last inputs and result of one function.
pub(crate) struct LastResult<K, V> {
    last: Option<(K, V)>,
    /// Results computed (not reused).
    computed: u64,
}

impl<K: PartialEq, V: Clone> LastResult<K, V> {
    pub(crate) const fn new() -> Self {
        Self {
            last: None,
            computed: 0,
        }
    }

    /// `compute(&key)`, or the kept result when `key` equals the kept inputs.
    pub(crate) fn get_or_try<E>(
        &mut self,
        key: K,
        compute: impl FnOnce(&K) -> Result<V, E>,
    ) -> Result<V, E> {
        if let Some((kept, value)) = &self.last {
            if *kept == key {
                return Ok(value.clone());
            }
        }
        let value = compute(&key)?;
        self.computed += 1;
        self.last = Some((key, value.clone()));
        Ok(value)
    }

    #[cfg(test)]
    pub(crate) fn computed(&self) -> u64 {
        self.computed
    }
}

/// [`LastResult::get_or_try`] on a process-wide memo.
pub(crate) fn reuse_or_try<K: PartialEq, V: Clone, E>(
    memo: &Mutex<LastResult<K, V>>,
    key: K,
    compute: impl FnOnce(&K) -> Result<V, E>,
) -> Result<V, E> {
    memo.lock()
        .unwrap_or_else(PoisonError::into_inner)
        .get_or_try(key, compute)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_inputs_reuse_and_others_compute() {
        let mut memo: LastResult<(u32, f64), u32> = LastResult::new();
        let calls = std::cell::Cell::new(0);
        let double = |k: &(u32, f64)| -> Result<u32, ()> {
            calls.set(calls.get() + 1);
            Ok(2 * k.0)
        };
        assert_eq!(memo.get_or_try((1, 0.5), double), Ok(2));
        assert_eq!(memo.get_or_try((1, 0.5), double), Ok(2));
        assert_eq!(memo.get_or_try((3, 0.5), double), Ok(6));
        assert_eq!(memo.get_or_try((3, f64::NAN), double), Ok(6));
        assert_eq!(memo.get_or_try((3, f64::NAN), double), Ok(6));
        assert_eq!(memo.computed(), 4);
        assert_eq!(calls.get(), 4);
        // A failure is not kept: the last success stays.
        assert_eq!(memo.get_or_try((9, 0.0), |_| Err("no")), Err("no"));
        assert_eq!(memo.get_or_try((3, 0.5), double), Ok(6));
        assert_eq!(memo.computed(), 5);
    }
}
