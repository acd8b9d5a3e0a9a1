//! Named deadlines of a node's cyclic work, in the shape of quinn-proto's `TimerTable`.
//!
//! A node lists its timers as an enum implementing [`Timer`]; the table keeps one
//! deadline per timer. A cyclic timer advances by whole cycles, never "now + cycle",
//! so a late call does not shift every later frame and the mean period stays exact.
use crate::Timestamp;
use std::marker::PhantomData;
use std::time::Duration;

/// A node's timer names. `ALL` lists every timer once; `index` is its position there.
pub trait Timer: Copy + 'static {
    const ALL: &'static [Self];
    fn index(self) -> usize;
}

/// One optional deadline per timer of `T`.
#[derive(Debug, Clone)]
pub struct TimerTable<T: Timer> {
    deadlines: Vec<Option<Timestamp>>,
    _timers: PhantomData<T>,
}

impl<T: Timer> Default for TimerTable<T> {
    fn default() -> Self {
        TimerTable {
            deadlines: vec![None; T::ALL.len()],
            _timers: PhantomData,
        }
    }
}

impl<T: Timer> TimerTable<T> {
    /// Every timer armed at `at` (a node that sends everything at its first call).
    pub fn all_at(at: Timestamp) -> Self {
        let mut t = Self::default();
        for &timer in T::ALL {
            t.set(timer, at);
        }
        t
    }

    pub fn set(&mut self, timer: T, at: Timestamp) {
        self.deadlines[timer.index()] = Some(at);
    }

    pub fn stop(&mut self, timer: T) {
        self.deadlines[timer.index()] = None;
    }

    pub fn get(&self, timer: T) -> Option<Timestamp> {
        self.deadlines[timer.index()]
    }

    /// Whether `timer` is armed and its deadline has come at `now`.
    pub fn is_due(&self, timer: T, now: Timestamp) -> bool {
        self.get(timer).is_some_and(|d| now >= d)
    }

    /// Moves `timer` forward by whole `cycle`s until it lies after `now`.
    pub fn advance_past(&mut self, timer: T, now: Timestamp, cycle: Duration) {
        if let Some(d) = &mut self.deadlines[timer.index()] {
            if cycle.is_zero() {
                *d = now + Duration::from_nanos(1);
                return;
            }
            while *d <= now {
                *d += cycle;
            }
        }
    }

    /// Brings `timer` forward to `at` if it is later (an event that needs the work now).
    pub fn pull_in(&mut self, timer: T, at: Timestamp) {
        if let Some(d) = &mut self.deadlines[timer.index()] {
            *d = (*d).min(at);
        }
    }

    /// The earliest armed deadline.
    pub fn next(&self) -> Option<Timestamp> {
        self.deadlines.iter().flatten().copied().min()
    }

    /// The timers due at `now`, in the order of `T::ALL`.
    pub fn due(&self, now: Timestamp) -> impl Iterator<Item = T> + '_ {
        T::ALL.iter().copied().filter(move |&t| self.is_due(t, now))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Tm {
        Fast,
        Slow,
    }

    impl Timer for Tm {
        const ALL: &'static [Self] = &[Tm::Fast, Tm::Slow];
        fn index(self) -> usize {
            self as usize
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn a_late_call_keeps_the_cycle_grid() {
        let mut t = TimerTable::<Tm>::all_at(Duration::ZERO);
        assert_eq!(
            t.due(Duration::ZERO).collect::<Vec<_>>(),
            [Tm::Fast, Tm::Slow]
        );
        t.advance_past(Tm::Fast, Duration::ZERO, 10 * MS);
        t.advance_past(Tm::Slow, Duration::ZERO, 100 * MS);
        assert_eq!(t.next(), Some(10 * MS));
        // 3 ms late, then 25 ms late: the deadlines stay on multiples of 10 ms.
        t.advance_past(Tm::Fast, 13 * MS, 10 * MS);
        assert_eq!(t.get(Tm::Fast), Some(20 * MS));
        t.advance_past(Tm::Fast, 45 * MS, 10 * MS);
        assert_eq!(t.get(Tm::Fast), Some(50 * MS));
        assert!(!t.is_due(Tm::Slow, 99 * MS) && t.is_due(Tm::Slow, 100 * MS));
    }

    #[test]
    fn stopped_timers_are_never_due_and_pull_in_only_brings_forward() {
        let mut t = TimerTable::<Tm>::all_at(50 * MS);
        t.stop(Tm::Slow);
        assert_eq!(t.due(Duration::from_secs(9)).count(), 1);
        t.pull_in(Tm::Fast, 20 * MS);
        assert_eq!(t.next(), Some(20 * MS));
        t.pull_in(Tm::Fast, 30 * MS);
        assert_eq!(t.get(Tm::Fast), Some(20 * MS));
        t.advance_past(Tm::Fast, 20 * MS, Duration::ZERO);
        assert!(
            t.get(Tm::Fast).is_some_and(|d| d > 20 * MS),
            "a zero cycle still moves on"
        );
    }
}
