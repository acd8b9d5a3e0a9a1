//! How the real-time loop sleeps until a node's next deadline.
//!
//! tokio's timer has a resolution of one millisecond: it rounds every deadline up to its
//! next tick and waits with `epoll_wait`'s millisecond timeout, so a node woken by it
//! sends its 10 ms frames anywhere up to 1-2 ms after their deadline (measured with
//! tools/bench-periods in the project's VM: sends spread over 1 ms of phase, p99 of
//! TCU_ClutchCmd's period 10.197 ms against 10.009 for a frame the kernel's broadcast
//! manager sent). On Linux the nodes therefore wait on a `timerfd` armed at the absolute
//! deadline on `CLOCK_MONOTONIC`, the clock std's and tokio's `Instant` read, registered
//! with tokio like a socket: the kernel wakes the loop within microseconds, and a late
//! wake-up still pushes no later deadline back.
use std::time::Duration;

/// The loop's timer: a `timerfd` ([`Wake::precise`]) or tokio's ([`Wake::Tokio`]).
pub enum Wake {
    /// tokio's timer (1 ms resolution); the one tokio's paused test clock drives.
    Tokio,
    /// A `timerfd` at absolute `CLOCK_MONOTONIC` deadlines.
    #[cfg(all(
        target_os = "linux",
        any(feature = "socketcan", feature = "udp_multicast")
    ))]
    TimerFd(precise::TimerFdWake),
}

impl Wake {
    /// A `timerfd` where the platform has one, else tokio's timer, saying why. `start`
    /// is the instant the loop's node times count from; call it inside the runtime.
    pub fn precise(start: tokio::time::Instant) -> Self {
        #[cfg(all(
            target_os = "linux",
            any(feature = "socketcan", feature = "udp_multicast")
        ))]
        match precise::TimerFdWake::new(start) {
            Ok(t) => return Wake::TimerFd(t),
            Err(e) => tracing::warn!(
                "no timerfd ({e}): the cycles wait on tokio's 1 ms timer and may be up to 2 ms late"
            ),
        }
        #[cfg(not(all(
            target_os = "linux",
            any(feature = "socketcan", feature = "udp_multicast")
        )))]
        {
            let _ = start;
            tracing::debug!("no timerfd on this platform: the cycles wait on tokio's 1 ms timer");
        }
        Wake::Tokio
    }

    /// Waits until `start + t`, `start` the instant given to [`Wake::precise`] (for
    /// [`Wake::Tokio`], the one passed here).
    pub async fn until(&mut self, start: tokio::time::Instant, t: Duration) {
        match self {
            Wake::Tokio => tokio::time::sleep_until(start + t).await,
            #[cfg(all(
                target_os = "linux",
                any(feature = "socketcan", feature = "udp_multicast")
            ))]
            Wake::TimerFd(w) => {
                if let Err(e) = w.until(t).await {
                    // Never seen; tokio's timer then, so that no cycle is lost.
                    tracing::warn!("timerfd failed ({e}): this cycle waits on tokio's timer");
                    tokio::time::sleep_until(start + t).await
                }
            }
        }
    }
}

#[cfg(all(
    target_os = "linux",
    any(feature = "socketcan", feature = "udp_multicast")
))]
mod precise {
    use nix::sys::time::TimeSpec;
    use nix::sys::timerfd::{ClockId, Expiration, TimerFd, TimerFlags, TimerSetTimeFlags};
    use std::os::fd::{AsFd, AsRawFd, RawFd};
    use std::time::Duration;
    use tokio::io::unix::AsyncFd;
    use tokio::io::Interest;

    /// The timer, owning its one fd from creation to drop (what tokio's reactor needs).
    pub struct Fd(TimerFd);

    impl AsRawFd for Fd {
        fn as_raw_fd(&self) -> RawFd {
            self.0.as_fd().as_raw_fd()
        }
    }

    pub struct TimerFdWake {
        fd: AsyncFd<Fd>,
        /// `CLOCK_MONOTONIC` at the loop's `start`.
        mono_start: Duration,
        /// The deadline the timer is armed at, so that a wait cancelled by another
        /// branch of the loop's `select!` is not re-armed for nothing.
        armed: Option<Duration>,
    }

    impl TimerFdWake {
        pub fn new(start: tokio::time::Instant) -> std::io::Result<Self> {
            let fd = TimerFd::new(
                ClockId::CLOCK_MONOTONIC,
                TimerFlags::TFD_NONBLOCK | TimerFlags::TFD_CLOEXEC,
            )?;
            // `Instant` reads CLOCK_MONOTONIC on Linux: the two readings back to back
            // tie the node's times to the timer's clock within a microsecond.
            let mono_now = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)?;
            let since_start = start.elapsed();
            let mono_start = Duration::from(mono_now).saturating_sub(since_start);
            // `AsyncFd::with_interest` is deprecated because a type may close or swap
            // the fd it reports while the reactor watches it (tokio #8587); `Fd` owns
            // its one fd from creation to drop, the contract `register_with_interest`
            // asks for, and this crate forbids `unsafe`.
            #[allow(deprecated)]
            let fd = AsyncFd::with_interest(Fd(fd), Interest::READABLE)?;
            Ok(Self {
                fd,
                mono_start,
                armed: None,
            })
        }

        pub async fn until(&mut self, t: Duration) -> std::io::Result<()> {
            let at = self.mono_start + t;
            if self.armed != Some(at) {
                // A zero expiration would disarm the timer: at least 1 ns (long past).
                let at_ts = TimeSpec::from_duration(at.max(Duration::from_nanos(1)));
                self.fd.get_ref().0.set(
                    Expiration::OneShot(at_ts),
                    TimerSetTimeFlags::TFD_TIMER_ABSTIME,
                )?;
                self.armed = Some(at);
            }
            loop {
                let mut guard = self.fd.readable().await?;
                // Reading the expiry count resets readiness; EAGAIN: woken early (a
                // spurious readiness), wait again.
                let mut count = [0u8; 8];
                match guard.try_io(|fd| {
                    nix::unistd::read(&fd.get_ref().0, &mut count).map_err(std::io::Error::from)
                }) {
                    Ok(Ok(_)) => {
                        self.armed = None;
                        return Ok(());
                    }
                    Ok(Err(e)) => return Err(e),
                    Err(_would_block) => continue,
                }
            }
        }
    }
}

#[cfg(all(
    test,
    target_os = "linux",
    any(feature = "socketcan", feature = "udp_multicast")
))]
mod tests {
    use super::*;

    /// The timerfd never wakes the loop before the deadline, and a deadline already
    /// past returns at once (a late loop catches up instead of waiting a cycle).
    #[tokio::test]
    async fn timerfd_wakes_at_absolute_deadlines_never_early() {
        let start = tokio::time::Instant::now();
        let mut w = Wake::precise(start);
        assert!(matches!(w, Wake::TimerFd(_)), "no timerfd on Linux");
        for k in 1..=20u64 {
            let t = Duration::from_millis(2 * k);
            w.until(start, t).await;
            assert!(start.elapsed() >= t, "woken before {t:?}");
        }
        let before = tokio::time::Instant::now();
        w.until(start, Duration::from_millis(1)).await;
        // Past: no wait for another timer round (a generous bound, not a timing figure).
        assert!(before.elapsed() < Duration::from_millis(500));
    }
}
